#pragma once
// models::MPViT<T>: the Multi-Path Vision Transformer backbone (docs/MPVIT.md) from the encoder parts of
// mpvit_blocks.hpp and the existing layers, with the public code's module tree and state_dict names
// (youngwanLEE/MPViT, mpvit.py). Classes (public name in brackets) and their members in registration order:
//   Conv2dBN [Conv2d_BN](in, out, k, stride, pad, act): `conv` (k×k, no bias), `bn`, `act_layer` (Hardswish or
//     Identity). Conv weight N(0, 2/(k·k·out)).
//   DWConv2dBN [DWConv2d_BN](in, out, k, stride): `dwconv` (k×k, groups = out, padding (k−1)/2, no bias), `pwconv`
//     (1×1, no bias), `bn`, `act` (Hardswish). Both conv weights N(0, 2/(k·k·out)), not divided by the groups.
//   DWCPatchEmbed(in, embed, patch_size, stride): `patch_conv` (a DWConv2dBN).
//   PatchEmbedStage [Patch_Embed_stage](C, P, is_pool): `patch_embeds.{j}`, P DWCPatchEmbed 3×3 applied as a chain
//     (stride 2 in unit 0 when is_pool); forward returns the P token maps.
//   ResBlock (the stage's `InvRes`)(C): `conv1` (1×1 Conv2dBN + Hardswish), `dwconv` (3×3 depthwise, no bias),
//     `norm` (BN), `act`, `conv2` (1×1 Conv2dBN, no activation); x + branch(x). Its own init: every conv
//     N(0, 2/fan_out), fan_out = k·k·out / groups (so the depthwise conv has std √(2/9)).
//   MHCAStage [MHCA_stage](C, C_out, L, heads, r, P, drop_path_list): `mhca_blks.{j}` (P MHCAEncoder), `InvRes`,
//     `aggregate` (1×1 Conv2dBN (P+1)·C → C_out + Hardswish); forward(maps) = aggregate(cat[InvRes(maps[0]),
//     enc_0(maps[0]), ..., enc_{P−1}(maps[P−1])]).
//   ClsHead [Cls_head](C, classes): `cls` Linear, on the global average pool.
//   MPViT(config): `stem.{0,1}` (Conv2dBN 3×3 stride 2 pad 1 + Hardswish, in → C1/2 → C1), `patch_embed_stages.{s}`,
//     `mhca_stages.{s}`, and `cls_head` only with config.classifier. Its constructor then applies
//     MPViT._init_weights to the head's Linear (the encoders already did to theirs): weight trunc_normal_ std 0.02,
//     bias 0. BatchNorm weights 1, biases 0, running stats 0 / 1; the encoders' depthwise convs keep PyTorch's
//     default init, as in the public code.
// Inputs: N×in_channels×H×W with N, H, W ≥ 1 — any size, as the public code (every 3×3 stride-2 conv with padding 1
// maps n to ⌈n/2⌉ ≥ 1); the stage outputs are ⌈H/2^k⌉ × ⌈W/2^k⌉ for k = 2..5. A wrong rank, channel count or an
// empty dimension throws gatedrccb::Error naming "MPViT" and the shape. (BatchNorm in training mode needs more than
// one value per channel, so training on a batch of 1 needs a stage-4 map of 2 pixels or more: H or W > 32.)
// forward_features(x) returns the four stage outputs; forward(x) the logits (only with the classifier).
#include <array>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "../nn/activation.hpp"
#include "../nn/container.hpp"
#include "../nn/conv.hpp"
#include "../nn/init.hpp"
#include "../nn/linear.hpp"
#include "../nn/normalization.hpp"
#include "../ops/activation.hpp"
#include "../ops/arithmetic.hpp"
#include "../ops/pool.hpp"
#include "../ops/shape_ops.hpp"
#include "mpvit_blocks.hpp"
#include "mpvit_config.hpp"

