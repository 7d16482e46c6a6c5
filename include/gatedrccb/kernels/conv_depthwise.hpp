#pragma once
// Depthwise convolutions (one input channel per group, e.g. MPViT's 3×3 depthwise convs): direct kernels per plane
// for any type, and for fp32 with AVX-512 (stride 1, dilation 1) register-blocked ones, with their gradients.
#include <algorithm>
#include <cstdint>
#include <type_traits>
#include <vector>

#include "../core/parallel.hpp"
#include "conv_packed_avx512.hpp"  // lane masks, hsum_ps
#include "conv_spec.hpp"

namespace gatedrccb {
namespace kernels {
GATEDRCCB_KERNELS_ISA_BEGIN

// ---- depthwise (Cg == 1): direct kernels ---------------------------------------------------------------------

// d[ow·step] += a · s[ow] for ow in [lo, hi): the one inner loop of the depthwise kernels (step 1 vectorises).
template <class T>
inline void axpy_strided(T a, const T* s, int64_t ss, T* d, int64_t ds, int64_t lo, int64_t hi) {
  if (ss == 1 && ds == 1) {
    for (int64_t i = lo; i < hi; ++i) d[i] += a * s[i];
  } else {
    for (int64_t i = lo; i < hi; ++i) d[i * ds] += a * s[i * ss];
  }
}

// acc[0..16) += a[i] · b[i·sb], lane i % 16 of the run [lo, hi): a fixed summation order that still vectorises.
template <class T>
inline void dot_lanes(const T* a, const T* b, int64_t sb, int64_t lo, int64_t hi, T* acc_out) {
  T acc[16];  // a local copy: acc_out might alias a or b as far as the compiler knows, which blocks vectorising
  for (int k = 0; k < 16; ++k) acc[k] = acc_out[k];
  int64_t i = lo;
  if (sb == 1) {
    for (; i + 16 <= hi; i += 16)
      for (int k = 0; k < 16; ++k) acc[k] += a[i + k] * b[i + k];
  } else {
    for (; i + 16 <= hi; i += 16)
      for (int k = 0; k < 16; ++k) acc[k] += a[i + k] * b[(i + k) * sb];
  }
  for (int k = 0; i < hi; ++i, ++k) acc[k] += a[i] * b[i * sb];
  for (int k = 0; k < 16; ++k) acc_out[k] = acc[k];
}

#if GATEDRCCB_CONV_AVX512
// fp32, unit stride: the same lanes in one zmm, the ragged tail by a masked load instead of a scalar loop (the
// depthwise weight gradient's rows start at lo = 1 for the left taps, so the tail is 15 of 128 elements).
inline void dot_lanes(const float* a, const float* b, int64_t sb, int64_t lo, int64_t hi, float* acc_out) {
  if (sb != 1) return dot_lanes<float>(a, b, sb, lo, hi, acc_out);
  __m512 acc = _mm512_loadu_ps(acc_out);
  int64_t i = lo;
  for (; i + 16 <= hi; i += 16) acc = _mm512_fmadd_ps(_mm512_loadu_ps(a + i), _mm512_loadu_ps(b + i), acc);
  if (i < hi) {
    const __mmask16 m = __mmask16((1u << (hi - i)) - 1);
    acc = _mm512_mask3_fmadd_ps(_mm512_maskz_loadu_ps(m, a + i), _mm512_maskz_loadu_ps(m, b + i), acc, m);
  }
  _mm512_storeu_ps(acc_out, acc);
}
#endif

#if GATEDRCCB_CONV_AVX512
// ---- fp32 depthwise, stride 1, dilation 1: register-blocked direct kernels -----------------------------------
// Output rows are walked in chunks of V·16 columns held in zmm accumulators over all kh·kw taps (one store per
// output instead of one read-modify-write per tap); the image borders are lane masks of the shifted input loads,
// computed once per column chunk (masked lanes are never read, so the loads may start before a row or end past it).
// Per output the sum is the same as the portable kernel's: init (bias), then the taps in row-major order.


// out (Ho × Wo) (+)= Σ_ij taps[i·kw + j] · in(oh - ph + i, ow - pw + j) over an Hi × Wi plane (zero outside);
// init: the starting value when not accumulating.
template <int V>
inline void dw_chunk_s1(const float* in, int64_t Hi, int64_t Wi, float* out, int64_t Ho, int64_t Wo, int64_t ow0,
                        const float* taps, int64_t kh, int64_t kw, int64_t ph, int64_t pw, float init, bool accumulate) {
  __mmask16 mo[V], mx[kDwMaxKw][V];
  for (int v = 0; v < V; ++v) {
    mo[v] = lane_mask(Wo - ow0 - 16 * v);
    for (int64_t j = 0; j < kw; ++j) mx[j][v] = dw_in_mask(ow0 - pw + j + 16 * v, Wi) & mo[v];
  }
  for (int64_t oh = 0; oh < Ho; ++oh) {
    float* orow = out + oh * Wo + ow0;
    __m512 acc[V];
#pragma GCC unroll 4
    for (int v = 0; v < V; ++v)
      acc[v] = accumulate ? _mm512_maskz_loadu_ps(mo[v], orow + 16 * v) : _mm512_set1_ps(init);
    const int64_t i0 = std::max<int64_t>(0, ph - oh), i1 = std::min<int64_t>(kh, Hi + ph - oh);
    for (int64_t i = i0; i < i1; ++i) {
      const float* row = in + (oh - ph + i) * Wi + ow0 - pw;
      for (int64_t j = 0; j < kw; ++j) {
        const __m512 wv = _mm512_set1_ps(taps[i * kw + j]);
#pragma GCC unroll 4
        for (int v = 0; v < V; ++v)
          acc[v] = _mm512_fmadd_ps(wv, _mm512_maskz_loadu_ps(mx[j][v], row + j + 16 * v), acc[v]);
      }
    }
#pragma GCC unroll 4
    for (int v = 0; v < V; ++v) _mm512_mask_storeu_ps(orow + 16 * v, mo[v], acc[v]);
  }
}

inline void dw_plane_s1(const float* in, int64_t Hi, int64_t Wi, float* out, int64_t Ho, int64_t Wo,
                        const float* taps, int64_t kh, int64_t kw, int64_t ph, int64_t pw, float init,
                        bool accumulate) {
  int64_t ow0 = 0;
  for (; ow0 + 64 <= Wo; ow0 += 64) dw_chunk_s1<4>(in, Hi, Wi, out, Ho, Wo, ow0, taps, kh, kw, ph, pw, init, accumulate);
  for (; ow0 < Wo; ow0 += 16) dw_chunk_s1<1>(in, Hi, Wi, out, Ho, Wo, ow0, taps, kh, kw, ph, pw, init, accumulate);
}

inline bool dw_avx512_ok(const ConvSpec& s) {
  const Window2d& g = s.g;
  return conv_avx512_enabled() && g.sh == 1 && g.sw == 1 && g.dh == 1 && g.dw == 1 && g.kw <= kDwMaxKw;
}

inline void conv_forward_depthwise_avx512(const ConvSpec& s, const float* x, const float* w, const float* bias,
                                          float* y) {
  const Window2d& g = s.g;
  const int64_t L = g.L(), HW = g.H * g.W, taps = g.taps();
  parallel_for(0, s.N * s.Cout, 1, [&](int64_t b0, int64_t b1) {
    for (int64_t p = b0; p < b1; ++p) {
      const int64_t n = p / s.Cout, oc = p % s.Cout, ic = oc / s.Coutg;
      dw_plane_s1(x + (n * s.C + ic) * HW, g.H, g.W, y + p * L, g.Ho, g.Wo, w + oc * taps, g.kh, g.kw, g.ph, g.pw,
                  bias ? bias[oc] : 0.f, false);
    }
  });
}

// Stride 1: the input gradient is the correlation of gY with the flipped kernel, padded by k - 1 - p.
inline void conv_backward_input_depthwise_avx512(const ConvSpec& s, const float* gy, const float* w, float* gx) {
  const Window2d& g = s.g;
  const int64_t L = g.L(), HW = g.H * g.W, taps = g.taps();
  parallel_for(0, s.N * s.C, 1, [&](int64_t b0, int64_t b1) {
    std::vector<float> flipped(static_cast<size_t>(taps));
    float* f = flipped.data();
    for (int64_t p = b0; p < b1; ++p) {
      const int64_t n = p / s.C, ic = p % s.C;
      for (int64_t m = 0; m < s.Coutg; ++m) {
        const int64_t oc = ic * s.Coutg + m;
        const float* wt = w + oc * taps;
        for (int64_t t = 0; t < taps; ++t) f[t] = wt[taps - 1 - t];
        dw_plane_s1(gy + (n * s.Cout + oc) * L, g.Ho, g.Wo, gx + p * HW, g.H, g.W, f, g.kh, g.kw, g.kh - 1 - g.ph,
                    g.kw - 1 - g.pw, 0.f, m > 0);
      }
    }
  });
}

// Weight gradient, KH × KW taps in registers: per 16 output columns one load of gY, KH·KW shifted input loads and
// FMAs; lanes summed at the end (fixed order); one block per channel over the whole batch.
template <int KH, int KW>
inline void conv_backward_weight_depthwise_avx512(const ConvSpec& s, const float* gy, const float* x, float* gw) {
  const Window2d& g = s.g;
  const int64_t L = g.L(), HW = g.H * g.W;
  parallel_for(0, s.Cout, 1, [&](int64_t b0, int64_t b1) {
    for (int64_t oc = b0; oc < b1; ++oc) {
      const int64_t ic = oc / s.Coutg;
      __m512 acc[KH * KW];
#pragma GCC unroll 16
      for (int t = 0; t < KH * KW; ++t) acc[t] = _mm512_setzero_ps();
      for (int64_t n = 0; n < s.N; ++n) {
        const float* go = gy + (n * s.Cout + oc) * L;
        const float* xin = x + (n * s.C + ic) * HW;
        for (int64_t ow0 = 0; ow0 < g.Wo; ow0 += 16) {
          const __mmask16 mo = lane_mask(g.Wo - ow0);
          __mmask16 mx[KW];
#pragma GCC unroll 8
          for (int j = 0; j < KW; ++j) mx[j] = dw_in_mask(ow0 - g.pw + j, g.W) & mo;
          for (int64_t oh = 0; oh < g.Ho; ++oh) {
            const __m512 gv = _mm512_maskz_loadu_ps(mo, go + oh * g.Wo + ow0);
#pragma GCC unroll 8
            for (int i = 0; i < KH; ++i) {
              const int64_t ih = oh - g.ph + i;
              if (ih < 0 || ih >= g.H) continue;
              const float* row = xin + ih * g.W + ow0 - g.pw;
#pragma GCC unroll 8
              for (int j = 0; j < KW; ++j)
                acc[i * KW + j] = _mm512_fmadd_ps(gv, _mm512_maskz_loadu_ps(mx[j], row + j), acc[i * KW + j]);
            }
          }
        }
      }
#pragma GCC unroll 16
      for (int t = 0; t < KH * KW; ++t) gw[oc * KH * KW + t] = hsum_ps(acc[t]);
    }
  });
}
#endif

// fp32 AVX-512 depthwise kernels where they apply (stride 1, dilation 1); false: use the portable ones.
template <class T>
bool depthwise_avx512_forward(const ConvSpec& s, const T* x, const T* w, const T* bias, T* y) {
#if GATEDRCCB_CONV_AVX512
  if constexpr (std::is_same_v<T, float>) {
    if (!dw_avx512_ok(s)) return false;
    conv_forward_depthwise_avx512(s, x, w, bias, y);
    return true;
  }
#endif
  (void)s, (void)x, (void)w, (void)bias, (void)y;
  return false;
}
template <class T>
bool depthwise_avx512_backward_input(const ConvSpec& s, const T* gy, const T* w, T* gx) {
#if GATEDRCCB_CONV_AVX512
  if constexpr (std::is_same_v<T, float>) {
    if (!dw_avx512_ok(s)) return false;
    conv_backward_input_depthwise_avx512(s, gy, w, gx);
    return true;
  }
#endif
  (void)s, (void)gy, (void)w, (void)gx;
  return false;
}
template <class T>
bool depthwise_avx512_backward_weight(const ConvSpec& s, const T* gy, const T* x, T* gw) {
#if GATEDRCCB_CONV_AVX512
  if constexpr (std::is_same_v<T, float>) {
    if (!dw_avx512_ok(s)) return false;
    if (s.g.kh == 3 && s.g.kw == 3) {
      conv_backward_weight_depthwise_avx512<3, 3>(s, gy, x, gw);
      return true;
    }
    return false;
  }
#endif
  (void)s, (void)gy, (void)x, (void)gw;
  return false;
}

template <class T>
void conv_forward_depthwise(const ConvSpec& s, const T* x, const T* w, const T* bias, T* y) {
  const Window2d& g = s.g;
  if (depthwise_avx512_forward(s, x, w, bias, y)) return;
  const int64_t L = g.L(), HW = g.H * g.W, taps = g.taps();
  parallel_for(0, s.N * s.Cout, 1, [&](int64_t b0, int64_t b1) {
    for (int64_t p = b0; p < b1; ++p) {
      const int64_t n = p / s.Cout, oc = p % s.Cout, ic = oc / s.Coutg;
      const T* xin = x + (n * s.C + ic) * HW;
      T* out = y + p * L;
      std::fill_n(out, L, bias ? bias[oc] : T(0));
      for (int64_t i = 0; i < g.kh; ++i)
        for (int64_t j = 0; j < g.kw; ++j) {
          const T wv = w[oc * taps + i * g.kw + j];
          int64_t lo, hi;
          valid_range(g.W, g.Wo, g.sw, g.pw, j * g.dw, lo, hi);
          for (int64_t oh = 0; oh < g.Ho; ++oh) {
            const int64_t ih = oh * g.sh - g.ph + i * g.dh;
            if (ih < 0 || ih >= g.H) continue;
            axpy_strided(wv, xin + ih * g.W + j * g.dw - g.pw, g.sw, out + oh * g.Wo, 1, lo, hi);
          }
        }
    }
  });
}

// Input gradient: each (n, input channel) plane gathers from its Coutg output channels.
template <class T>
void conv_backward_input_depthwise(const ConvSpec& s, const T* gy, const T* w, T* gx) {
  const Window2d& g = s.g;
  if (depthwise_avx512_backward_input(s, gy, w, gx)) return;
  const int64_t L = g.L(), HW = g.H * g.W, taps = g.taps();
  parallel_for(0, s.N * s.C, 1, [&](int64_t b0, int64_t b1) {
    for (int64_t p = b0; p < b1; ++p) {
      const int64_t n = p / s.C, ic = p % s.C;
      T* d = gx + p * HW;
      std::fill_n(d, HW, T(0));
      for (int64_t m = 0; m < s.Coutg; ++m) {
        const int64_t oc = ic * s.Coutg + m;
        const T* go = gy + (n * s.Cout + oc) * L;
        for (int64_t i = 0; i < g.kh; ++i)
          for (int64_t j = 0; j < g.kw; ++j) {
            const T wv = w[oc * taps + i * g.kw + j];
            int64_t lo, hi;
            valid_range(g.W, g.Wo, g.sw, g.pw, j * g.dw, lo, hi);
            for (int64_t oh = 0; oh < g.Ho; ++oh) {
              const int64_t ih = oh * g.sh - g.ph + i * g.dh;
              if (ih < 0 || ih >= g.H) continue;
              axpy_strided(wv, go + oh * g.Wo, 1, d + ih * g.W + j * g.dw - g.pw, g.sw, lo, hi);
            }
          }
      }
    }
  });
}

// Weight gradient: one block per output channel sums over the batch itself (no partial sums needed).
template <class T>
void conv_backward_weight_depthwise(const ConvSpec& s, const T* gy, const T* x, T* gw) {
  const Window2d& g = s.g;
  if (depthwise_avx512_backward_weight(s, gy, x, gw)) return;
  const int64_t L = g.L(), HW = g.H * g.W, taps = g.taps();
  parallel_for(0, s.Cout, 1, [&](int64_t b0, int64_t b1) {
    for (int64_t oc = b0; oc < b1; ++oc) {
      const int64_t ic = oc / s.Coutg;
      for (int64_t i = 0; i < g.kh; ++i)
        for (int64_t j = 0; j < g.kw; ++j) {
          T acc[16] = {};
          int64_t lo, hi;
          valid_range(g.W, g.Wo, g.sw, g.pw, j * g.dw, lo, hi);
          for (int64_t n = 0; n < s.N; ++n) {
            const T* go = gy + (n * s.Cout + oc) * L;
            const T* xin = x + (n * s.C + ic) * HW;
            for (int64_t oh = 0; oh < g.Ho; ++oh) {
              const int64_t ih = oh * g.sh - g.ph + i * g.dh;
              if (ih < 0 || ih >= g.H) continue;
              dot_lanes(go + oh * g.Wo, xin + ih * g.W + j * g.dw - g.pw, g.sw, lo, hi, acc);
            }
          }
          gw[oc * taps + i * g.kw + j] = sum_lanes(acc);
        }
    }
  });
}

GATEDRCCB_KERNELS_ISA_END
}  // namespace kernels
}  // namespace gatedrccb
