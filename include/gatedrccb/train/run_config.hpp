#pragma once
// train::RunConfig: everything a training run reads, as one JSON file (docs/CONFIG.md lists every key, its default
// and meaning; train/run_config_presets.hpp has the named presets, `gatedrccb config` prints them).
//
//   { "version": 1,
//     "model": { "name": "gated-rccb", "gated_rccb": { every models::GatedRCCBConfig field } }
//          or  { "name": "crestereo", "crestereo": { every models::CREStereoConfig field }, "iters": 10 },
//          and in both: "recompute_update": false,
//     "data": { "split", "val_split", "crop": [h, w], "batch", "num_workers", "prefetch",
//               "augment": { "flip", "photometric", "scale", "right_shift", "occlusion" } },
//     "losses": { "c1", "c2", "c3", "lidar_gamma", "sequence_gamma", "max_disparity", "cs_training", "lidar",
//                 "views" },
//     "optimizer": { "name", "lr", "weight_decay", "betas": [b1, b2], "eps", "momentum", "grad_clip",
//                    "grad_accum_steps" },
//     "schedule": { "name", "steps", "warmup", "decay_from", "final_lr_ratio" },
//     "intervals": { "log", "checkpoint", "validate" },
//     "seed": 1 }
//
// Enum values are written as the models' to_string names, search windows as [rows, cols, dilation].
// run_config_from_json is strict: an unknown key anywhere, a value of the wrong type or an invalid value is a
// gatedrccb::Error "run_config: <where>: <json path>: <problem>" (an unknown key also says which known key it is
// closest to); a missing key keeps the default of RunConfig{} (the `cpu` preset). The model section is checked by
// the model's own validate(), whose message is kept.
//
// The crop rule (crop_plan below; the trainer applies it): data.crop is in gated-camera pixels for gated-rccb (the
// RCCB images are cut over the same field of view, resolution_ratio times as many pixels) and in image pixels for
// crestereo, and must be a multiple of run_crop_multiple = 32 (every level of the cascade, the 1/32 MPViT stage
// included, then has whole-pixel sizes). A frame smaller than the crop clamps the crop to the frame, and the clamped
// region is padded at the bottom and right up to the next multiple of 32 by edge replication; the padded pixels
// are excluded from every loss (their masks are zero).
//
// Layering: train/ (docs/ARCHITECTURE.md), because it reads the models' config structs; the JSON and file helpers
// come from io/.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <type_traits>
#include <vector>

#include <nlohmann/json.hpp>

#include "../core/error.hpp"
#include "../models/crestereo_config.hpp"
#include "../models/gated_rccb_config.hpp"
#include "../io/atomic_file.hpp"
#include "../io/calibration.hpp"

