#pragma once
// The LoFTR pieces CREStereo runs at 1/16 (docs/CRESTEREO.md "Attention at 1/16"):
//   position_encoding_sine(C, h, w): the 2-D sinusoidal table, C×h×w. Channel c uses frequency k = c / 4 and holds
//     sin(x·w_k), cos(x·w_k), sin(y·w_k), cos(y·w_k) for c % 4 = 0..3, with x, y counted from 1 and, as LoFTR's
//     original version (whose exponent floor division turns into −1) and the released weights expect,
//     w_k = exp(−2k). Computed in T as PyTorch computes it in float (the product x·w_k, then sin / cos).
//   LoFTREncoderLayer(d_model, heads): q, k, v projections without bias, linear attention, merge, LayerNorm, then an
//     MLP on concat[x, message] (2d → 2d, ReLU, 2d → d, no bias) and a LayerNorm; the output is x + MLP result.
//   LocalFeatureTransformer(d_model, heads, "self" | "cross"): one such layer, applied as LoFTR does to a pair:
//     self: a = L(a, a), b = L(b, b); cross: a = L(a, b), then b = L(b, a) with the updated a.
//   attend_pair(self_att, cross_att, a, b): CREStereo's 1/16 step on two N×C×h×w maps: add the positional encoding,
//     flatten to tokens, self-attention, cross-attention (on the self-attended tokens, as the port does), back to
//     maps.
// Tokens are N×L×C, row-major over the map (index y·W + x). Names as the PyTorch port: layers.0.q_proj, k_proj,
// v_proj, merge, mlp.0, mlp.2, norm1, norm2; parameters with two or more dims start Xavier-uniform.
#include <cmath>
#include <memory>
#include <string>
#include <utility>

#include "../nn/activation.hpp"
#include "../nn/container.hpp"
#include "../nn/init.hpp"
#include "../nn/linear.hpp"
#include "../nn/normalization.hpp"
#include "../ops/arithmetic.hpp"
#include "../ops/attention.hpp"
#include "../ops/shape_ops.hpp"

namespace gatedrccb {
namespace models {

template <class T>
Tensor<T> position_encoding_sine(int64_t channels, int64_t h, int64_t w) {
  check(channels > 0 && channels % 4 == 0 && h >= 0 && w >= 0, "position_encoding_sine", "channels=", channels,
        " must be a positive multiple of 4 and the map ", h, "x", w, " non-negative");
  Tensor<T> pe = Tensor<T>::empty({channels, h, w});
  T* p = pe.data();
  for (int64_t c = 0; c < channels; ++c) {
    const T wk = T(std::exp(T(-2 * (c / 4))));
    for (int64_t y = 0; y < h; ++y)
      for (int64_t x = 0; x < w; ++x) {
        const T a = (c % 4 < 2 ? T(x + 1) : T(y + 1)) * wk;
        p[(c * h + y) * w + x] = (c % 2 == 0) ? T(std::sin(a)) : T(std::cos(a));
      }
  }
  return pe;
}

template <class T>
class LoFTREncoderLayer : public nn::Module<T> {
 public:
  LoFTREncoderLayer(int64_t d_model, int64_t heads, Generator& gen = default_generator())
      : nn::Module<T>("LoFTREncoderLayer"), d_model(d_model), heads(heads) {
    check(heads > 0 && d_model % heads == 0, "LoFTREncoderLayer", "heads=", heads, " must divide d_model=", d_model);
    q_proj = this->register_module("q_proj", std::make_shared<nn::Linear<T>>(d_model, d_model, false, gen));
    k_proj = this->register_module("k_proj", std::make_shared<nn::Linear<T>>(d_model, d_model, false, gen));
    v_proj = this->register_module("v_proj", std::make_shared<nn::Linear<T>>(d_model, d_model, false, gen));
    merge = this->register_module("merge", std::make_shared<nn::Linear<T>>(d_model, d_model, false, gen));
    mlp = this->register_module(
        "mlp", std::make_shared<nn::Sequential<T>>(std::initializer_list<nn::ModulePtr<T>>{
                   std::make_shared<nn::Linear<T>>(2 * d_model, 2 * d_model, false, gen),
                   std::make_shared<nn::ReLU<T>>(), std::make_shared<nn::Linear<T>>(2 * d_model, d_model, false, gen)}));
    norm1 = this->register_module("norm1", std::make_shared<nn::LayerNorm<T>>(Shape{d_model}));
    norm2 = this->register_module("norm2", std::make_shared<nn::LayerNorm<T>>(Shape{d_model}));
    for (auto& p : this->named_parameters())
      if (p.second.dim() > 1) nn::init::xavier_uniform_(p.second, 1.0, gen);
  }
  // x N×L×C attends to source N×S×C.
  Tensor<T> forward(const Tensor<T>& x, const Tensor<T>& source) {
    const char* op = "LoFTREncoderLayer";
    check(x.dim() == 3 && source.dim() == 3 && x.size(2) == d_model && source.size(2) == d_model &&
              x.size(0) == source.size(0),
          op, "x ", x.shape(), " and source ", source.shape(), " must be N×L×", d_model, " and N×S×", d_model);
    const int64_t N = x.size(0), L = x.size(1), S = source.size(1), D = d_model / heads;
    Tensor<T> q = reshape(q_proj->forward(x), {N, L, heads, D});
    Tensor<T> k = reshape(k_proj->forward(source), {N, S, heads, D});
    Tensor<T> v = reshape(v_proj->forward(source), {N, S, heads, D});
    Tensor<T> message = norm1->forward(merge->forward(reshape(linear_attention(q, k, v), {N, L, d_model})));
    message = norm2->forward(mlp->forward(cat({x, message}, 2)));
    return x + message;
  }
  Tensor<T> forward(const Tensor<T>& x) override { return forward(x, x); }

