#pragma once
// This project's on-disk dataset layout, read for training and `gatedrccb eval` without the simulator (the writer,
// which saves simulated frames, is own_layout_writer.hpp); documented in docs/SIMULATOR.md. One folder per sensor
// stream, like the public gated datasets, and frame ids (6 digits) as file names:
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
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "../core/tensor.hpp"
#include "../io/atomic_file.hpp"
#include "../io/calibration.hpp"
#include "../io/image.hpp"
#include "../io/npy.hpp"
#include "camera.hpp"
#include "dataset.hpp"
#include "gating_json.hpp"
#include "sample.hpp"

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

inline bool frame_complete(const std::string& root, const std::string& id, bool raw) {
  for (const auto& f : OwnLayout::frame_files(id, raw))
    if (!io::file_exists(root + "/" + f)) return false;
  return true;
}

struct SplitEntry {
  std::string id;
  bool night = false;
};

// Reads splits/<name>.txt: "all" gives tagged entries; "train_day" etc. give plain ids (tag from the name).
inline std::vector<SplitEntry> read_split(const std::string& root, const std::string& name) {
  const std::string path = root + "/splits/" + name + ".txt";
  std::vector<SplitEntry> out;
  const bool night_name = name.find("night") != std::string::npos;
  for (const std::string& line : io::read_text_lines(path, "read_split")) {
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
  }
  return out;
}

namespace detail {
inline Tensor<float> load_npy_f32(const std::string& path) { return io::load_npy<float>(path); }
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

inline std::string calibration_path(const std::string& root) { return root + "/calib.json"; }

// The calibration fields of a Sample from the layout's calib.json (cameras gated_left, gated_right, rccb_left,
// rccb_right; poses in the gated-left optical frame).
inline void set_calibration(Sample<float>& f, const io::Calibration& c, const std::string& path) {
  auto cam = [&](const char* name) -> const io::CameraInfo& {
    const auto it = c.cameras.find(name);
    if (it == c.cameras.end()) fail("read_frame", path, ": no camera '", name, "'");
    return it->second;
  };
  f.K_gated_left = K_matrix<float>(intrinsics_from_camera_info(cam("gated_left")));
  f.K_gated_right = K_matrix<float>(intrinsics_from_camera_info(cam("gated_right")));
  f.K_rccb_left = K_matrix<float>(intrinsics_from_camera_info(cam("rccb_left")));
  f.K_rccb_right = K_matrix<float>(intrinsics_from_camera_info(cam("rccb_right")));
  const std::string gl = cam("gated_left").frame_id;
  f.T_gl_gr = calibration_pose<float>(c, gl, cam("gated_right").frame_id);
  f.T_gl_cl = calibration_pose<float>(c, gl, cam("rccb_left").frame_id);
  f.T_gl_cr = calibration_pose<float>(c, gl, cam("rccb_right").frame_id);
}

// One frame as a Sample (sample.hpp): gated slices and passive captures normalised clip(DN, 0, 1023) / 1023 as
// every gated loader does, RCCB in [0, 1], exact depth and LiDAR in metres (from the .npy files; 0 = none) with
// their validity masks, the semantic classes, night, time offset and ego speed from meta/ID.json, and the
// calibration from `calib` (undefined K and T when it is null).
inline Sample<float> read_frame(const std::string& root, const std::string& id, const io::Calibration* calib) {
  Sample<float> f;
  f.ids = {id};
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
  f.lidar_sparse_valid = detail::positive_mask(f.lidar_sparse);
  f.lidar_dense_valid = detail::positive_mask(f.lidar_dense);
  f.semantic = io::load_image<float>(root + "/" + OwnLayout::semantic_dir + "/" + id + ".png");
  const std::string mp = root + "/" + OwnLayout::meta_dir + "/" + id + ".json";
  const nlohmann::json meta = io::load_json(mp, "read_frame");
  if (!meta.is_object() || !meta.contains("daytime") || !meta["daytime"].is_string())
    fail("read_frame", mp, ": missing \"daytime\"");
  f.night = Tensor<float>::scalar(meta["daytime"] == "night" ? 1.f : 0.f);
  auto number = [&](const char* key) {
    if (!meta.contains(key) || !meta[key].is_number() || !std::isfinite(meta[key].get<double>()))
      fail("read_frame", mp, ": \"", key, "\" must be a finite number");
    return float(meta[key].get<double>());
  };
  f.time_offset = Tensor<float>::scalar(number("rccb_time_offset_s"));
  f.ego_speed = Tensor<float>::scalar(number("ego_speed_mps"));
  const Shape& s = f.gated_left.shape();
  for (const Tensor<float>* t : {&f.depth_left, &f.lidar_sparse, &f.lidar_dense, &f.semantic})
    check(t->size(1) == s[1] && t->size(2) == s[2], "read_frame", root, "/", id, ": ground truth ", t->shape(),
          " does not match the gated frames ", s);
  if (calib) set_calibration(f, *calib, calibration_path(root));
  return f;
}

// The same, with the calibration of ROOT/calib.json when the dataset has one.
inline Sample<float> read_frame(const std::string& root, const std::string& id) {
  const std::string cp = calibration_path(root);
  if (!io::file_exists(cp)) return read_frame(root, id, nullptr);
  const io::Calibration c = io::load_calibration(cp);
  return read_frame(root, id, &c);
}

// The frames of one split (splits/<name>.txt); calib.json, when present, is read once.
template <class T = float>
class OwnDataset : public Dataset<T> {
 public:
  OwnDataset(std::string root, const std::string& split) : root_(std::move(root)), entries_(read_split(root_, split)) {
    if (io::file_exists(calibration_path(root_))) {
      calib_ = io::load_calibration(calibration_path(root_));
      has_calib_ = true;
    }
  }
  int64_t size() const override { return int64_t(entries_.size()); }
  const std::vector<SplitEntry>& entries() const { return entries_; }

 protected:
  Sample<T> read(int64_t i) const override {
    return sample_cast<T>(read_frame(root_, entries_[size_t(i)].id, has_calib_ ? &calib_ : nullptr));
  }

 private:
  std::string root_;
  std::vector<SplitEntry> entries_;
  io::Calibration calib_;
  bool has_calib_ = false;
};

}  // namespace gatedrccb::data
