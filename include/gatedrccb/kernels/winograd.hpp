#pragma once
// fp32, AVX-512: the Winograd driver (winograd_schemes.hpp has the method): which convolutions each scheme takes,
// the tile grid, the filter transform, and the forward of every scheme over panels of 48 tiles on the 8×48 register
// kernel; the 3×3 stride-2 input gradient on the same driver (winograd_s2.hpp). Empty without AVX-512.
#include <algorithm>
#include <cstdint>

#include "../core/parallel.hpp"
#include "conv_packed_avx512.hpp"
#include "conv_spec.hpp"
#include "winograd_s2.hpp"
#include "winograd_schemes.hpp"

#if GATEDRCCB_KERNELS_AVX512
namespace gatedrccb {
namespace kernels {
GATEDRCCB_KERNELS_ISA_BEGIN

// A kernel size and stride one of the schemes handles, dilation 1, one group, and where it pays (measured, 1 thread,
// against the implicit GEMM): at least 32 channels in and out (with fewer the transforms, 10-20 % of the time at
// 128 channels, grow past the saving: 3×3 16→16 at 19×45 ran 0.8× the direct kernel's speed, 32→32 0.9×), and at
// most 25 % of the computed outputs dropped as tile padding (3×3 32→32 at 19×45 computes 1.5× its outputs).
template <class S>
inline bool winograd_scheme_ok(const ConvSpec& s) {
  const Window2d& g = s.g;
  if (!(S::applies(g) && g.dh == 1 && g.dw == 1 && s.groups == 1 && s.C >= 32 &&
        s.Cout >= 32 && g.Ho >= 1 && g.Wo >= 1))
    return false;
  const int64_t computed = (g.Ho + S::TM - 1) / S::TM * S::TM * ((g.Wo + S::COLS - 1) / S::COLS * S::COLS);
  return 4 * computed <= 5 * g.Ho * g.Wo;
}
// Stride 2 also needs >= 1024 outputs per plane: at 16×32 (8 groups, one or two panels per thread) it measured
// 0.77-0.97× the implicit GEMM at 2 threads (32→32 to 128→128), at 32×64 1.18-1.42×.
inline bool winograd_forward_ok(const ConvSpec& s) {
  return winograd_scheme_ok<WinogradF2x2K3x3>(s) || winograd_scheme_ok<WinogradF4K5x1>(s) ||
         winograd_scheme_ok<WinogradF4K1x5>(s) || (winograd_scheme_ok<WinogradS2K3x3>(s) && s.g.L() >= 1024);
}

// The kernels themselves take any dilation-1, one-group conv with a scheme's kernel size and stride (tests run
// them on edge shapes the dispatch would not send them).
inline bool winograd_kernel_applies(const ConvSpec& s) {
  const Window2d& g = s.g;
  const bool kernel = WinogradF2x2K3x3::applies(g) || WinogradF4K5x1::applies(g) || WinogradF4K1x5::applies(g) ||
                      WinogradS2K3x3::applies(g);
  return kernel && g.dh == 1 && g.dw == 1 && s.groups == 1 && g.Ho >= 1 && g.Wo >= 1;
}

// Tile grid of an output plane: TH rows of tiles, each of GR groups of 16 tiles (the last one padded).
struct WinogradGrid {
  int64_t TH = 0, GR = 0, NG = 0;  // NG = TH·GR groups
  int64_t NP = 0;                  // panels of 3 groups (the last one short where 3 does not divide NG)
  int64_t blocks = 0;              // work blocks per image of whole panels (an even number where NP >= 2)
  // Groups [g0, g1) of block bi.
  int64_t g0(int64_t bi) const { return std::min(NG, bi * NP / blocks * 3); }
  int64_t g1(int64_t bi) const { return std::min(NG, (bi + 1) * NP / blocks * 3); }
};

template <class S>
inline WinogradGrid winograd_grid_for(const Window2d& g) {
  WinogradGrid t;
  t.TH = (g.Ho + S::TM - 1) / S::TM;
  t.GR = (g.Wo + S::COLS - 1) / S::COLS;
  t.NG = t.TH * t.GR;
  t.NP = (t.NG + 2) / 3;
  t.blocks = (t.NP + 7) / 8;
  if (t.NP >= 2) t.blocks = (t.blocks + 1) / 2 * 2;
  t.blocks = std::min(t.blocks, t.NP);
  return t;
}
inline WinogradGrid winograd_grid(const Window2d& g) {
  if (WinogradF2x2K3x3::applies(g)) return winograd_grid_for<WinogradF2x2K3x3>(g);
  if (WinogradS2K3x3::applies(g)) return winograd_grid_for<WinogradS2K3x3>(g);
  return WinogradF4K5x1::applies(g) ? winograd_grid_for<WinogradF4K5x1>(g) : winograd_grid_for<WinogradF4K1x5>(g);
}

// U_ξ of every (k, c), in double and rounded once, packed for the 8×48 kernel: for each ξ the C_out × C matrix U_ξ
// in 8-row panels [C][8] (rows past C_out zero); panel q of ξ at up + (ξ·mp + q)·C·8. One block per panel q: its
// 8 kernels are first regrouped as [C][taps][8 rows], then each channel's 8 rows transform as one vector of doubles
// into a run of 8 floats of each ξ's panel.
template <class S>
inline void winograd_filter_transform(const float* w, int64_t Cout, int64_t C, float* up) {
  const int64_t mp = (Cout + kConvMR - 1) / kConvMR;
  constexpr int T = S::TAPS;
  parallel_for(0, mp, 1, [&](int64_t q0, int64_t q1) {
    float* wq = thread_scratch<WinogradScratch, float>(3, size_t(C * T * kConvMR));
    for (int64_t q = q0; q < q1; ++q) {
      for (int64_t r = 0; r < kConvMR; ++r) {
        const int64_t k = q * kConvMR + r;
        for (int64_t e = 0; e < C * T; ++e) wq[e * kConvMR + r] = k < Cout ? w[k * C * T + e] : 0.f;
      }
      const int64_t xs = mp * C * kConvMR;  // from one ξ's panels to the next
      for (int64_t c = 0; c < C; ++c) {
        __m512d g[T], u[S::NX];
        for (int e = 0; e < T; ++e)
          g[e] = _mm512_maskz_cvtps_pd(__mmask8(0xFF), _mm256_load_ps(wq + (c * T + e) * kConvMR));
        S::filter(g, u);
        float* dst = up + q * C * kConvMR + c * kConvMR;
        for (int x = 0; x < S::NX; ++x) _mm256_store_ps(dst + x * xs, _mm512_maskz_cvtpd_ps(__mmask8(0xFF), u[x]));
      }
    }
  });
}

// y = conv2d(x, w, bias) for winograd_scheme_ok<S>(s); w row-major C_out × C × kh × kw. sc: the scheme's state
// (the stride-2 input gradient's phases; the others have none).
template <class S>
inline void conv_forward_winograd_scheme(const ConvSpec& s, const float* x, const float* w, const float* bias,
                                         float* y, const S& sc = S()) {
  const Window2d& g = s.g;
  const int64_t C = s.C, Cout = s.Cout, L = g.L(), HW = g.H * g.W;
  const int64_t mp = (Cout + kConvMR - 1) / kConvMR;
  const WinogradGrid t = winograd_grid_for<S>(g);
  constexpr int NX = S::NX;
  float* up = thread_scratch<WinogradScratch, float>(0, size_t(NX * mp * C * kConvMR));
  winograd_filter_transform<S>(w, Cout, C, up);
  constexpr int64_t NR = kConvNR, GPP = kConvNR / 16;  // tiles and groups of 16 per panel
  static_assert(GPP == 3, "WinogradGrid splits blocks at panels of 3 groups");
  const __mmask16 full[3] = {0xFFFF, 0xFFFF, 0xFFFF};
  const int64_t qc = std::min<int64_t>(mp, kWinogradOutPanels);
  parallel_for(0, s.N * t.blocks, 1, [&](int64_t b0, int64_t b1) {
    float* vbuf = thread_scratch<WinogradScratch, float>(1, size_t(NX * C * NR));
    float* mbuf = thread_scratch<WinogradScratch, float>(2, size_t(NX * qc * kConvMR * NR));
    for (int64_t blk = b0; blk < b1; ++blk) {
      const int64_t n = blk / t.blocks, bi = blk % t.blocks;
      const int64_t g0 = t.g0(bi), g1 = t.g1(bi);
      const float* xn = x + n * C * HW;
      float* yn = y + n * Cout * L;
      for (int64_t p0 = g0; p0 < g1; p0 += GPP) {
        const int64_t ng = std::min(GPP, g1 - p0);
        int64_t oh0[GPP], ow0[GPP];
        __mmask16 lm[GPP][S::NMASK];
        for (int64_t q = 0; q < ng; ++q) {
          oh0[q] = (p0 + q) / t.GR * S::TM, ow0[q] = (p0 + q) % t.GR * S::COLS;
          S::masks(S::origin(ow0[q], g.pw), g.W, lm[q]);
        }
        // V_ξ panels [C][48]; the lanes of missing groups zero (the kernel reads all 48 columns).
        for (int64_t c = 0; c < C; ++c) {
          for (int64_t q = 0; q < ng; ++q)
            sc.input(xn + c * HW, g.H, g.W, S::origin(oh0[q], g.ph), S::origin(ow0[q], g.pw), lm[q],
                     vbuf + c * NR + q * 16, C * NR);
          for (int64_t q = ng; q < GPP; ++q)
            for (int xi = 0; xi < NX; ++xi) std::fill_n(vbuf + (xi * C + c) * NR + q * 16, 16, 0.f);
        }
        for (int64_t q0 = 0; q0 < mp; q0 += qc) {
          const int64_t nq = std::min(qc, mp - q0), rows = nq * kConvMR;
          for (int xi = 0; xi < NX; ++xi)
            for (int64_t q = 0; q < nq; ++q)
              conv_kernel_8x48(C, up + (xi * mp + q0 + q) * C * kConvMR, vbuf + xi * C * NR,
                               mbuf + (xi * rows + q * kConvMR) * NR, NR, kConvMR, full, false, nullptr);
          for (int64_t k = q0 * kConvMR; k < std::min(Cout, (q0 + nq) * kConvMR); ++k)
            for (int64_t q = 0; q < ng; ++q)
              sc.output(mbuf + (k - q0 * kConvMR) * NR + q * 16, rows * NR, bias ? bias[k] : 0.f, yn + k * L, g.Ho,
                        g.Wo, oh0[q], ow0[q]);
        }
      }
    }
  });
}

// y = conv2d(x, w, bias) for winograd_kernel_applies(s) (dispatched where winograd_forward_ok(s)).
inline void conv_forward_winograd_avx512(const ConvSpec& s, const float* x, const float* w, const float* bias,
                                         float* y) {
  if (WinogradF2x2K3x3::applies(s.g))
    conv_forward_winograd_scheme<WinogradF2x2K3x3>(s, x, w, bias, y);
  else if (WinogradS2K3x3::applies(s.g))
    conv_forward_winograd_scheme<WinogradS2K3x3>(s, x, w, bias, y);
  else if (WinogradF4K5x1::applies(s.g))
    conv_forward_winograd_scheme<WinogradF4K5x1>(s, x, w, bias, y);
  else
    conv_forward_winograd_scheme<WinogradF4K1x5>(s, x, w, bias, y);
}

// gX of a 3×3 stride-2 conv (dilation 1, one group) by WinogradS2K3x3T where it pays: >= 32 channels each way
// (as the forward schemes), at most 25 % of the computed gX dropped as tile padding (tiles of 4 rows × 64 columns).
inline bool winograd_backward_input_ok(const ConvSpec& s) {
  const Window2d& g = s.g;
  if (!(WinogradS2K3x3::applies(g) && g.dh == 1 && g.dw == 1 && s.groups == 1 && s.C >= 32 && s.Cout >= 32 &&
        g.H >= 1 && g.W >= 1 && g.Ho >= 1 && g.Wo >= 1))
    return false;
  const int64_t computed = (g.H + 3) / 4 * 4 * ((g.W + 63) / 64 * 64);
  return 4 * computed <= 5 * g.H * g.W;
}

// gX (N × C × H × W) of a 3×3 stride-2 conv with dilation 1 and one group, from gY and w (C_out × C × 3 × 3): the
// forward driver on gY with the channels swapped (see winograd_s2.hpp).
inline void conv_backward_input_winograd_avx512(const ConvSpec& s, const float* gy, const float* w, float* gx) {
  const Window2d& g = s.g;
  ConvSpec t = s;
  t.C = t.Cg = s.Cout, t.Cout = t.Coutg = s.C, t.K = s.Cout * 9;
  t.g.H = g.Ho, t.g.W = g.Wo, t.g.Ho = g.H, t.g.Wo = g.W;
  float* wt = thread_scratch<WinogradScratch, float>(8, size_t(s.C * s.Cout * 9));
  for (int64_t c = 0; c < s.C; ++c)
    for (int64_t o = 0; o < s.Cout; ++o)
      std::copy_n(w + (o * s.C + c) * 9, 9, wt + (c * s.Cout + o) * 9);
  conv_forward_winograd_scheme(t, gy, wt, nullptr, gx, WinogradS2K3x3T{int(g.ph & 1), int(g.pw & 1)});
}


GATEDRCCB_KERNELS_ISA_END
}  // namespace kernels
}  // namespace gatedrccb
#endif