  int64_t d_model, heads;
  std::shared_ptr<nn::Linear<T>> q_proj, k_proj, v_proj, merge;
  std::shared_ptr<nn::Sequential<T>> mlp;
  std::shared_ptr<nn::LayerNorm<T>> norm1, norm2;
};

template <class T>
class LocalFeatureTransformer : public nn::Module<T> {
 public:
  // kind: "self" or "cross" (one layer, as CREStereo's two transformers).
  LocalFeatureTransformer(int64_t d_model, int64_t heads, std::string kind, Generator& gen = default_generator())
      : nn::Module<T>("LocalFeatureTransformer"), kind(std::move(kind)) {
    check(this->kind == "self" || this->kind == "cross", "LocalFeatureTransformer", "kind must be 'self' or 'cross', got '",
          this->kind, "'");
    layers = this->register_module("layers", std::make_shared<nn::ModuleList<T>>());
    layer = layers->push_back(std::make_shared<LoFTREncoderLayer<T>>(d_model, heads, gen));
  }
  std::pair<Tensor<T>, Tensor<T>> forward(const Tensor<T>& a, const Tensor<T>& b) {
    if (kind == "self") return {layer->forward(a, a), layer->forward(b, b)};
    Tensor<T> a2 = layer->forward(a, b);
    return {a2, layer->forward(b, a2)};
  }

  std::string kind;
  std::shared_ptr<nn::ModuleList<T>> layers;
  std::shared_ptr<LoFTREncoderLayer<T>> layer;
};

template <class T>
std::pair<Tensor<T>, Tensor<T>> attend_pair(LocalFeatureTransformer<T>& self_att, LocalFeatureTransformer<T>& cross_att,
                                            const Tensor<T>& a, const Tensor<T>& b) {
  if (a.dim() != 4 || a.shape() != b.shape())
    fail("attend_pair", "a ", a.shape(), " and b ", b.shape(), " must be N×C×h×w maps of one shape");
  const int64_t N = a.size(0), C = a.size(1), h = a.size(2), w = a.size(3);
  Tensor<T> pe = reshape(position_encoding_sine<T>(C, h, w), {1, C, h, w});
  auto tokens = [&](const Tensor<T>& x) { return reshape(permute(x + pe, {0, 2, 3, 1}), {N, h * w, C}); };
  auto maps = [&](const Tensor<T>& x) { return permute(reshape(x, {N, h, w, C}), {0, 3, 1, 2}); };
  auto s = self_att.forward(tokens(a), tokens(b));
  auto c = cross_att.forward(s.first, s.second);
  return {maps(c.first), maps(c.second)};
}

}  // namespace models
}  // namespace gatedrccb
