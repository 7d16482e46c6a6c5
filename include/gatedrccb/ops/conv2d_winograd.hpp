#pragma once
// Part of conv2d.hpp (included there after the AVX-512 register kernel, whose helpers it uses; not a header of its
// own): fp32 3×3 stride-1 convolutions by Winograd's minimal filtering F(2×2, 3×3) (Lavin & Gray, "Fast Algorithms
// for Convolutional Neural Networks", CVPR 2016, eq. 8 and §4.1). Every 2×2 block ("tile") of one output plane is
//   Y = Aᵀ [ Σ_c (G g_kc Gᵀ) ⊙ (Bᵀ d_c B) ] A,
// d_c the 4×4 input patch of channel c under the tile (zero outside the image), g_kc the 3×3 kernel from c to
// output channel k, and
//   Bᵀ = [1 0 -1 0; 0 1 1 0; 0 -1 1 0; 0 1 0 -1],  G = [1 0 0; ½ ½ ½; ½ -½ ½; 0 0 1],  Aᵀ = [1 1 1 0; 0 1 -1 -1].
// Over a panel of tiles the bracket is 16 independent GEMMs, one per element ξ of the 4×4 transformed patch:
// M_ξ (C_out × tiles) = U_ξ (C_out × C) · V_ξ (C × tiles), 16 multiplies per (tile, c, k) where the direct
// convolution has 36: 2.25× fewer FMAs, run by the same 8×48 register kernel as the implicit GEMM. The transforms
// are adds and permutes (a few % of the work): the input patches are read straight from x with masked loads (no
// padded copy), 16 tiles of a tile row per vector; the output transform adds the bias and interleaves the tiles'
// columns back into whole output rows.
// Panels of 48 tiles (3 groups of 16 consecutive tiles of one tile row; tile rows padded to whole groups, the
// extra tiles computed and dropped). Blocks of about 24 groups, an even number of blocks, each writing its own
// output tiles: results depend on the sizes only, bitwise identical for any thread count. Each M_ξ element sums its
// C products in channel order in one lane, like the direct kernel, over C terms instead of 9·C.
// Accuracy: the transforms add up to 4 inputs (V) and 9 products (Y) in fp32, the filter transform is computed in
// double and rounded once; tests/ops_conv/test_conv2d_winograd.cpp measures the error against a double reference.
#include <cstdint>

