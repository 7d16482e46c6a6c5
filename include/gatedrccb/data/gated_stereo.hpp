#pragma once
// Reader for the Gated Stereo layout as far as it is known (docs/GATED.md "Gated Stereo", from the stewal-commits forks;
// the public layout is unverified). One folder per recording, named by its start time:
//   ROOT/<rec>/framegrabber/{left,right}/bwv/type{6,7,8,9,10}/image_raw/<5-digit idx>*.tiff   16-bit TIFF, 10-bit
//   ROOT/<rec>/framegrabber/left/lidar_vls128_projected/<idx>*.npz     arr_0 720×1280 z-depth [m] in the left view
//   ROOT/splits/<name>.txt                                            "<rec>,<5-digit idx>" per line
// Active slices are type8, type9, type10 (slices 1–3), normalised clip(DN, 0, 1023) / 1023; the passive captures
// type7 and type6 are normalised the same way (Sample::passive_*), and the passive (ambient) target the loader
// trains on is type6 at night and type7 by day, normalised clip((DN/1023 − 87/1023)·factor, 0, 1) with
// factor 0.40178904 at night and 1.49722222 by day (Sample::ambient_*). Night/day comes from the split's name (…night…) unless the
// entry's recording is listed in ROOT/recording_info_gatedstereo.json with a "daytime" field (true/"day" = day).
// A frame's id for predictions is "<rec>_<idx>" (the comma becomes '_', as Gated2Gated names STF samples).
// Everything is validated and errors name the file.
#include <dirent.h>

#include <algorithm>
#include <string>
#include <vector>

#include "../io/calibration.hpp"
#include "dataset.hpp"
#include "gated2depth.hpp"
#include "sample.hpp"

