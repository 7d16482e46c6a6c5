#pragma once
// Writer of this project's dataset layout (own_layout.hpp describes the folders): the files of one simulated
// frame (imaging::FrameData), calib.json from the rig, and the split files. Every file goes through a temporary
// name and a rename (io/atomic_file.hpp); meta/ID.json is written last, so a frame interrupted halfway counts as
// incomplete (frame_complete) and is rendered again by a resumed run. The reader does not include this file, so
// reading a dataset does not pull in the simulator.
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>
#include <sys/stat.h>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "../core/tensor.hpp"
#include "../imaging/gating.hpp"
#include "../imaging/simulator.hpp"
#include "../io/atomic_file.hpp"
#include "../io/calibration.hpp"
#include "../io/image.hpp"
#include "../io/npy.hpp"
#include "camera.hpp"
#include "gating_json.hpp"
#include "own_layout.hpp"

namespace gatedrccb::data {

namespace detail {
inline void make_dir(const std::string& p) {
  if (::mkdir(p.c_str(), 0755) != 0 && errno != EEXIST) fail("own_layout", p, ": cannot create folder (", std::strerror(errno), ")");
}
inline void make_dirs(const std::string& path) {
  std::string cur;
  for (size_t i = 0; i <= path.size(); ++i) {
    if (i == path.size() || path[i] == '/') {
      if (!cur.empty() && cur != ".") make_dir(cur);
    }
    if (i < path.size()) cur += path[i];
  }
}

inline void save_npy_f32(const std::string& path, const Tensor<float>& t) { io::save_npy(path, t); }

inline Tensor<float> depth_to_png_values(const Tensor<float>& d) {
  std::vector<float> v = d.to_vector();
  for (float& x : v) {
    const double s = double(x) * kDepthPngScale;
    x = (x > 0 && s <= 65535.0) ? float(std::round(s)) : 0.f;  // beyond 255.99 m: no data in the PNG
  }
  return Tensor<float>::from_vector(d.shape(), v);
}

inline Tensor<float> channel(const Tensor<float>& t, int64_t c) {
  const int64_t h = t.size(1), w = t.size(2);
  std::vector<float> v(t.data() + c * h * w, t.data() + (c + 1) * h * w);
  return Tensor<float>::from_vector({1, h, w}, v);
}
}  // namespace detail

// The rig's calibration (cameras as rectified pinholes, extrinsics in the left gated optical frame, gating).
inline io::Calibration rig_calibration(const imaging::Rig& rig, const imaging::SimConfig& cfg) {
  io::Calibration c;
  auto info = [](const imaging::CameraModel& m, double b) { return camera_info_from_intrinsics(m.name + "_optical", m, b); };
  c.cameras["gated_left"] = info(rig.gated_left, 0);
  c.cameras["gated_right"] = info(rig.gated_right, rig.baseline_gated);
  c.cameras["rccb_left"] = info(rig.rccb_left, 0);
  c.cameras["rccb_right"] = info(rig.rccb_right, rig.baseline_rccb);
  // Optical frames: x right, y down, z forward; world y is up, so a height difference dh becomes y = −dh.
  auto tf = [&](const std::string& child, const imaging::Vec3& p) {
    const imaging::Vec3 d = p - rig.gated_left.pos;
    return io::Transform{"gated_left_optical", child, {d.x, -d.y, d.z}, {0, 0, 0, 1}};
  };
  c.extrinsics.push_back(tf("gated_right_optical", rig.gated_right.pos));
  c.extrinsics.push_back(tf("rccb_left_optical", rig.rccb_left.pos));
  c.extrinsics.push_back(tf("rccb_right_optical", rig.rccb_right.pos));
  io::Transform lid = tf("lidar_vls128", rig.lidar);
  // The LiDAR frame is x forward, y left, z up: rotation from it into the optical frame (a −90°/90° pair).
  lid.q = {0.5, -0.5, 0.5, -0.5};
  c.extrinsics.push_back(lid);
  nlohmann::json& e = c.extra;
  e["gating"] = gating_to_json(cfg.gated.gating);
  e["gated_sensor"] = {{"bits", 10},
                       {"normalisation", "I = clip(DN, 0, 1023) / 1023"},
                       {"model", "I_k = clip(alpha*C_k(z) + Lambda + D_k, 0, 1)"},
                       {"gain_e_per_dn", cfg.gated.gain_e_per_dn},
                       {"read_noise_dn", cfg.gated.read_noise_dn},
                       {"passive_dark_level", cfg.gated.passive_dark},
                       {"passive_exposure_day_us", cfg.gated.exposure_day_us},
                       {"passive_exposure_night_us", cfg.gated.exposure_night_us}};
  e["rccb_sensor"] = {{"channels", "R, C (clear), B"},
                      {"nir_leak", cfg.rccb.nir_leak},
                      {"clear_gain", cfg.rccb.clear_gain},
                      {"hdr_db", cfg.rccb.hdr_db},
                      {"tone_mapping", "Reinhard, log-average mapped to key, gamma 1/2.2"},
                      {"key", cfg.rccb.key},
                      {"cfa", "RCCB 2x2: [R C; C B]"}};
  e["depth"] = {{"png_scale", kDepthPngScale}, {"png_zero", "no data / sky"}, {"kind", "pinhole z in gated_left"}};
  e["lidar"] = {{"sparse_max_range_m", cfg.sparse_max_range}, {"dense_max_range_m", cfg.dense_max_range},
                {"accumulated_scans", cfg.lidar_scans}};
  e["scale"] = cfg.scale;
  e["semantic_classes"] = nlohmann::json::array();
  for (int k = 0; k < imaging::kNumClasses; ++k) e["semantic_classes"].push_back(imaging::class_name(k));
  return c;
}

inline nlohmann::json frame_meta(const imaging::FrameData& f, const std::string& id) {
  const imaging::Vec3 sh = imaging::rccb_capture_shift(f.scene);
  nlohmann::json cargo = nlohmann::json::array();
  for (int32_t o : f.scene.cargo_objects)
    for (const auto& p : f.scene.prims)
      if (p.object == o) {
        const imaging::Vec3 lo = p.box_lo(), hi = p.box_hi();
        cargo.push_back({{"x", 0.5 * (lo.x + hi.x)}, {"z", 0.5 * (lo.z + hi.z)}, {"height", hi.y}});
      }
  return {{"id", id},
          {"daytime", f.night ? "night" : "day"},
          {"fog_sigma_per_m", f.fog},
          {"ego_speed_mps", f.speed},
          {"rccb_time_offset_s", f.time_offset},
          // The RCCB rig at capture, in the left gated optical frame at t = 0: nominal extrinsic + v·t forward.
          {"rccb_capture_shift_m", {sh.x, -sh.y, sh.z}},
          {"seed", f.seed},
          {"frame", f.frame},
          {"lanes", f.scene.lanes},
          {"lost_cargo", cargo}};
}

// Writes every file of one frame (meta last).
inline void write_frame(const std::string& root, const std::string& id, const imaging::FrameData& f) {
  using detail::channel;
  for (const char* side : {"left", "right"}) {
    const bool l = std::strcmp(side, "left") == 0;
    const Tensor<float>& g = l ? f.gated_left : f.gated_right;
    const Tensor<float>& p = l ? f.passive_left : f.passive_right;
    const auto gd = OwnLayout::gated_dirs(side), pd = OwnLayout::passive_dirs(side);
    for (int k = 0; k < 3; ++k) io::save_png16(root + "/" + gd[size_t(k)] + "/" + id + ".png", channel(g, k));
    for (int k = 0; k < 2; ++k) io::save_png16(root + "/" + pd[size_t(k)] + "/" + id + ".png", channel(p, k));
    std::vector<float> rc = (l ? f.rccb_left : f.rccb_right).to_vector();
    for (float& x : rc) x *= 255.f;
    io::save_png8(root + "/" + OwnLayout::rccb_dir(side) + "/" + id + ".png",
                  Tensor<float>::from_vector((l ? f.rccb_left : f.rccb_right).shape(), rc));
    const Tensor<float>& raw = l ? f.rccb_raw_left : f.rccb_raw_right;
    if (raw.defined()) io::save_png16(root + "/" + OwnLayout::rccb_raw_dir(side) + "/" + id + ".png", raw);
    const Tensor<float>& d = l ? f.depth_left : f.depth_right;
    io::save_png16(root + "/" + OwnLayout::depth_dir(side) + "/" + id + ".png", detail::depth_to_png_values(d));
    detail::save_npy_f32(root + "/" + OwnLayout::depth_dir(side) + "/" + id + ".npy", d);
  }
  for (const auto& [dir, t] : {std::pair<const char*, const Tensor<float>*>{OwnLayout::sparse_dir, &f.lidar_sparse},
                               {OwnLayout::dense_dir, &f.lidar_dense}}) {
    io::save_png16(root + "/" + dir + "/" + id + ".png", detail::depth_to_png_values(*t));
    detail::save_npy_f32(root + "/" + dir + "/" + id + ".npy", *t);
  }
  io::save_png8(root + "/" + OwnLayout::semantic_dir + "/" + id + ".png", f.semantic_left);
  io::save_json(root + "/" + OwnLayout::meta_dir + "/" + id + ".json", frame_meta(f, id));
}

inline void prepare_root(const std::string& root, bool raw) {
  detail::make_dirs(root);
  for (const auto& d : OwnLayout::all_dirs(raw)) detail::make_dir(root + "/" + d);
}

// Rewrites the split files from the given frames: test = index % 10 == 9, val = 8, train otherwise.
inline void write_splits(const std::string& root, const std::vector<std::pair<uint64_t, bool>>& frames) {
  std::string all, parts[3][2];
  const char* names[3] = {"train", "val", "test"};
  for (const auto& [i, night] : frames) {
    const std::string id = frame_id(i);
    all += id + (night ? " night\n" : " day\n");
    const int s = i % 10 == 9 ? 2 : i % 10 == 8 ? 1 : 0;
    parts[s][night ? 1 : 0] += id + "\n";
  }
  io::write_file_atomic(root + "/splits/all.txt", all, "write_splits");
  for (int s = 0; s < 3; ++s)
    for (int n = 0; n < 2; ++n)
      io::write_file_atomic(root + "/splits/" + names[s] + (n ? "_night" : "_day") + ".txt", parts[s][n], "write_splits");
}

}  // namespace gatedrccb::data