namespace gatedrccb::train {

// ---- the enums of the run (the models' own enums keep their to_string / parse_* in models/) ---------------------
enum class ModelKind { GatedRCCB, CREStereo };
enum class LidarKind { Sparse, Accumulated };
enum class OptimizerKind { AdamW, Adam, SGD };
enum class ScheduleKind { OneCycle, Piecewise, Constant };

inline const char* to_string(ModelKind m) { return m == ModelKind::GatedRCCB ? "gated-rccb" : "crestereo"; }
inline const char* to_string(LidarKind l) { return l == LidarKind::Sparse ? "sparse" : "accumulated"; }
inline const char* to_string(OptimizerKind o) {
  return o == OptimizerKind::AdamW ? "adamw" : o == OptimizerKind::Adam ? "adam" : "sgd";
}
inline const char* to_string(ScheduleKind s) {
  return s == ScheduleKind::OneCycle ? "onecycle" : s == ScheduleKind::Piecewise ? "piecewise" : "constant";
}

// Parse the names above; throw gatedrccb::Error listing the accepted ones.
inline ModelKind parse_model_kind(const std::string& s) {
  if (s == "gated-rccb") return ModelKind::GatedRCCB;
  if (s == "crestereo") return ModelKind::CREStereo;
  fail("run_config", "unknown model '", s, "' (expected gated-rccb or crestereo)");
}
inline LidarKind parse_lidar_kind(const std::string& s) {
  if (s == "sparse") return LidarKind::Sparse;
  if (s == "accumulated") return LidarKind::Accumulated;
  fail("run_config", "unknown lidar kind '", s, "' (expected sparse or accumulated)");
}
inline OptimizerKind parse_optimizer_kind(const std::string& s) {
  if (s == "adamw") return OptimizerKind::AdamW;
  if (s == "adam") return OptimizerKind::Adam;
  if (s == "sgd") return OptimizerKind::SGD;
  fail("run_config", "unknown optimizer '", s, "' (expected adamw, adam or sgd)");
}
inline ScheduleKind parse_schedule_kind(const std::string& s) {
  if (s == "onecycle") return ScheduleKind::OneCycle;
  if (s == "piecewise") return ScheduleKind::Piecewise;
  if (s == "constant") return ScheduleKind::Constant;
  fail("run_config", "unknown schedule '", s, "' (expected onecycle, piecewise or constant)");
}

// data.crop must be a multiple of this (gated pixels for gated-rccb, image pixels for crestereo).
inline constexpr int64_t run_crop_multiple = 32;

// ---- the sections (defaults: the `cpu` preset, small-scale Gated-RCCB training on a 2-core CPU) ----------------
struct ModelSection {
  ModelKind name = ModelKind::GatedRCCB;
  // Only the section of `name` is written and read; the other keeps its default.
  models::GatedRCCBConfig gated_rccb = models::GatedRCCBConfig::cpu();
  models::CREStereoConfig crestereo = models::CREStereoConfig::cpu_small();
  // crestereo only: I, the iterations per training forward (1/16 and 1/8 run I / coarse_divisor each); the
  // official training uses 10. Gated-RCCB's counts are gated_rccb.iterations.
  int64_t iters = 10;
  // Both models, training only: recompute each cascade iteration's update block in backward instead of keeping its
  // activations (ops/checkpoint.hpp): less memory, one more update-block forward per iteration (docs/TRAINING.md).
  bool recompute_update = false;
};

// Random augmentation of training samples (the ranges are the official CREStereo ones, docs/CONFIG.md).
struct AugmentConfig {
  bool flip = false;         // mirror both views and swap them (left ↔ right), probability 0.5
  bool photometric = true;   // brightness/contrast/gamma in [0.8, 1.2]; gated images: one common gain only
  bool scale = false;        // random scale in [0.6, 1.0] before the crop (intrinsics scaled with it)
  bool right_shift = false;  // small rotation and vertical shift of the right image
  bool occlusion = false;    // occlusion patches on the right image
};

struct DataConfig {
  std::string split = "train";
  std::string val_split = "val";
  std::array<int64_t, 2> crop{64, 128};  // [h, w]; see the crop rule above
  int64_t batch = 1;
  int64_t num_workers = 1;  // loader threads; 0 loads on the training thread
  int64_t prefetch = 2;     // batches read ahead
  AugmentConfig augment;
};

struct LossConfig {
  // L = c1·L_reproj + c2·L_recon + c3·L_lidar (docs/NETWORK.md, "Losses"); for crestereo c3 weighs its L1
  // sequence loss and c1 = c2 = 0. c3 = 0.1: the best of 1, 0.1 and 0.01 in a measured comparison
  // (docs/TRAINING.md, "Loss weights").
  double c1 = 1.0;
  double c2 = 1.0;
  double c3 = 0.1;
  double lidar_gamma = 0.9;       // γ of L_lidar's weights γ^(n−i) (gated-rccb)
  double sequence_gamma = 0.8;    // γ of CREStereo's sequence loss (crestereo)
  double max_disparity = 256.0;   // crestereo: ground truth valid where 0 < d < max_disparity (crop pixels)
  // The paper's cross-spectral training (its Table 3): uni-modal steps (CSM and PCW off) alternating with
  // multi-modal steps. Table 3's "no CS training" is cs_training false with c1 = c2 = 0 and sparse LiDAR.
  bool cs_training = true;
  LidarKind lidar = LidarKind::Accumulated;  // the ground truth of the supervised term
  // gated-rccb: the cameras a multi-modal step predicts, one forward each (empty: model.gated_rccb.target alone).
  // Their losses are averaged over the views, and pairs of predicted views that are a rectified pair or sit on one
  // side of the rig add the depth-consistency term to L_reproj (docs/TRAINING.md, "What one step predicts").
  std::vector<models::Camera> views;
};

struct OptimizerConfig {
  OptimizerKind name = OptimizerKind::AdamW;
  double lr = 4e-4;  // the peak learning rate of the schedule
  double weight_decay = 1e-4;
  std::array<double, 2> betas{0.9, 0.999};  // adam, adamw
  double eps = 1e-8;                        // adam, adamw
  double momentum = 0.9;                    // sgd
  double grad_clip = 1.0;                   // max gradient norm; 0: no clipping
  int64_t grad_accum_steps = 1;             // micro-batches summed per optimizer step
};

struct ScheduleConfig {
  // onecycle: PyTorch's OneCycleLR (cos, div_factor 25, final_div_factor 1e4) with pct_start = warmup / steps;
  // piecewise: linear warm-up from 0 over `warmup` steps, constant to `decay_from`, then linear to
  //            final_lr_ratio·lr at `steps` (CREStereo's: 2 %, 60 %, 5 %);
  // constant: linear warm-up over `warmup` steps, then lr.
  ScheduleKind name = ScheduleKind::OneCycle;
  int64_t steps = 2000;  // optimizer steps of the run
  int64_t warmup = 100;
  int64_t decay_from = 1200;    // piecewise only
  double final_lr_ratio = 0.05;  // piecewise only
};

struct IntervalConfig {  // in optimizer steps; 0 switches the action off (a checkpoint is still written at the end)
  int64_t log = 10;
  int64_t checkpoint = 250;
  int64_t validate = 250;
};

struct RunConfig {
  ModelSection model;
  DataConfig data;
  LossConfig losses;
  OptimizerConfig optimizer;
  ScheduleConfig schedule;
  IntervalConfig intervals;
  uint64_t seed = 1;

