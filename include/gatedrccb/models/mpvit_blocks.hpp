#pragma once
// MPViT's transformer-encoder parts (docs/MPVIT.md, "Building units"), with the public code's state_dict names
// (youngwanLEE/MPViT, mpvit.py; factorised attention and CRPE from CoaT). Tokens are B×N×C, N = H·W row-major
// (token y·W + x); `size` is the map's {H, W}.
//   ConvPosEnc(dim, k = 3): x ← x + DWConv_k×k(x) on the B×C×H×W map (groups = dim, padding k/2, bias); `proj`.
//   ConvRelPosEnc(head_dim, heads, windows = {{3,2},{5,3},{7,3}}): forward(q, v, size) = q ⊙ DWConv(v), v as
//     B×(h·d)×H×W (channel head·d + c) split by heads into one group per (window, head count) entry, in order;
//     each group a depthwise conv with bias, padding window/2; `conv_list.{i}`. Not scaled.
//   FactorAttnConvRelPosEnc(dim, heads, qkv_bias, crpe): qkv = Linear C→3C split as B×N×3×h×d; softmax of k over
//     the tokens; out = d^(−1/2)·q·(softmax(k)ᵀ·v) + crpe(q, v) per head, heads merged head-major, Linear C→C;
//     `qkv`, `proj`, `crpe` (the shared CRPE, registered by this module too).
//   MHCABlock(dim, heads, mlp_ratio, drop_path, cpe, crpe): x ← cpe(x); x ← x + DropPath(attn(norm1(x)));
//     x ← x + DropPath(mlp(norm2(x))); LayerNorm eps 1e-6; Mlp fc1 C→rC, GELU (erf), fc2 rC→C. Members in the
//     public registration order: cpe, crpe, factoratt_crpe, mlp, drop_path, norm1, norm2. cpe may be null (no
//     position encoding, as the public code allows); crpe may not.
//   MHCAEncoder(dim, num_layers, heads, mlp_ratio, drop_path_list): one ConvPosEnc `cpe` and one ConvRelPosEnc
//     `crpe`, shared by the blocks `MHCA_layers.{l}`; forward(tokens, size) returns the B×C×H×W map (as the public
//     code), forward(map) flattens a B×C×H×W map first (what MHCA_stage does before calling its encoders). Its
//     constructor initialises as MPViT._init_weights: Linear weights trunc_normal_(std 0.02, bounds ±2), biases 0,
//     LayerNorm weight 1 / bias 0; the convs keep PyTorch's default (kaiming_uniform(a = √5)).
// Sharing: the CPE and CRPE objects are registered under every name the public module has them (encoder `cpe`,
// `crpe`; block `cpe`, `crpe`; attention `crpe`), so state_dict() holds every alias in PyTorch's order while
// parameters() lists each shared tensor once (under `cpe.proj.*` / `crpe.conv_list.*`).
// Dropout in the public code is 0 everywhere (attn_drop, proj_drop, Mlp drop) and is left out.
#include <cmath>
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
#include "../ops/matmul.hpp"
#include "../ops/shape_ops.hpp"
#include "../ops/softmax.hpp"

namespace gatedrccb {
namespace models {

namespace detail {
// Checks tokens B×N×C against the channel count and the map size; `what` names the module.
template <class T>
void check_tokens(const Tensor<T>& x, int64_t dim, Int2 size, const char* what) {
  if (x.dim() != 3 || x.size(2) != dim)
    fail(what, "expected tokens B×N×", dim, ", got ", x.shape());
  if (size.h <= 0 || size.w <= 0 || x.size(1) != size.h * size.w)
    fail(what, "tokens ", x.shape(), " hold ", x.size(1), " tokens but the size ", size.h, "x", size.w, " needs ",
         size.h * size.w);
}
}  // namespace detail

template <class T>
class ConvPosEnc : public nn::Module<T> {
 public:
  using nn::Module<T>::forward;
  ConvPosEnc(int64_t dim, int64_t k = 3, Generator& gen = default_generator())
      : nn::Module<T>("ConvPosEnc"), dim(dim), k(k) {
    check(dim > 0 && k > 0 && k % 2 == 1, "ConvPosEnc", "dim=", dim, " must be positive and k=", k,
          " positive and odd");
    proj = this->register_module(
        "proj", std::make_shared<nn::Conv2d<T>>(dim, dim, k, 1, k / 2, 1, dim, true, gen));
  }
  Tensor<T> forward(const Tensor<T>& x, Int2 size) {
    detail::check_tokens(x, dim, size, "ConvPosEnc");
    const int64_t B = x.size(0);
    Tensor<T> feat = reshape(transpose(x, 1, 2), {B, dim, size.h, size.w});
    Tensor<T> y = proj->forward(feat) + feat;
    return transpose(reshape(y, {B, dim, size.h * size.w}), 1, 2);
  }

