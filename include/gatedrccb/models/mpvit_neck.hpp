#pragma once
// models::MPViTNeck<T>: a light FPN that merges MPViT's four stage outputs into one D-channel map at stride 4
// (docs/MPVIT.md, "The backbone in the library"):
//   out = fuse( Σ_i up_i(lateral_i(f_i)) ),
// lateral_i a 1×1 conv C_i → D with bias, up_i bilinear resampling (interpolate, align_corners = false) to f_0's
// size (the identity for i = 0), fuse one 3×3 conv D → D, padding 1, with bias. state_dict names `lateral.{0..3}`
// and `fuse` (weight, bias each); the convs keep PyTorch's default init. No normalisation and no activation, so the
// neck is linear in its inputs.
// models::MPViTFeatures<T>: backbone + neck, image N×in_channels×H×W → N×D×⌈H/4⌉×⌈W/4⌉; submodules `backbone`
// (an MPViT, built without the classifier) and `neck`.
#include <array>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "../nn/container.hpp"
#include "../nn/conv.hpp"
#include "../ops/arithmetic.hpp"
#include "../ops/interpolate.hpp"
#include "mpvit.hpp"

namespace gatedrccb {
namespace models {

template <class T>
class MPViTNeck : public nn::Module<T> {
 public:
  explicit MPViTNeck(std::array<int64_t, 4> in_channels, int64_t out_channels = 256,
                     Generator& gen = default_generator())
      : nn::Module<T>("MPViTNeck"), in_channels(in_channels), out_channels(out_channels) {
    const char* op = "MPViTNeck";
    check(out_channels >= 1, op, "out_channels must be >= 1, got ", out_channels);
    for (size_t i = 0; i < 4; ++i)
      check(in_channels[i] >= 1, op, "in_channels[", i, "]=", in_channels[i], " must be >= 1");
    lateral = this->register_module("lateral", std::make_shared<nn::ModuleList<T>>());
    for (size_t i = 0; i < 4; ++i)
      laterals.push_back(lateral->push_back(
          std::make_shared<nn::Conv2d<T>>(in_channels[i], out_channels, 1, 1, 0, 1, 1, true, gen)));
    fuse = this->register_module(
        "fuse", std::make_shared<nn::Conv2d<T>>(out_channels, out_channels, 3, 1, 1, 1, 1, true, gen));
  }
  using nn::Module<T>::forward;
  // feats: the four stage outputs (strides 4, 8, 16, 32), B×C_i×H_i×W_i, one batch size; any spatial sizes (each
  // is resampled to feats[0]'s). Returns B×D×H_0×W_0.
  Tensor<T> forward(const std::vector<Tensor<T>>& feats) {
    const char* op = "MPViTNeck";
    if (feats.size() != 4) fail(op, "expected the 4 stage outputs, got ", feats.size(), " tensors");
    for (size_t i = 0; i < 4; ++i) {
      const Tensor<T>& f = feats[i];
      if (!f.defined() || f.dim() != 4 || f.size(1) != in_channels[i] || f.size(0) != feats[0].size(0))
        fail(op, "feature ", i, " must be B×", in_channels[i], "×H×W with the batch of feature 0 (",
             feats[0].defined() && feats[0].dim() > 0 ? feats[0].size(0) : 0, "), got ",
             f.defined() ? f.shape() : Shape{});
    }
    const Int2 size{feats[0].size(2), feats[0].size(3)};
    Tensor<T> sum = laterals[0]->forward(feats[0]);
    for (size_t i = 1; i < 4; ++i) {
      Tensor<T> l = laterals[i]->forward(feats[i]);
      if (l.size(2) != size.h || l.size(3) != size.w) l = interpolate(l, size, InterpMode::Bilinear, false);
      sum = sum + l;
    }
    return fuse->forward(sum);
  }

  std::array<int64_t, 4> in_channels;
  int64_t out_channels;
  std::shared_ptr<nn::ModuleList<T>> lateral;
  std::vector<std::shared_ptr<nn::Conv2d<T>>> laterals;
  std::shared_ptr<nn::Conv2d<T>> fuse;
};

template <class T>
class MPViTFeatures : public nn::Module<T> {
 public:
  explicit MPViTFeatures(MPViTConfig cfg = {}, int64_t out_channels = 256, Generator& gen = default_generator())
      : nn::Module<T>("MPViTFeatures") {
    cfg.classifier = false;
    backbone = this->register_module("backbone", std::make_shared<MPViT<T>>(std::move(cfg), gen));
    neck = this->register_module("neck",
                                 std::make_shared<MPViTNeck<T>>(backbone->out_channels(), out_channels, gen));
  }
  // Image N×in_channels×H×W -> N×D×⌈H/4⌉×⌈W/4⌉.
  Tensor<T> forward(const Tensor<T>& x) override { return neck->forward(backbone->forward_features(x)); }
  int64_t out_channels() const { return neck->out_channels; }

  std::shared_ptr<MPViT<T>> backbone;
  std::shared_ptr<MPViTNeck<T>> neck;
};

}  // namespace models
}  // namespace gatedrccb