namespace gatedrccb {
namespace models {

namespace detail {
// normal_(0, √(2/fan)) on a conv weight (the public code's He-normal by fan_out).
template <class T>
void he_normal_fan(Tensor<T>& w, int64_t fan, Generator& gen) {
  nn::init::normal_(w, 0.0, std::sqrt(2.0 / double(fan)), gen);
}
}  // namespace detail

template <class T>
class Conv2dBN : public nn::Module<T> {
 public:
  Conv2dBN(int64_t in, int64_t out, int64_t k = 1, int64_t stride = 1, int64_t pad = 0, bool hardswish = false,
           Generator& gen = default_generator())
      : nn::Module<T>("Conv2d_BN"), use_act(hardswish) {
    conv = this->register_module("conv", std::make_shared<nn::Conv2d<T>>(in, out, k, stride, pad, 1, 1, false, gen));
    bn = this->register_module("bn", std::make_shared<nn::BatchNorm2d<T>>(out));
    if (hardswish)
      act_layer = this->register_module("act_layer", std::make_shared<nn::Hardswish<T>>());
    else
      act_layer = this->register_module("act_layer", std::make_shared<nn::Identity<T>>());
    detail::he_normal_fan(conv->weight, k * k * out, gen);
  }
  Tensor<T> forward(const Tensor<T>& x) override {
    Tensor<T> y = bn->forward(conv->forward(x));
    return use_act ? gatedrccb::hardswish(y) : y;
  }

  bool use_act;
  std::shared_ptr<nn::Conv2d<T>> conv;
  std::shared_ptr<nn::BatchNorm2d<T>> bn;
  std::shared_ptr<nn::Module<T>> act_layer;
};

template <class T>
class DWConv2dBN : public nn::Module<T> {
 public:
  DWConv2dBN(int64_t in, int64_t out, int64_t k = 1, int64_t stride = 1, Generator& gen = default_generator())
      : nn::Module<T>("DWConv2d_BN") {
    dwconv = this->register_module(
        "dwconv", std::make_shared<nn::Conv2d<T>>(in, out, k, stride, (k - 1) / 2, 1, out, false, gen));
    pwconv = this->register_module("pwconv", std::make_shared<nn::Conv2d<T>>(out, out, 1, 1, 0, 1, 1, false, gen));
    bn = this->register_module("bn", std::make_shared<nn::BatchNorm2d<T>>(out));
    act = this->register_module("act", std::make_shared<nn::Hardswish<T>>());
    detail::he_normal_fan(dwconv->weight, k * k * out, gen);
    detail::he_normal_fan(pwconv->weight, out, gen);
  }
  Tensor<T> forward(const Tensor<T>& x) override {
    return hardswish(bn->forward(pwconv->forward(dwconv->forward(x))));
  }

  std::shared_ptr<nn::Conv2d<T>> dwconv, pwconv;
  std::shared_ptr<nn::BatchNorm2d<T>> bn;
  std::shared_ptr<nn::Hardswish<T>> act;
};

template <class T>
class DWCPatchEmbed : public nn::Module<T> {
 public:
  DWCPatchEmbed(int64_t in_chans, int64_t embed_dim, int64_t patch_size, int64_t stride,
                Generator& gen = default_generator())
      : nn::Module<T>("DWCPatchEmbed") {
    patch_conv = this->register_module(
        "patch_conv", std::make_shared<DWConv2dBN<T>>(in_chans, embed_dim, patch_size, stride, gen));
  }
  Tensor<T> forward(const Tensor<T>& x) override { return patch_conv->forward(x); }

  std::shared_ptr<DWConv2dBN<T>> patch_conv;
};

template <class T>
class PatchEmbedStage : public nn::Module<T> {
 public:
  PatchEmbedStage(int64_t embed_dim, int64_t num_path, bool is_pool, Generator& gen = default_generator())
      : nn::Module<T>("Patch_Embed_stage") {
    check(num_path >= 1, "PatchEmbedStage", "num_path must be >= 1, got ", num_path);
    patch_embeds = this->register_module("patch_embeds", std::make_shared<nn::ModuleList<T>>());
    for (int64_t j = 0; j < num_path; ++j)
      units.push_back(patch_embeds->push_back(
          std::make_shared<DWCPatchEmbed<T>>(embed_dim, embed_dim, 3, is_pool && j == 0 ? 2 : 1, gen)));
  }
  using nn::Module<T>::forward;
  // The P token maps: unit j applied to unit j−1's output.
  std::vector<Tensor<T>> forward_paths(const Tensor<T>& x) {
    std::vector<Tensor<T>> out;
    Tensor<T> y = x;
    for (auto& u : units) out.push_back(y = u->forward(y));
    return out;
  }