namespace gatedrccb {
namespace detail {

// Winograd F(2×2, 3×3) for the convolutions that qualify (winograd_forward_ok); a knob so that tests and bench/
// can compare it with the direct implicit GEMM.
inline bool& conv_winograd_enabled() {
  static bool on = true;
  return on;
}

// 3×3, stride 1, dilation 1, one group, and enough channels that the GEMMs dominate the transforms (with C or
// C_out below 16 the 8×48 panels run mostly on padding and the direct kernel is as fast).
inline bool winograd_forward_ok(const ConvSpec& s) {
  const Window2d& g = s.g;
  return g.kh == 3 && g.kw == 3 && g.sh == 1 && g.sw == 1 && g.dh == 1 && g.dw == 1 && s.groups == 1 &&
         s.C >= 16 && s.Cout >= 16 && g.Ho >= 1 && g.Wo >= 1;
}

struct WinogradScratch;

// Tile grid of an output plane: TH × TW tiles, tile rows padded to GR groups of 16.
struct WinogradGrid {
  int64_t TH = 0, TW = 0, GR = 0, NG = 0;  // NG = TH·GR groups of 16 tiles
  int64_t blocks = 0;                      // work blocks per image (an even number where there are >= 2 groups)
};

inline WinogradGrid winograd_grid(const Window2d& g) {
  WinogradGrid t;
  t.TH = (g.Ho + 1) / 2, t.TW = (g.Wo + 1) / 2;
  t.GR = (t.TW + 15) / 16;
  t.NG = t.TH * t.GR;
  t.blocks = (t.NG + 23) / 24;
  if (t.NG >= 2) t.blocks = (t.blocks + 1) / 2 * 2;
  t.blocks = std::min(t.blocks, t.NG);
  return t;
}

// U_ξ = G g Gᵀ for every (k, c), in double and rounded once, packed for the 8×48 kernel: for each ξ the C_out × C
// matrix U_ξ in 8-row panels [C][8] (rows past C_out zero); panel q of ξ at up + (ξ·mp + q)·C·8. One block per
// panel q: its 8 kernels are first regrouped as [C][9 taps][8 rows], then each channel's 8 rows transform as one
// vector of doubles into a run of 8 floats of each ξ's panel.
inline void winograd_filter_transform(const float* w, int64_t Cout, int64_t C, float* up) {
  const int64_t mp = (Cout + kConvMR - 1) / kConvMR;
  parallel_for(0, mp, 1, [&](int64_t q0, int64_t q1) {
    float* wq = thread_scratch<WinogradScratch, float>(3, size_t(C * 9 * kConvMR));
    for (int64_t q = q0; q < q1; ++q) {
      for (int64_t r = 0; r < kConvMR; ++r) {
        const int64_t k = q * kConvMR + r;
        for (int64_t e = 0; e < C * 9; ++e) wq[e * kConvMR + r] = k < Cout ? w[k * C * 9 + e] : 0.f;
      }
      const int64_t xs = mp * C * kConvMR;  // from one ξ's panels to the next
      const __m512d half = _mm512_set1_pd(0.5);
      for (int64_t c = 0; c < C; ++c) {
        __m512d g[9];
        for (int e = 0; e < 9; ++e) g[e] = _mm512_maskz_cvtps_pd(__mmask8(0xFF), _mm256_load_ps(wq + (c * 9 + e) * kConvMR));
        __m512d gg[4][3];  // G·g
        for (int j = 0; j < 3; ++j) {
          const __m512d a = g[j], b = g[3 + j], e = g[6 + j];
          gg[0][j] = a;
          gg[1][j] = _mm512_mul_pd(half, _mm512_add_pd(_mm512_add_pd(a, b), e));
          gg[2][j] = _mm512_mul_pd(half, _mm512_add_pd(_mm512_sub_pd(a, b), e));
          gg[3][j] = e;
        }
        float* dst = up + q * C * kConvMR + c * kConvMR;
        for (int i = 0; i < 4; ++i) {  // (G·g)·Gᵀ, row i
          const __m512d a = gg[i][0], b = gg[i][1], e = gg[i][2];
          const __m512d u1 = _mm512_mul_pd(half, _mm512_add_pd(_mm512_add_pd(a, b), e));
          const __m512d u2 = _mm512_mul_pd(half, _mm512_add_pd(_mm512_sub_pd(a, b), e));
          _mm256_store_ps(dst + (i * 4 + 0) * xs, _mm512_maskz_cvtpd_ps(__mmask8(0xFF), a));
          _mm256_store_ps(dst + (i * 4 + 1) * xs, _mm512_maskz_cvtpd_ps(__mmask8(0xFF), u1));
          _mm256_store_ps(dst + (i * 4 + 2) * xs, _mm512_maskz_cvtpd_ps(__mmask8(0xFF), u2));
          _mm256_store_ps(dst + (i * 4 + 3) * xs, _mm512_maskz_cvtpd_ps(__mmask8(0xFF), e));
        }
      }
    }
  });
}

// Lanes l of a 16-float load at row offset `off` with 0 <= off + l < W.
inline __mmask16 winograd_row_mask(int64_t off, int64_t W) {
  return static_cast<__mmask16>(lane_mask(W - off) & ~lane_mask(-off));
}

// Bᵀ d B of 16 consecutive tiles of channel plane xc (H × W) whose patches start at input row h0 and column c0
// (may lie in the padding), stored as V_ξ lanes vout + ξ·vstride. m[4]: masks of the loads at c0, c0+16, c0+2,
// c0+18.
inline void winograd_input_tile16(const float* xc, int64_t H, int64_t W, int64_t h0, int64_t c0, const __mmask16* m,
                                  float* vout, int64_t vstride) {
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
    const __m512 a = _mm512_maskz_loadu_ps(m[0], row), b = _mm512_maskz_loadu_ps(m[1], row + 16);
    const __m512 c = _mm512_maskz_loadu_ps(m[2], row + 2), d = _mm512_maskz_loadu_ps(m[3], row + 18);
    const __m512 d0 = _mm512_permutex2var_ps(a, ie, b), d1 = _mm512_permutex2var_ps(a, io, b);  // x[2l], x[2l+1]
    const __m512 d2 = _mm512_permutex2var_ps(c, ie, d), d3 = _mm512_permutex2var_ps(c, io, d);  // x[2l+2], x[2l+3]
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

// Aᵀ M A (+ bias) of 16 consecutive tiles of one output channel, M_ξ lanes at min + ξ·mstride, written into the
// output plane yk (Ho × Wo) at output row oh0 and column ow0 (rows and columns past the plane dropped).
inline void winograd_output_tile16(const float* min, int64_t mstride, float bias, float* yk, int64_t Ho, int64_t Wo,
                                   int64_t oh0, int64_t ow0) {
  const __m512i il = _mm512_setr_epi32(0, 16, 1, 17, 2, 18, 3, 19, 4, 20, 5, 21, 6, 22, 7, 23);
  const __m512i ih = _mm512_setr_epi32(8, 24, 9, 25, 10, 26, 11, 27, 12, 28, 13, 29, 14, 30, 15, 31);
  __m512 s[2][4];  // Aᵀ M
  for (int j = 0; j < 4; ++j) {
    const __m512 m0 = _mm512_load_ps(min + (0 * 4 + j) * mstride), m1 = _mm512_load_ps(min + (1 * 4 + j) * mstride);
    const __m512 m2 = _mm512_load_ps(min + (2 * 4 + j) * mstride), m3 = _mm512_load_ps(min + (3 * 4 + j) * mstride);
    s[0][j] = _mm512_add_ps(_mm512_add_ps(m0, m1), m2);
    s[1][j] = _mm512_sub_ps(_mm512_sub_ps(m1, m2), m3);
  }
  const __m512 bv = _mm512_set1_ps(bias);
  const __mmask16 mlo = lane_mask(Wo - ow0), mhi = lane_mask(Wo - ow0 - 16);
  for (int i = 0; i < 2 && oh0 + i < Ho; ++i) {
    const __m512 y0 = _mm512_add_ps(_mm512_add_ps(_mm512_add_ps(s[i][0], s[i][1]), s[i][2]), bv);
    const __m512 y1 = _mm512_add_ps(_mm512_sub_ps(_mm512_sub_ps(s[i][1], s[i][2]), s[i][3]), bv);
    float* row = yk + (oh0 + i) * Wo + ow0;
    _mm512_mask_storeu_ps(row, mlo, _mm512_permutex2var_ps(y0, il, y1));
    _mm512_mask_storeu_ps(row + 16, mhi, _mm512_permutex2var_ps(y0, ih, y1));
  }
}

// y = conv2d(x, w, bias) for winograd_forward_ok(s); w row-major C_out × C × 3 × 3.
inline void conv_forward_winograd_avx512(const ConvSpec& s, const float* x, const float* w, const float* bias,
                                         float* y) {
  const Window2d& g = s.g;
  const int64_t C = s.C, Cout = s.Cout, L = g.L(), HW = g.H * g.W;
  const int64_t mp = (Cout + kConvMR - 1) / kConvMR, MP = mp * kConvMR;
  const WinogradGrid t = winograd_grid(g);
  float* up = thread_scratch<WinogradScratch, float>(0, size_t(16 * mp * C * kConvMR));
  winograd_filter_transform(w, Cout, C, up);
  constexpr int64_t NR = kConvNR, GPP = kConvNR / 16;  // tiles and groups of 16 per panel
  const __mmask16 full[3] = {0xFFFF, 0xFFFF, 0xFFFF};
  parallel_for(0, s.N * t.blocks, 1, [&](int64_t b0, int64_t b1) {
    float* vbuf = thread_scratch<WinogradScratch, float>(1, size_t(16 * C * NR));
    float* mbuf = thread_scratch<WinogradScratch, float>(2, size_t(16 * MP * NR));
    for (int64_t blk = b0; blk < b1; ++blk) {
      const int64_t n = blk / t.blocks, bi = blk % t.blocks;
      const int64_t g0 = bi * t.NG / t.blocks, g1 = (bi + 1) * t.NG / t.blocks;
      const float* xn = x + n * C * HW;
      float* yn = y + n * Cout * L;
      for (int64_t p0 = g0; p0 < g1; p0 += GPP) {
        const int64_t ng = std::min(GPP, g1 - p0);
        int64_t th[GPP], tw0[GPP];
        __mmask16 lm[GPP][4];
        for (int64_t q = 0; q < ng; ++q) {
          th[q] = (p0 + q) / t.GR, tw0[q] = (p0 + q) % t.GR * 16;
          const int64_t c0 = 2 * tw0[q] - g.pw;
          lm[q][0] = winograd_row_mask(c0, g.W), lm[q][1] = winograd_row_mask(c0 + 16, g.W);
          lm[q][2] = winograd_row_mask(c0 + 2, g.W), lm[q][3] = winograd_row_mask(c0 + 18, g.W);
        }
        // V_ξ panels [C][48]; the lanes of missing groups zero (the kernel reads all 48 columns).
        for (int64_t c = 0; c < C; ++c) {
          for (int64_t q = 0; q < ng; ++q)
            winograd_input_tile16(xn + c * HW, g.H, g.W, 2 * th[q] - g.ph, 2 * tw0[q] - g.pw, lm[q],
                                  vbuf + c * NR + q * 16, C * NR);
          for (int64_t q = ng; q < GPP; ++q)
            for (int xi = 0; xi < 16; ++xi) std::fill_n(vbuf + (xi * C + c) * NR + q * 16, 16, 0.f);
        }
        for (int xi = 0; xi < 16; ++xi)
          for (int64_t q = 0; q < mp; ++q)
            conv_kernel_8x48(C, up + (xi * mp + q) * C * kConvMR, vbuf + xi * C * NR,
                             mbuf + (xi * MP + q * kConvMR) * NR, NR, kConvMR, full, false, nullptr);
        for (int64_t k = 0; k < Cout; ++k)
          for (int64_t q = 0; q < ng; ++q)
            winograd_output_tile16(mbuf + k * NR + q * 16, MP * NR, bias ? bias[k] : 0.f, yn + k * L, g.Ho, g.Wo,
                                   2 * th[q], 2 * tw0[q]);
      }
    }
  });
}

}  // namespace detail
}  // namespace gatedrccb
