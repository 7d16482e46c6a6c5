#pragma once
// conv2d (torch.nn.functional.conv2d): input N×C×H×W, weight C_out×(C/groups)×kh×kw, optional bias C_out,
// stride / padding / dilation as Int2 pairs, groups. Output N×C_out×H_out×W_out,
// H_out = (H + 2·ph - dh·(kh-1) - 1) / sh + 1 (floor), likewise W_out.
//
// Portable kernels (double, and float without AVX-512), one contract:
//  * pointwise (1×1, stride 1, no padding): the input planes already are the GEMM operand, Y_n = W · X_n;
//  * depthwise (one input channel per group, e.g. MPViT's 3×3 depthwise convs): a direct kernel per plane;
//  * general: im2col of a tile of output positions into a per-thread buffer, then one GEMM per tile
//    (detail::gemm_serial, the library's deterministic GEMM).
// fp32 with AVX-512 (kernels::conv_avx512_enabled(), on by default):
//  * forward: an implicit GEMM, an 8×48 register kernel reading the im2col rows in place from a zero-padded
//    (for strides: phase-split) copy of the input (conv_forward_implicit_avx512); output rows shorter than one
//    vector after padding fall back to panels of im2col written right before their GEMM (conv_forward_avx512);
//  * 3×3, 5×1 and 1×5, stride 1 (one group, >= 32 channels in and out, little tile padding): Winograd F(2×2, 3×3)
//    and F(4, 5) on the same register kernel, 2.25× and 2.5× fewer FMAs (kernels/winograd.hpp); 3×3 stride 2
//    by F(2, 2) on the polyphase split, 1.44× fewer (kernels/winograd_s2.hpp);
//  * input gradient: stride 1 as the forward of gY with the flipped, channel-swapped kernel (so through Winograd
//    too where that applies); 3×3 stride 2 by the polyphase F(2, 2) on gY; other strides by output phases, or
//    W_gᵀ · gY per channel chunk, then col2im;
//  * weight gradient: outer products over the output positions, gYᵀ (16 output channels per vector) times the
//    broadcast input value of each tap, read in place from the padded input copy (pointwise: from x itself);
//    3×3 stride 1 where Winograd applies: F(2×2, 3×3) transposed, on the same kernel (kernels/winograd_weight.hpp);
//  * depthwise, stride 1: direct kernels holding a row chunk of outputs (or the 3×3 weight-gradient taps) in zmm.
// Determinism (docs/ARCHITECTURE.md): blocks depend only on the sizes. The forward and the input gradient write disjoint
// outputs per block; the weight gradient's blocks own disjoint outputs too, or (few taps over many positions) one
// partial sum per position part, combined in part order; bias and depthwise weight gradients are computed per
// channel by one block each.
// detail::conv2d_impl(..., ConvPath::General) forces the general path (the tests' oracle for the fast paths).
// This file is the op: argument checks, output shape, dispatch and the autograd record. The kernels, on raw pointers
// and a kernels::ConvSpec, are in kernels/ (conv_gemm.hpp portable, conv_depthwise.hpp, conv_avx512.hpp and what it
// includes for fp32 AVX-512); their knobs in kernels/tuning.hpp.
#include <algorithm>
#include <cstdint>
#include <vector>

#include "../core/instances.hpp"
#include "../core/tensor.hpp"
#include "../kernels/conv_avx512.hpp"
#include "../kernels/conv_depthwise.hpp"
#include "../kernels/conv_gemm.hpp"
#include "../kernels/conv_spec.hpp"
#include "correlation_kernels.hpp"  // what conv2d.hpp's includers got from it before the kernels moved
#include "gemm.hpp"
#include "unfold.hpp"

