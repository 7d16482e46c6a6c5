#pragma once
// fp32 3×3 stride-2 convolutions and their input gradients by minimal filtering on the polyphase split, on the
// stride-1 schemes' helpers (winograd_schemes.hpp); the driver is winograd.hpp's.
//
// Forward. Along one axis y_o = w0 x_{2o} + w1 x_{2o+1} + w2 x_{2o+2} (x from the padded origin) splits into the
// even samples, a 2-tap correlation with (w0, w2), and the odd ones, a 1-tap one with w1. Two outputs o = 2t, 2t+1
// read the 5 inputs d = x_{4t..4t+4}; F(2, 2) on the even part (3 multiplies for 2 outputs instead of 4) plus the
// odd part (2):
//   Bᵀ d = (d0 - d2, d2, d4 - d2, d1, d3),   G w = (w0, w0 + w2, w2, w1, w1),
//   y_{2t} = m0 + m1 + m3,   y_{2t+1} = m1 + m2 + m4   (m = G w ⊙ Bᵀ d).
// In 2-D, per 2×2 output tile, Y = Aᵀ [ Σ_c (G g_kc Gᵀ) ⊙ (Bᵀ d_c B) ] A with d_c the 5×5 input patch: 25
// multiplies per (tile, c, k) where the direct convolution has 36 (1.44×), as 25 GEMMs on the stride-1 schemes'
// driver and register kernel. Every coefficient is 0 or ±1, so the transforms only add (they round no worse than
// the direct sums; the filter transform sums up to 4 taps, in double).
//
// Input gradient. gX_u = Σ_{2o + i = u} w_i gY_o (u from the padded origin): the even u = 2m receive
// w0 gY_m + w2 gY_{m-1}, the odd u = 2m + 1 only w1 gY_m. Tiles of 4 consecutive gX (along each axis) read 3 gY
// values d, and split the same way: F(2, 2) for the two even outputs, (w2, w0) over (d0, d1) and (d1, d2), plus
// two odd ones, w1 times one d each:
//   Bᵀ d = (d0 - d1, d1, d2 - d1, d_{1-φ}, d_{2-φ}),   G w = (w2, w0 + w2, w0, w1, w1),
//   e0 = m0 + m1, e1 = m1 + m2, o0 = m3, o1 = m4,   the tile's outputs (e0, o0, e1, o1) or, φ = 1, (o0, e0, o1, e1),
// where φ = p mod 2 is the parity of the tile's first padded position (tiles start at gX index 0, padded index p +
// 4t). Again 25 multiplies per 4×4 gX tile and pair of channels where the direct (phase-split) gradient has 36.
// Its driver is the forward's, on gY with C_out input channels and the transposed (C × C_out) kernel.
// Empty without AVX-512.
#include <cstdint>

#include "conv_spec.hpp"
#include "winograd_schemes.hpp"