  std::shared_ptr<nn::ModuleList<T>> patch_embeds;
  std::vector<std::shared_ptr<DWCPatchEmbed<T>>> units;
};

template <class T>
class ResBlock : public nn::Module<T> {
 public:
  explicit ResBlock(int64_t features, Generator& gen = default_generator()) : nn::Module<T>("ResBlock") {
    conv1 = this->register_module("conv1", std::make_shared<Conv2dBN<T>>(features, features, 1, 1, 0, true, gen));
    dwconv = this->register_module(
        "dwconv", std::make_shared<nn::Conv2d<T>>(features, features, 3, 1, 1, 1, features, false, gen));
    norm = this->register_module("norm", std::make_shared<nn::BatchNorm2d<T>>(features));
    act = this->register_module("act", std::make_shared<nn::Hardswish<T>>());
    conv2 = this->register_module("conv2", std::make_shared<Conv2dBN<T>>(features, features, 1, 1, 0, false, gen));
    // ResBlock._init_weights over its convs, in module order (conv1's and conv2's 1×1 convs draw again).
    detail::he_normal_fan(conv1->conv->weight, features, gen);
    detail::he_normal_fan(dwconv->weight, 9, gen);
    detail::he_normal_fan(conv2->conv->weight, features, gen);
  }
  Tensor<T> forward(const Tensor<T>& x) override {
    Tensor<T> feat = hardswish(norm->forward(dwconv->forward(conv1->forward(x))));
    return x + conv2->forward(feat);
  }

  std::shared_ptr<Conv2dBN<T>> conv1, conv2;
  std::shared_ptr<nn::Conv2d<T>> dwconv;
  std::shared_ptr<nn::BatchNorm2d<T>> norm;
  std::shared_ptr<nn::Hardswish<T>> act;
};

template <class T>
class MHCAStage : public nn::Module<T> {
 public:
  MHCAStage(int64_t embed_dim, int64_t out_embed_dim, int64_t num_layers, int64_t num_heads, int64_t mlp_ratio,
            int64_t num_path, const std::vector<double>& drop_path_list,
            const typename ConvRelPosEnc<T>::Windows& crpe_window = ConvRelPosEnc<T>::default_windows(),
            Generator& gen = default_generator())
      : nn::Module<T>("MHCA_stage"), embed_dim(embed_dim), num_path(num_path) {
    check(num_path >= 1, "MHCAStage", "num_path must be >= 1, got ", num_path);
    mhca_blks = this->register_module("mhca_blks", std::make_shared<nn::ModuleList<T>>());
    for (int64_t j = 0; j < num_path; ++j)
      encoders.push_back(mhca_blks->push_back(std::make_shared<MHCAEncoder<T>>(
          embed_dim, num_layers, num_heads, mlp_ratio, drop_path_list, crpe_window, gen)));
    InvRes = this->register_module("InvRes", std::make_shared<ResBlock<T>>(embed_dim, gen));
    aggregate = this->register_module(
        "aggregate", std::make_shared<Conv2dBN<T>>(embed_dim * (num_path + 1), out_embed_dim, 1, 1, 0, true, gen));
  }
  using nn::Module<T>::forward;
  // maps: the P token maps of the stage's patch embedding, B×C×H×W each.
  Tensor<T> forward_paths(const std::vector<Tensor<T>>& maps) {
    if (int64_t(maps.size()) != num_path)
      fail("MHCAStage", "expected ", num_path, " token maps, got ", maps.size());
    std::vector<Tensor<T>> outs{InvRes->forward(maps[0])};
    for (size_t j = 0; j < maps.size(); ++j) outs.push_back(encoders[j]->forward(maps[j]));
    return aggregate->forward(cat(outs, 1));
  }

  int64_t embed_dim, num_path;
  std::shared_ptr<nn::ModuleList<T>> mhca_blks;
  std::vector<std::shared_ptr<MHCAEncoder<T>>> encoders;
  std::shared_ptr<ResBlock<T>> InvRes;  // NOLINT: the public name
  std::shared_ptr<Conv2dBN<T>> aggregate;
};

template <class T>
class ClsHead : public nn::Module<T> {
 public:
  ClsHead(int64_t embed_dim, int64_t num_classes, Generator& gen = default_generator()) : nn::Module<T>("Cls_head") {
    cls = this->register_module("cls", std::make_shared<nn::Linear<T>>(embed_dim, num_classes, true, gen));
  }
  // B×C×H×W -> B×classes.
  Tensor<T> forward(const Tensor<T>& x) override { return cls->forward(flatten(adaptive_avg_pool2d(x, 1), 1)); }

