#pragma once
// fp32 stride-1 convolutions by Winograd's minimal filtering (Lavin & Gray, "Fast Algorithms for
// Convolutional Neural Networks", CVPR 2016, eq. 8 and §4.1), three schemes (and, in winograd_s2.hpp, 3×3
// stride 2 by the polyphase split, on the same driver):
//  * 3×3 by F(2×2, 3×3): every 2×2 block ("tile") of one output plane is
//      Y = Aᵀ [ Σ_c (G g_kc Gᵀ) ⊙ (Bᵀ d_c B) ] A,
//    d_c the 4×4 input patch of channel c under the tile (zero outside the image), g_kc the 3×3 kernel from c to
//    output channel k, Bᵀ = [1 0 -1 0; 0 1 1 0; 0 -1 1 0; 0 1 0 -1], G = [1 0 0; ½ ½ ½; ½ -½ ½; 0 0 1],
//    Aᵀ = [1 1 1 0; 0 1 -1 -1]: 16 multiplies per (tile, c, k) where the direct convolution has 36 (2.25×);
//  * 5×1 and 1×5 (the GRU's kernels) by F(4, 5) along the kernel's axis: tiles of 4 outputs of one column (5×1)
//    or row (1×5), y = Aᵀ [ Σ_c (G g_kc) ⊙ (Bᵀ d_c) ], d_c the 8 inputs under the tile, with the Toom-Cook
//    matrices of the points 0, ±1, ±2, ±½, ∞ (below): 8 multiplies where the direct convolution has 20 (2.5×).
// Over a panel of tiles the bracket is one GEMM per element ξ of the transformed patch (16 or 8):
// M_ξ (C_out × tiles) = U_ξ (C_out × C) · V_ξ (C × tiles), run by the same 8×48 register kernel as the implicit
// GEMM. The transforms are adds, FMAs with constants and permutes (10-20 % of the time): the input patches are
// read straight from x with masked loads (no padded copy), 16 tiles of a tile row per vector; the output transform
// adds the bias and writes whole output rows (3×3: the tiles' two columns interleaved back).
// Panels of 48 tiles (3 groups of 16 consecutive tiles of one tile row; tile rows padded to whole groups, the
// extra tiles computed and dropped). Blocks of whole panels (about 8; only the plane's last panel may be short), an
// even number of blocks, each writing its own output tiles: results depend on the sizes only (and not even on the
// blocks: each output is one lane of one panel), bitwise identical for any thread count. Each M_ξ element sums its
// C products in channel order in one lane, like the direct kernel, but over C terms instead of C·taps.
// Accuracy: the filter transform is computed in double and rounded once; the input and output transforms combine
// 4-8 values in fp32. tests/ops_conv/test_conv2d_winograd.cpp checks both against a double reference (measured
// max abs errors are in bench/conv.md: below the direct kernel's for 3×3, 2-6× it for F(4, 5)).
// This header holds the schemes' transforms and their helpers; the driver is winograd.hpp. Empty without AVX-512.
#include <algorithm>
#include <cstdint>

#include "conv_packed_avx512.hpp"
#include "conv_spec.hpp"