  int64_t dim, k;
  std::shared_ptr<nn::Conv2d<T>> proj;
};

template <class T>
class ConvRelPosEnc : public nn::Module<T> {
 public:
  using nn::Module<T>::forward;
  // (window, head count) per group, in channel order; the head counts must sum to `heads`.
  using Windows = std::vector<std::pair<int64_t, int64_t>>;
  static Windows default_windows() { return {{3, 2}, {5, 3}, {7, 3}}; }

  ConvRelPosEnc(int64_t head_dim, int64_t heads, Windows windows = default_windows(),
                Generator& gen = default_generator())
      : nn::Module<T>("ConvRelPosEnc"), head_dim(head_dim), heads(heads), windows(std::move(windows)) {
    check(head_dim > 0 && heads > 0, "ConvRelPosEnc", "head_dim=", head_dim, " and heads=", heads,
          " must be positive");
    int64_t sum = 0;
    std::string table;
    for (auto& w : this->windows) {
      table += (table.empty() ? "{" : ", {") + std::to_string(w.first) + "," + std::to_string(w.second) + "}";
      check(w.first > 0 && w.first % 2 == 1 && w.second > 0, "ConvRelPosEnc", "window ", w.first, " with ",
            w.second, " heads: windows must be positive and odd, head counts positive");
      sum += w.second;
    }
    check(sum == heads, "ConvRelPosEnc", "the windows {", table, "} split ", sum, " heads, expected heads=", heads);
    conv_list = this->register_module("conv_list", std::make_shared<nn::ModuleList<T>>());
    for (auto& w : this->windows) {
      const int64_t ch = w.second * head_dim;
      convs.push_back(conv_list->push_back(
          std::make_shared<nn::Conv2d<T>>(ch, ch, w.first, 1, w.first / 2, 1, ch, true, gen)));
    }
  }
  // q, v: B×h×N×d; returns q ⊙ DWConv(v), B×h×N×d.
  Tensor<T> forward(const Tensor<T>& q, const Tensor<T>& v, Int2 size) {
    const char* op = "ConvRelPosEnc";
    if (q.dim() != 4 || q.shape() != v.shape() || q.size(1) != heads || q.size(3) != head_dim)
      fail(op, "q ", q.shape(), " and v ", v.shape(), " must both be B×", heads, "×N×", head_dim);
    if (size.h <= 0 || size.w <= 0 || q.size(2) != size.h * size.w)
      fail(op, "q ", q.shape(), " holds ", q.size(2), " tokens but the size ", size.h, "x", size.w, " needs ",
           size.h * size.w);
    const int64_t B = q.size(0), N = q.size(2), C = heads * head_dim;
    // B×h×N×d -> B×h×d×N -> B×(h·d)×H×W (channel head·d + c).
    Tensor<T> img = reshape(transpose(v, 2, 3), {B, C, size.h, size.w});
    std::vector<Tensor<T>> parts;
    int64_t start = 0;
    for (auto& conv : convs) {
      parts.push_back(conv->forward(narrow(img, 1, start, conv->in_channels)));
      start += conv->in_channels;
    }
    Tensor<T> out = parts.size() == 1 ? parts[0] : cat(parts, 1);
    return q * transpose(reshape(out, {B, heads, head_dim, N}), 2, 3);
  }