namespace gatedrccb {

namespace detail {

enum class ConvPath { Auto, General };

template <class T>
kernels::ConvSpec conv_spec(const Tensor<T>& input, const Tensor<T>& weight, const Tensor<T>& bias, Int2 stride,
                            Int2 padding, Int2 dilation, int64_t groups, ConvPath path) {
  const char* op = "conv2d";
  check(input.defined() && weight.defined(), op, "input and weight must be defined");
  check(input.dim() == 4, op, "input must be 4-d N×C×H×W, got ", input.shape());
  check(weight.dim() == 4, op, "weight must be 4-d C_out×C_in/groups×kh×kw, got ", weight.shape(), " (input ",
        input.shape(), ")");
  check(groups >= 1, op, "groups must be >= 1, got ", groups, " (input ", input.shape(), ", weight ", weight.shape(),
        ")");
  kernels::ConvSpec s;
  s.N = input.size(0), s.C = input.size(1), s.Cout = weight.size(0), s.groups = groups;
  if (s.Cout % groups != 0)
    fail(op, "weight ", weight.shape(), " has ", s.Cout, " output channels, not divisible by groups=", groups);
  if (s.C != weight.size(1) * groups)
    fail(op, "input ", input.shape(), " has ", s.C, " channels but weight ", weight.shape(), " expects ",
         weight.size(1) * groups, " (groups=", groups, ")");
  if (bias.defined() && (bias.dim() != 1 || bias.size(0) != s.Cout))
    fail(op, "bias ", bias.shape(), " must have shape [", s.Cout, "] for weight ", weight.shape());
  s.g = make_window(op, input.shape(), Int2(weight.size(2), weight.size(3)), stride, padding, dilation);
  s.Cg = s.C / groups;
  s.Coutg = s.Cout / groups;
  s.K = s.Cg * s.g.taps();
  const bool fast = path == ConvPath::Auto;
  const Window2d& g = s.g;
  s.pointwise = fast && g.kh == 1 && g.kw == 1 && g.sh == 1 && g.sw == 1 && g.ph == 0 && g.pw == 0;
  s.depthwise = fast && !s.pointwise && s.Cg == 1;
  kernels::set_conv_tiles(s);
  return s;
}

// gX, gW, gB of conv2d from gY (need: which of input, weight, bias want one). xs: the contiguous input, saved only
// where gW is needed; ws: the contiguous weight, saved only where gX is needed.
template <class T>
std::vector<Tensor<T>> conv2d_backward(const kernels::ConvSpec& s, const Tensor<T>& xs, const Tensor<T>& ws,
                                       bool has_bias, const Tensor<T>& gout, const std::vector<bool>& need) {
  Tensor<T> gyt = gout.detached_contiguous();
  const T* gy = gyt.data();
  Tensor<T> gx, gw, gb;
  if (need[0]) {
    gx = Tensor<T>::empty({s.N, s.C, s.g.H, s.g.W});
    if (gx.numel() > 0 && s.g.L() == 0) std::fill_n(gx.data(), gx.numel(), T(0));
    else if (s.depthwise) kernels::conv_backward_input_depthwise(s, gy, ws.data(), gx.data());
    else if (!kernels::use_avx512_backward_input<T>(s, gy, ws.data(), gx.data()))
      kernels::conv_backward_input_gemm(s, gy, ws.data(), gx.data());
  }
  if (need[1]) {
    gw = Tensor<T>::empty({s.Cout, s.Cg, s.g.kh, s.g.kw});
    if (s.N == 0) std::fill_n(gw.data(), gw.numel(), T(0));
    else if (s.depthwise) kernels::conv_backward_weight_depthwise(s, gy, xs.data(), gw.data());
    else if (!kernels::use_avx512_backward_weight<T>(s, gy, xs.data(), gw.data()))
      kernels::conv_backward_weight_gemm(s, gy, xs.data(), gw.data());
  }
  if (has_bias && need[2]) {
    gb = Tensor<T>::empty({s.Cout});
    kernels::conv_backward_bias(s, gy, gb.data());
  }
  return std::vector<Tensor<T>>{gx, gw, gb};
}

template <class T>
Tensor<T> conv2d_impl(const Tensor<T>& input, const Tensor<T>& weight, const Tensor<T>& bias, Int2 stride,
                      Int2 padding, Int2 dilation, int64_t groups, ConvPath path) {
  const kernels::ConvSpec s = conv_spec(input, weight, bias, stride, padding, dilation, groups, path);
  Tensor<T> x = input.detached_contiguous();
  Tensor<T> w = weight.detached_contiguous();
  Tensor<T> b = bias.defined() ? bias.detached_contiguous() : Tensor<T>();
  Tensor<T> y = Tensor<T>::empty({s.N, s.Cout, s.g.Ho, s.g.Wo});
  if (y.numel() > 0) {
    if (s.depthwise)
      kernels::conv_forward_depthwise(s, x.data(), w.data(), b.defined() ? b.data() : nullptr, y.data());
    else if (!kernels::use_avx512_forward<T>(s, x.data(), w.data(), b.defined() ? b.data() : nullptr, y.data()))
      kernels::conv_forward_gemm(s, x.data(), w.data(), b.defined() ? b.data() : nullptr, y.data());
  }
  if (autograd::should_record<T>({&input, &weight, &bias})) {
    // Keep only what each gradient needs: W for gX, X for gW.
    Tensor<T> xs = weight.requires_grad() ? x : Tensor<T>();
    Tensor<T> ws = input.requires_grad() ? w : Tensor<T>();
    const bool has_bias = bias.defined();
    autograd::record<T>(y, "conv2d", {input, weight, bias},
                        [s, xs, ws, has_bias](const Tensor<T>& gout, const std::vector<bool>& need) {
                          return conv2d_backward<T>(s, xs, ws, has_bias, gout, need);
                        });
    autograd::save_versions(y, {xs, ws});
  }
  return y;
}

}  // namespace detail

template <class T>
Tensor<T> conv2d(const Tensor<T>& input, const Tensor<T>& weight, const Tensor<T>& bias = {}, Int2 stride = 1,
                 Int2 padding = 0, Int2 dilation = 1, int64_t groups = 1) {
  GATEDRCCB_PROFILE("conv2d");
  return detail::conv2d_impl(input, weight, bias, stride, padding, dilation, groups, detail::ConvPath::Auto);
}

}  // namespace gatedrccb

// The specialisations the compiled component instantiates once (core/instances.hpp).
#define GATEDRCCB_CONV2D_INSTANCES(X, T)                                                                          \
  X Tensor<T> detail::conv2d_impl<T>(const Tensor<T>&, const Tensor<T>&, const Tensor<T>&, Int2, Int2, Int2,    \
                                     int64_t, detail::ConvPath);                                               \
  X std::vector<Tensor<T>> detail::conv2d_backward<T>(const kernels::ConvSpec&, const Tensor<T>&, const Tensor<T>&, \
                                                      bool, const Tensor<T>&, const std::vector<bool>&);         \
  X Tensor<T> conv2d<T>(const Tensor<T>&, const Tensor<T>&, const Tensor<T>&, Int2, Int2, Int2, int64_t);
namespace gatedrccb {
GATEDRCCB_EXTERN_INSTANCES(GATEDRCCB_CONV2D_INSTANCES)
}  // namespace gatedrccb