#if GATEDRCCB_KERNELS_AVX512
namespace gatedrccb {
namespace kernels {
GATEDRCCB_KERNELS_ISA_BEGIN

struct WinogradScratch;

// Output-channel panels (of 8) per pass of GEMMs and output transforms: the M_ξ of 16 channels (25 ξ: 77 KiB) stay
// in L2 between the two instead of all C_out's (64→96 stride 2 forward 2-3 % faster than with all 12 panels; no
// difference measured on 3×3 128→128 stride 1).
constexpr int64_t kWinogradOutPanels = 2;

// Lanes l of a 16-float load at row offset `off` with 0 <= off + l < W.
inline __mmask16 winograd_row_mask(int64_t off, int64_t W) {
  return static_cast<__mmask16>(lane_mask(W - off) & ~lane_mask(-off));
}

// Software prefetches of the line at p + off floats (the same place in the next channel's plane, which the driver
// visits next): short row segments of C planes in turn are no stream the hardware prefetchers follow, and
// without them the transforms stalled on L3 (figures: bench/conv.md, "Notes moved from the headers").
// The address is formed as an integer (off may lead past the tensor, where a
// prefetch is harmless but pointer arithmetic is not).
inline void winograd_prefetch(const float* p, int64_t off) {
  _mm_prefetch(reinterpret_cast<const char*>(reinterpret_cast<uintptr_t>(p) + uintptr_t(off) * sizeof(float)),
               _MM_HINT_T0);
}
inline void winograd_prefetch_write(const float* p, int64_t off) {
  _mm_prefetch(reinterpret_cast<const char*>(reinterpret_cast<uintptr_t>(p) + uintptr_t(off) * sizeof(float)),
               _MM_HINT_ET0);
}

// Output columns 2l and 2l + 1 (l < 16) from y0 and y1 lane l: 32 columns from `row`, the first n of them stored.
inline void winograd_store2(__m512 y0, __m512 y1, float* row, int64_t n) {
  const __m512i il = _mm512_setr_epi32(0, 16, 1, 17, 2, 18, 3, 19, 4, 20, 5, 21, 6, 22, 7, 23);
  const __m512i ih = _mm512_setr_epi32(8, 24, 9, 25, 10, 26, 11, 27, 12, 28, 13, 29, 14, 30, 15, 31);
  _mm512_mask_storeu_ps(row, lane_mask(n), _mm512_permutex2var_ps(y0, il, y1));
  _mm512_mask_storeu_ps(row + 16, lane_mask(n - 16), _mm512_permutex2var_ps(y0, ih, y1));
}

// Output columns 4l + j (l < 16, j < 4) from y[j] lane l: 64 columns from `row`, the first n of them stored.
inline void winograd_store4(const __m512 (&y)[4], float* row, int64_t n) {
  const __m512i plo = _mm512_setr_epi32(0, 16, 1, 17, 2, 18, 3, 19, 4, 20, 5, 21, 6, 22, 7, 23);
  const __m512i phi = _mm512_setr_epi32(8, 24, 9, 25, 10, 26, 11, 27, 12, 28, 13, 29, 14, 30, 15, 31);
  const __m512 p01[2] = {_mm512_permutex2var_ps(y[0], plo, y[1]), _mm512_permutex2var_ps(y[0], phi, y[1])};
  const __m512 p23[2] = {_mm512_permutex2var_ps(y[2], plo, y[3]), _mm512_permutex2var_ps(y[2], phi, y[3])};
  const __m512i q0 = _mm512_setr_epi32(0, 1, 16, 17, 2, 3, 18, 19, 4, 5, 20, 21, 6, 7, 22, 23);
  const __m512i q1 = _mm512_setr_epi32(8, 9, 24, 25, 10, 11, 26, 27, 12, 13, 28, 29, 14, 15, 30, 31);
  for (int h = 0; h < 2; ++h) {
    _mm512_mask_storeu_ps(row + 32 * h, lane_mask(n - 32 * h), _mm512_permutex2var_ps(p01[h], q0, p23[h]));
    _mm512_mask_storeu_ps(row + 32 * h + 16, lane_mask(n - 32 * h - 16), _mm512_permutex2var_ps(p01[h], q1, p23[h]));
  }
}

// ---- F(2×2, 3×3) ----------------------------------------------------------------------------------------------
// Tiles of 2×2 outputs; a group is 16 tiles of a tile row (32 output columns), the patches of its tiles start
// at input column c0 = 32·group - pw and are loaded as 4 vectors per row, at c0, c0+16, c0+2, c0+18.
struct WinogradF2x2K3x3 {
  static constexpr int NX = 16, TAPS = 9, TM = 2, COLS = 32, NMASK = 4;
  static bool applies(const Window2d& g) { return g.kh == 3 && g.kw == 3 && g.sh == 1 && g.sw == 1; }
  static int64_t origin(int64_t o, int64_t p) { return o - p; }  // the patch of output o starts at input o - p
  static void masks(int64_t c0, int64_t W, __mmask16* m) {
    m[0] = winograd_row_mask(c0, W), m[1] = winograd_row_mask(c0 + 16, W);
    m[2] = winograd_row_mask(c0 + 2, W), m[3] = winograd_row_mask(c0 + 18, W);
  }
  // U = G g Gᵀ for 8 kernels at once (lanes), g[i·3 + j] the taps, u[ξ] with ξ = 4·i + j.
  static void filter(const __m512d* g, __m512d* u) {
    const __m512d half = _mm512_set1_pd(0.5);
    __m512d gg[4][3];  // G·g
    for (int j = 0; j < 3; ++j) {
      const __m512d a = g[j], b = g[3 + j], e = g[6 + j];
      gg[0][j] = a;
      gg[1][j] = _mm512_mul_pd(half, _mm512_add_pd(_mm512_add_pd(a, b), e));
      gg[2][j] = _mm512_mul_pd(half, _mm512_add_pd(_mm512_sub_pd(a, b), e));
      gg[3][j] = e;
    }
    for (int i = 0; i < 4; ++i) {  // (G·g)·Gᵀ, row i
      const __m512d a = gg[i][0], b = gg[i][1], e = gg[i][2];
      u[i * 4 + 0] = a;
      u[i * 4 + 1] = _mm512_mul_pd(half, _mm512_add_pd(_mm512_add_pd(a, b), e));
      u[i * 4 + 2] = _mm512_mul_pd(half, _mm512_add_pd(_mm512_sub_pd(a, b), e));
      u[i * 4 + 3] = e;
    }
  }
  // Bᵀ d B of the group's 16 tiles of channel plane xc (H × W), patches from input row h0 and column c0 (may lie
  // in the padding), stored as V_ξ lanes vout + ξ·vstride.
  static void input(const float* xc, int64_t H, int64_t W, int64_t h0, int64_t c0, const __mmask16* m, float* vout,
                    int64_t vstride) {
    const __m512i ie = _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30);
    const __m512i io = _mm512_setr_epi32(1, 3, 5, 7, 9, 11, 13, 15, 17, 19, 21, 23, 25, 27, 29, 31);
    __m512 r[4][4];  // Bᵀ applied along the columns: r[i][j] = (d B)_ij of input row h0 + i
    for (int i = 0; i < 4; ++i) {
      const int64_t h = h0 + i;
      if (h < 0 || h >= H) {
        r[i][0] = r[i][1] = r[i][2] = r[i][3] = _mm512_setzero_ps();
        continue;
      }
      const float* row = xc + h * W + c0;
      for (int v = 0; v < 3; ++v) winograd_prefetch(row + 16 * v, H * W);  // this row of the next channel
      const __m512 a = _mm512_maskz_loadu_ps(m[0], row), b = _mm512_maskz_loadu_ps(m[1], row + 16);
      const __m512 c = _mm512_maskz_loadu_ps(m[2], row + 2), d = _mm512_maskz_loadu_ps(m[3], row + 18);
      const __m512 d0 = _mm512_permutex2var_ps(a, ie, b), d1 = _mm512_permutex2var_ps(a, io, b);  // x[2l], x[2l+1]
      const __m512 d2 = _mm512_permutex2var_ps(c, ie, d), d3 = _mm512_permutex2var_ps(c, io, d);  // x[2l+2], [2l+3]
      r[i][0] = _mm512_sub_ps(d0, d2);
      r[i][1] = _mm512_add_ps(d1, d2);
      r[i][2] = _mm512_sub_ps(d2, d1);
      r[i][3] = _mm512_sub_ps(d1, d3);
    }
    for (int j = 0; j < 4; ++j) {
      _mm512_store_ps(vout + (0 * 4 + j) * vstride, _mm512_sub_ps(r[0][j], r[2][j]));
      _mm512_store_ps(vout + (1 * 4 + j) * vstride, _mm512_add_ps(r[1][j], r[2][j]));
      _mm512_store_ps(vout + (2 * 4 + j) * vstride, _mm512_sub_ps(r[2][j], r[1][j]));
      _mm512_store_ps(vout + (3 * 4 + j) * vstride, _mm512_sub_ps(r[1][j], r[3][j]));
    }
  }
  // Aᵀ M A (+ bias) of the group's 16 tiles for one output channel, M_ξ lanes at min + ξ·mstride, written into
  // the output plane yk (Ho × Wo) from output row oh0 and column ow0 (rows and columns past the plane dropped).
  static void output(const float* min, int64_t mstride, float bias, float* yk, int64_t Ho, int64_t Wo, int64_t oh0,
                     int64_t ow0) {
    __m512 s[2][4];  // Aᵀ M
    for (int j = 0; j < 4; ++j) {
      const __m512 m0 = _mm512_load_ps(min + (0 * 4 + j) * mstride), m1 = _mm512_load_ps(min + (1 * 4 + j) * mstride);
      const __m512 m2 = _mm512_load_ps(min + (2 * 4 + j) * mstride), m3 = _mm512_load_ps(min + (3 * 4 + j) * mstride);
      s[0][j] = _mm512_add_ps(_mm512_add_ps(m0, m1), m2);
      s[1][j] = _mm512_sub_ps(_mm512_sub_ps(m1, m2), m3);
    }
    const __m512 bv = _mm512_set1_ps(bias);
    for (int i = 0; i < 2 && oh0 + i < Ho; ++i) {
      const __m512 y0 = _mm512_add_ps(_mm512_add_ps(_mm512_add_ps(s[i][0], s[i][1]), s[i][2]), bv);
      const __m512 y1 = _mm512_add_ps(_mm512_sub_ps(_mm512_sub_ps(s[i][1], s[i][2]), s[i][3]), bv);
      for (int v = 0; v < 2; ++v) winograd_prefetch_write(yk + (oh0 + i) * Wo + ow0 + 16 * v, Ho * Wo);
      winograd_store2(y0, y1, yk + (oh0 + i) * Wo + ow0, Wo - ow0);
    }
  }
};

// ---- F(4, 5) along the columns, for 5×1 kernels ---------------------------------------------------------------
// Toom-Cook matrices of the points 0, 1, -1, 2, -2, ½, -½, ∞ (rows of G and Bᵀ per point; checked exact in
// double by the tests): y_j = Σ_t g_t d_{j+t}, j < 4, t < 5, is Aᵀ [(G g) ⊙ (Bᵀ d)].
struct WinogradF4K5x1 {
  static constexpr int NX = 8, TAPS = 5, TM = 4, COLS = 16, NMASK = 1;
  static constexpr float BT[8][8] = {
      {-1, 0, 21.f / 4, 0, -21.f / 4, 0, 1, 0},           {0, 1, 1, -17.f / 4, -17.f / 4, 1, 1, 0},
      {0, -1, 1, 17.f / 4, -17.f / 4, -1, 1, 0},          {0, 0.5f, 0.25f, -2.5f, -1.25f, 2, 1, 0},
      {0, -0.5f, 0.25f, 2.5f, -1.25f, -2, 1, 0},          {0, 2, 4, -2.5f, -5, 0.5f, 1, 0},
      {0, -2, 4, 2.5f, -5, -0.5f, 1, 0},                  {0, -1, 0, 21.f / 4, 0, -21.f / 4, 0, 1}};
  static constexpr float AT[4][8] = {{1, 1, 1, 1, 1, 1, 1, 0},
                                     {0, 1, -1, 2, -2, 0.5f, -0.5f, 0},
                                     {0, 1, 1, 4, 4, 0.25f, 0.25f, 0},
                                     {0, 1, -1, 8, -8, 0.125f, -0.125f, 1}};
  // G in double: rows ±1/90 … 32/45 are not exact in float.
  static constexpr double G[8][5] = {{-1, 0, 0, 0, 0},
                                     {-2. / 9, -2. / 9, -2. / 9, -2. / 9, -2. / 9},
                                     {-2. / 9, 2. / 9, -2. / 9, 2. / 9, -2. / 9},
                                     {1. / 90, 1. / 45, 2. / 45, 4. / 45, 8. / 45},
                                     {1. / 90, -1. / 45, 2. / 45, -4. / 45, 8. / 45},
                                     {32. / 45, 16. / 45, 8. / 45, 4. / 45, 2. / 45},
                                     {32. / 45, -16. / 45, 8. / 45, -4. / 45, 2. / 45},
                                     {0, 0, 0, 0, 1}};
  static bool applies(const Window2d& g) { return g.kh == 5 && g.kw == 1 && g.sh == 1 && g.sw == 1; }
  static int64_t origin(int64_t o, int64_t p) { return o - p; }  // the patch of output o starts at input o - p
  static void masks(int64_t c0, int64_t W, __mmask16* m) { m[0] = winograd_row_mask(c0, W); }
  static void filter(const __m512d* g, __m512d* u) {
    for (int x = 0; x < 8; ++x) {
      __m512d a = _mm512_mul_pd(_mm512_set1_pd(G[x][0]), g[0]);
      for (int t = 1; t < 5; ++t) a = _mm512_add_pd(a, _mm512_mul_pd(_mm512_set1_pd(G[x][t]), g[t]));
      u[x] = a;
    }
  }
  // acc + c·v for a constant c (unrolled, so the tests on c fold): zeros skipped, ±1 as add / sub.
  static __m512 term(__m512 acc, bool& first, float c, __m512 v) {
    if (c == 0.f) return acc;
    if (first) {
      first = false;
      if (c == 1.f) return v;
      if (c == -1.f) return _mm512_sub_ps(_mm512_setzero_ps(), v);
      return _mm512_mul_ps(_mm512_set1_ps(c), v);
    }
    if (c == 1.f) return _mm512_add_ps(acc, v);
    if (c == -1.f) return _mm512_sub_ps(acc, v);
    return _mm512_fmadd_ps(_mm512_set1_ps(c), v, acc);
  }
  // Σ_i c[i]·v[i] for one row c of a transform matrix, in order (inlined and unrolled: the constants fold).
  static __m512 combine(const float (&c)[8], const __m512* v) {
    __m512 a = _mm512_setzero_ps();
    bool first = true;
#pragma GCC unroll 8
    for (int i = 0; i < 8; ++i) a = term(a, first, c[i], v[i]);
    return a;
  }
  static void input(const float* xc, int64_t H, int64_t W, int64_t h0, int64_t c0, const __mmask16* m, float* vout,
                    int64_t vstride) {
    __m512 r[8];
    for (int i = 0; i < 8; ++i) {
      const int64_t h = h0 + i;
      if (h < 0 || h >= H) {
        r[i] = _mm512_setzero_ps();
        continue;
      }
      winograd_prefetch(xc + h * W + c0, H * W);
      r[i] = _mm512_maskz_loadu_ps(m[0], xc + h * W + c0);
    }
#pragma GCC unroll 8
    for (int x = 0; x < 8; ++x) _mm512_store_ps(vout + x * vstride, combine(BT[x], r));
  }
  static void output(const float* min, int64_t mstride, float bias, float* yk, int64_t Ho, int64_t Wo, int64_t oh0,
                     int64_t ow0) {
    __m512 mv[8];
    for (int x = 0; x < 8; ++x) mv[x] = _mm512_load_ps(min + x * mstride);
    const __mmask16 mk = lane_mask(Wo - ow0);
    const __m512 bv = _mm512_set1_ps(bias);
#pragma GCC unroll 4
    for (int j = 0; j < 4; ++j)
      if (oh0 + j < Ho) {
        winograd_prefetch_write(yk + (oh0 + j) * Wo + ow0, Ho * Wo);
        _mm512_mask_storeu_ps(yk + (oh0 + j) * Wo + ow0, mk, _mm512_add_ps(combine(AT[j], mv), bv));
      }
  }
};

// ---- F(4, 5) along the rows, for 1×5 kernels ------------------------------------------------------------------
// The matrices of WinogradF4K5x1 on tiles of 4 consecutive outputs of a row; a group is 16 tiles (64 output
// columns), tile l's inputs x[c0 + 4l + i], i < 8, gathered from 8 loads of the row (at c0 + 16v and c0 + 4 + 16v,
// v < 4) by permutes; the 4 outputs of each tile interleaved back into whole rows.
struct WinogradF4K1x5 {
  using F = WinogradF4K5x1;
  static constexpr int NX = 8, TAPS = 5, TM = 1, COLS = 64, NMASK = 8;
  static bool applies(const Window2d& g) { return g.kh == 1 && g.kw == 5 && g.sh == 1 && g.sw == 1; }
  static int64_t origin(int64_t o, int64_t p) { return o - p; }  // the patch of output o starts at input o - p
  static void masks(int64_t c0, int64_t W, __mmask16* m) {
    for (int v = 0; v < 4; ++v) {
      m[v] = winograd_row_mask(c0 + 16 * v, W);
      m[4 + v] = winograd_row_mask(c0 + 4 + 16 * v, W);
    }
  }
  static void filter(const __m512d* g, __m512d* u) { F::filter(g, u); }
  static void input(const float* xc, int64_t H, int64_t W, int64_t h0, int64_t c0, const __mmask16* m, float* vout,
                    int64_t vstride) {
    if (h0 < 0 || h0 >= H) {
      for (int x = 0; x < 8; ++x) _mm512_store_ps(vout + x * vstride, _mm512_setzero_ps());
      return;
    }
    const float* row = xc + h0 * W + c0;
    for (int v = 0; v < 5; ++v) winograd_prefetch(row + 16 * v, H * W);  // this row of the next channel
    __m512 r[8];  // r[i] lane l = x[c0 + 4l + i]
    for (int half = 0; half < 2; ++half) {
      const float* src = row + 4 * half;
      const __mmask16* mh = m + 4 * half;
      const __m512 a0 = _mm512_maskz_loadu_ps(mh[0], src), a1 = _mm512_maskz_loadu_ps(mh[1], src + 16);
      const __m512 a2 = _mm512_maskz_loadu_ps(mh[2], src + 32), a3 = _mm512_maskz_loadu_ps(mh[3], src + 48);
      for (int i = 0; i < 4; ++i) {
        // (4l + i) mod 32: lanes 0-7 from (a0, a1), lanes 8-15 from (a2, a3).
        const __m512i idx = _mm512_setr_epi32(i, 4 + i, 8 + i, 12 + i, 16 + i, 20 + i, 24 + i, 28 + i, i, 4 + i, 8 + i,
                                              12 + i, 16 + i, 20 + i, 24 + i, 28 + i);
        r[4 * half + i] = _mm512_mask_blend_ps(__mmask16(0xFF00), _mm512_permutex2var_ps(a0, idx, a1),
                                               _mm512_permutex2var_ps(a2, idx, a3));
      }
    }
#pragma GCC unroll 8
    for (int x = 0; x < 8; ++x) _mm512_store_ps(vout + x * vstride, F::combine(F::BT[x], r));
  }
  static void output(const float* min, int64_t mstride, float bias, float* yk, int64_t Ho, int64_t Wo, int64_t oh0,
                     int64_t ow0) {
    __m512 mv[8], yv[4];
    for (int x = 0; x < 8; ++x) mv[x] = _mm512_load_ps(min + x * mstride);
    const __m512 bv = _mm512_set1_ps(bias);
#pragma GCC unroll 4
    for (int j = 0; j < 4; ++j) yv[j] = _mm512_add_ps(F::combine(F::AT[j], mv), bv);
    for (int v = 0; v < 4; ++v) winograd_prefetch_write(yk + oh0 * Wo + ow0 + 16 * v, Ho * Wo);
    winograd_store4(yv, yk + oh0 * Wo + ow0, Wo - ow0);  // output column ow0 + 4l + j is yv[j] lane l
  }
};

GATEDRCCB_KERNELS_ISA_END
}  // namespace kernels
}  // namespace gatedrccb
#endif
