#pragma once
// Calibration JSON (docs/GATED.md, "Calibration files") through nlohmann_json: ROS sensor_msgs/CameraInfo fields per camera
// (K 9, D 5, R 9, P 12, width, height, distortion_model, binning, roi, header), extrinsics as tf entries
// (parent frame_id, child_frame_id, translation {x,y,z} [m], rotation {x,y,z,w}; ROS semantics: the child's pose
// in the parent frame), and an open "extra" object (this project stores the gating parameters and capture timing
// there, see data/own_layout.hpp). Readers validate every field and throw gatedrccb::Error naming the file.
#include <array>
#include <cmath>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "../core/error.hpp"
#include "atomic_file.hpp"

namespace gatedrccb::io {

struct CameraInfo {
  std::string frame_id;
  int64_t width = 0, height = 0;
  std::string distortion_model = "plumb_bob";
  std::array<double, 9> K{}, R{1, 0, 0, 0, 1, 0, 0, 0, 1};
  std::array<double, 5> D{};
  std::array<double, 12> P{};
  int64_t binning_x = 0, binning_y = 0;
  double stamp = 0;  // header.stamp as seconds (secs + nsecs·1e-9)

  // A rectified pinhole camera: K = [f 0 cx; 0 f cy; 0 0 1], P = [K | (−f·baseline, 0, 0)ᵀ].
  static CameraInfo pinhole(std::string frame, int64_t w, int64_t h, double fx, double fy, double cx, double cy,
                            double baseline_x = 0) {
    CameraInfo c;
    c.frame_id = std::move(frame), c.width = w, c.height = h;
    c.K = {fx, 0, cx, 0, fy, cy, 0, 0, 1};
    c.P = {fx, 0, cx, -fx * baseline_x, 0, fy, cy, 0, 0, 0, 1, 0};
    return c;
  }
};

struct Transform {
  std::string parent, child;
  std::array<double, 3> t{0, 0, 0};
  std::array<double, 4> q{0, 0, 0, 1};  // x, y, z, w
};

struct Calibration {
  std::map<std::string, CameraInfo> cameras;  // by name (e.g. "gated_left")
  std::vector<Transform> extrinsics;
  nlohmann::json extra = nlohmann::json::object();
};

namespace detail {
template <size_t N>
nlohmann::json arr(const std::array<double, N>& a) {
  return nlohmann::json(std::vector<double>(a.begin(), a.end()));
}
template <size_t N>
std::array<double, N> get_arr(const nlohmann::json& j, const char* key, const std::string& path, const std::string& where) {
  if (!j.contains(key) || !j[key].is_array() || j[key].size() != N)
    fail("load_calibration", path, ": ", where, ".", key, " must be an array of ", N, " numbers");
  std::array<double, N> a{};
  for (size_t i = 0; i < N; ++i) {
    if (!j[key][i].is_number()) fail("load_calibration", path, ": ", where, ".", key, "[", i, "] is not a number");
    a[i] = j[key][i].get<double>();
    if (!std::isfinite(a[i])) fail("load_calibration", path, ": ", where, ".", key, "[", i, "] is not finite");
  }
  return a;
}
inline double get_num(const nlohmann::json& j, const char* key, const std::string& path, const std::string& where) {
  if (!j.contains(key) || !j[key].is_number()) fail("load_calibration", path, ": ", where, ".", key, " must be a number");
  const double v = j[key].get<double>();
  if (!std::isfinite(v)) fail("load_calibration", path, ": ", where, ".", key, " is not finite");
  return v;
}
}  // namespace detail

inline nlohmann::json camera_info_to_json(const CameraInfo& c) {
  nlohmann::json j;
  const double secs = std::floor(c.stamp);
  j["header"] = {{"seq", 0}, {"stamp", {{"secs", int64_t(secs)}, {"nsecs", int64_t(std::lround((c.stamp - secs) * 1e9))}}},
                 {"frame_id", c.frame_id}};
  j["height"] = c.height, j["width"] = c.width;
  j["distortion_model"] = c.distortion_model;
  j["D"] = detail::arr(c.D), j["K"] = detail::arr(c.K), j["R"] = detail::arr(c.R), j["P"] = detail::arr(c.P);
  j["binning_x"] = c.binning_x, j["binning_y"] = c.binning_y;
  j["roi"] = {{"x_offset", 0}, {"y_offset", 0}, {"height", 0}, {"width", 0}, {"do_rectify", false}};
  return j;
}

// Parses one CameraInfo object; `path` and `where` only name the place in error messages.
inline CameraInfo camera_info_from_json(const nlohmann::json& j, const std::string& path, const std::string& where) {
  if (!j.is_object()) fail("load_calibration", path, ": ", where, " must be an object");
  CameraInfo c;
  // Range-check the doubles before converting: int64_t(1e300) is undefined (UBSan, an input run through
  // fuzz_calibration).
  const double w = detail::get_num(j, "width", path, where), h = detail::get_num(j, "height", path, where);
  // Whole numbers only: a width of 640.5 was truncated to 640 (ROS stores uint32).
  if (!(w >= 1 && h >= 1 && w <= (1 << 16) && h <= (1 << 16) && w == std::floor(w) && h == std::floor(h)))
    fail("load_calibration", path, ": ", where, " has a bad image size ", w, "x", h);
  c.width = int64_t(w), c.height = int64_t(h);
  c.K = detail::get_arr<9>(j, "K", path, where);
  c.R = detail::get_arr<9>(j, "R", path, where);
  c.P = detail::get_arr<12>(j, "P", path, where);
  if (j.contains("D") && j["D"].is_array() && j["D"].empty()) c.D = {};
  else c.D = detail::get_arr<5>(j, "D", path, where);
  if (!(c.K[0] > 0) || !(c.K[4] > 0)) fail("load_calibration", path, ": ", where, ".K has non-positive focal lengths");
  if (j.contains("distortion_model") && j["distortion_model"].is_string())
    c.distortion_model = j["distortion_model"].get<std::string>();
  if (j.contains("binning_x") && j["binning_x"].is_number_integer()) c.binning_x = j["binning_x"].get<int64_t>();
  if (j.contains("binning_y") && j["binning_y"].is_number_integer()) c.binning_y = j["binning_y"].get<int64_t>();
  if (j.contains("header") && j["header"].is_object()) {
    const auto& h = j["header"];
    if (h.contains("frame_id") && h["frame_id"].is_string()) c.frame_id = h["frame_id"].get<std::string>();
    if (h.contains("stamp") && h["stamp"].is_object() && h["stamp"].contains("secs") && h["stamp"]["secs"].is_number())
      c.stamp = h["stamp"]["secs"].get<double>() +
                (h["stamp"].contains("nsecs") && h["stamp"]["nsecs"].is_number() ? h["stamp"]["nsecs"].get<double>() * 1e-9 : 0.0);
  }
  return c;
}

inline nlohmann::json calibration_to_json(const Calibration& c) {
  nlohmann::json j;
  j["cameras"] = nlohmann::json::object();
  for (const auto& [name, cam] : c.cameras) j["cameras"][name] = camera_info_to_json(cam);
  j["extrinsics"] = nlohmann::json::array();
  for (const Transform& t : c.extrinsics)
    j["extrinsics"].push_back({{"header", {{"frame_id", t.parent}}},
                               {"child_frame_id", t.child},
                               {"transform",
                                {{"translation", {{"x", t.t[0]}, {"y", t.t[1]}, {"z", t.t[2]}}},
                                 {"rotation", {{"x", t.q[0]}, {"y", t.q[1]}, {"z", t.q[2]}, {"w", t.q[3]}}}}}});
  j["extra"] = c.extra;
  return j;
}

inline Calibration calibration_from_json(const nlohmann::json& j, const std::string& path) {
  if (!j.is_object()) fail("load_calibration", path, ": top level must be an object");
  Calibration c;
  if (!j.contains("cameras") || !j["cameras"].is_object()) fail("load_calibration", path, ": missing object \"cameras\"");
  for (const auto& [name, cj] : j["cameras"].items()) c.cameras[name] = camera_info_from_json(cj, path, "cameras." + name);
  if (j.contains("extrinsics")) {
    if (!j["extrinsics"].is_array()) fail("load_calibration", path, ": \"extrinsics\" must be an array");
    size_t i = 0;
    for (const auto& e : j["extrinsics"]) {
      const std::string where = "extrinsics[" + std::to_string(i++) + "]";
      Transform t;
      if (!e.is_object() || !e.contains("transform") || !e["transform"].is_object())
        fail("load_calibration", path, ": ", where, " needs a transform object");
      if (e.contains("header") && e["header"].is_object() && e["header"].contains("frame_id") && e["header"]["frame_id"].is_string())
        t.parent = e["header"]["frame_id"].get<std::string>();
      if (e.contains("child_frame_id") && e["child_frame_id"].is_string()) t.child = e["child_frame_id"].get<std::string>();
      const auto& tr = e["transform"];
      if (!tr.contains("translation") || !tr.contains("rotation")) fail("load_calibration", path, ": ", where, " needs translation and rotation");
      t.t = {detail::get_num(tr["translation"], "x", path, where), detail::get_num(tr["translation"], "y", path, where),
             detail::get_num(tr["translation"], "z", path, where)};
      t.q = {detail::get_num(tr["rotation"], "x", path, where), detail::get_num(tr["rotation"], "y", path, where),
             detail::get_num(tr["rotation"], "z", path, where), detail::get_num(tr["rotation"], "w", path, where)};
      const double qn = std::sqrt(t.q[0] * t.q[0] + t.q[1] * t.q[1] + t.q[2] * t.q[2] + t.q[3] * t.q[3]);
      if (!(qn > 1e-12)) fail("load_calibration", path, ": ", where, " has a zero quaternion");
      for (double& v : t.q) v /= qn;  // STF scales its quaternions; normalising undoes that (gated.md §3.5)
      c.extrinsics.push_back(t);
    }
  }
  if (j.contains("extra")) c.extra = j["extra"];
  return c;
}

// Parses a JSON file; throws "<op>: <path>: ..." on I/O or syntax errors.
inline nlohmann::json load_json(const std::string& path, const char* op = "load_json") {
  const auto bytes = read_file_bytes(path, op);
  // Nesting limit: nlohmann parses iteratively but copies and compares recursively, so "[[[[..." 30 000 deep
  // overflowed the stack in load_calibration's copy of "extra" (an input run through fuzz_calibration). The callback drops
  // everything below the limit, so no deep value is ever built.
  constexpr int kMaxDepth = 64;
  bool too_deep = false;
  nlohmann::json j = nlohmann::json::parse(
      bytes.begin(), bytes.end(),
      [&](int depth, nlohmann::json::parse_event_t, nlohmann::json&) {
        if (depth > kMaxDepth) too_deep = true;
        return !too_deep;
      },
      false);
  if (too_deep) fail(op, path, ": JSON nested deeper than ", kMaxDepth, " levels");
  if (j.is_discarded()) fail(op, path, ": not valid JSON (", bytes.size(), " bytes)");
  return j;
}
inline void save_json(const std::string& path, const nlohmann::json& j, const char* op = "save_json") {
  write_file_atomic(path, j.dump(2) + "\n", op);
}

inline Calibration load_calibration(const std::string& path) {
  return calibration_from_json(load_json(path, "load_calibration"), path);
}
inline void save_calibration(const std::string& path, const Calibration& c) {
  save_json(path, calibration_to_json(c), "save_calibration");
}
// A single ROS CameraInfo file (the Gated Stereo calib_gated_{left,right}_bwv.json layout).
inline CameraInfo load_camera_info(const std::string& path) {
  return camera_info_from_json(load_json(path, "load_calibration"), path, "CameraInfo");
}
inline void save_camera_info(const std::string& path, const CameraInfo& c) {
  save_json(path, camera_info_to_json(c), "save_camera_info");
}

}  // namespace gatedrccb::io
