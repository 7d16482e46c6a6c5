#pragma once
// Which fp32 AVX-512 kernel runs a dense (not depthwise) convolution and its gradients; each entry returns false
// where the caller should run the portable kernels instead (double, a build without AVX-512, or
// conv_avx512_enabled() off).
#include <type_traits>

#include "conv_dense_avx512.hpp"
#include "conv_packed_avx512.hpp"
#include "conv_spec.hpp"
#include "conv_weight_avx512.hpp"
#include "winograd.hpp"
#include "winograd_weight.hpp"

namespace gatedrccb {
namespace kernels {
GATEDRCCB_KERNELS_ISA_BEGIN

template <class T>
bool use_avx512_forward(const ConvSpec& s, const T* x, const T* w, const T* bias, T* y) {
#if GATEDRCCB_CONV_AVX512
  if constexpr (std::is_same_v<T, float>) {
    if (!conv_avx512_enabled()) return false;
    conv_forward_dense_avx512(s, x, w, bias, y);
    return true;
  }
#endif
  (void)s, (void)x, (void)w, (void)bias, (void)y;
  return false;
}

template <class T>
bool use_avx512_backward_input(const ConvSpec& s, const T* gy, const T* w, T* gx) {
#if GATEDRCCB_CONV_AVX512
  if constexpr (std::is_same_v<T, float>) {
    if (!conv_avx512_enabled()) return false;
    // As forward convolutions the input gradients have C/groups output rows: with few (the stems' 3, convf1's 2)
    // the 8-row panels run mostly empty, where W_gᵀ · gY has (C/groups)·kh·kw rows. 1×1 (gY read in place, no
    // col2im either way) only with >= 192 output channels, where the GEMM path's packing of gY (C_out/groups rows
    // per tile and chunk) costs most (figures: bench/conv.md, "Notes moved from the headers").
    const bool as_forward = !s.pointwise && s.Cg >= 32;
    const bool pointwise_as_forward = s.pointwise && s.Cg >= 32 && s.Coutg >= 192;
    if ((as_forward || pointwise_as_forward) && implicit_backward_input_ok(s))
      conv_backward_input_implicit_avx512(s, gy, w, gx);
    else if (as_forward && conv_winograd_enabled() && winograd_backward_input_ok(s))
      conv_backward_input_winograd_avx512(s, gy, w, gx);
    else if (!(as_forward && phased_backward_input_ok(s) && conv_backward_input_phased_avx512(s, gy, w, gx)))
      conv_backward_input_avx512(s, gy, w, gx);
    return true;
  }
#endif
  (void)s, (void)gy, (void)w, (void)gx;
  return false;
}
template <class T>
bool use_avx512_backward_weight(const ConvSpec& s, const T* gy, const T* x, T* gw) {
#if GATEDRCCB_CONV_AVX512
  if constexpr (std::is_same_v<T, float>) {
    if (!conv_avx512_enabled()) return false;
    if (conv_winograd_enabled() && winograd_weight_ok(s))
      conv_backward_weight_winograd_avx512(s, gy, x, gw);
    else
      conv_backward_weight_outer_avx512(s, gy, x, gw);
    return true;
  }
#endif
  (void)s, (void)gy, (void)x, (void)gw;
  return false;
}

GATEDRCCB_KERNELS_ISA_END
}  // namespace kernels
}  // namespace gatedrccb
