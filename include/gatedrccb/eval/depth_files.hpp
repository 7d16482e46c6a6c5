#pragma once
// Depth maps on disk for evaluation (needs the io component): one file per frame id,
//   <id>.png  16-bit PNG, metres × 256 (KITTI convention; 0 = no value), or
//   <id>.npy  float32 (or any dtype io::load_npy reads) metres,
//   <id>.npz  its array arr_0 in metres (the public datasets' LiDAR maps; io/npz.hpp),
// each H×W or 1×H×W. Every value must be finite and >= 0; 8-bit PNGs and multi-channel images are rejected.
// Errors are gatedrccb::Error naming the file.
#include <string>

#include "../io/atomic_file.hpp"
#include "../io/image.hpp"
#include "../io/npy.hpp"
#include "../io/npz.hpp"

namespace gatedrccb::eval {

inline bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

// A 1×H×W float tensor of metres.
inline Tensor<float> load_depth_map(const std::string& path) {
  const char* op = "load_depth_map";
  Tensor<float> t;
  if (ends_with(path, ".png")) {
    const io::ImageInfo info = io::image_info(path);
    if (info.bit_depth != 16) fail(op, path, ": expected a 16-bit PNG (metres × 256), got ", info.bit_depth, " bits");
    if (info.channels != 1) fail(op, path, ": expected one channel, got ", info.channels);
    t = io::load_image<float>(path);
    float* p = t.data();
    for (int64_t i = 0; i < t.numel(); ++i) p[i] = float(double(p[i]) / 256.0);
  } else if (ends_with(path, ".npy")) {
    t = io::load_npy<float>(path).contiguous();
  } else if (ends_with(path, ".npz")) {
    t = io::load_npz<float>(path, "arr_0");
  } else {
    fail(op, path, ": unknown depth file type (expected .png, .npy or .npz)");
  }
  if (t.dim() == 2) t = Tensor<float>::make_view(t, {1, t.size(0), t.size(1)}, {t.size(0) * t.size(1), t.size(1), 1}, t.offset());
  if (t.dim() != 3 || t.size(0) != 1) fail(op, path, ": expected an H×W or 1×H×W depth map, got ", t.shape());
  const float* p = t.data();
  for (int64_t i = 0; i < t.numel(); ++i)
    if (!std::isfinite(p[i]) || p[i] < 0)
      fail(op, path, ": value ", p[i], " at element ", i, " is not a finite depth >= 0");
  return t;
}

// dir/<id>.npy if it exists, else dir/<id>.png; throws naming both when neither exists.
inline std::string find_depth_file(const std::string& dir, const std::string& id) {
  const std::string npy = dir + "/" + id + ".npy", png = dir + "/" + id + ".png";
  if (io::file_exists(npy)) return npy;
  if (io::file_exists(png)) return png;
  fail("find_depth_file", "no depth file for frame ", id, ": neither ", npy, " nor ", png, " exists");
}

// One frame to evaluate: its id (the prediction's file name), day/night, and its ground-truth files (an empty
// dense path: the layout has no accumulated LiDAR, the accumulated ranges then stay empty).
struct EvalItem {
  std::string id;
  bool night = false;
  std::string sparse_path, dense_path;
};

}  // namespace gatedrccb::eval