  int64_t head_dim, heads;
  Windows windows;
  std::shared_ptr<nn::ModuleList<T>> conv_list;
  std::vector<std::shared_ptr<nn::Conv2d<T>>> convs;
};

template <class T>
class FactorAttnConvRelPosEnc : public nn::Module<T> {
 public:
  using nn::Module<T>::forward;
  FactorAttnConvRelPosEnc(int64_t dim, int64_t heads, bool qkv_bias, std::shared_ptr<ConvRelPosEnc<T>> shared_crpe,
                          Generator& gen = default_generator())
      : nn::Module<T>("FactorAttnConvRelPosEnc"), dim(dim), heads(heads) {
    const char* op = "FactorAttnConvRelPosEnc";
    check(dim > 0 && heads > 0 && dim % heads == 0, op, "dim=", dim, " must be a positive multiple of heads=", heads);
    head_dim = dim / heads;
    scale = 1.0 / std::sqrt(double(head_dim));
    check(shared_crpe != nullptr, op, "needs a ConvRelPosEnc (got null)");
    check(shared_crpe->heads == heads && shared_crpe->head_dim == head_dim, op, "the ConvRelPosEnc has ",
          shared_crpe->heads, " heads of ", shared_crpe->head_dim, " channels, dim=", dim, " heads=", heads,
          " needs ", heads, " of ", head_dim);
    qkv = this->register_module("qkv", std::make_shared<nn::Linear<T>>(dim, 3 * dim, qkv_bias, gen));
    proj = this->register_module("proj", std::make_shared<nn::Linear<T>>(dim, dim, true, gen));
    crpe = this->register_module("crpe", std::move(shared_crpe));
  }
  // The factor term alone, d^(−1/2)·q·(softmax_N(k)ᵀ·v), B×h×N×d (the tests check it by hand).
  static Tensor<T> factor_attention(const Tensor<T>& q, const Tensor<T>& k, const Tensor<T>& v, double scale) {
    Tensor<T> context = matmul(transpose(softmax(k, 2), 2, 3), v);  // B×h×d×d
    return matmul(q, context) * T(scale);
  }
  Tensor<T> forward(const Tensor<T>& x, Int2 size) {
    detail::check_tokens(x, dim, size, "FactorAttnConvRelPosEnc");
    const int64_t B = x.size(0), N = x.size(1);
    Tensor<T> r = reshape(qkv->forward(x), {B, N, 3, heads, head_dim});
    auto part = [&](int64_t i) { return permute(reshape(narrow(r, 2, i, 1), {B, N, heads, head_dim}), {0, 2, 1, 3}); };
    Tensor<T> q = part(0), k = part(1), v = part(2);
    Tensor<T> y = factor_attention(q, k, v, scale) + crpe->forward(q, v, size);
    return proj->forward(reshape(transpose(y, 1, 2), {B, N, dim}));
  }

  int64_t dim, heads, head_dim;
  double scale;
  std::shared_ptr<nn::Linear<T>> qkv, proj;
  std::shared_ptr<ConvRelPosEnc<T>> crpe;
};

template <class T>
class Mlp : public nn::Module<T> {
 public:
  Mlp(int64_t in_features, int64_t hidden_features, Generator& gen = default_generator()) : nn::Module<T>("Mlp") {
    check(in_features > 0 && hidden_features > 0, "Mlp", "in_features=", in_features,
          " and hidden_features=", hidden_features, " must be positive");
    fc1 = this->register_module("fc1", std::make_shared<nn::Linear<T>>(in_features, hidden_features, true, gen));
    act = this->register_module("act", std::make_shared<nn::GELU<T>>());
    fc2 = this->register_module("fc2", std::make_shared<nn::Linear<T>>(hidden_features, in_features, true, gen));
  }
  Tensor<T> forward(const Tensor<T>& x) override { return fc2->forward(gelu(fc1->forward(x))); }

  std::shared_ptr<nn::Linear<T>> fc1, fc2;
  std::shared_ptr<nn::GELU<T>> act;
};

template <class T>
class MHCABlock : public nn::Module<T> {
 public:
  using nn::Module<T>::forward;
  MHCABlock(int64_t dim, int64_t heads, int64_t mlp_ratio, double drop_path_rate,
            std::shared_ptr<ConvPosEnc<T>> shared_cpe, std::shared_ptr<ConvRelPosEnc<T>> shared_crpe,
            Generator& gen = default_generator())
      : nn::Module<T>("MHCABlock"), dim(dim) {
    const char* op = "MHCABlock";
    check(dim > 0 && heads > 0 && dim % heads == 0, op, "dim=", dim, " must be a positive multiple of heads=", heads);
    check(mlp_ratio > 0, op, "mlp_ratio must be positive, got ", mlp_ratio);
    check(drop_path_rate >= 0 && drop_path_rate <= 1, op, "drop_path must be in [0, 1], got ", drop_path_rate);
    check(shared_crpe != nullptr, op, "needs a ConvRelPosEnc (got null)");
    if (shared_cpe) {
      check(shared_cpe->dim == dim, op, "the ConvPosEnc has dim=", shared_cpe->dim, ", the block dim=", dim);
      cpe = this->register_module("cpe", std::move(shared_cpe));
    }
    crpe = this->register_module("crpe", shared_crpe);
    factoratt_crpe = this->register_module(
        "factoratt_crpe", std::make_shared<FactorAttnConvRelPosEnc<T>>(dim, heads, true, shared_crpe, gen));
    mlp = this->register_module("mlp", std::make_shared<Mlp<T>>(dim, dim * mlp_ratio, gen));
    drop_path = this->register_module("drop_path", std::make_shared<nn::DropPath<T>>(drop_path_rate, gen));
    norm1 = this->register_module("norm1", std::make_shared<nn::LayerNorm<T>>(Shape{dim}, 1e-6));
    norm2 = this->register_module("norm2", std::make_shared<nn::LayerNorm<T>>(Shape{dim}, 1e-6));
  }
  Tensor<T> forward(const Tensor<T>& x_in, Int2 size) {
    detail::check_tokens(x_in, dim, size, "MHCABlock");
    Tensor<T> x = cpe ? cpe->forward(x_in, size) : x_in;
    x = x + drop_path->forward(factoratt_crpe->forward(norm1->forward(x), size));
    return x + drop_path->forward(mlp->forward(norm2->forward(x)));
  }

