#pragma once
// fp32, AVX-512: the forward of every convolution but the depthwise ones (Winograd, implicit GEMM or im2col
// panels), and the input gradients that run as forward convolutions: stride 1 with the flipped, channel-swapped
// kernel, and strides by output phases. Empty without AVX-512.
#include <algorithm>
#include <cstdint>
#include <vector>

#include "../core/parallel.hpp"
#include "conv_implicit_avx512.hpp"
#include "conv_packed_avx512.hpp"
#include "conv_spec.hpp"
#include "winograd.hpp"

#if GATEDRCCB_KERNELS_AVX512
namespace gatedrccb {
namespace kernels {
GATEDRCCB_KERNELS_ISA_BEGIN

// The fp32 forward of every convolution but the depthwise ones: Winograd where it applies, else the implicit GEMM,
// else im2col panels.
inline void conv_forward_dense_avx512(const ConvSpec& s, const float* x, const float* w, const float* bias, float* y) {
  if (conv_winograd_enabled() && winograd_forward_ok(s))
    conv_forward_winograd_avx512(s, x, w, bias, y);
  else if (implicit_forward_ok(s))
    conv_forward_implicit_avx512(s, x, w, bias, y);
  else
    conv_forward_avx512(s, x, w, bias, y);
}

// Input gradient for stride 1 as a forward convolution through the implicit GEMM: gX = conv(gY, W') with
// W'[c][o][i][j] = W[o][c][kh-1-i][kw-1-j] (input and output channels swapped per group, taps flipped) and padding
// (k-1)·d - p. No col2im scatter, no column buffer, no zero fill of gX.
inline bool implicit_backward_input_ok(const ConvSpec& s) {
  const Window2d& g = s.g;
  const int64_t ph = (g.kh - 1) * g.dh - g.ph, pw = (g.kw - 1) * g.dw - g.pw;
  return g.sh == 1 && g.sw == 1 && ph >= 0 && pw >= 0 && g.Wo + 2 * pw >= 16;
}

inline void conv_backward_input_implicit_avx512(const ConvSpec& s, const float* gy, const float* w, float* gx) {
  const Window2d& g = s.g;
  const int64_t taps = g.taps(), G = s.groups;
  ConvSpec t = s;
  t.C = s.Cout, t.Cout = s.C, t.Cg = s.Coutg, t.Coutg = s.Cg, t.K = s.Coutg * taps;
  t.pointwise = s.pointwise;  // 1×1: the transposed conv is pointwise too, and reads gY in place
  t.depthwise = false;
  t.g.H = g.Ho, t.g.W = g.Wo, t.g.Ho = g.H, t.g.Wo = g.W;
  t.g.ph = (g.kh - 1) * g.dh - g.ph, t.g.pw = (g.kw - 1) * g.dw - g.pw;
  set_default_tiles(t);
  float* wt = conv_scratch<float>(size_t(s.C * t.K), 4);
  for (int64_t grp = 0; grp < G; ++grp)
    for (int64_t o = 0; o < s.Coutg; ++o)
      for (int64_t c = 0; c < s.Cg; ++c) {
        const float* src = w + ((grp * s.Coutg + o) * s.Cg + c) * taps;
        float* dst = wt + (grp * s.Cg + c) * t.K + o * taps;
        for (int64_t k = 0; k < taps; ++k) dst[k] = src[taps - 1 - k];
      }
  conv_forward_dense_avx512(t, gy, wt, nullptr, gx);
}

// Strided input gradient (dilation 1) by output phases: the pixels h = sh·u + a of gX receive only the kernel rows
// i with (a + ph - i) ≡ 0 (mod sh), from gY row u + (a + ph - i) / sh; so each of the sh·sw phases of gX is a
// stride-1 correlation of gY with a sub-kernel (every tap of W in exactly one phase, no zero taps), run through the
// implicit GEMM on one shared padded copy of gY, then interleaved into gX.
struct GradPhase {
  int64_t n = 0, i0 = 0, base = 0;  // taps i0 + s·t, t < n; gY row u + base + t (per axis)
};
inline GradPhase grad_phase(int64_t a, int64_t p, int64_t k, int64_t st) {
  GradPhase r;
  r.i0 = -1;
  for (int64_t i = 0; i < k; ++i)
    if (((a + p - i) % st + st) % st == 0) {
      if (r.i0 < 0) r.i0 = i;
      ++r.n;
    }
  if (r.n > 0) r.base = (a + p - r.i0) / st - (r.n - 1);
  return r;
}

// d[2v] = s0[v], d[2v + 1] = s1[v] for 2v (+ 1) < W (null source: zeros).
inline void interleave2(const float* s0, const float* s1, float* d, int64_t W) {
  const __m512i lo = _mm512_setr_epi32(0, 16, 1, 17, 2, 18, 3, 19, 4, 20, 5, 21, 6, 22, 7, 23);
  const __m512i hi = _mm512_setr_epi32(8, 24, 9, 25, 10, 26, 11, 27, 12, 28, 13, 29, 14, 30, 15, 31);
  int64_t v = 0;
  if (s0 && s1)
    for (; 2 * v + 32 <= W; v += 16) {
      const __m512 a = _mm512_loadu_ps(s0 + v), b = _mm512_loadu_ps(s1 + v);
      _mm512_storeu_ps(d + 2 * v, _mm512_permutex2var_ps(a, lo, b));
      _mm512_storeu_ps(d + 2 * v + 16, _mm512_permutex2var_ps(a, hi, b));
    }
  for (; 2 * v < W; ++v) {
    d[2 * v] = s0 ? s0[v] : 0.f;
    if (2 * v + 1 < W) d[2 * v + 1] = s1 ? s1[v] : 0.f;
  }
}

inline bool phased_backward_input_ok(const ConvSpec& s) {
  const Window2d& g = s.g;
  return (g.sh > 1 || g.sw > 1) && g.dh == 1 && g.dw == 1 && g.sh <= g.kh && g.sw <= g.kw;
}

inline bool conv_backward_input_phased_avx512(const ConvSpec& s, const float* gy, const float* w, float* gx) {
  const Window2d& g = s.g;
  const int64_t taps = g.taps(), G = s.groups;
  if (s.N > 1) {  // one image at a time (bounded scratch)
    ConvSpec one = s;
    one.N = 1;
    for (int64_t n = 0; n < s.N; ++n)
      if (!conv_backward_input_phased_avx512(one, gy + n * s.Cout * g.L(), w, gx + n * s.C * g.H * g.W)) {
        if (n == 0) return false;  // (depends on the sizes only: never after the first image)
      }
    return true;
  }
  // One symmetric padding of gY that covers every phase: output u of a phase's conv sits at u + base + P.
  int64_t P = 0, Pw = 0;
  for (int64_t a = 0; a < g.sh; ++a) {
    const GradPhase r = grad_phase(a, g.ph, g.kh, g.sh);
    const int64_t hs = (g.H - a + g.sh - 1) / g.sh;
    if (r.n > 0 && hs > 0) P = std::max({P, -r.base, hs + r.base + r.n - 1 - g.Ho});
  }
  for (int64_t b = 0; b < g.sw; ++b) {
    const GradPhase r = grad_phase(b, g.pw, g.kw, g.sw);
    const int64_t ws = (g.W - b + g.sw - 1) / g.sw;
    if (r.n > 0 && ws > 0) Pw = std::max({Pw, -r.base, ws + r.base + r.n - 1 - g.Wo});
  }
  Window2d pg;  // the padded copy of gY shared by all phases (slack for the widest sub-kernel)
  pg.H = g.Ho, pg.W = g.Wo, pg.kh = g.kh, pg.kw = g.kw, pg.ph = P, pg.pw = Pw;
  pg.Ho = g.Ho + 2 * P - g.kh + 1, pg.Wo = g.Wo + 2 * Pw - g.kw + 1;
  if (g.Wo + 2 * Pw < 16) return false;
  const ImplicitLayout lay = implicit_layout(pg);
  float* gyp = conv_scratch<float>(size_t(s.N * s.Cout * lay.CP + lay.slack), 3);
  implicit_phase_copy(pg, lay, gy, s.N * s.Cout, gyp);
  float* wt_all = conv_scratch<float>(size_t(s.C * s.Coutg * taps), 5);
  const int64_t HW = g.H * g.W;
  // Per row phase a: the sw column phases' convolutions into one buffer, then one pass that interleaves them into
  // whole rows of gX (each row of gX written once, not once per column phase).
  std::vector<const float*> src(static_cast<size_t>(g.sw));
  std::vector<int64_t> src_ld(static_cast<size_t>(g.sw)), src_pl(static_cast<size_t>(g.sw));
  std::vector<int64_t> src_ws(static_cast<size_t>(g.sw));
  for (int64_t a = 0; a < g.sh; ++a) {
    const GradPhase ra = grad_phase(a, g.ph, g.kh, g.sh);
    const int64_t hs = (g.H - a + g.sh - 1) / g.sh;
    if (hs <= 0) continue;
    int64_t total = 0;
    for (int64_t b = 0; b < g.sw; ++b) {
      const GradPhase rb = grad_phase(b, g.pw, g.kw, g.sw);
      if (ra.n > 0 && rb.n > 0) total += s.N * s.C * (g.Ho + 2 * P - ra.n + 1) * (g.Wo + 2 * Pw - rb.n + 1);
    }
    float* out = conv_scratch<float>(size_t(std::max<int64_t>(total, 1)), 6);
    for (int64_t b = 0; b < g.sw; ++b) {
      const GradPhase rb = grad_phase(b, g.pw, g.kw, g.sw);
      src[size_t(b)] = nullptr;  // no tap reaches these pixels: zeros
      src_ws[size_t(b)] = (g.W - b + g.sw - 1) / g.sw;
      if (ra.n == 0 || rb.n == 0 || src_ws[size_t(b)] <= 0) continue;
      ConvSpec t = s;
      t.C = s.Cout, t.Cout = s.C, t.Cg = s.Coutg, t.Coutg = s.Cg, t.K = s.Coutg * ra.n * rb.n;
      t.pointwise = t.depthwise = false;
      t.g = pg;
      t.g.kh = ra.n, t.g.kw = rb.n;
      t.g.Ho = g.Ho + 2 * P - ra.n + 1, t.g.Wo = g.Wo + 2 * Pw - rb.n + 1;
      set_default_tiles(t);
      float* wt = wt_all;
      for (int64_t grp = 0; grp < G; ++grp)
        for (int64_t c = 0; c < s.Cg; ++c)
          for (int64_t o = 0; o < s.Coutg; ++o)
            for (int64_t ti = 0; ti < ra.n; ++ti)
              for (int64_t si = 0; si < rb.n; ++si) {
                const int64_t i = ra.i0 + g.sh * (ra.n - 1 - ti), j = rb.i0 + g.sw * (rb.n - 1 - si);
                wt[((grp * s.Cg + c) * s.Coutg + o) * ra.n * rb.n + ti * rb.n + si] =
                    w[((grp * s.Coutg + o) * s.Cg + c) * taps + i * g.kw + j];
              }
      conv_forward_implicit_avx512(t, gy, wt, nullptr, out, gyp);
      // Row u of this phase's output plane pl is at src + pl·src_pl + u·src_ld.
      src[size_t(b)] = out + (ra.base + P) * t.g.Wo + rb.base + Pw;
      src_ld[size_t(b)] = t.g.Wo;
      src_pl[size_t(b)] = t.g.Ho * t.g.Wo;
      out += s.N * s.C * src_pl[size_t(b)];
    }
    parallel_for(0, s.N * s.C, 1, [&](int64_t b0, int64_t b1) {
      for (int64_t pl = b0; pl < b1; ++pl)
        for (int64_t u = 0; u < hs; ++u) {
          float* dst = gx + pl * HW + (g.sh * u + a) * g.W;
          if (g.sw == 2) {
            const float* s0 = src[0] ? src[0] + pl * src_pl[0] + u * src_ld[0] : nullptr;
            const float* s1 = src[1] ? src[1] + pl * src_pl[1] + u * src_ld[1] : nullptr;
            interleave2(s0, s1, dst, g.W);
            continue;
          }
          for (int64_t b = 0; b < g.sw; ++b) {
            const float* sr = src[size_t(b)] ? src[size_t(b)] + pl * src_pl[size_t(b)] + u * src_ld[size_t(b)] : nullptr;
            for (int64_t v = 0; v < src_ws[size_t(b)]; ++v) dst[g.sw * v + b] = sr ? sr[v] : 0.f;
          }
        }
    });
  }
  return true;
}

GATEDRCCB_KERNELS_ISA_END
}  // namespace kernels
}  // namespace gatedrccb
#endif