  // Throws gatedrccb::Error "run_config: <where>: <json path>: <problem>" for the first inconsistent value (the
  // model section through its own validate()).
  void validate(const std::string& where = "<config>") const;
};

// The crop of one frame under the crop rule above: crop_h × crop_w is cut from the frame (the configured crop,
// clamped to the frame), input_h × input_w the network's input (the cut padded up to a multiple of 32).
struct CropPlan {
  int64_t crop_h = 0, crop_w = 0, input_h = 0, input_w = 0;
};
inline CropPlan crop_plan(const RunConfig& cfg, int64_t frame_h, int64_t frame_w) {
  check(frame_h > 0 && frame_w > 0, "crop_plan", "the frame must be non-empty, got ", frame_h, "x", frame_w);
  auto up = [](int64_t v) { return (v + run_crop_multiple - 1) / run_crop_multiple * run_crop_multiple; };
  CropPlan p;
  p.crop_h = std::min(cfg.data.crop[0], frame_h);
  p.crop_w = std::min(cfg.data.crop[1], frame_w);
  p.input_h = up(p.crop_h);
  p.input_w = up(p.crop_w);
  return p;
}

namespace detail {

// Levenshtein distance (the did-you-mean of unknown keys).
inline size_t edit_distance(const std::string& a, const std::string& b) {
  std::vector<size_t> row(b.size() + 1);
  for (size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (size_t i = 1; i <= a.size(); ++i) {
    size_t diag = row[0];
    row[0] = i;
    for (size_t j = 1; j <= b.size(); ++j) {
      const size_t up = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diag + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diag = up;
    }
  }
  return row[b.size()];
}

[[noreturn]] inline void rc_fail(const std::string& where, const std::string& path, const std::string& msg) {
  fail("run_config", where, ": ", path.empty() ? std::string("(top level)") : path, ": ", msg);
}
inline std::string rc_join(const std::string& path, const std::string& key) {
  return path.empty() ? key : path + "." + key;
}
inline std::string rc_got(const nlohmann::json& v) {
  std::string s = v.dump();
  if (s.size() > 40) s = s.substr(0, 37) + "...";
  return std::string("got ") + v.type_name() + " " + s;
}

// ---- JSON values of the field types ----
inline nlohmann::json rc_to(bool v) { return v; }
inline nlohmann::json rc_to(int64_t v) { return v; }
inline nlohmann::json rc_to(uint64_t v) { return v; }
inline nlohmann::json rc_to(double v) { return v; }
inline nlohmann::json rc_to(const std::string& v) { return v; }
inline nlohmann::json rc_to(const std::vector<int64_t>& v) { return v; }
template <class T, size_t N>
nlohmann::json rc_to(const std::array<T, N>& v) {
  return std::vector<T>(v.begin(), v.end());
}
inline nlohmann::json rc_to(const std::vector<CorrelationWindow>& v) {
  nlohmann::json a = nlohmann::json::array();
  for (const auto& w : v) a.push_back({w.rows, w.cols, w.dilation});
  return a;
}
inline nlohmann::json rc_to(const std::vector<models::Camera>& v) {
  nlohmann::json a = nlohmann::json::array();
  for (models::Camera c : v) a.push_back(models::to_string(c));
  return a;
}
inline nlohmann::json rc_to(nn::AttentionNorm n) { return models::to_string(n); }  // lives in models::, not nn::
template <class E, class = std::enable_if_t<std::is_enum_v<E>>>
nlohmann::json rc_to(E e) {
  return to_string(e);  // models:: or train:: to_string, by argument-dependent lookup
}

struct RcIn {
  const std::string& where;
  std::string path;
  [[noreturn]] void bad(const std::string& msg) const { rc_fail(where, path, msg); }
};

inline void rc_from(const nlohmann::json& j, const RcIn& in, bool& v) {
  if (!j.is_boolean()) in.bad("expected true or false, " + rc_got(j));
  v = j.get<bool>();
}
inline void rc_from(const nlohmann::json& j, const RcIn& in, int64_t& v) {
  if (!j.is_number_integer()) in.bad("expected an integer, " + rc_got(j));
  if (j.is_number_unsigned() && j.get<uint64_t>() > uint64_t(std::numeric_limits<int64_t>::max()))
    in.bad("integer out of range, " + rc_got(j));
  v = j.get<int64_t>();
}
inline void rc_from(const nlohmann::json& j, const RcIn& in, uint64_t& v) {
  if (!j.is_number_integer()) in.bad("expected a non-negative integer, " + rc_got(j));
  if (!j.is_number_unsigned()) in.bad("expected a non-negative integer, " + rc_got(j));
  v = j.get<uint64_t>();
}
inline void rc_from(const nlohmann::json& j, const RcIn& in, double& v) {
  if (!j.is_number()) in.bad("expected a number, " + rc_got(j));
  v = j.get<double>();
  if (!std::isfinite(v)) in.bad("expected a finite number, " + rc_got(j));
}
inline void rc_from(const nlohmann::json& j, const RcIn& in, std::string& v) {
  if (!j.is_string()) in.bad("expected a string, " + rc_got(j));
  v = j.get<std::string>();
}
template <class T>
void rc_from_elem(const nlohmann::json& j, const RcIn& in, size_t i, T& v) {
  rc_from(j[i], RcIn{in.where, in.path + "[" + std::to_string(i) + "]"}, v);
}
inline void rc_from(const nlohmann::json& j, const RcIn& in, std::vector<int64_t>& v) {
  if (!j.is_array()) in.bad("expected an array of integers, " + rc_got(j));
  std::vector<int64_t> r(j.size());
  for (size_t i = 0; i < j.size(); ++i) rc_from_elem(j, in, i, r[i]);
  v = std::move(r);
}
template <class T, size_t N>
void rc_from(const nlohmann::json& j, const RcIn& in, std::array<T, N>& v) {
  if (!j.is_array() || j.size() != N)
    in.bad("expected an array of " + std::to_string(N) + (std::is_integral_v<T> ? " integers, " : " numbers, ") +
           rc_got(j));
  std::array<T, N> r{};
  for (size_t i = 0; i < N; ++i) rc_from_elem(j, in, i, r[i]);
  v = r;
}
inline void rc_from(const nlohmann::json& j, const RcIn& in, std::vector<CorrelationWindow>& v) {
  if (!j.is_array()) in.bad("expected an array of [rows, cols, dilation] windows, " + rc_got(j));
  std::vector<CorrelationWindow> r(j.size());
  for (size_t i = 0; i < j.size(); ++i) {
    const RcIn e{in.where, in.path + "[" + std::to_string(i) + "]"};
    std::array<int64_t, 3> w{};
    if (!j[i].is_array() || j[i].size() != 3) e.bad("expected a window [rows, cols, dilation], " + rc_got(j[i]));
    for (size_t k = 0; k < 3; ++k) rc_from_elem(j[i], e, k, w[k]);
    r[i] = CorrelationWindow{w[0], w[1], w[2]};
  }
  v = std::move(r);
}
template <class E, class Parse>
void rc_from_enum(const nlohmann::json& j, const RcIn& in, E& v, Parse parse) {
  if (!j.is_string()) in.bad("expected a string, " + rc_got(j));
  try {
    v = parse(j.get<std::string>());
  } catch (const Error& e) {
    // "GatedRCCBConfig: unknown modality 'x' (expected ...)": the path replaces the parser's op name.
    std::string msg = e.what();
    const size_t colon = msg.find(": ");
    if (colon != std::string::npos && msg.find(' ') > colon) msg = msg.substr(colon + 2);
    in.bad(msg);
  }
}
inline void rc_from(const nlohmann::json& j, const RcIn& in, models::Modality& v) {
  rc_from_enum(j, in, v, models::parse_modality);
}
inline void rc_from(const nlohmann::json& j, const RcIn& in, models::Camera& v) {
  rc_from_enum(j, in, v, models::parse_camera);
}
inline void rc_from(const nlohmann::json& j, const RcIn& in, std::vector<models::Camera>& v) {
  if (!j.is_array()) in.bad("expected an array of camera names, " + rc_got(j));
  std::vector<models::Camera> r(j.size());
  for (size_t i = 0; i < j.size(); ++i) rc_from_elem(j, in, i, r[i]);
  v = std::move(r);
}
inline void rc_from(const nlohmann::json& j, const RcIn& in, models::BackboneKind& v) {
  rc_from_enum(j, in, v, models::parse_backbone);
}
inline void rc_from(const nlohmann::json& j, const RcIn& in, nn::AttentionNorm& v) {
  rc_from_enum(j, in, v, models::parse_attention_norm);
}
inline void rc_from(const nlohmann::json& j, const RcIn& in, ModelKind& v) { rc_from_enum(j, in, v, parse_model_kind); }
inline void rc_from(const nlohmann::json& j, const RcIn& in, LidarKind& v) { rc_from_enum(j, in, v, parse_lidar_kind); }
inline void rc_from(const nlohmann::json& j, const RcIn& in, OptimizerKind& v) {
  rc_from_enum(j, in, v, parse_optimizer_kind);
}
inline void rc_from(const nlohmann::json& j, const RcIn& in, ScheduleKind& v) {
  rc_from_enum(j, in, v, parse_schedule_kind);
}

// ---- the field lists: one visit per section, shared by the writer, the reader and the key lists ----
// v(key, field) for a value, v.section(key, f) for a nested object whose fields f(v') visits.
template <class V>
void visit_fields(models::GatedRCCBConfig& c, V& v) {
  v("modality", c.modality);
  v("full_resolution", c.full_resolution);
  v("pose_refinement", c.pose_refinement);
  v("attention_fusion", c.attention_fusion);
  v("backbone", c.backbone);
  v("target", c.target);
  v("resolution_ratio", c.resolution_ratio);
  v("gated_channels", c.gated_channels);
  v("rccb_channels", c.rccb_channels);
  v("mpvit", c.mpvit);
  v("feature_channels", c.feature_channels);
  v("encoder_stem", c.encoder_stem);
  v("encoder_layers", c.encoder_layers);
  v("drop_path_rate", c.drop_path_rate);
  v("iterations", c.iterations);
  v("groups", c.groups);
  v("search_schedule", c.search_schedule);
  v("offset_range", c.offset_range);
  v("attention_heads", c.attention_heads);
  v("modality_period", c.modality_period);
  v("csm_period", c.csm_period);
  v("csm_norm", c.csm_norm);
  v("fusion_reduction", c.fusion_reduction);
  v("posenet_hidden", c.posenet_hidden);
  v("posenet_downsamples", c.posenet_downsamples);
  v("min_disparity", c.min_disparity);
  v("albedo_head", c.albedo_head);
}
template <class V>
void visit_fields(models::CREStereoConfig& c, V& v) {
  v("stem_channels", c.stem_channels);
  v("layer_channels", c.layer_channels);
  v("feature_channels", c.feature_channels);
  v("groups", c.groups);
  v("search_schedule", c.search_schedule);
  v("offset_range", c.offset_range);
  v("attention_heads", c.attention_heads);
  v("coarse_divisor", c.coarse_divisor);
}
template <class V>
void visit_fields(AugmentConfig& c, V& v) {
  v("flip", c.flip);
  v("photometric", c.photometric);
  v("scale", c.scale);
  v("right_shift", c.right_shift);
  v("occlusion", c.occlusion);
}
template <class V>
void visit_fields(DataConfig& c, V& v) {
  v("split", c.split);
  v("val_split", c.val_split);
  v("crop", c.crop);
  v("batch", c.batch);
  v("num_workers", c.num_workers);
  v("prefetch", c.prefetch);
  v.section("augment", c.augment);
}
template <class V>
void visit_fields(LossConfig& c, V& v) {
  v("c1", c.c1);
  v("c2", c.c2);
  v("c3", c.c3);
  v("lidar_gamma", c.lidar_gamma);
  v("sequence_gamma", c.sequence_gamma);
  v("max_disparity", c.max_disparity);
  v("cs_training", c.cs_training);
  v("lidar", c.lidar);
  v("views", c.views);
}
template <class V>
void visit_fields(OptimizerConfig& c, V& v) {
  v("name", c.name);
  v("lr", c.lr);
  v("weight_decay", c.weight_decay);
  v("betas", c.betas);
  v("eps", c.eps);
  v("momentum", c.momentum);
  v("grad_clip", c.grad_clip);
  v("grad_accum_steps", c.grad_accum_steps);
}
template <class V>
void visit_fields(ScheduleConfig& c, V& v) {
  v("name", c.name);
  v("steps", c.steps);
  v("warmup", c.warmup);
  v("decay_from", c.decay_from);
  v("final_lr_ratio", c.final_lr_ratio);
}
template <class V>
void visit_fields(IntervalConfig& c, V& v) {
  v("log", c.log);
  v("checkpoint", c.checkpoint);
  v("validate", c.validate);
}

struct RcWriter {
  nlohmann::json j = nlohmann::json::object();
  template <class T>
  void operator()(const char* key, const T& v) {
    j[key] = rc_to(v);
  }
  template <class S>
  void section(const char* key, S& s) {
    RcWriter w;
    visit_fields(s, w);
    j[key] = std::move(w.j);
  }
};
template <class S>
nlohmann::json rc_write(S s) {
  RcWriter w;
  visit_fields(s, w);
  return std::move(w.j);
}

struct RcKeys {
  std::vector<std::string> keys;
  template <class T>
  void operator()(const char* key, const T&) {
    keys.push_back(key);
  }
  template <class S>
  void section(const char* key, S&) {
    keys.push_back(key);
  }
};

// `j` must be an object whose keys are all in `known`.
inline void rc_check_keys(const nlohmann::json& j, const RcIn& in, const std::vector<std::string>& known) {
  if (!j.is_object()) in.bad("expected an object, " + rc_got(j));
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string& k = it.key();
    if (std::find(known.begin(), known.end(), k) != known.end()) continue;
    std::string best;
    size_t best_d = std::numeric_limits<size_t>::max();
    for (const auto& c : known) {
      const size_t d = edit_distance(k, c);
      if (d < best_d) best_d = d, best = c;
    }
    const RcIn at{in.where, rc_join(in.path, k)};
    if (best_d <= 2 && 2 * best_d < std::max(k.size(), best.size())) at.bad("unknown key (did you mean " + best + "?)");
    std::string list;
    for (const auto& c : known) list += (list.empty() ? "" : ", ") + c;
    at.bad("unknown key (expected one of " + list + ")");
  }
}

struct RcReader {
  const nlohmann::json& j;
  RcIn in;
  template <class T>
  void operator()(const char* key, T& v) {
    if (j.contains(key)) rc_from(j[key], RcIn{in.where, rc_join(in.path, key)}, v);
  }
  template <class S>
  void section(const char* key, S& s) {
    if (j.contains(key)) rc_read(j[key], RcIn{in.where, rc_join(in.path, key)}, s);
  }
  template <class S>
  static void rc_read(const nlohmann::json& j, const RcIn& in, S& s) {
    RcKeys k;
    visit_fields(s, k);
    rc_check_keys(j, in, k.keys);
    RcReader r{j, in};
    visit_fields(s, r);
  }
};

}  // namespace detail

// ---- validation ---------------------------------------------------------------------------------------------------
inline void RunConfig::validate(const std::string& where) const {
  auto req = [&](bool ok, const char* path, const auto&... parts) {
    if (!ok) fail("run_config", where, ": ", path, ": ", parts...);
  };
  const bool gated = model.name == ModelKind::GatedRCCB;
  const std::string mod = models::to_string(model.gated_rccb.modality);
  // The model, by its own rules.
  try {
    if (gated)
      model.gated_rccb.validate();
    else
      model.crestereo.validate();
  } catch (const Error& e) {
    fail("run_config", where, ": ", gated ? "model.gated_rccb" : "model.crestereo", ": ", e.what());
  }
  if (!gated) req(model.iters >= 1, "model.iters", "must be >= 1, got ", model.iters);

  req(!data.split.empty(), "data.split", "must not be empty");
  req(!data.val_split.empty(), "data.val_split", "must not be empty");
  for (int64_t v : data.crop)
    req(v > 0 && v % run_crop_multiple == 0, "data.crop", "[", data.crop[0], ", ", data.crop[1],
        "] must be positive multiples of ", run_crop_multiple, gated ? " (gated-camera pixels)" : " (image pixels)");
  req(data.batch >= 1, "data.batch", "must be >= 1, got ", data.batch);
  req(data.num_workers >= 0, "data.num_workers", "must be >= 0, got ", data.num_workers);
  req(data.prefetch >= 0, "data.prefetch", "must be >= 0, got ", data.prefetch);
  if (gated)
    for (auto [on, key] : {std::pair<bool, const char*>{data.augment.flip, "data.augment.flip"},
                           {data.augment.scale, "data.augment.scale"},
                           {data.augment.right_shift, "data.augment.right_shift"},
                           {data.augment.occlusion, "data.augment.occlusion"}})
      req(!on, key, "is one of CREStereo's supervised augmentations, for model crestereo only (the Gated-RCCB ",
          "losses compare the images as the cameras took them and need the left-view LiDAR); set it false");

  const LossConfig& l = losses;
  req(l.c1 >= 0, "losses.c1", "must be >= 0, got ", l.c1);
  req(l.c2 >= 0, "losses.c2", "must be >= 0, got ", l.c2);
  req(l.c3 >= 0, "losses.c3", "must be >= 0, got ", l.c3);
  req(l.c1 + l.c2 + l.c3 > 0, "losses", "c1, c2 and c3 are all 0: nothing to train");
  req(l.lidar_gamma > 0 && l.lidar_gamma <= 1, "losses.lidar_gamma", "must be in (0, 1], got ", l.lidar_gamma);
  req(l.sequence_gamma > 0 && l.sequence_gamma <= 1, "losses.sequence_gamma", "must be in (0, 1], got ",
      l.sequence_gamma);
  req(l.max_disparity > 0, "losses.max_disparity", "must be positive, got ", l.max_disparity);
  if (gated) {
    const models::GatedRCCBConfig& g = model.gated_rccb;
    for (size_t i = 0; i < l.views.size(); ++i) {
      models::GatedRCCBConfig v = g;
      v.target = l.views[i];
      try {
        v.validate();
      } catch (const Error& e) {
        req(false, "losses.views", "camera ", models::to_string(l.views[i]), ": ", e.what());
      }
      for (size_t k = 0; k < i; ++k)
        req(l.views[k] != l.views[i], "losses.views", "lists ", models::to_string(l.views[i]), " twice");
    }
    req(!l.cs_training || g.cross_spectral(), "losses.cs_training",
        "the cross-spectral training alternates uni- and multi-modal steps, which needs both camera types "
        "(modality stereo-rccb-gated or rccb-gated); modality ",
        mod, " has one, set it false");
    req(l.c1 == 0 || g.target_pair() || g.cross_spectral(), "losses.c1",
        "the reprojection loss needs a second view, which modality ", mod, " does not have; set it 0");
    req(l.c2 == 0 || g.albedo_head, "losses.c2",
        "the gated reconstruction loss reads the albedo head, which is off (model.gated_rccb.albedo_head); set it 0");
  } else {
    req(!l.cs_training, "losses.cs_training", "the cross-spectral training is Gated-RCCB's; model crestereo needs false");
    req(l.c1 == 0 && l.c2 == 0, "losses", "model crestereo trains on its L1 sequence loss alone (c3): c1 and c2 must ",
        "be 0, got ", l.c1, " and ", l.c2);
  }

  const OptimizerConfig& o = optimizer;
  req(o.lr > 0, "optimizer.lr", "must be positive, got ", o.lr);
  req(o.weight_decay >= 0, "optimizer.weight_decay", "must be >= 0, got ", o.weight_decay);
  req(o.betas[0] >= 0 && o.betas[0] < 1 && o.betas[1] >= 0 && o.betas[1] < 1, "optimizer.betas", "[", o.betas[0],
      ", ", o.betas[1], "] must lie in [0, 1)");
  req(o.eps > 0, "optimizer.eps", "must be positive, got ", o.eps);
  req(o.momentum >= 0 && o.momentum < 1, "optimizer.momentum", "must be in [0, 1), got ", o.momentum);
  req(o.grad_clip >= 0, "optimizer.grad_clip", "must be >= 0 (0: no clipping), got ", o.grad_clip);
  req(o.grad_accum_steps >= 1, "optimizer.grad_accum_steps", "must be >= 1, got ", o.grad_accum_steps);

  const ScheduleConfig& s = schedule;
  req(s.steps >= 1, "schedule.steps", "must be >= 1, got ", s.steps);
  if (s.name == ScheduleKind::OneCycle)
    req(s.warmup >= 1 && s.warmup < s.steps, "schedule.warmup", "onecycle needs 1 <= warmup < steps = ", s.steps,
        ", got ", s.warmup);
  else
    req(s.warmup >= 0 && s.warmup <= s.steps, "schedule.warmup", "must be in [0, steps = ", s.steps, "], got ",
        s.warmup);
  if (s.name == ScheduleKind::Piecewise)
    req(s.decay_from >= s.warmup && s.decay_from <= s.steps, "schedule.decay_from", "must be in [warmup = ",
        s.warmup, ", steps = ", s.steps, "], got ", s.decay_from);
  req(s.final_lr_ratio >= 0 && s.final_lr_ratio <= 1, "schedule.final_lr_ratio", "must be in [0, 1], got ",
      s.final_lr_ratio);

  req(intervals.log >= 0, "intervals.log", "must be >= 0 (0: off), got ", intervals.log);
  req(intervals.checkpoint >= 0, "intervals.checkpoint", "must be >= 0 (0: only at the end), got ",
      intervals.checkpoint);
  req(intervals.validate >= 0, "intervals.validate", "must be >= 0 (0: off), got ", intervals.validate);
}

// ---- JSON ---------------------------------------------------------------------------------------------------------
inline constexpr int64_t run_config_version = 1;

// The complete JSON of `cfg`: every key, the model section of cfg.model.name only.
inline nlohmann::json to_json(const RunConfig& cfg) {
  nlohmann::json j = nlohmann::json::object();
  j["version"] = run_config_version;
  nlohmann::json m = nlohmann::json::object();
  m["name"] = to_string(cfg.model.name);
  if (cfg.model.name == ModelKind::GatedRCCB) {
    m["gated_rccb"] = detail::rc_write(cfg.model.gated_rccb);
  } else {
    m["crestereo"] = detail::rc_write(cfg.model.crestereo);
    m["iters"] = cfg.model.iters;
  }
  m["recompute_update"] = cfg.model.recompute_update;
  j["model"] = std::move(m);
  j["data"] = detail::rc_write(cfg.data);
  j["losses"] = detail::rc_write(cfg.losses);
  j["optimizer"] = detail::rc_write(cfg.optimizer);
  j["schedule"] = detail::rc_write(cfg.schedule);
  j["intervals"] = detail::rc_write(cfg.intervals);
  j["seed"] = cfg.seed;
  return j;
}

// Strict reading (see the top of this file); `where` names the source in every message (a file name).
inline RunConfig run_config_from_json(const nlohmann::json& j, const std::string& where) {
  using detail::RcIn;
  RunConfig c;
  const RcIn top{where, ""};
  if (!j.is_object()) top.bad("a run configuration is a JSON object, " + detail::rc_got(j));
  detail::rc_check_keys(j, top, {"version", "model", "data", "losses", "optimizer", "schedule", "intervals", "seed"});
  if (j.contains("version")) {
    int64_t v = 0;
    detail::rc_from(j["version"], RcIn{where, "version"}, v);
    if (v != run_config_version)
      RcIn{where, "version"}.bad("this build reads version " + std::to_string(run_config_version) + ", got " +
                                 std::to_string(v));
  }
  if (j.contains("model")) {
    const nlohmann::json& m = j["model"];
    const RcIn in{where, "model"};
    detail::rc_check_keys(m, in, {"name", "gated_rccb", "crestereo", "iters", "recompute_update"});
    if (m.contains("name")) detail::rc_from(m["name"], RcIn{where, "model.name"}, c.model.name);
    const bool gated = c.model.name == ModelKind::GatedRCCB;
    const char* other = gated ? "crestereo" : "gated_rccb";
    if (m.contains(other))
      RcIn{where, std::string("model.") + other}.bad(std::string("this section is for model ") +
                                                     (gated ? "crestereo" : "gated-rccb") + ", but model.name is " +
                                                     to_string(c.model.name));
    if (gated && m.contains("iters"))
      RcIn{where, "model.iters"}.bad("model crestereo only; gated-rccb's counts are model.gated_rccb.iterations");
    if (gated && m.contains("gated_rccb"))
      detail::RcReader::rc_read(m["gated_rccb"], RcIn{where, "model.gated_rccb"}, c.model.gated_rccb);
    if (!gated && m.contains("crestereo"))
      detail::RcReader::rc_read(m["crestereo"], RcIn{where, "model.crestereo"}, c.model.crestereo);
    if (!gated && m.contains("iters")) detail::rc_from(m["iters"], RcIn{where, "model.iters"}, c.model.iters);
    if (m.contains("recompute_update"))
      detail::rc_from(m["recompute_update"], RcIn{where, "model.recompute_update"}, c.model.recompute_update);
  }
  if (j.contains("data")) detail::RcReader::rc_read(j["data"], RcIn{where, "data"}, c.data);
  if (j.contains("losses")) detail::RcReader::rc_read(j["losses"], RcIn{where, "losses"}, c.losses);
  if (j.contains("optimizer")) detail::RcReader::rc_read(j["optimizer"], RcIn{where, "optimizer"}, c.optimizer);
  if (j.contains("schedule")) detail::RcReader::rc_read(j["schedule"], RcIn{where, "schedule"}, c.schedule);
  if (j.contains("intervals")) detail::RcReader::rc_read(j["intervals"], RcIn{where, "intervals"}, c.intervals);
  if (j.contains("seed")) detail::rc_from(j["seed"], RcIn{where, "seed"}, c.seed);
  c.validate(where);
  return c;
}

// Reads and checks a run configuration file; every error names the file ("load_run_config: <path>: ..." for an
// unreadable or malformed file, "run_config: <path>: <json path>: ..." for its content).
inline RunConfig load_run_config(const std::string& path) {
  return run_config_from_json(io::load_json(path, "load_run_config"), path);
}

// Checks `cfg` (an invalid one is never written), then writes its JSON (2-space indent) to a temporary file next to
// `path` and renames it over `path`: an existing file is replaced whole or not at all.
inline void save_run_config(const std::string& path, const RunConfig& cfg) {
  cfg.validate(path);
  io::save_json(path, to_json(cfg), "save_run_config");
}

}  // namespace gatedrccb::train
