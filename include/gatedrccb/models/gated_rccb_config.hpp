#pragma once
// models::GatedRCCBConfig: the knobs of the Gated-RCCB stereo network (docs/NETWORK.md, "Configuration"). The
// switches of the paper's ablation (its Table 3) are fields here; `paper()` is the full model, `cpu()` a small one
// for training on a laptop. The JSON form of this struct lives in io/ (models/ stays engine-only).
//
// Modalities (which cameras the network reads, and how it matches):
//   stereo-rccb-gated  both rectified pairs; the target modality is matched as a stereo pair, the other through the
//                      cross-spectral matching (registration, pose refinement, fusion) and pre-correlation warping.
//   stereo-gated       the gated pair alone (CREStereo's matching on gated features).
//   stereo-rccb        the RCCB pair alone.
//   rccb-gated         gated-left and RCCB-left, a cross-spectral pair that is not rectified: every correlation is
//                      against the other camera's left features through the registration and PCW.
//   mono-gated         gated-left alone: no second view, the correlation is replaced by a learned projection of the
//                      target features (the slices' intensity ratios carry depth: docs/GATED.md).
// A switch that cannot apply to a modality is an error (validate() says which and why).
#include <cstdint>
#include <string>
#include <vector>

#include "../core/error.hpp"
#include "../nn/channel_attention.hpp"
#include "../ops/correlation.hpp"
#include "crestereo_config.hpp"

namespace gatedrccb {
namespace models {

enum class Modality { StereoRccbGated, StereoGated, StereoRccb, RccbGated, MonoGated };
enum class Camera { GatedLeft, GatedRight, RccbLeft, RccbRight };
enum class BackboneKind { MPViT, CREStereo };

inline const char* to_string(Modality m) {
  switch (m) {
    case Modality::StereoRccbGated: return "stereo-rccb-gated";
    case Modality::StereoGated: return "stereo-gated";
    case Modality::StereoRccb: return "stereo-rccb";
    case Modality::RccbGated: return "rccb-gated";
    case Modality::MonoGated: return "mono-gated";
  }
  return "?";
}
inline const char* to_string(Camera c) {
  switch (c) {
    case Camera::GatedLeft: return "gated-left";
    case Camera::GatedRight: return "gated-right";
    case Camera::RccbLeft: return "rccb-left";
    case Camera::RccbRight: return "rccb-right";
  }
  return "?";
}
inline const char* to_string(BackboneKind b) { return b == BackboneKind::MPViT ? "mpvit" : "crestereo"; }
inline const char* to_string(nn::AttentionNorm n) {
  return n == nn::AttentionNorm::Batch ? "batch" : n == nn::AttentionNorm::Group ? "group" : "none";
}

// Parse the names above; throws gatedrccb::Error listing the accepted ones.
inline Modality parse_modality(const std::string& s) {
  for (Modality m : {Modality::StereoRccbGated, Modality::StereoGated, Modality::StereoRccb, Modality::RccbGated,
                     Modality::MonoGated})
    if (s == to_string(m)) return m;
  fail("GatedRCCBConfig", "unknown modality '", s,
       "' (expected stereo-rccb-gated, stereo-gated, stereo-rccb, rccb-gated or mono-gated)");
}
inline Camera parse_camera(const std::string& s) {
  for (Camera c : {Camera::GatedLeft, Camera::GatedRight, Camera::RccbLeft, Camera::RccbRight})
    if (s == to_string(c)) return c;
  fail("GatedRCCBConfig", "unknown camera '", s, "' (expected gated-left, gated-right, rccb-left or rccb-right)");
}
inline BackboneKind parse_backbone(const std::string& s) {
  if (s == "mpvit") return BackboneKind::MPViT;
  if (s == "crestereo") return BackboneKind::CREStereo;
  fail("GatedRCCBConfig", "unknown backbone '", s, "' (expected mpvit or crestereo)");
}
inline nn::AttentionNorm parse_attention_norm(const std::string& s) {
  if (s == "batch") return nn::AttentionNorm::Batch;
  if (s == "group") return nn::AttentionNorm::Group;
  if (s == "none") return nn::AttentionNorm::None;
  fail("GatedRCCBConfig", "unknown norm '", s, "' (expected batch, group or none)");
}

inline bool is_gated(Camera c) { return c == Camera::GatedLeft || c == Camera::GatedRight; }
inline bool is_right(Camera c) { return c == Camera::GatedRight || c == Camera::RccbRight; }

struct GatedRCCBConfig {
  // --- the paper's Table 3 ---
  Modality modality = Modality::StereoRccbGated;
  // Predict on the target camera's grid at s× the gated resolution (s = resolution_ratio) instead of s = 1.
  bool full_resolution = true;
  bool pose_refinement = true;
  // false: F̂ = 1×1 conv of concat(F^g, F^{c|g}) instead of the MS-CAM fusion.
  bool attention_fusion = true;
  BackboneKind backbone = BackboneKind::MPViT;

