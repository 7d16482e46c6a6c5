#pragma once
// Channel attention of "Attentional Feature Fusion" (Dai et al., WACV 2021; docs/MPVIT.md part B):
//
//   MSCAM(channels, r = 4): the gate M(X) = sigmoid(L(X) ⊕ g(X)), N×C×H×W, where
//     local branch  L = 1×1 conv C→C' · norm · ReLU · 1×1 conv C'→C · norm          (keeps H×W)
//     global branch g = global average pool · the same five layers with their own weights   (N×C×1×1)
//     C' = floor(C / r); the 1×1 convs carry a bias (framework default, as in both code bases).
//     forward(x) returns the gate (the stand-alone module's output would be x ⊙ M(x)).
//   AFF(channels, r = 4): Z = M(X + Y) ⊙ X + (1 − M(X + Y)) ⊙ Y (paper). The open-aff code multiplies the blend by
//     2; that form is behind `doubled = true` (trained open-aff weights expect it).
//   iAFF(channels, r = 4): w1 = M1(X + Y), I = w1 X + (1 − w1) Y, w2 = M2(I), Z = w2 X + (1 − w2) Y, with fully
//     separate weights for M1 and M2 (MXNet's version; the PyTorch port re-uses M1's global branch, a bug).
//
// Norm choice: BatchNorm2d as in the paper, or GroupNorm, or none. The global branch sees 1×1 maps, so batch norm
// needs batch size > 1 in training (it throws otherwise, as PyTorch); use Group or None for batch size 1.
// GroupNorm's group count: the largest divisor of the channel count not above min(32, channels / 4), so that a
// group holds at least 4 channels (on 1×1 maps a group of one channel would normalise every value to its bias).
//
// Submodule names follow the open-aff PyTorch port, so its state_dicts map name for name:
//   local_att.{0,1,3,4}.*, global_att.{1,2,4,5}.* (index 0 of global_att is the pooling); iAFF adds local_att2,
//   global_att2. With no norm, the norm slots hold Identity modules (no parameters).
#include <memory>

#include "../ops/activation.hpp"
#include "../ops/arithmetic.hpp"
#include "activation.hpp"
#include "container.hpp"
#include "conv.hpp"
#include "normalization.hpp"
#include "pooling.hpp"

namespace gatedrccb {
namespace nn {

enum class AttentionNorm { Batch, Group, None };

namespace aff_detail {

inline int64_t attention_norm_groups(int64_t channels) {
  const int64_t cap = std::max<int64_t>(1, std::min<int64_t>(32, channels / 4));
  for (int64_t g = cap; g > 1; --g)
    if (channels % g == 0) return g;
  return 1;
}

template <class T>
ModulePtr<T> attention_norm(AttentionNorm norm, int64_t channels) {
  switch (norm) {
    case AttentionNorm::Batch:
      return std::make_shared<BatchNorm2d<T>>(channels);
    case AttentionNorm::Group:
      return std::make_shared<GroupNorm<T>>(attention_norm_groups(channels), channels);
    case AttentionNorm::None:
      break;
  }
  return std::make_shared<Identity<T>>();
}

// conv C→C' · norm · ReLU · conv C'→C · norm, optionally preceded by global average pooling.
template <class T>
std::shared_ptr<Sequential<T>> attention_branch(int64_t channels, int64_t inter, AttentionNorm norm, bool global,
                                                Generator& gen) {
  auto s = std::make_shared<Sequential<T>>();
  if (global) s->push_back(std::make_shared<AdaptiveAvgPool2d<T>>(1));
  s->push_back(std::make_shared<Conv2d<T>>(channels, inter, 1, 1, 0, 1, 1, true, gen));
  s->push_back(attention_norm<T>(norm, inter));
  s->push_back(std::make_shared<ReLU<T>>());
  s->push_back(std::make_shared<Conv2d<T>>(inter, channels, 1, 1, 0, 1, 1, true, gen));
  s->push_back(attention_norm<T>(norm, channels));
  return s;
}

inline int64_t attention_inter(const char* op, int64_t channels, int64_t r) {
  check(channels > 0 && r > 0, op, "channels and r must be positive, got channels=", channels, ", r=", r);
  const int64_t inter = channels / r;
  check(inter >= 1, op, "channels=", channels, " / r=", r, " leaves no inner channel");
  return inter;
}

template <class T>
void check_pair(const char* op, const Tensor<T>& x, const Tensor<T>& y, int64_t channels) {
  if (x.shape() != y.shape()) fail(op, "inputs ", x.shape(), " and ", y.shape(), " must have the same shape");
  if (x.dim() != 4 || x.size(1) != channels)
    fail(op, "input ", x.shape(), " must be N×", channels, "×H×W");
}

}  // namespace aff_detail

template <class T>
class MSCAM : public Module<T> {
 public:
  explicit MSCAM(int64_t channels, int64_t r = 4, AttentionNorm norm = AttentionNorm::Batch,
                 Generator& gen = default_generator())
      : MSCAM("MSCAM", channels, r, norm, gen) {}

