#pragma once
// Reader for the Gated Stereo layout as far as it is known (docs/GATED.md "Gated Stereo", from the stewal-commits forks;
// the public layout is unverified). One folder per recording, named by its start time:
//   ROOT/<rec>/framegrabber/{left,right}/bwv/type{6,7,8,9,10}/image_raw/<5-digit idx>*.tiff   16-bit TIFF, 10-bit
//   ROOT/<rec>/framegrabber/left/lidar_vls128_projected/<idx>*.npz     arr_0 720×1280 z-depth [m] in the left view
//   ROOT/splits/<name>.txt                                            "<rec>,<5-digit idx>" per line
// Active slices are type8, type9, type10 (slices 1–3), normalised clip(DN, 0, 1023) / 1023; the passive
// (ambient) target is type6 at night and type7 by day, normalised clip((DN/1023 − 87/1023)·factor, 0, 1) with
// factor 0.40178904 at night and 1.49722222 by day. Night/day comes from the split's name (…night…) unless the
// entry's recording is listed in ROOT/recording_info_gatedstereo.json with a "daytime" field (true/"day" = day).
// A frame's id for predictions is "<rec>_<idx>" (the comma becomes '_', as Gated2Gated names STF samples).
// Everything is validated and errors name the file.
#include <dirent.h>

#include <algorithm>
#include <string>
#include <vector>

#include "../io/calibration.hpp"
#include "gated2depth.hpp"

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
  const std::string path = detail::regular_file(name) ? name : l.split_path(name);
  const bool night_name = name.find("night") != std::string::npos;
  nlohmann::json info;
  const std::string info_path = l.root + "/recording_info_gatedstereo.json";
  if (detail::regular_file(info_path)) info = io::load_json(info_path, op);
  std::vector<GatedStereoEntry> out;
  for (const auto& s : detail::text_lines(path, op)) {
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

struct GatedStereoFrame {
  Tensor<float> gated_left, gated_right;      // 3×H×W (type8, type9, type10) in [0, 1]
  Tensor<float> passive_left, passive_right;  // 1×H×W ambient target (type6 night / type7 day), normalised
  Tensor<float> lidar;                        // 1×H×W metres in the left view, 0 = no point
};

inline std::string gated_stereo_lidar_path(const GatedStereoLayout& l, const GatedStereoEntry& e) {
  return detail::find_indexed(l.lidar_dir(e.recording), e.idx, ".npz", "read_gated_stereo_frame");
}

inline GatedStereoFrame read_gated_stereo_frame(const GatedStereoLayout& l, const GatedStereoEntry& e) {
  const char* op = "read_gated_stereo_frame";
  GatedStereoFrame f;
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
  for (const char* side : {"left", "right"}) {
    std::vector<Tensor<float>> cs;
    std::vector<std::string> ps;
    for (int type : {8, 9, 10}) {
      ps.push_back(detail::find_indexed(l.gated_dir(e.recording, side, type), e.idx, ".tiff", op));
      Tensor<float> t = detail::load_tiff10(ps.back(), op);
      same(t, ps.back());
      float* p = t.data();
      for (int64_t i = 0; i < t.numel(); ++i) p[i] = std::min(p[i], 1023.f) / 1023.f;
      cs.push_back(t);
    }
    const std::string pp = detail::find_indexed(l.gated_dir(e.recording, side, e.night ? 6 : 7), e.idx, ".tiff", op);
    Tensor<float> pas = detail::load_tiff10(pp, op);
    same(pas, pp);
    const double factor = e.night ? kGatedStereoPassiveFactorNight : kGatedStereoPassiveFactorDay;
    float* p = pas.data();
    for (int64_t i = 0; i < pas.numel(); ++i)
      p[i] = float(std::min(std::max((double(p[i]) - kGatedStereoPassiveDark) / 1023.0 * factor, 0.0), 1.0));
    Tensor<float> g = detail::stack3(cs, ps, op);
    if (std::string(side) == "left") {
      f.gated_left = g;
      f.passive_left = pas;
    } else {
      f.gated_right = g;
      f.passive_right = pas;
    }
  }
  const std::string lp = gated_stereo_lidar_path(l, e);
  f.lidar = detail::load_npz_depth(lp, op);
  if (f.lidar.shape() != first_shape) fail(op, lp, " is ", f.lidar.shape(), " but ", first, " is ", first_shape);
  return f;
}

}  // namespace gatedrccb::data
