#pragma once
// This project's on-disk dataset layout (written by `gatedrccb simulate`, read by training and `gatedrccb eval`);
// documented in docs/SIMULATOR.md. One folder per sensor stream, like the public gated datasets, and frame ids
// (6 digits) as file names:
//   gated{0,1,2}_10bit_{left,right}/ID.png            active slices, 10-bit values in 16-bit PNG
//   gated_passive_{short,long}_10bit_{left,right}/ID.png  passive HDR captures (day 21/108 µs, night 805/1745 µs)
//   rccb_{left,right}_8bit/ID.png                    tone-mapped R, C, B (3-channel 8-bit PNG, channel order R,C,B)
//   rccb_{left,right}_raw16/ID.png                   optional raw RCCB mosaic, linear, 16-bit (--raw)
//   depth_gated_{left,right}/ID.png, ID.npy          exact z-depth: PNG metres×256 (0 = none/sky), .npy float32 m
//   lidar_vls128_gated_left/ID.png, ID.npy           sparse LiDAR projected into the left gated camera
//   lidar_accumulated_gated_left/ID.png, ID.npy      accumulated dense LiDAR (≤ 220 m)
//   semantic_gated_left/ID.png                       class ids (8-bit, imaging::SemanticClass)
//   meta/ID.json                                     daytime, fog, ego speed, RCCB–gated time offset, pose at capture
//   calib.json                                       ROS CameraInfo per camera + extrinsics + gating parameters
//   splits/all.txt ("ID day|night"), splits/{train,val,test}_{day,night}.txt (one ID per line)
// A frame is complete when all its files exist; meta/ID.json is written last, so a frame interrupted halfway is
// redone by a resumed run.
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>
#include <sys/stat.h>
#include <vector>

#include <nlohmann/json.hpp>

#include "../core/tensor.hpp"
#include "../imaging/gating.hpp"
#include "../imaging/simulator.hpp"
#include "../io/atomic_file.hpp"
#include "../io/calibration.hpp"
#include "../io/image.hpp"
#include "../io/npy.hpp"

namespace gatedrccb::data {

inline constexpr double kDepthPngScale = 256.0;  // KITTI convention

inline std::string frame_id(uint64_t i) {
  char b[32];
  std::snprintf(b, sizeof(b), "%06llu", static_cast<unsigned long long>(i));
  return b;
}

struct OwnLayout {
  static std::vector<std::string> gated_dirs(const std::string& side) {
    return {"gated0_10bit_" + side, "gated1_10bit_" + side, "gated2_10bit_" + side};
  }
  static std::vector<std::string> passive_dirs(const std::string& side) {
    return {"gated_passive_short_10bit_" + side, "gated_passive_long_10bit_" + side};
  }
  static std::string rccb_dir(const std::string& side) { return "rccb_" + side + "_8bit"; }
  static std::string rccb_raw_dir(const std::string& side) { return "rccb_" + side + "_raw16"; }
  static std::string depth_dir(const std::string& side) { return "depth_gated_" + side; }
  static constexpr const char* sparse_dir = "lidar_vls128_gated_left";
  static constexpr const char* dense_dir = "lidar_accumulated_gated_left";
  static constexpr const char* semantic_dir = "semantic_gated_left";
  static constexpr const char* meta_dir = "meta";
  static constexpr const char* splits_dir = "splits";