  // --- cameras ---
  Camera target = Camera::GatedLeft;
  // The RCCB camera's resolution over the gated one's (3 on the paper's rig and in the simulator): s when
  // full_resolution.
  int64_t resolution_ratio = 3;
  // Gated input channels: 5 in the simulator's layout (3 slices + 2 passive), 4 in Gated Stereo's.
  int64_t gated_channels = 5;
  int64_t rccb_channels = 3;

  // --- features ---
  // MPViT variant of both backbones: tiny, xsmall, small or cpu (docs/MPVIT.md).
  std::string mpvit = "small";
  // D: channels of the 1/4 features (the neck's output, or CREStereo's encoder output); half hidden state, half
  // context in the update block.
  int64_t feature_channels = 256;
  // CREStereo backbone (backbone = crestereo): the encoder's stem and layer widths.
  int64_t encoder_stem = 64;
  std::vector<int64_t> encoder_layers{64, 96, 128};
  double drop_path_rate = 0.0;

  // --- cascade (CREStereo's, docs/CRESTEREO.md) ---
  // Iterations at 1/16, 1/8 and 1/4 of the target grid (CREStereo's I/2, I/2, I with I = 10).
  std::vector<int64_t> iterations{5, 5, 10};
  int64_t groups = 4;
  std::vector<CorrelationWindow> search_schedule{{1, 9, 1}, {3, 3, 1}};
  double offset_range = 1.0;
  int64_t attention_heads = 8;
  // The correlation alternates the modality every `modality_period` iterations (target, target, secondary, ...).
  int64_t modality_period = 2;

  // --- cross-spectral matching ---
  // R: the CSM runs at the start of every level (once a depth exists) and every csm_period iterations.
  int64_t csm_period = 2;
  nn::AttentionNorm csm_norm = nn::AttentionNorm::Group;
  int64_t fusion_reduction = 4;
  int64_t posenet_hidden = 64;
  int64_t posenet_downsamples = 3;
  // The PCW depth z = f·b / max(d, min_disparity) (target-grid pixels of the level): a zero flow is "far".
  double min_disparity = 0.01;

  // --- heads ---
  bool albedo_head = true;

  int64_t scale() const { return full_resolution ? resolution_ratio : 1; }
  int64_t candidates() const { return search_schedule.empty() ? 0 : search_schedule[0].rows * search_schedule[0].cols; }
  int64_t correlation_channels() const { return groups * candidates(); }
  int64_t hidden_channels() const { return feature_channels / 2; }
  bool uses_gated() const { return modality != Modality::StereoRccb; }
  bool uses_rccb() const { return modality != Modality::StereoGated && modality != Modality::MonoGated; }
  bool cross_spectral() const { return modality == Modality::StereoRccbGated || modality == Modality::RccbGated; }
  bool target_pair() const { return modality != Modality::RccbGated && modality != Modality::MonoGated; }
  int64_t total_iterations() const {
    int64_t n = 0;
    for (int64_t i : iterations) n += i;
    return n;
  }

  // The full model of the paper: MPViT-small, D = 256, s = 3, every switch on.
  static GatedRCCBConfig paper() { return GatedRCCBConfig{}; }
  // A small model for a 2-core CPU (docs/NETWORK.md gives its parameter count): MPViT-cpu backbones, D = 64,
  // 2/2/4 iterations, a 32-wide PoseNet.
  static GatedRCCBConfig cpu() {
    GatedRCCBConfig c;
    c.mpvit = "cpu";
    c.feature_channels = 64;
    c.encoder_stem = 32;
    c.encoder_layers = {32, 48, 64};
    c.iterations = {2, 2, 4};
    c.attention_heads = 4;
    c.posenet_hidden = 32;
    return c;
  }

