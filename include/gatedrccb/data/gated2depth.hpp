#pragma once
// Reader for the Gated2Depth layout (docs/GATED.md "Gated2Depth"; DENSE download of gruberto/Gated2Depth):
//   ROOT/data/real/gated{0,1,2}_10bit/<id>.png          16-bit PNG holding 10-bit values 0..1023 (720×1280)
//   ROOT/data/real/depth_hdl64_gated_compressed/<id>.npz  key arr_0, float32 720×1280 z-depth [m], 0 = no point
//   ROOT/data/sim/{gated{0,1,2}_10bit, depth_compressed}  the synthetic (GTA V) part, dense depth
//   ROOT/splits/{real,syn}_{train,val,test}_{day,night}.txt  one 5-digit id per line
// Gated values are normalised as every gated loader does, clip(DN, 0, 1023) / 1023. Everything is validated
// (one channel, 16 bits, equal sizes, finite non-negative depth of the gated size) and errors name the file.
#include <string>
#include <vector>

#include "../io/atomic_file.hpp"
#include "../io/image.hpp"
#include "../io/npz.hpp"
#include "dataset.hpp"
#include "sample.hpp"

namespace gatedrccb::data {

struct Gated2DepthLayout {
  std::string root;
  bool real = true;  // false: the synthetic part
  std::string data_dir() const { return root + (real ? "/data/real" : "/data/sim"); }
  std::string gated_path(int k, const std::string& id) const {
    return data_dir() + "/gated" + std::to_string(k) + "_10bit/" + id + ".png";
  }
  std::string lidar_path(const std::string& id) const {
    return data_dir() + (real ? "/depth_hdl64_gated_compressed/" : "/depth_compressed/") + id + ".npz";
  }
  std::string split_path(const std::string& name) const { return root + "/splits/" + name + ".txt"; }
};

struct IdEntry {
  std::string id;
  bool night = false;
};

namespace detail {
inline bool all_digits(const std::string& s) {
  if (s.empty()) return false;
  for (char c : s)
    if (c < '0' || c > '9') return false;
  return true;
}

// One 10-bit gated capture as 1×H×W in [0, 1].
inline Tensor<float> load_gated10(const std::string& path, const char* op) {
  const io::ImageInfo info = io::image_info(path);
  if (info.channels != 1) fail(op, path, ": expected one channel, got ", info.channels);
  if (info.bit_depth != 16) fail(op, path, ": expected 16-bit samples (10-bit values), got ", info.bit_depth);
  Tensor<float> t = io::load_image<float>(path);
  float* p = t.data();
  for (int64_t i = 0; i < t.numel(); ++i) p[i] = std::min(p[i], 1023.f) / 1023.f;
  return t;
}

// An .npz depth map (arr_0, H×W or 1×H×W) as 1×H×W metres; finite and >= 0.
inline Tensor<float> load_npz_depth(const std::string& path, const char* op) {
  Tensor<float> t = io::load_npz<float>(path, "arr_0");
  if (t.dim() == 2) t = Tensor<float>::make_view(t, {1, t.size(0), t.size(1)}, {t.numel(), t.size(1), 1}, 0);
  if (t.dim() != 3 || t.size(0) != 1) fail(op, path, ": expected an H×W depth map, got ", t.shape());
  const float* p = t.data();
  for (int64_t i = 0; i < t.numel(); ++i)
    if (!std::isfinite(p[i]) || p[i] < 0) fail(op, path, ": depth ", p[i], " at element ", i, " is not finite and >= 0");
  return t;
}

inline Tensor<float> stack3(const std::vector<Tensor<float>>& cs, const std::vector<std::string>& paths,
                            const char* op) {
  const int64_t h = cs[0].size(1), w = cs[0].size(2);
  Tensor<float> out = Tensor<float>::empty({int64_t(cs.size()), h, w});
  for (size_t k = 0; k < cs.size(); ++k) {
    if (cs[k].size(1) != h || cs[k].size(2) != w)
      fail(op, paths[k], " is ", cs[k].shape(), " but ", paths[0], " is ", cs[0].shape());
    std::copy(cs[k].data(), cs[k].data() + h * w, out.data() + int64_t(k) * h * w);
  }
  return out;
}
}  // namespace detail

// ids of ROOT/splits/<name>.txt; night when the name says so (real_test_night, ...).
inline std::vector<IdEntry> read_gated2depth_split(const Gated2DepthLayout& l, const std::string& name) {
  const std::string path = l.split_path(name);
  std::vector<IdEntry> out;
  const bool night = name.find("night") != std::string::npos;
  for (const auto& s : io::read_text_lines(path, "read_gated2depth_split")) {
    if (!detail::all_digits(s)) fail("read_gated2depth_split", path, ": bad sample id '", s, "'");
    out.push_back({s, night});
  }
  return out;
}

// One frame as a Sample: gated_left (3×H×W, slices 0..2 in [0, 1]) and the depth map, which is lidar_sparse (with
// lidar_sparse_valid) for the real part and depth_left (dense) for the synthetic one. night stays undefined: only
// the split says it (the IdEntry overload).
inline Sample<float> read_gated2depth_frame(const Gated2DepthLayout& l, const std::string& id) {
  const char* op = "read_gated2depth_frame";
  std::vector<Tensor<float>> cs;
  std::vector<std::string> paths;
  for (int k = 0; k < 3; ++k) {
    paths.push_back(l.gated_path(k, id));
    cs.push_back(detail::load_gated10(paths.back(), op));
  }
  Sample<float> f;
  f.ids = {id};
  f.gated_left = detail::stack3(cs, paths, op);
  const std::string lp = l.lidar_path(id);
  const Tensor<float> depth = detail::load_npz_depth(lp, op);
  if (depth.size(1) != f.gated_left.size(1) || depth.size(2) != f.gated_left.size(2))
    fail(op, lp, " is ", depth.shape(), " but the gated frame ", paths[0], " is ", cs[0].shape());
  if (l.real) {
    f.lidar_sparse = depth;
    f.lidar_sparse_valid = detail::positive_mask(depth);
  } else {
    f.depth_left = depth;
  }
  return f;
}
inline Sample<float> read_gated2depth_frame(const Gated2DepthLayout& l, const IdEntry& e) {
  Sample<float> f = read_gated2depth_frame(l, e.id);
  f.night = Tensor<float>::scalar(e.night ? 1.f : 0.f);
  return f;
}

// The frames of one split (ROOT/splits/<name>.txt).
template <class T = float>
class Gated2DepthDataset : public Dataset<T> {
 public:
  Gated2DepthDataset(Gated2DepthLayout layout, const std::string& split)
      : layout_(std::move(layout)), entries_(read_gated2depth_split(layout_, split)) {}
  int64_t size() const override { return int64_t(entries_.size()); }
  const std::vector<IdEntry>& entries() const { return entries_; }

 protected:
  Sample<T> read(int64_t i) const override { return sample_cast<T>(read_gated2depth_frame(layout_, entries_[size_t(i)])); }

 private:
  Gated2DepthLayout layout_;
  std::vector<IdEntry> entries_;
};

}  // namespace gatedrccb::data