  std::shared_ptr<nn::Linear<T>> cls;
};

template <class T>
class MPViT : public nn::Module<T> {
 public:
  explicit MPViT(MPViTConfig cfg = {}, Generator& gen = default_generator())
      : nn::Module<T>("MPViT"), config((cfg.validate(), std::move(cfg))) {
    const auto& C = config.embed_dims;
    const auto dpr = config.drop_path_rates();
    stem = this->register_module("stem", std::make_shared<nn::Sequential<T>>());
    stem->push_back(std::make_shared<Conv2dBN<T>>(config.in_channels, C[0] / 2, 3, 2, 1, true, gen));
    stem->push_back(std::make_shared<Conv2dBN<T>>(C[0] / 2, C[0], 3, 2, 1, true, gen));
    patch_embed_stages = this->register_module("patch_embed_stages", std::make_shared<nn::ModuleList<T>>());
    for (size_t s = 0; s < 4; ++s)
      embeds.push_back(patch_embed_stages->push_back(
          std::make_shared<PatchEmbedStage<T>>(C[s], config.num_paths[s], s > 0, gen)));
    mhca_stages = this->register_module("mhca_stages", std::make_shared<nn::ModuleList<T>>());
    for (size_t s = 0; s < 4; ++s)
      stages.push_back(mhca_stages->push_back(std::make_shared<MHCAStage<T>>(
          C[s], C[s < 3 ? s + 1 : 3], config.num_layers[s], config.num_heads, config.mlp_ratio, config.num_paths[s],
          dpr[s], config.crpe_windows, gen)));
    if (config.classifier) {
      cls_head = this->register_module("cls_head", std::make_shared<ClsHead<T>>(C[3], config.num_classes, gen));
      nn::init::trunc_normal_(cls_head->cls->weight, 0.0, 0.02, -2.0, 2.0, gen);
      nn::init::zeros_(cls_head->cls->bias);
    }
  }

  // Widths of forward_features' outputs (strides 4, 8, 16, 32).
  std::array<int64_t, 4> out_channels() const { return config.out_channels(); }

  // The four stage outputs, B×C2×⌈H/4⌉×⌈W/4⌉, B×C3×⌈H/8⌉×⌈W/8⌉, B×C4×⌈H/16⌉×⌈W/16⌉, B×C4×⌈H/32⌉×⌈W/32⌉.
  std::vector<Tensor<T>> forward_features(const Tensor<T>& x) {
    if (!x.defined() || x.dim() != 4 || x.size(1) != config.in_channels || x.size(0) < 1 || x.size(2) < 1 ||
        x.size(3) < 1)
      fail("MPViT", config.name, " expects an image N×", config.in_channels, "×H×W with N, H, W >= 1, got ",
           x.defined() ? x.shape() : Shape{});
    std::vector<Tensor<T>> out;
    Tensor<T> y = stem->forward(x);
    for (size_t s = 0; s < 4; ++s) {
      y = stages[s]->forward_paths(embeds[s]->forward_paths(y));
      out.push_back(y);
    }
    return out;
  }
  // Logits B×num_classes; needs config.classifier.
  Tensor<T> forward(const Tensor<T>& x) override {
    if (!cls_head)
      fail("MPViT::forward", config.name, " was built without the classifier (config.classifier = false): use ",
           "forward_features for the stage outputs, input ", x.defined() ? x.shape() : Shape{});
    return cls_head->forward(forward_features(x).back());
  }

  MPViTConfig config;
  std::shared_ptr<nn::Sequential<T>> stem;
  std::shared_ptr<nn::ModuleList<T>> patch_embed_stages, mhca_stages;
  std::vector<std::shared_ptr<PatchEmbedStage<T>>> embeds;
  std::vector<std::shared_ptr<MHCAStage<T>>> stages;
  std::shared_ptr<ClsHead<T>> cls_head;
};

}  // namespace models
}  // namespace gatedrccb