  // Throws gatedrccb::Error naming the first knob that is inconsistent, or that cannot apply to the modality.
  void validate() const {
    const char* op = "GatedRCCBConfig";
    const std::string mod = to_string(modality);
    check(gated_channels > 0 && rccb_channels > 0, op, "gated_channels=", gated_channels, " and rccb_channels=",
          rccb_channels, " must be positive");
    check(resolution_ratio >= 1, op, "resolution_ratio must be >= 1, got ", resolution_ratio);
    check(feature_channels >= 8 && feature_channels % 2 == 0 && (feature_channels / 2) % 2 == 0, op,
          "feature_channels must be a multiple of 4 and >= 8, got ", feature_channels);
    check(groups > 0 && feature_channels % groups == 0, op, "groups=", groups, " must divide feature_channels=",
          feature_channels);
    check(attention_heads > 0 && feature_channels % attention_heads == 0, op, "attention_heads=", attention_heads,
          " must divide feature_channels=", feature_channels);
    check(iterations.size() == 3, op, "iterations needs 3 counts (1/16, 1/8, 1/4), got ", iterations.size());
    for (int64_t i : iterations) check(i >= 0, op, "iterations must be >= 0, got ", i);
    check(iterations[2] >= 1, op, "the 1/4 level needs at least 1 iteration, got ", iterations[2]);
    validate_search_schedule(search_schedule, op);
    check(offset_range > 0, op, "offset_range must be positive, got ", offset_range);
    check(modality_period >= 1, op, "modality_period must be >= 1, got ", modality_period);
    check(csm_period >= 1, op, "csm_period must be >= 1, got ", csm_period);
    check(fusion_reduction >= 1 && fusion_reduction <= feature_channels, op, "fusion_reduction=", fusion_reduction,
          " must be in [1, feature_channels=", feature_channels, "]");
    check(posenet_hidden > 0 && posenet_downsamples >= 1, op, "posenet_hidden=", posenet_hidden,
          " and posenet_downsamples=", posenet_downsamples, " must be positive");
    check(min_disparity > 0, op, "min_disparity must be positive, got ", min_disparity);
    check(drop_path_rate >= 0 && drop_path_rate < 1, op, "drop_path_rate must be in [0, 1), got ", drop_path_rate);
    if (backbone == BackboneKind::MPViT)
      check(mpvit == "tiny" || mpvit == "xsmall" || mpvit == "small" || mpvit == "cpu", op, "unknown mpvit variant '",
            mpvit, "' (expected tiny, xsmall, small or cpu)");
    else
      check(encoder_stem > 0 && encoder_layers.size() == 3, op, "the crestereo backbone needs encoder_stem > 0 and 3 ",
            "encoder_layers, got ", encoder_stem, " and ", encoder_layers.size());
    // Switches that need both modalities.
    check(!full_resolution || cross_spectral(), op, "full_resolution needs the RCCB and the gated camera together ",
          "(modality stereo-rccb-gated or rccb-gated); modality ", mod, " has one camera type, set it false");
    check(!pose_refinement || cross_spectral(), op, "pose_refinement refines the RCCB-to-gated pose, which modality ",
          mod, " does not use; set it false");
    check(!attention_fusion || cross_spectral(), op, "attention_fusion fuses gated and RCCB features, which modality ",
          mod, " does not have together; set it false");
    // The target camera must be one the modality reads.
    if (modality == Modality::StereoGated || modality == Modality::MonoGated)
      check(is_gated(target), op, "modality ", mod, " reads no RCCB camera, the target ", to_string(target),
            " must be gated-left or gated-right");
    if (modality == Modality::StereoRccb)
      check(!is_gated(target), op, "modality stereo-rccb reads no gated camera, the target ", to_string(target),
            " must be rccb-left or rccb-right");
    if (modality == Modality::RccbGated || modality == Modality::MonoGated)
      check(!is_right(target), op, "modality ", mod, " reads only the left cameras, the target ", to_string(target),
            " must be a left camera");
    check(!albedo_head || uses_gated(), op, "albedo_head decodes the gated features, which modality ", mod,
          " does not have; set it false");
  }
};

}  // namespace models
}  // namespace gatedrccb
