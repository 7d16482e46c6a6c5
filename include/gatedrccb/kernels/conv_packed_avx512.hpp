#pragma once
// fp32, AVX-512: the 8×48 register kernel on packed panels and what packs them, the masked-load im2col panels,
// and the two paths that run on them directly: the im2col-panel forward (output rows shorter than one vector after
// padding) and the input gradient as W_gᵀ · gY with col2im. The implicit GEMM (conv_implicit_avx512.hpp), Winograd
// (winograd*.hpp) and the depthwise kernels reuse the kernel and the lane masks. Empty without AVX-512.
#include <algorithm>
#include <cstdint>
#include <cstring>

#include "../core/parallel.hpp"
#include "conv_spec.hpp"

#if GATEDRCCB_KERNELS_AVX512
namespace gatedrccb {
namespace kernels {
GATEDRCCB_KERNELS_ISA_BEGIN

// ---- fp32 forward with an AVX-512 register-blocked kernel -----------------------------------------------------
// The GEMM Y_g (Coutg × t) = W_g (Coutg × K) · col (K × t) of conv_forward_gemm, with both operands packed the way
// the kernel reads them: W_g in panels of 8 rows ([K][8]), and the im2col tile written straight into panels of 48
// columns ([K][48]) by im2col_tile (so there is no separate packing pass). The kernel keeps an 8×48 block of Y in
// 24 zmm accumulators; K is walked in chunks of kKC so that a B sub-panel (kKC×48) stays in L1 while all row panels
// pass over it. Each output is summed over k in order, chunk after chunk: a fixed order for any thread count.
constexpr int64_t kConvMR = 8, kConvNR = 48, kConvKC = GATEDRCCB_CONV_KC;

inline void conv_kernel_8x48(int64_t kc, const float* a, const float* b, float* c, int64_t ldc, int64_t rows,
                             const __mmask16* m, bool accumulate, const float* rbias) {
  __m512 acc[8][3];
#pragma GCC unroll 8
  for (int r = 0; r < 8; ++r) acc[r][0] = acc[r][1] = acc[r][2] = _mm512_setzero_ps();
  for (int64_t k = 0; k < kc; ++k) {
    const __m512 b0 = _mm512_load_ps(b + k * kConvNR), b1 = _mm512_load_ps(b + k * kConvNR + 16),
                 b2 = _mm512_load_ps(b + k * kConvNR + 32);
#pragma GCC unroll 8
    for (int r = 0; r < 8; ++r) {
      const __m512 av = _mm512_set1_ps(a[k * kConvMR + r]);
      acc[r][0] = _mm512_fmadd_ps(av, b0, acc[r][0]);
      acc[r][1] = _mm512_fmadd_ps(av, b1, acc[r][1]);
      acc[r][2] = _mm512_fmadd_ps(av, b2, acc[r][2]);
    }
  }
  for (int r = 0; r < 8; ++r) {
    if (r >= rows) break;
    float* cr = c + r * ldc;
    for (int v = 0; v < 3; ++v) {
      __m512 x = acc[r][v];
      if (accumulate) x = _mm512_add_ps(_mm512_maskz_loadu_ps(m[v], cr + 16 * v), x);
      if (rbias) x = _mm512_add_ps(x, _mm512_set1_ps(rbias[r]));
      _mm512_mask_storeu_ps(cr + 16 * v, m[v], x);
    }
  }
}

inline __mmask16 lane_mask(int64_t n) { return n >= 16 ? __mmask16(0xFFFF) : n <= 0 ? __mmask16(0) : __mmask16((1u << n) - 1); }

// The sum of a vector's 16 lanes in _mm512_reduce_add_ps's order (halves, quarters, pairs), without the
// _mm256_undefined_pd() operand of GCC 12's extracts and casts, which it reports as maybe-uninitialized where
// the call is inlined.
inline float hsum_ps(__m512 v) {
  const __m256 hi = _mm256_castpd_ps(_mm512_maskz_extractf64x4_pd(__mmask8(0xF), _mm512_castps_pd(v), 1));
  const __m256 lo = _mm256_castpd_ps(_mm512_maskz_extractf64x4_pd(__mmask8(0xF), _mm512_castps_pd(v), 0));
  const __m256 h = _mm256_add_ps(hi, lo);
  const __m128 q = _mm_add_ps(_mm256_extractf128_ps(h, 1), _mm256_castps256_ps128(h));
  const __m128 p = _mm_add_ps(q, _mm_shuffle_ps(q, q, _MM_SHUFFLE(1, 0, 3, 2)));
  return _mm_cvtss_f32(p) + _mm_cvtss_f32(_mm_shuffle_ps(p, p, _MM_SHUFFLE(1, 1, 1, 1)));
}

// C (M × N, ld ldc) (+)= A · B over an inner size D, A packed as ceil(M/8) panels [D][8], B as ceil(N/48) panels
// [D][48] (64-byte aligned). accumulate: add to C's contents instead of overwriting them. bias (M values or null):
// added to each row once its sum is complete (the same rounding as a separate pass over C afterwards).
inline void gemm_packed_avx512(int64_t M, int64_t N, int64_t D, const float* ap, const float* bp, float* c,
                               int64_t ldc, bool accumulate, const float* bias = nullptr) {
  const int64_t mp = (M + kConvMR - 1) / kConvMR, np = (N + kConvNR - 1) / kConvNR;
  for (int64_t d0 = 0; d0 < D; d0 += kConvKC) {
    const int64_t dc = std::min(kConvKC, D - d0);
    for (int64_t p = 0; p < np; ++p) {
      const int64_t cols = std::min(kConvNR, N - p * kConvNR);
      const __mmask16 m[3] = {lane_mask(cols), lane_mask(cols - 16), lane_mask(cols - 32)};
      for (int64_t q = 0; q < mp; ++q)
        conv_kernel_8x48(dc, ap + (q * D + d0) * kConvMR, bp + (p * D + d0) * kConvNR,
                         c + q * kConvMR * ldc + p * kConvNR, ldc, std::min(kConvMR, M - q * kConvMR), m,
                         accumulate || d0 > 0, bias && d0 + dc == D ? bias + q * kConvMR : nullptr);
    }
  }
}

// Packs rows [0, M) of a row-major M × D matrix (ld) into 8-row panels [D][8] (rows past M are zero).
inline void pack_rows8(const float* a, int64_t lda, int64_t M, int64_t D, float* ap) {
  const int64_t mp = (M + kConvMR - 1) / kConvMR;
  for (int64_t q = 0; q < mp; ++q) {
    float* dst = ap + q * D * kConvMR;
    for (int64_t r = 0; r < kConvMR; ++r) {
      const int64_t row = q * kConvMR + r;
      if (row < M) {
        const float* src = a + row * lda;
        for (int64_t d = 0; d < D; ++d) dst[d * kConvMR + r] = src[d];
      } else {
        for (int64_t d = 0; d < D; ++d) dst[d * kConvMR + r] = 0.f;
      }
    }
  }
}

// Packs the transpose of a row-major D × M matrix (ld), i.e. rows of Aᵀ, into 8-row panels [D][8].
inline void pack_cols8(const float* a, int64_t lda, int64_t M, int64_t D, float* ap) {
  const int64_t mp = (M + kConvMR - 1) / kConvMR;
  for (int64_t q = 0; q < mp; ++q) {
    float* dst = ap + q * D * kConvMR;
    const int64_t r1 = std::min(kConvMR, M - q * kConvMR);
    for (int64_t d = 0; d < D; ++d) {
      const float* src = a + d * lda + q * kConvMR;
      int64_t r = 0;
      for (; r < r1; ++r) dst[d * kConvMR + r] = src[r];
      for (; r < kConvMR; ++r) dst[d * kConvMR + r] = 0.f;
    }
  }
}

// Packs a row-major D × N matrix (ld) into 48-column panels [D][48] (columns past N are zero).
inline void pack_colsNR(const float* b, int64_t ldb, int64_t D, int64_t N, float* bp) {
  const int64_t np = (N + kConvNR - 1) / kConvNR;
  for (int64_t p = 0; p < np; ++p) {
    float* dst = bp + p * D * kConvNR;
    const int64_t n0 = p * kConvNR, nn = std::min(kConvNR, N - n0);
    for (int64_t d = 0; d < D; ++d) {
      std::memcpy(dst + d * kConvNR, b + d * ldb + n0, size_t(nn) * sizeof(float));
      if (nn < kConvNR) std::fill(dst + d * kConvNR + nn, dst + (d + 1) * kConvNR, 0.f);
    }
  }
}

// Lanes l of a 16-lane run starting at column c that lie in [0, W).
inline __mmask16 dw_in_mask(int64_t c, int64_t W) {
  return __mmask16(lane_mask(W - c) & ~lane_mask(-c));
}
constexpr int64_t kDwMaxKw = 8;

// im2col of output positions [c0, c1) (at most 48) into one 48-column panel [K][48], zero past c1: each 16-lane run
// is one or two masked loads of an input row (two where it wraps to the next output row), so there are no short
// copies and no separate zero fill. Stride 1 along the width, output rows of at least 16, kw <= kDwMaxKw.
inline bool panel_im2col_ok(const Window2d& g) { return g.sw == 1 && g.Wo >= 16 && g.kw <= kDwMaxKw; }

inline void im2col_panel48_avx512(const float* x, int64_t nc, const Window2d& g, int64_t c0, int64_t c1,
                                  float* panel) {
  const int64_t plane = g.H * g.W;
  int64_t ohA[3], n1[3];
  __mmask16 mA[3][kDwMaxKw], mB[3][kDwMaxKw];
  bool live[3];
  for (int v = 0; v < 3; ++v) {
    const int64_t pos = c0 + 16 * v;
    live[v] = pos < c1;
    const __mmask16 valid = live[v] ? lane_mask(c1 - pos) : __mmask16(0);
    ohA[v] = live[v] ? pos / g.Wo : 0;
    const int64_t ow = pos - ohA[v] * g.Wo;
    n1[v] = std::min<int64_t>(16, g.Wo - ow);
    const __mmask16 first = lane_mask(n1[v]);
    for (int64_t j = 0; j < g.kw; ++j) {
      mA[v][j] = valid & first & dw_in_mask(ow - g.pw + j * g.dw, g.W);
      mB[v][j] = valid & __mmask16(~first) & dw_in_mask(-n1[v] - g.pw + j * g.dw, g.W);
    }
  }
  for (int64_t c = 0; c < nc; ++c) {
    const float* xc = x + c * plane;
    for (int64_t i = 0; i < g.kh; ++i) {
      const float* rowA[3];
      const float* rowB[3];
      for (int v = 0; v < 3; ++v) {
        const int64_t ia = ohA[v] * g.sh - g.ph + i * g.dh, ib = ia + g.sh;
        rowA[v] = live[v] && ia >= 0 && ia < g.H ? xc + ia * g.W + (c0 + 16 * v - ohA[v] * g.Wo) - g.pw : nullptr;
        rowB[v] = live[v] && ib >= 0 && ib < g.H ? xc + ib * g.W - n1[v] - g.pw : nullptr;
      }
      float* dst = panel + (c * g.kh + i) * g.kw * kConvNR;
      for (int64_t j = 0; j < g.kw; ++j) {
#pragma GCC unroll 3
        for (int v = 0; v < 3; ++v) {
          __m512 r = _mm512_setzero_ps();
          if (rowA[v] && mA[v][j]) r = _mm512_maskz_loadu_ps(mA[v][j], rowA[v] + j * g.dw);
          if (rowB[v] && mB[v][j]) r = _mm512_mask_loadu_ps(r, mB[v][j], rowB[v] + j * g.dw);
          _mm512_store_ps(dst + j * kConvNR + 16 * v, r);
        }
      }
    }
  }
}

inline void conv_forward_avx512(const ConvSpec& s, const float* x, const float* w, const float* bias, float* y) {
  const Window2d& g = s.g;
  const int64_t L = g.L(), HW = g.H * g.W, G = s.groups, nt = s.tiles, K = s.K;
  const int64_t mp = (s.Coutg + kConvMR - 1) / kConvMR;
  float* ap = conv_scratch<float>(size_t(G * mp * K * kConvMR), 2);
  for (int64_t grp = 0; grp < G; ++grp) pack_rows8(w + grp * s.Coutg * K, K, s.Coutg, K, ap + grp * mp * K * kConvMR);
  parallel_for(0, s.N * G * nt, 1, [&](int64_t b0, int64_t b1) {
    for (int64_t blk = b0; blk < b1; ++blk) {
      const int64_t n = blk / (G * nt), grp = (blk / nt) % G, ti = blk % nt;
      const int64_t l0 = ti * s.tile_cols(), l1 = std::min(L, l0 + s.tile_cols()), t = l1 - l0;
      const int64_t np = (t + kConvNR - 1) / kConvNR;
      const float* xin = x + (n * s.C + grp * s.Cg) * HW;
      // One 48-column panel of the im2col tile at a time, multiplied right after it is written: the panel
      // (K × 48, ~200 KiB for K = 1152) stays in L2, where the whole tile (MiBs) went to L3 and back.
      float* panel = conv_scratch<float>(size_t(K * kConvNR), 0);
      float* out = y + (n * s.Cout + grp * s.Coutg) * L + l0;
      for (int64_t p = 0; p < np; ++p) {
        const int64_t c0 = l0 + p * kConvNR, c1 = std::min(l1, c0 + kConvNR);
        if (panel_im2col_ok(g)) {
          im2col_panel48_avx512(xin, s.Cg, g, c0, c1, panel);
        } else {
          im2col_tile(xin, s.Cg, g, c0, c1, panel, kConvNR);
          if (c1 - c0 < kConvNR)
            for (int64_t k = 0; k < K; ++k) std::fill(panel + k * kConvNR + (c1 - c0), panel + (k + 1) * kConvNR, 0.f);
        }
        gemm_packed_avx512(s.Coutg, c1 - c0, K, ap + grp * mp * K * kConvMR, panel, out + p * kConvNR, L, false,
                           bias ? bias + grp * s.Coutg : nullptr);
      }
    }
  });
}

// Input gradient, general path (see conv_backward_input_gemm): per (image, group, channel chunk) block,
// dcol = W_g[:, chunk]ᵀ · gY_g[:, tile] for each tile in order, scattered by col2im.
inline void conv_backward_input_avx512(const ConvSpec& s, const float* gy, const float* w, float* gx) {
  const Window2d& g = s.g;
  const int64_t L = g.L(), HW = g.H * g.W, G = s.groups, taps = g.taps();
  // Chunks of a quarter of the group's channels (at least 64 GEMM rows): few repacks of gY, 4 balanced blocks.
  const int64_t cc = std::min<int64_t>(s.Cg, std::max<int64_t>((64 + taps - 1) / taps, (s.Cg + 3) / 4));
  const int64_t chunks = (s.Cg + cc - 1) / cc;
  if (s.pointwise) {
    // gX_g = W_gᵀ · gY_g has no col2im: the tiles write disjoint columns of gX, so (chunk, tile) blocks run in
    // parallel and the GEMM stores straight into gX (the same sums as through a column buffer).
    parallel_for(0, s.N * G * chunks * s.tiles, 1, [&](int64_t b0, int64_t b1) {
      for (int64_t blk = b0; blk < b1; ++blk) {
        const int64_t ti = blk % s.tiles, ch = blk / s.tiles % chunks, grp = blk / (s.tiles * chunks) % G;
        const int64_t n = blk / (s.tiles * chunks * G);
        const int64_t c0 = ch * cc, nc = std::min(s.Cg, c0 + cc) - c0;
        const int64_t l0 = ti * s.tile_cols(), t = std::min(L, l0 + s.tile_cols()) - l0;
        float* ap = conv_scratch<float>(size_t((nc + kConvMR) * s.Coutg), 2);
        pack_cols8(w + grp * s.Coutg * s.K + c0, s.K, nc, s.Coutg, ap);
        float* bp = conv_scratch<float>(size_t((s.tile_cols() + kConvNR) * s.Coutg), 0);
        pack_colsNR(gy + (n * s.Cout + grp * s.Coutg) * L + l0, L, s.Coutg, t, bp);
        gemm_packed_avx512(nc, t, s.Coutg, ap, bp, gx + (n * s.C + grp * s.Cg + c0) * HW + l0, HW, false);
      }
    });
    return;
  }
  parallel_for(0, s.N * G * chunks, 1, [&](int64_t b0, int64_t b1) {
    for (int64_t blk = b0; blk < b1; ++blk) {
      const int64_t n = blk / (G * chunks), grp = (blk / chunks) % G, ch = blk % chunks;
      const int64_t c0 = ch * cc, nc = std::min(s.Cg, c0 + cc) - c0, M = nc * taps;
      float* planes = gx + (n * s.C + grp * s.Cg + c0) * HW;
      std::fill_n(planes, nc * HW, 0.f);
      float* ap = conv_scratch<float>(size_t((M + kConvMR) * s.Coutg), 2);
      pack_cols8(w + grp * s.Coutg * s.K + c0 * taps, s.K, M, s.Coutg, ap);
      float* dcol = conv_scratch<float>(size_t(M * s.tile_cols()), 1);
      float* bp = conv_scratch<float>(size_t((s.tile_cols() + kConvNR) * s.Coutg), 0);
      for (int64_t ti = 0; ti < s.tiles; ++ti) {
        const int64_t oh0 = ti * s.rows_per_tile, oh1 = std::min(g.Ho, oh0 + s.rows_per_tile);
        const int64_t l0 = oh0 * g.Wo, t = (oh1 - oh0) * g.Wo;
        pack_colsNR(gy + (n * s.Cout + grp * s.Coutg) * L + l0, L, s.Coutg, t, bp);
        gemm_packed_avx512(M, t, s.Coutg, ap, bp, dcol, t, false);
        for (int64_t c = 0; c < nc; ++c) col2im_rows(dcol + c * taps * t, t, g, oh0, oh1, planes + c * HW);
      }
    }
  });
}

GATEDRCCB_KERNELS_ISA_END
}  // namespace kernels
}  // namespace gatedrccb
#endif