#if GATEDRCCB_KERNELS_AVX512
namespace gatedrccb {
namespace kernels {
GATEDRCCB_KERNELS_ISA_BEGIN

// U = G g Gᵀ (5×5 = 25 per kernel) of 8 kernels at once (lanes), G a 5×3 matrix of 0s and 1s: zeros skipped, so
// each U entry sums its 1-4 taps in double.
inline void winograd_filter_5x3(const double (&G)[5][3], const __m512d* g, __m512d* u) {
  __m512d gg[5][3];  // G·g
#pragma GCC unroll 5
  for (int a = 0; a < 5; ++a)
#pragma GCC unroll 3
    for (int j = 0; j < 3; ++j) {
      __m512d s = _mm512_setzero_pd();
      for (int i = 0; i < 3; ++i)
        if (G[a][i] != 0) s = _mm512_add_pd(s, g[3 * i + j]);
      gg[a][j] = s;
    }
#pragma GCC unroll 5
  for (int a = 0; a < 5; ++a)
#pragma GCC unroll 5
    for (int b = 0; b < 5; ++b) {
      __m512d s = _mm512_setzero_pd();
      for (int j = 0; j < 3; ++j)
        if (G[b][j] != 0) s = _mm512_add_pd(s, gg[a][j]);
      u[5 * a + b] = s;
    }
}

// ---- forward, 3×3 stride 2 ------------------------------------------------------------------------------------
// Tiles of 2×2 outputs; a group is 16 tiles of a tile row (32 output columns), tile l's patch columns
// c0 + 4l + i, i < 5 (c0 = 2·32·group - pw): gathered from 4 loads of the row (c0 + 16v) by permutes, i = 4 as
// i = 0 of the next tile (one more value at c0 + 64).
struct WinogradS2K3x3 {
  static constexpr int NX = 25, TAPS = 9, TM = 2, COLS = 32, NMASK = 5;
  static constexpr double G[5][3] = {{1, 0, 0}, {1, 0, 1}, {0, 0, 1}, {0, 1, 0}, {0, 1, 0}};
  static bool applies(const Window2d& g) { return g.kh == 3 && g.kw == 3 && g.sh == 2 && g.sw == 2; }
  static int64_t origin(int64_t o, int64_t p) { return 2 * o - p; }
  static void masks(int64_t c0, int64_t W, __mmask16* m) {
    for (int v = 0; v < 4; ++v) m[v] = winograd_row_mask(c0 + 16 * v, W);
    m[4] = static_cast<__mmask16>(winograd_row_mask(c0 + 64, W) & 1);
  }
  static void filter(const __m512d* g, __m512d* u) { winograd_filter_5x3(G, g, u); }
  // (d0 - d2, d2, d4 - d2, d1, d3)
  static void bt(const __m512* d, __m512* o) {
    o[0] = _mm512_sub_ps(d[0], d[2]), o[1] = d[2], o[2] = _mm512_sub_ps(d[4], d[2]), o[3] = d[1], o[4] = d[3];
  }
  static void input(const float* xc, int64_t H, int64_t W, int64_t h0, int64_t c0, const __mmask16* m, float* vout,
                    int64_t vstride) {
    __m512 r[5][5];  // r[i][j]: row h0 + i, column component j
    for (int i = 0; i < 5; ++i) {
      const int64_t h = h0 + i;
      if (h < 0 || h >= H) {
        for (int j = 0; j < 5; ++j) r[i][j] = _mm512_setzero_ps();
        continue;
      }
      const float* row = xc + h * W + c0;
      for (int v = 0; v < 5; ++v) winograd_prefetch(row + 16 * v, H * W);  // this row of the next channel
      const __m512 a0 = _mm512_maskz_loadu_ps(m[0], row), a1 = _mm512_maskz_loadu_ps(m[1], row + 16);
      const __m512 a2 = _mm512_maskz_loadu_ps(m[2], row + 32), a3 = _mm512_maskz_loadu_ps(m[3], row + 48);
      __m512 d[5];  // d[i] lane l = x[c0 + 4l + i]
      for (int k = 0; k < 4; ++k) {
        // (4l + k) mod 32: lanes 0-7 from (a0, a1), lanes 8-15 from (a2, a3).
        const __m512i idx = _mm512_setr_epi32(k, 4 + k, 8 + k, 12 + k, 16 + k, 20 + k, 24 + k, 28 + k, k, 4 + k, 8 + k,
                                              12 + k, 16 + k, 20 + k, 24 + k, 28 + k);
        d[k] = _mm512_mask_blend_ps(__mmask16(0xFF00), _mm512_permutex2var_ps(a0, idx, a1),
                                    _mm512_permutex2var_ps(a2, idx, a3));
      }
      const __m512 next = _mm512_maskz_loadu_ps(m[4], row + 64);  // x[c0 + 64] in lane 0
      const __m512i up1 = _mm512_setr_epi32(1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16);
      d[4] = _mm512_permutex2var_ps(d[0], up1, next);  // d[0] one lane on
      bt(d, r[i]);
    }
    for (int j = 0; j < 5; ++j) {
      const __m512 col[5] = {r[0][j], r[1][j], r[2][j], r[3][j], r[4][j]};
      __m512 v[5];
      bt(col, v);
      for (int i = 0; i < 5; ++i) _mm512_store_ps(vout + (5 * i + j) * vstride, v[i]);
    }
  }
  static void output(const float* min, int64_t mstride, float bias, float* yk, int64_t Ho, int64_t Wo, int64_t oh0,
                     int64_t ow0) {
    __m512 s[2][5];  // Aᵀ M
    for (int j = 0; j < 5; ++j) {
      __m512 m[5];
      for (int i = 0; i < 5; ++i) m[i] = _mm512_load_ps(min + (5 * i + j) * mstride);
      s[0][j] = _mm512_add_ps(_mm512_add_ps(m[0], m[1]), m[3]);
      s[1][j] = _mm512_add_ps(_mm512_add_ps(m[1], m[2]), m[4]);
    }
    const __m512 bv = _mm512_set1_ps(bias);
    for (int i = 0; i < 2 && oh0 + i < Ho; ++i) {
      const __m512 y0 = _mm512_add_ps(_mm512_add_ps(_mm512_add_ps(s[i][0], s[i][1]), s[i][3]), bv);
      const __m512 y1 = _mm512_add_ps(_mm512_add_ps(_mm512_add_ps(s[i][1], s[i][2]), s[i][4]), bv);
      for (int v = 0; v < 2; ++v) winograd_prefetch_write(yk + (oh0 + i) * Wo + ow0 + 16 * v, Ho * Wo);
      winograd_store2(y0, y1, yk + (oh0 + i) * Wo + ow0, Wo - ow0);
    }
  }
};

// ---- input gradient, 3×3 stride 2 -----------------------------------------------------------------------------
// As a "convolution" from gY (C_out channels, Ho × Wo) to gX (C, H × W), kernel w transposed to C × C_out × 3 × 3
// (not flipped: G holds the reversal). Tiles of 4×4 gX; a group is 16 tiles of a tile row (64 gX columns), tile
// l's patch gY columns c0 + 2l + i, i < 3, loaded like F(2×2, 3×3)'s (c0 = 32·group + ⌈pw/2⌉ - 1). ph, pw: the
// parities φ of the forward's paddings.
struct WinogradS2K3x3T {
  static constexpr int NX = 25, TAPS = 9, TM = 4, COLS = 64, NMASK = 4;
  static constexpr double G[5][3] = {{0, 0, 1}, {1, 0, 1}, {1, 0, 0}, {0, 1, 0}, {0, 1, 0}};
  int ph = 0, pw = 0;
  // gX tile at index o (a multiple of 4) reads gY from o/2 + ⌈p/2⌉ - 1.
  static int64_t origin(int64_t o, int64_t p) { return o / 2 + (p + 1) / 2 - 1; }
  static void masks(int64_t c0, int64_t W, __mmask16* m) { WinogradF2x2K3x3::masks(c0, W, m); }
  static void filter(const __m512d* g, __m512d* u) { winograd_filter_5x3(G, g, u); }
  // (d0 - d1, d1, d2 - d1, d_{1-φ}, d_{2-φ})
  static void bt(const __m512* d, int phase, __m512* o) {
    o[0] = _mm512_sub_ps(d[0], d[1]), o[1] = d[1], o[2] = _mm512_sub_ps(d[2], d[1]);
    o[3] = d[1 - phase], o[4] = d[2 - phase];
  }
  // The tile's 4 outputs along one axis: (e0, o0, e1, o1), or (o0, e0, o1, e1) for φ = 1.
  static void at(const __m512* m, int phase, __m512* o) {
    o[phase] = _mm512_add_ps(m[0], m[1]), o[1 - phase] = m[3];
    o[2 + phase] = _mm512_add_ps(m[1], m[2]), o[3 - phase] = m[4];
  }
  void input(const float* xc, int64_t H, int64_t W, int64_t h0, int64_t c0, const __mmask16* m, float* vout,
             int64_t vstride) const {
    const __m512i ie = _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30);
    const __m512i io = _mm512_setr_epi32(1, 3, 5, 7, 9, 11, 13, 15, 17, 19, 21, 23, 25, 27, 29, 31);
    __m512 r[3][5];
    for (int i = 0; i < 3; ++i) {
      const int64_t h = h0 + i;
      if (h < 0 || h >= H) {
        for (int j = 0; j < 5; ++j) r[i][j] = _mm512_setzero_ps();
        continue;
      }
      const float* row = xc + h * W + c0;
      for (int v = 0; v < 3; ++v) winograd_prefetch(row + 16 * v, H * W);  // this row of the next channel
      const __m512 a = _mm512_maskz_loadu_ps(m[0], row), b = _mm512_maskz_loadu_ps(m[1], row + 16);
      const __m512 c = _mm512_maskz_loadu_ps(m[2], row + 2), e = _mm512_maskz_loadu_ps(m[3], row + 18);
      const __m512 d[3] = {_mm512_permutex2var_ps(a, ie, b), _mm512_permutex2var_ps(a, io, b),
                           _mm512_permutex2var_ps(c, ie, e)};  // gY[c0 + 2l + i]
      bt(d, pw, r[i]);
    }
    for (int j = 0; j < 5; ++j) {
      const __m512 col[3] = {r[0][j], r[1][j], r[2][j]};
      __m512 v[5];
      bt(col, ph, v);
      for (int i = 0; i < 5; ++i) _mm512_store_ps(vout + (5 * i + j) * vstride, v[i]);
    }
  }
  void output(const float* min, int64_t mstride, float bias, float* yk, int64_t Ho, int64_t Wo, int64_t oh0,
              int64_t ow0) const {
    __m512 s[4][5];  // Aᵀ M
    for (int j = 0; j < 5; ++j) {
      __m512 m[5], o[4];
      for (int i = 0; i < 5; ++i) m[i] = _mm512_load_ps(min + (5 * i + j) * mstride);
      at(m, ph, o);
      for (int i = 0; i < 4; ++i) s[i][j] = o[i];
    }
    const __m512 bv = _mm512_set1_ps(bias);
    for (int i = 0; i < 4 && oh0 + i < Ho; ++i) {
      __m512 y[4];
      at(s[i], pw, y);
      for (int v = 0; v < 4; ++v) winograd_prefetch_write(yk + (oh0 + i) * Wo + ow0 + 16 * v, Ho * Wo);
      for (int j = 0; j < 4; ++j) y[j] = _mm512_add_ps(y[j], bv);
      winograd_store4(y, yk + (oh0 + i) * Wo + ow0, Wo - ow0);
    }
  }
};

GATEDRCCB_KERNELS_ISA_END
}  // namespace kernels
}  // namespace gatedrccb
#endif