  int64_t dim;
  std::shared_ptr<ConvPosEnc<T>> cpe;
  std::shared_ptr<ConvRelPosEnc<T>> crpe;
  std::shared_ptr<FactorAttnConvRelPosEnc<T>> factoratt_crpe;
  std::shared_ptr<Mlp<T>> mlp;
  std::shared_ptr<nn::DropPath<T>> drop_path;
  std::shared_ptr<nn::LayerNorm<T>> norm1, norm2;
};

template <class T>
class MHCAEncoder : public nn::Module<T> {
 public:
  // drop_path_list: one rate per layer (empty: all 0).
  MHCAEncoder(int64_t dim, int64_t num_layers = 1, int64_t heads = 8, int64_t mlp_ratio = 3,
              std::vector<double> drop_path_list = {},
              typename ConvRelPosEnc<T>::Windows crpe_window = ConvRelPosEnc<T>::default_windows(),
              Generator& gen = default_generator())
      : nn::Module<T>("MHCAEncoder"), dim(dim), num_layers(num_layers) {
    const char* op = "MHCAEncoder";
    check(num_layers >= 1, op, "num_layers must be >= 1, got ", num_layers);
    check(dim > 0 && heads > 0 && dim % heads == 0, op, "dim=", dim, " must be a positive multiple of heads=", heads);
    if (drop_path_list.empty()) drop_path_list.assign(size_t(num_layers), 0.0);
    check(int64_t(drop_path_list.size()) == num_layers, op, "drop_path_list has ", drop_path_list.size(),
          " rates for num_layers=", num_layers);
    cpe = this->register_module("cpe", std::make_shared<ConvPosEnc<T>>(dim, 3, gen));
    crpe = this->register_module("crpe",
                                 std::make_shared<ConvRelPosEnc<T>>(dim / heads, heads, std::move(crpe_window), gen));
    MHCA_layers = this->register_module("MHCA_layers", std::make_shared<nn::ModuleList<T>>());
    for (int64_t l = 0; l < num_layers; ++l)
      blocks.push_back(MHCA_layers->push_back(
          std::make_shared<MHCABlock<T>>(dim, heads, mlp_ratio, drop_path_list[size_t(l)], cpe, crpe, gen)));
    // MPViT._init_weights.
    for (auto& m : this->named_modules()) {
      if (auto lin = std::dynamic_pointer_cast<nn::Linear<T>>(m.second)) {
        nn::init::trunc_normal_(lin->weight, 0.0, 0.02, -2.0, 2.0, gen);
        if (lin->bias.defined()) nn::init::zeros_(lin->bias);
      } else if (auto ln = std::dynamic_pointer_cast<nn::LayerNorm<T>>(m.second)) {
        if (ln->weight.defined()) nn::init::ones_(ln->weight);
        if (ln->bias.defined()) nn::init::zeros_(ln->bias);
      }
    }
  }
  // tokens B×N×C -> map B×C×H×W.
  Tensor<T> forward(const Tensor<T>& tokens, Int2 size) {
    detail::check_tokens(tokens, dim, size, "MHCAEncoder");
    Tensor<T> x = tokens;
    for (auto& b : blocks) x = b->forward(x, size);
    return permute(reshape(x, {x.size(0), size.h, size.w, dim}), {0, 3, 1, 2}).contiguous();
  }
  // map B×C×H×W -> map B×C×H×W (flattened to tokens first, as MHCA_stage).
  Tensor<T> forward(const Tensor<T>& map) override {
    if (map.dim() != 4 || map.size(1) != dim)
      fail("MHCAEncoder", "expected a map B×", dim, "×H×W, got ", map.shape());
    const Int2 size{map.size(2), map.size(3)};
    return forward(transpose(reshape(map, {map.size(0), dim, size.h * size.w}), 1, 2), size);
  }

  int64_t dim, num_layers;
  std::shared_ptr<ConvPosEnc<T>> cpe;
  std::shared_ptr<ConvRelPosEnc<T>> crpe;
  std::shared_ptr<nn::ModuleList<T>> MHCA_layers;
  std::vector<std::shared_ptr<MHCABlock<T>>> blocks;
};

}  // namespace models
}  // namespace gatedrccb