  // Every folder the writer creates.
  static std::vector<std::string> all_dirs(bool raw) {
    std::vector<std::string> d;
    for (const char* s : {"left", "right"}) {
      for (auto& x : gated_dirs(s)) d.push_back(x);
      for (auto& x : passive_dirs(s)) d.push_back(x);
      d.push_back(rccb_dir(s));
      if (raw) d.push_back(rccb_raw_dir(s));
      d.push_back(depth_dir(s));
    }
    d.push_back(sparse_dir), d.push_back(dense_dir), d.push_back(semantic_dir), d.push_back(meta_dir),
        d.push_back(splits_dir);
    return d;
  }
  // Every file of frame `id` (relative to the root).
  static std::vector<std::string> frame_files(const std::string& id, bool raw) {
    std::vector<std::string> f;
    for (const char* s : {"left", "right"}) {
      for (auto& x : gated_dirs(s)) f.push_back(x + "/" + id + ".png");
      for (auto& x : passive_dirs(s)) f.push_back(x + "/" + id + ".png");
      f.push_back(rccb_dir(s) + "/" + id + ".png");
      if (raw) f.push_back(rccb_raw_dir(s) + "/" + id + ".png");
      f.push_back(depth_dir(s) + "/" + id + ".png");
      f.push_back(depth_dir(s) + "/" + id + ".npy");
    }
    for (const char* d : {sparse_dir, dense_dir}) {
      f.push_back(std::string(d) + "/" + id + ".png");
      f.push_back(std::string(d) + "/" + id + ".npy");
    }
    f.push_back(std::string(semantic_dir) + "/" + id + ".png");
    f.push_back(std::string(meta_dir) + "/" + id + ".json");
    return f;
  }
};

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
inline Tensor<float> load_npy_f32(const std::string& path) { return io::load_npy<float>(path); }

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

inline nlohmann::json gating_to_json(const imaging::GatingConfig& g) {
  nlohmann::json j;
  j["model"] = g.use_chebyshev ? "chebyshev_degree6" : "analytic_gate_pulse";
  j["pulse_shape"] = g.pulse == imaging::PulseShape::rectangular ? "rectangular" : "gaussian";
  j["z0_m"] = g.z0;
  j["sigma_per_m"] = g.sigma;
  j["units"] = "C_k in DN/1023 per unit NIR albedo; amplitude in DN/1023*m^2; delay/gate/pulse in range metres (c*t/2)";
  j["slices"] = nlohmann::json::array();
  for (int k = 0; k < 3; ++k) {
    const auto& s = g.slices[size_t(k)];
    j["slices"].push_back({{"amplitude", s.amplitude}, {"delay_m", s.delay_m}, {"gate_m", s.gate_m}, {"pulse_m", s.pulse_m},
                           {"dark_level", g.dark[size_t(k)]}});
  }
  if (g.use_chebyshev) {
    j["chebyshev"] = nlohmann::json::array();
    for (const auto& c : g.cheb) j["chebyshev"].push_back(std::vector<double>(c.begin(), c.end()));
  }
  return j;
}

inline imaging::GatingConfig gating_from_json(const nlohmann::json& j, const std::string& path) {
  imaging::GatingConfig g = imaging::GatingConfig::defaults();
  const char* op = "load_calibration";
  if (!j.is_object() || !j.contains("slices") || !j["slices"].is_array() || j["slices"].size() != 3)
    fail(op, path, ": gating needs 3 slices");
  for (size_t k = 0; k < 3; ++k) {
    const auto& s = j["slices"][k];
    const std::string where = "gating.slices[" + std::to_string(k) + "]";
    g.slices[k] = {io::detail::get_num(s, "amplitude", path, where), io::detail::get_num(s, "delay_m", path, where),
                   io::detail::get_num(s, "gate_m", path, where), io::detail::get_num(s, "pulse_m", path, where)};
    g.dark[k] = io::detail::get_num(s, "dark_level", path, where);
  }
  if (j.contains("pulse_shape") && j["pulse_shape"] == "gaussian") g.pulse = imaging::PulseShape::gaussian;
  if (j.contains("z0_m")) g.z0 = io::detail::get_num(j, "z0_m", path, "gating");
  if (j.contains("sigma_per_m")) g.sigma = io::detail::get_num(j, "sigma_per_m", path, "gating");
  if (j.contains("chebyshev")) {
    const auto& c = j["chebyshev"];
    if (!c.is_array() || c.size() != 3) fail(op, path, ": gating.chebyshev must hold 3 rows of 7");
    for (size_t k = 0; k < 3; ++k) {
      if (!c[k].is_array() || c[k].size() != 7) fail(op, path, ": gating.chebyshev must hold 3 rows of 7");
      for (size_t i = 0; i < 7; ++i) {
        // get<double>() on a string throws nlohmann's type_error, not gatedrccb::Error (an input run through
        // fuzz_calibration).
        if (!c[k][i].is_number() || !std::isfinite(c[k][i].get<double>()))
          fail(op, path, ": gating.chebyshev[", k, "][", i, "] is not a finite number");
        g.cheb[k][i] = c[k][i].get<double>();
      }
    }
    g.use_chebyshev = true;
  }
  try {
    g.validate("load_calibration");
  } catch (const Error& e) {
    fail(op, path, ": ", e.what());
  }
  return g;
}

// The rig's calibration (cameras as rectified pinholes, extrinsics in the left gated optical frame, gating).
inline io::Calibration rig_calibration(const imaging::Rig& rig, const imaging::SimConfig& cfg) {
  io::Calibration c;
  auto info = [](const imaging::CameraModel& m, double b) {
    return io::CameraInfo::pinhole(m.name + "_optical", m.width, m.height, m.fx, m.fy, m.cx, m.cy, b);
  };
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

inline bool frame_complete(const std::string& root, const std::string& id, bool raw) {
  for (const auto& f : OwnLayout::frame_files(id, raw))
    if (!io::file_exists(root + "/" + f)) return false;
  return true;
}

inline void prepare_root(const std::string& root, bool raw) {
  detail::make_dirs(root);
  for (const auto& d : OwnLayout::all_dirs(raw)) detail::make_dir(root + "/" + d);
}

struct SplitEntry {
  std::string id;
  bool night = false;
};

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

// Reads splits/<name>.txt: "all" gives tagged entries; "train_day" etc. give plain ids (tag from the name).
inline std::vector<SplitEntry> read_split(const std::string& root, const std::string& name) {
  const std::string path = root + "/splits/" + name + ".txt";
  const auto b = io::read_file_bytes(path, "read_split");
  std::vector<SplitEntry> out;
  std::string line;
  const bool night_name = name.find("night") != std::string::npos;
  auto flush = [&]() {
    while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
    if (line.empty()) return;
    SplitEntry e;
    const size_t sp = line.find(' ');
    e.id = line.substr(0, sp);
    if (e.id.empty()) fail("read_split", path, ": line '", line, "' has no frame id");  // " day" (found by fuzz_splits)
    for (char c : e.id)
      if (c < '0' || c > '9') fail("read_split", path, ": bad frame id '", e.id, "'");
    if (sp != std::string::npos) {
      const std::string tag = line.substr(sp + 1);
      if (tag != "day" && tag != "night") fail("read_split", path, ": bad day/night tag '", tag, "'");
      e.night = tag == "night";
    } else {
      e.night = night_name;
    }
    out.push_back(e);
    line.clear();
  };
  for (unsigned char c : b) {
    if (c == '\n') flush();
    else line += char(c);
  }
  flush();
  return out;
}

// One frame read back. Gated values normalised (clip(DN, 0, 1023)/1023) as every gated loader does; RCCB in
// [0, 1]; depth and LiDAR in metres (from the .npy files; 0 = none).
struct OwnFrame {
  Tensor<float> gated_left, gated_right;      // 3×H×W
  Tensor<float> passive_left, passive_right;  // 2×H×W
  Tensor<float> rccb_left, rccb_right;        // 3×H'×W'
  Tensor<float> depth_left, depth_right, lidar_sparse, lidar_dense, semantic_left;  // 1×H×W
  nlohmann::json meta;
  bool night = false;
};

namespace detail {
inline Tensor<float> stack_channels(const std::vector<Tensor<float>>& cs, const std::string& what) {
  const int64_t h = cs[0].size(1), w = cs[0].size(2);
  Tensor<float> out = Tensor<float>::empty({int64_t(cs.size()), h, w});
  for (size_t k = 0; k < cs.size(); ++k) {
    check(cs[k].dim() == 3 && cs[k].size(0) == 1 && cs[k].size(1) == h && cs[k].size(2) == w, "read_frame", what,
          ": channel ", k, " has shape ", cs[k].shape(), ", expected [1,", h, ",", w, "]");
    const std::vector<float> v = cs[k].to_vector();
    std::copy(v.begin(), v.end(), out.data() + int64_t(k) * h * w);
  }
  return out;
}
inline Tensor<float> load_gray(const std::string& path, double div, double clip) {
  Tensor<float> t = io::load_image<float>(path);
  check(t.size(0) == 1, "read_frame", path, ": expected one channel, got ", t.shape());
  std::vector<float> v = t.to_vector();
  for (float& x : v) x = float(std::min(double(x), clip) / div);
  return Tensor<float>::from_vector(t.shape(), v);
}
inline Tensor<float> load_depth(const std::string& base) {
  Tensor<float> t = load_npy_f32(base + ".npy");
  check(t.dim() == 3 && t.size(0) == 1, "read_frame", base, ".npy: expected 1×H×W, got ", t.shape());
  for (float v : t.to_vector())
    if (!std::isfinite(v) || v < 0) fail("read_frame", base, ".npy: depth must be finite and >= 0");
  return t;
}
}  // namespace detail

inline OwnFrame read_frame(const std::string& root, const std::string& id) {
  OwnFrame f;
  for (const char* side : {"left", "right"}) {
    const bool l = std::strcmp(side, "left") == 0;
    std::vector<Tensor<float>> g, p;
    for (const auto& d : OwnLayout::gated_dirs(side)) g.push_back(detail::load_gray(root + "/" + d + "/" + id + ".png", 1023.0, 1023.0));
    for (const auto& d : OwnLayout::passive_dirs(side)) p.push_back(detail::load_gray(root + "/" + d + "/" + id + ".png", 1023.0, 1023.0));
    (l ? f.gated_left : f.gated_right) = detail::stack_channels(g, root + "/" + OwnLayout::gated_dirs(side)[0]);
    (l ? f.passive_left : f.passive_right) = detail::stack_channels(p, root + "/" + OwnLayout::passive_dirs(side)[0]);
    const std::string rp = root + "/" + OwnLayout::rccb_dir(side) + "/" + id + ".png";
    Tensor<float> rc = io::load_image<float>(rp);
    check(rc.size(0) == 3, "read_frame", rp, ": expected 3 channels (R, C, B), got ", rc.shape());
    std::vector<float> v = rc.to_vector();
    for (float& x : v) x /= 255.f;
    (l ? f.rccb_left : f.rccb_right) = Tensor<float>::from_vector(rc.shape(), v);
    (l ? f.depth_left : f.depth_right) = detail::load_depth(root + "/" + OwnLayout::depth_dir(side) + "/" + id);
  }
  f.lidar_sparse = detail::load_depth(root + "/" + OwnLayout::sparse_dir + "/" + id);
  f.lidar_dense = detail::load_depth(root + "/" + OwnLayout::dense_dir + "/" + id);
  f.semantic_left = io::load_image<float>(root + "/" + OwnLayout::semantic_dir + "/" + id + ".png");
  const std::string mp = root + "/" + OwnLayout::meta_dir + "/" + id + ".json";
  f.meta = io::load_json(mp, "read_frame");
  if (!f.meta.is_object() || !f.meta.contains("daytime") || !f.meta["daytime"].is_string())
    fail("read_frame", mp, ": missing \"daytime\"");
  f.night = f.meta["daytime"] == "night";
  const Shape& s = f.gated_left.shape();
  for (const Tensor<float>* t : {&f.depth_left, &f.lidar_sparse, &f.lidar_dense, &f.semantic_left})
    check(t->size(1) == s[1] && t->size(2) == s[2], "read_frame", root, "/", id, ": ground truth ", t->shape(),
          " does not match the gated frames ", s);
  return f;
}

}  // namespace gatedrccb::data