namespace gatedrccb::data {

inline constexpr double kGatedStereoPassiveFactorNight = 0.40178904;
inline constexpr double kGatedStereoPassiveFactorDay = 1.49722222;
inline constexpr double kGatedStereoPassiveDark = 87.0;

struct GatedStereoEntry {
  std::string recording, idx;
  bool night = false;
  std::string id() const { return recording + "_" + idx; }
};

struct GatedStereoLayout {
  std::string root;
  std::string grabber(const std::string& rec, const std::string& side) const {
    return root + "/" + rec + "/framegrabber/" + side;
  }
  std::string gated_dir(const std::string& rec, const std::string& side, int type) const {
    return grabber(rec, side) + "/bwv/type" + std::to_string(type) + "/image_raw";
  }
  std::string lidar_dir(const std::string& rec) const { return grabber(rec, "left") + "/lidar_vls128_projected"; }
  std::string split_path(const std::string& name) const { return root + "/splits/" + name + ".txt"; }
};

namespace detail {
// The one file in `dir` whose name starts with `idx` and ends with `ext` (the names carry a timestamp suffix).
inline std::string find_indexed(const std::string& dir, const std::string& idx, const std::string& ext,
                                const char* op) {
  DIR* d = ::opendir(dir.c_str());
  if (!d) fail(op, dir, ": cannot open folder");
  std::vector<std::string> hits;
  while (dirent* e = ::readdir(d)) {
    const std::string n = e->d_name;
    if (n.size() >= idx.size() + ext.size() && n.compare(0, idx.size(), idx) == 0 &&
        n.compare(n.size() - ext.size(), ext.size(), ext) == 0 &&
        (n.size() == idx.size() + ext.size() || !(n[idx.size()] >= '0' && n[idx.size()] <= '9')))
      hits.push_back(n);
  }
  ::closedir(d);
  std::sort(hits.begin(), hits.end());
  if (hits.empty()) fail(op, dir, ": no file ", idx, "*", ext);
  if (hits.size() > 1) fail(op, dir, ": ", hits.size(), " files match ", idx, "*", ext, " (", hits[0], ", ", hits[1], ")");
  return dir + "/" + hits[0];
}

// One 10-bit TIFF capture as raw DN, 1×H×W.
inline Tensor<float> load_tiff10(const std::string& path, const char* op) {
  const io::ImageInfo info = io::image_info(path);
  if (info.channels != 1) fail(op, path, ": expected one channel, got ", info.channels);
  if (info.bit_depth != 16) fail(op, path, ": expected 16-bit samples (10-bit values), got ", info.bit_depth);
  return io::load_image<float>(path);
}
}  // namespace detail

// Entries of ROOT/splits/<name>.txt (or of `name` itself when it is a path to a file).
inline std::vector<GatedStereoEntry> read_gated_stereo_split(const GatedStereoLayout& l, const std::string& name) {
  const char* op = "read_gated_stereo_split";
  const std::string path = io::file_exists(name) ? name : l.split_path(name);
  const bool night_name = name.find("night") != std::string::npos;
  nlohmann::json info;
  const std::string info_path = l.root + "/recording_info_gatedstereo.json";
  if (io::file_exists(info_path)) info = io::load_json(info_path, op);
  std::vector<GatedStereoEntry> out;
  for (const auto& s : io::read_text_lines(path, op)) {
    const size_t c = s.find(',');
    if (c == std::string::npos || c == 0) fail(op, path, ": line '", s, "' is not '<recording>,<index>'");
    GatedStereoEntry e{s.substr(0, c), s.substr(c + 1), night_name};
    if (!detail::all_digits(e.idx)) fail(op, path, ": bad frame index '", e.idx, "' in line '", s, "'");
    if (e.recording.find('/') != std::string::npos || e.recording == "." || e.recording == "..")
      fail(op, path, ": bad recording name '", e.recording, "'");
    if (info.is_object() && info.contains(e.recording) && info[e.recording].is_object() &&
        info[e.recording].contains("daytime")) {
      const auto& d = info[e.recording]["daytime"];
      if (d.is_boolean()) e.night = !d.get<bool>();
      else if (d.is_string()) e.night = d.get<std::string>() == "night";
      else fail(op, info_path, ": recording ", e.recording, ": 'daytime' must be a boolean or \"day\"/\"night\"");
    }
    out.push_back(e);
  }
  return out;
}

inline std::string gated_stereo_lidar_path(const GatedStereoLayout& l, const GatedStereoEntry& e) {
  return detail::find_indexed(l.lidar_dir(e.recording), e.idx, ".npz", "read_gated_stereo_frame");
}

// One frame as a Sample: gated_{left,right} (type8, type9, type10), passive_{left,right} (type7 as the short and
// type6 as the long capture, normalised as the slices), ambient_{left,right} (the loader's passive target: type6
// at night, type7 by day, dark level and daytime factor applied), lidar_sparse (+ valid) and night.
inline Sample<float> read_gated_stereo_frame(const GatedStereoLayout& l, const GatedStereoEntry& e) {
  const char* op = "read_gated_stereo_frame";
  Sample<float> f;
  f.ids = {e.id()};
  f.night = Tensor<float>::scalar(e.night ? 1.f : 0.f);
  std::string first;
  Shape first_shape;
  auto same = [&](const Tensor<float>& t, const std::string& p) {
    if (first.empty()) {
      first = p;
      first_shape = t.shape();
    } else if (t.shape() != first_shape) {
      fail(op, p, " is ", t.shape(), " but ", first, " is ", first_shape);
    }
  };
  auto normalise = [](const Tensor<float>& t) {
    Tensor<float> out = Tensor<float>::empty(t.shape());
    const float* p = t.data();
    float* q = out.data();
    for (int64_t i = 0; i < t.numel(); ++i) q[i] = std::min(p[i], 1023.f) / 1023.f;
    return out;
  };
  for (const char* side : {"left", "right"}) {
    std::vector<Tensor<float>> cs;
    std::vector<std::string> ps;
    for (int type : {8, 9, 10}) {
      ps.push_back(detail::find_indexed(l.gated_dir(e.recording, side, type), e.idx, ".tiff", op));
      Tensor<float> t = detail::load_tiff10(ps.back(), op);
      same(t, ps.back());
      cs.push_back(normalise(t));
    }
    std::vector<Tensor<float>> passive;
    std::vector<std::string> pps;
    Tensor<float> amb;
    for (int type : {7, 6}) {
      pps.push_back(detail::find_indexed(l.gated_dir(e.recording, side, type), e.idx, ".tiff", op));
      const Tensor<float> raw = detail::load_tiff10(pps.back(), op);
      same(raw, pps.back());
      if (type == (e.night ? 6 : 7)) {
        amb = Tensor<float>::empty(raw.shape());
        const double factor = e.night ? kGatedStereoPassiveFactorNight : kGatedStereoPassiveFactorDay;
        const float* p = raw.data();
        float* a = amb.data();
        for (int64_t i = 0; i < raw.numel(); ++i)
          a[i] = float(std::min(std::max((double(p[i]) - kGatedStereoPassiveDark) / 1023.0 * factor, 0.0), 1.0));
      }
      passive.push_back(normalise(raw));
    }
    const bool left = std::string(side) == "left";
    (left ? f.gated_left : f.gated_right) = detail::stack3(cs, ps, op);
    (left ? f.passive_left : f.passive_right) = detail::stack3(passive, pps, op);
    (left ? f.ambient_left : f.ambient_right) = amb;
  }
  const std::string lp = gated_stereo_lidar_path(l, e);
  f.lidar_sparse = detail::load_npz_depth(lp, op);
  if (f.lidar_sparse.shape() != first_shape)
    fail(op, lp, " is ", f.lidar_sparse.shape(), " but ", first, " is ", first_shape);
  f.lidar_sparse_valid = detail::positive_mask(f.lidar_sparse);
  return f;
}

// The frames of one split (ROOT/splits/<name>.txt, or a path to a split file).
template <class T = float>
class GatedStereoDataset : public Dataset<T> {
 public:
  GatedStereoDataset(GatedStereoLayout layout, const std::string& split)
      : layout_(std::move(layout)), entries_(read_gated_stereo_split(layout_, split)) {}
  int64_t size() const override { return int64_t(entries_.size()); }
  const std::vector<GatedStereoEntry>& entries() const { return entries_; }

 protected:
  Sample<T> read(int64_t i) const override { return sample_cast<T>(read_gated_stereo_frame(layout_, entries_[size_t(i)])); }

 private:
  GatedStereoLayout layout_;
  std::vector<GatedStereoEntry> entries_;
};

}  // namespace gatedrccb::data