  // The gate M(x) = sigmoid(L(x) + g(x)), N×C×H×W.
  Tensor<T> forward(const Tensor<T>& x) override {
    if (x.dim() != 4 || x.size(1) != channels) fail("MSCAM", "input ", x.shape(), " must be N×", channels, "×H×W");
    return gate(*local_att, *global_att, x);
  }

  int64_t channels, inter_channels;
  AttentionNorm norm;
  std::shared_ptr<Sequential<T>> local_att, global_att;

 protected:
  MSCAM(const char* type, int64_t channels, int64_t r, AttentionNorm norm, Generator& gen)
      : Module<T>(type), channels(channels), inter_channels(aff_detail::attention_inter(type, channels, r)), norm(norm) {
    local_att = this->register_module("local_att", aff_detail::attention_branch<T>(channels, inter_channels, norm, false, gen));
    global_att = this->register_module("global_att", aff_detail::attention_branch<T>(channels, inter_channels, norm, true, gen));
  }
  static Tensor<T> gate(Sequential<T>& local, Sequential<T>& global, const Tensor<T>& x) {
    return sigmoid(local.forward(x) + global.forward(x));  // N×C×H×W + N×C×1×1, broadcast
  }
};

template <class T>
class AFF : public MSCAM<T> {
 public:
  explicit AFF(int64_t channels, int64_t r = 4, AttentionNorm norm = AttentionNorm::Batch, bool doubled = false,
               Generator& gen = default_generator())
      : MSCAM<T>("AFF", channels, r, norm, gen), doubled(doubled) {}

  // Z = M(x + y) ⊙ x + (1 − M(x + y)) ⊙ y  (times 2 when doubled); x is the gated input (the residual branch in
  // the ResNet blocks of the code), y the other.
  Tensor<T> forward(const Tensor<T>& x, const Tensor<T>& y) {
    aff_detail::check_pair("AFF", x, y, this->channels);
    Tensor<T> w = MSCAM<T>::gate(*this->local_att, *this->global_att, x + y);
    Tensor<T> z = w * x + (1 - w) * y;
    return doubled ? z * 2 : z;
  }
  Tensor<T> forward(const Tensor<T>& x) override {
    fail("AFF", "forward takes two inputs (x, y), got one of shape ", x.shape());
  }
  Tensor<T> operator()(const Tensor<T>& x, const Tensor<T>& y) { return forward(x, y); }

  bool doubled;
};

template <class T>
class iAFF : public Module<T> {
 public:
  explicit iAFF(int64_t channels, int64_t r = 4, AttentionNorm norm = AttentionNorm::Batch,
                Generator& gen = default_generator())
      : Module<T>("iAFF"), channels(channels), inter_channels(aff_detail::attention_inter("iAFF", channels, r)), norm(norm) {
    // Registration order as the open-aff port: local_att, global_att, local_att2, global_att2.
    local_att = this->register_module("local_att", aff_detail::attention_branch<T>(channels, inter_channels, norm, false, gen));
    global_att = this->register_module("global_att", aff_detail::attention_branch<T>(channels, inter_channels, norm, true, gen));
    local_att2 = this->register_module("local_att2", aff_detail::attention_branch<T>(channels, inter_channels, norm, false, gen));
    global_att2 = this->register_module("global_att2", aff_detail::attention_branch<T>(channels, inter_channels, norm, true, gen));
  }

  Tensor<T> forward(const Tensor<T>& x, const Tensor<T>& y) {
    aff_detail::check_pair("iAFF", x, y, channels);
    const Tensor<T> xy = x + y;
    Tensor<T> w1 = sigmoid(local_att->forward(xy) + global_att->forward(xy));
    Tensor<T> xi = w1 * x + (1 - w1) * y;
    Tensor<T> w2 = sigmoid(local_att2->forward(xi) + global_att2->forward(xi));  // the second global branch
    return w2 * x + (1 - w2) * y;  // blends the original inputs, not xi
  }
  Tensor<T> forward(const Tensor<T>& x) override {
    fail("iAFF", "forward takes two inputs (x, y), got one of shape ", x.shape());
  }
  Tensor<T> operator()(const Tensor<T>& x, const Tensor<T>& y) { return forward(x, y); }

  int64_t channels, inter_channels;
  AttentionNorm norm;
  std::shared_ptr<Sequential<T>> local_att, global_att, local_att2, global_att2;
};

}  // namespace nn
}  // namespace gatedrccb
