#pragma once
// The Gated-RCCB network's inputs, outputs and small parts (docs/NETWORK.md):
//   GatedRCCBInputs<T>   the tensors of one batch (data/ or train/ builds them from data::Sample).
//   GatedRCCBOutput<T>   what a forward returns.
//   make_modality_encoder(config, in_channels, gen): one modality's feature network, image N×C×H×W in [−1, 1] →
//     N×D×H/4×W/4: models::MPViTFeatures (MPViT backbone + neck, docs/MPVIT.md) or CREStereo's BasicEncoder.
//   AlbedoHead<T>(D): the albedo/ambient decoder over the gated 1/4 features: 3×3 conv D→D/2 + ReLU, 2× bilinear,
//     3×3 conv D/2→D/4 + ReLU, 2× bilinear, 3×3 conv D/4→2, sigmoid; channel 0 α̃, channel 1 Λ̃, both in (0, 1) at
//     the gated image's resolution (names `conv1`, `conv2`, `conv3`).
#include <memory>
#include <string>
#include <vector>

#include "../nn/conv.hpp"
#include "../ops/activation.hpp"
#include "../ops/interpolate.hpp"
#include "crestereo_encoder.hpp"
#include "gated_rccb_config.hpp"
#include "mpvit_neck.hpp"

namespace gatedrccb {
namespace models {

// One batch. Images are normalised to [0, 1] (gated: DN/1023; RCCB: 8- or 16-bit scaled); the rectified pairs share
// their intrinsics (K_gated for both gated cameras, K_rccb for both RCCB cameras), given at the images' resolution,
// B×3×3 with B = N or 1. Cameras the modality does not read may be left undefined.
template <class T>
struct GatedRCCBInputs {
  Tensor<T> gated_left, gated_right;  // N×gated_channels×Hg×Wg
  Tensor<T> rccb_left, rccb_right;    // N×rccb_channels×Hc×Wc
  Tensor<T> K_gated, K_rccb;          // B×3×3
  Tensor<T> X_rccb_to_gated;          // B×4×4: p_gated_left = X·p_rccb_left
  Tensor<T> baseline_gated, baseline_rccb;  // N or 1 values, metres (right camera at +b along x)
  Tensor<T> time_offset;              // N or 1 values, seconds (undefined: 0)
};

template <class T>
struct GatedRCCBOutput {
  // Disparity of the target view in target-grid pixels, N×1×H×W at the target size (the target camera's
  // resolution, ×s for a gated target with full_resolution): every iteration's (1/16, 1/8, 1/4 levels in order) in
  // training mode, only the last in eval mode.
  std::vector<Tensor<T>> disparities;
  Tensor<T> depth;       // N×1×H×W, z = f·b / d of the last disparity (metres)
  Tensor<T> xi;          // N×6, the last pose correction ξ of the CSM (zeros when none ran)
  Tensor<T> albedo, ambient;  // N×1×Hg×Wg of the gated camera on the target's side (undefined without the head)
  Tensor<T> K_target;    // B×3×3, intrinsics of the target grid (for the losses)
  Int2 size{0, 0};       // the target size H×W
};

inline MPViTConfig mpvit_variant(const std::string& name) {
  if (name == "tiny") return MPViTConfig::tiny();
  if (name == "xsmall") return MPViTConfig::xsmall();
  if (name == "small") return MPViTConfig::small();
  if (name == "cpu") return MPViTConfig::cpu();
  fail("mpvit_variant", "unknown MPViT variant '", name, "' (expected tiny, xsmall, small or cpu)");
}

template <class T>
std::shared_ptr<nn::Module<T>> make_modality_encoder(const GatedRCCBConfig& c, int64_t in_channels, Generator& gen) {
  if (c.backbone == BackboneKind::MPViT) {
    MPViTConfig m = mpvit_variant(c.mpvit);
    m.in_channels = in_channels;
    m.drop_path_rate = c.drop_path_rate;
    return std::make_shared<MPViTFeatures<T>>(std::move(m), c.feature_channels, gen);
  }
  return std::make_shared<BasicEncoder<T>>(c.encoder_stem, c.encoder_layers, c.feature_channels, gen, in_channels);
}

template <class T>
class AlbedoHead : public nn::Module<T> {
 public:
  explicit AlbedoHead(int64_t channels, Generator& gen = default_generator()) : nn::Module<T>("AlbedoHead") {
    check(channels >= 4, "AlbedoHead", "channels must be >= 4, got ", channels);
    const int64_t c2 = channels / 2, c4 = channels / 4;
    conv1 = this->register_module("conv1", std::make_shared<nn::Conv2d<T>>(channels, c2, 3, 1, 1, 1, 1, true, gen));
    conv2 = this->register_module("conv2", std::make_shared<nn::Conv2d<T>>(c2, c4, 3, 1, 1, 1, 1, true, gen));
    conv3 = this->register_module("conv3", std::make_shared<nn::Conv2d<T>>(c4, 2, 3, 1, 1, 1, 1, true, gen));
  }
  // features N×D×h×w -> N×2×4h×4w.
  Tensor<T> forward(const Tensor<T>& x) override {
    GATEDRCCB_PROFILE("GatedRCCB.albedo_head");
    auto up2 = [](const Tensor<T>& y) {
      return interpolate(y, Int2{2 * y.size(2), 2 * y.size(3)}, InterpMode::Bilinear, false);
    };
    Tensor<T> y = up2(relu(conv1->forward(x)));
    y = up2(relu(conv2->forward(y)));
    return sigmoid(conv3->forward(y));
  }

  std::shared_ptr<nn::Conv2d<T>> conv1, conv2, conv3;
};

}  // namespace models
}  // namespace gatedrccb
