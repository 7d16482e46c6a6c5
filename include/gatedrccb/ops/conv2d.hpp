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
// fp32 with AVX-512 (conv_avx512_enabled(), on by default):
//  * forward: an implicit GEMM, an 8×48 register kernel reading the im2col rows in place from a zero-padded
//    (for strides: phase-split) copy of the input (conv_forward_implicit_avx512); output rows shorter than one
//    vector after padding fall back to panels of im2col written right before their GEMM (conv_forward_avx512);
//  * 3×3, 5×1 and 1×5, stride 1 (one group, >= 32 channels in and out, little tile padding): Winograd F(2×2, 3×3)
//    and F(4, 5) on the same register kernel, 2.25× and 2.5× fewer FMAs (conv2d_winograd.hpp); 3×3 stride 2
//    by F(2, 2) on the polyphase split, 1.44× fewer (conv2d_winograd_s2.hpp);
//  * input gradient: stride 1 as the forward of gY with the flipped, channel-swapped kernel (so through Winograd
//    too where that applies); 3×3 stride 2 by the polyphase F(2, 2) on gY; other strides by output phases, or
//    W_gᵀ · gY per channel chunk, then col2im;
//  * weight gradient: outer products over the output positions, gYᵀ (16 output channels per vector) times the
//    broadcast input value of each tap, read in place from the padded input copy (pointwise: from x itself);
//    3×3 stride 1 where Winograd applies: F(2×2, 3×3) transposed, on the same kernel (conv2d_winograd_weight.hpp);
//  * depthwise, stride 1: direct kernels holding a row chunk of outputs (or the 3×3 weight-gradient taps) in zmm.
// Determinism (docs/ARCHITECTURE.md): blocks depend only on the sizes. The forward and the input gradient write disjoint
// outputs per block; the weight gradient's blocks own disjoint outputs too, or (few taps over many positions) one
// partial sum per position part, combined in part order; bias and depthwise weight gradients are computed per
// channel by one block each.
// detail::conv2d_impl(..., ConvPath::General) forces the general path (the tests' oracle for the fast paths).
#include <algorithm>
#include <cstdint>
#include <cstring>
#include <type_traits>
#include <vector>

#include "../core/scratch.hpp"
#include "correlation_kernels.hpp"  // transpose_2d: 16×16 register transposes
#include "gemm.hpp"
#include "unfold.hpp"

#if defined(__AVX512F__)
#include <immintrin.h>
#define GATEDRCCB_CONV_AVX512 1
#else
#define GATEDRCCB_CONV_AVX512 0
#endif

namespace gatedrccb {

namespace detail {

enum class ConvPath { Auto, General };

struct ConvSpec {
  Window2d g;
  int64_t N = 0, C = 0, Cout = 0, groups = 1;
  int64_t Cg = 0, Coutg = 0;  // channels per group, in and out
  int64_t K = 0;              // Cg·kh·kw: the GEMM's inner size per group
  bool pointwise = false, depthwise = false;
  // Output positions per tile: whole output rows, about `cols` columns (a few MiB of im2col buffer).
  int64_t rows_per_tile = 1, tiles = 1;
  int64_t tile_cols() const { return rows_per_tile * g.Wo; }
};

// Elements of im2col buffer a tile aims for (0: the default, 2^20); a knob for bench/ experiments only.
inline int64_t& conv_tile_target() {
  static int64_t v = 0;
  return v;
}

// AVX-512 builds: floats of phase copy per block below which each block of the implicit forward copies just the
// phase rows it reads into a per-thread buffer (0: the default, 65536 = 256 KiB; negative: never); a knob for
// tests and bench/.
inline int64_t& conv_local_copy_floats() {
  static int64_t v = 0;
  return v;
}

// AVX-512 builds: floats of the weight gradient's transposed operand per tile (0: the default, 98304 = 384 KiB,
// which stays in L2 while every item of the tile reads it); a knob for tests (many tiles on small shapes) and
// bench/ experiments.
inline int64_t& conv_wg_tile_floats() {
  static int64_t v = 0;
  return v;
}

template <class T>
ConvSpec conv_spec(const Tensor<T>& input, const Tensor<T>& weight, const Tensor<T>& bias, Int2 stride,
                   Int2 padding, Int2 dilation, int64_t groups, ConvPath path) {
  const char* op = "conv2d";
  check(input.defined() && weight.defined(), op, "input and weight must be defined");
  check(input.dim() == 4, op, "input must be 4-d N×C×H×W, got ", input.shape());
  check(weight.dim() == 4, op, "weight must be 4-d C_out×C_in/groups×kh×kw, got ", weight.shape(), " (input ",
        input.shape(), ")");
  check(groups >= 1, op, "groups must be >= 1, got ", groups, " (input ", input.shape(), ", weight ", weight.shape(),
        ")");
  ConvSpec s;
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
  const int64_t cols = conv_tile_target() > 0
                           ? std::max<int64_t>(16, conv_tile_target() / std::max<int64_t>(s.K, 1))
                           : std::clamp<int64_t>((int64_t(1) << 20) / std::max<int64_t>(s.K, 1), 256, 2048);
  s.rows_per_tile = std::clamp<int64_t>(g.Wo > 0 ? cols / g.Wo : 1, 1, std::max<int64_t>(g.Ho, 1));
  s.tiles = (g.Ho + s.rows_per_tile - 1) / s.rows_per_tile;
  return s;
}

// The AVX-512 kernels for fp32 where they are compiled in (false: use the portable paths). A knob turns them off so
// that tests and benchmarks can compare them with the Eigen / portable direct paths.
inline bool& conv_avx512_enabled() {
  static bool on = true;
  return on;
}

// A per-thread scratch buffer (core/scratch.hpp; slot: independent buffers for uses alive at the same time),
// grown on demand and kept for reuse (fresh pages are expensive here: first touch of 1 MiB costs ~10 ms on the
// shared VM). 64-byte aligned. Slots 0-3 the GEMM paths' panels and copies; 4-6 the implicit kernels' weights and
// outputs; 7 the implicit forward's per-block local copy; 9-11 the weight gradient's transposed operand, partial
// sums and per-thread tile (one slot per buffer). The Winograd kernels have their own (WinogradScratch).
struct ConvScratch;
template <class T>
T* conv_scratch(size_t n, int slot) {
  return thread_scratch<ConvScratch, T>(slot, n);
}

// ---- general / pointwise forward -----------------------------------------------------------------------------

template <class T>
void conv_forward_gemm(const ConvSpec& s, const T* x, const T* w, const T* bias, T* y) {
  const Window2d& g = s.g;
  const int64_t L = g.L(), HW = g.H * g.W, G = s.groups, nt = s.tiles;
  parallel_for(0, s.N * G * nt, 1, [&](int64_t b0, int64_t b1) {
    for (int64_t blk = b0; blk < b1; ++blk) {
      const int64_t n = blk / (G * nt), grp = (blk / nt) % G, ti = blk % nt;
      const int64_t l0 = ti * s.tile_cols(), l1 = std::min(L, l0 + s.tile_cols()), t = l1 - l0;
      const T* xin = x + (n * s.C + grp * s.Cg) * HW;
      const T* B;
      int64_t ldb;
      if (s.pointwise) {
        B = xin + l0;
        ldb = L;
      } else {
        T* col = conv_scratch<T>(size_t(s.K * t), 0);
        im2col_tile(xin, s.Cg, g, l0, l1, col, t);
        B = col;
        ldb = t;
      }
      T* out = y + (n * s.Cout + grp * s.Coutg) * L + l0;
      gemm_serial<T>(false, false, s.Coutg, t, s.K, T(1), w + grp * s.Coutg * s.K, s.K, B, ldb, T(0), out, L);
      if (bias)
        for (int64_t r = 0; r < s.Coutg; ++r) {
          const T bv = bias[grp * s.Coutg + r];
          T* o = out + r * L;
          for (int64_t l = 0; l < t; ++l) o[l] += bv;
        }
    }
  });
}

#if GATEDRCCB_CONV_AVX512
// ---- fp32 forward with an AVX-512 register-blocked kernel -----------------------------------------------------
// The GEMM Y_g (Coutg × t) = W_g (Coutg × K) · col (K × t) of conv_forward_gemm, with both operands packed the way
// the kernel reads them: W_g in panels of 8 rows ([K][8]), and the im2col tile written straight into panels of 48
// columns ([K][48]) by im2col_tile (so there is no separate packing pass). The kernel keeps an 8×48 block of Y in
// 24 zmm accumulators; K is walked in chunks of kKC so that a B sub-panel (kKC×48) stays in L1 while all row panels
// pass over it. Each output is summed over k in order, chunk after chunk: a fixed order for any thread count.
#ifndef GATEDRCCB_CONV_KC
#define GATEDRCCB_CONV_KC 256
#endif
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

// ---- fp32 forward, stride 1: implicit GEMM over a zero-padded copy of the input ---------------------------------
// With stride 1 and the input zero-padded to Hp × Wp, output (oh, ow) at the "padded position" q = oh·Wp + ow reads
// tap (c, i, j) at xpad[c][q + i·dh·Wp + j·dw]: for every row k of the im2col matrix, 48 consecutive padded positions
// are 48 consecutive floats of xpad. So the kernel loads B straight from xpad at a per-k offset (no im2col at all),
// and computes the Wp - Wo junk columns per output row on the way (dropped at the store: lane masks map each
// 16-lane run onto one or two output rows). Per output the sum runs over k in order, in chunks of 512 input rows
// (512·kw taps: 3×3 128→128 is one chunk, 5×1 384→128 four; 1 thread, whole K ran 10-20 % faster than 256-tap
// chunks on 3×3 but 30 % slower on 5×1) — a fixed order for any thread count, but not the packed kernel's
// 256-chunks, so the two paths agree to rounding only.
// K chunk of the implicit kernel, in input rows: kConvKCi · kw taps (the kw taps of a row share its cache lines).
#ifndef GATEDRCCB_CONV_KCI
#define GATEDRCCB_CONV_KCI 512
#endif
constexpr int64_t kConvKCi = GATEDRCCB_CONV_KCI;
struct ImplicitStoreMap {
  int64_t oa[3] = {0, 0, 0}, ob[3] = {0, 0, 0};  // output offsets of lane 0 in each run's two parts
  __mmask16 ma[3] = {0, 0, 0}, mb[3] = {0, 0, 0};
};

inline void conv_kernel_8x48_implicit(int64_t kc, const float* a, const float* bbase, const int64_t* off, float* c,
                                      int64_t ldc, int64_t rows, const ImplicitStoreMap& sm, bool accumulate,
                                      const float* rbias) {
  __m512 acc[8][3];
#pragma GCC unroll 8
  for (int r = 0; r < 8; ++r) acc[r][0] = acc[r][1] = acc[r][2] = _mm512_setzero_ps();
  for (int64_t k = 0; k < kc; ++k) {
    const float* b = bbase + off[k];
    const __m512 b0 = _mm512_loadu_ps(b), b1 = _mm512_loadu_ps(b + 16), b2 = _mm512_loadu_ps(b + 32);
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
      if (accumulate) {
        __m512 old = _mm512_maskz_loadu_ps(sm.ma[v], cr + sm.oa[v]);
        if (sm.mb[v]) old = _mm512_mask_loadu_ps(old, sm.mb[v], cr + sm.ob[v]);
        x = _mm512_add_ps(old, x);
      }
      if (rbias) x = _mm512_add_ps(x, _mm512_set1_ps(rbias[r]));
      if (sm.ma[v]) _mm512_mask_storeu_ps(cr + sm.oa[v], sm.ma[v], x);
      if (sm.mb[v]) _mm512_mask_storeu_ps(cr + sm.ob[v], sm.mb[v], x);
    }
  }
}

// Strides: the padded input is split into sh × sw phases, phase (a, b) holding xpad[sh·r + a][sw·col + b] as an
// Hs × Ws plane; tap (i, j) of output (oh, ow) is then phase ((i·dh) % sh, (j·dw) % sw) at (oh + i·dh / sh,
// ow + j·dw / sw), so the output rows again read consecutive floats (space-to-depth, no extra taps).
struct ImplicitLayout {
  int64_t Hs = 0, Ws = 0, PPs = 0, CP = 0;  // phase plane, and floats per channel (sh·sw phase planes)
  int64_t Lp = 0;                           // padded positions to compute: up to the last real output
  int64_t slack = 0;                        // floats read past the last channel (junk lanes only)
};

inline ImplicitLayout implicit_layout(const Window2d& g) {
  ImplicitLayout l;
  const int64_t Hp = g.H + 2 * g.ph, Wp = g.W + 2 * g.pw;
  l.Hs = (Hp + g.sh - 1) / g.sh, l.Ws = (Wp + g.sw - 1) / g.sw, l.PPs = l.Hs * l.Ws, l.CP = g.sh * g.sw * l.PPs;
  l.Lp = (g.Ho - 1) * l.Ws + g.Wo;
  l.slack = (g.kw - 1) * g.dw + 2 * kConvNR;
  return l;
}

inline bool implicit_forward_ok(const ConvSpec& s) {
  const Window2d& g = s.g;
  return (g.W + 2 * g.pw + g.sw - 1) / g.sw >= 16 && g.Wo >= 1 && s.K >= 1;
}

// Row r of phase (a, b) of the zero-padded input plane src (H × W): Ws floats (zeros in the padding and for rows
// past the padded plane).
inline void implicit_phase_row(const Window2d& g, const ImplicitLayout& lay, const float* src, int64_t a, int64_t b,
                               int64_t r, float* row) {
  const int64_t h = g.sh * r + a - g.ph;
  if (h < 0 || h >= g.H) {
    std::fill_n(row, lay.Ws, 0.f);
    return;
  }
  // Columns col with 0 <= sw·col + b - pw < W: [lo, hi); a branch-free strided copy in between.
  const int64_t lo = std::min(lay.Ws, std::max<int64_t>(0, (g.pw - b + g.sw - 1) / g.sw));
  const int64_t hi = std::max(lo, std::min(lay.Ws, (g.W - 1 + g.pw - b) / g.sw + 1));
  const float* sr = src + h * g.W + b - g.pw;
  std::fill_n(row, lo, 0.f);
  if (g.sw == 1)
    std::memcpy(row + lo, sr + lo, size_t(hi - lo) * sizeof(float));
  else if (g.sw == 2)
    for (int64_t col = lo; col < hi; ++col) row[col] = sr[2 * col];
  else
    for (int64_t col = lo; col < hi; ++col) row[col] = sr[g.sw * col];
  std::fill_n(row + hi, lay.Ws - hi, 0.f);
}

// The phase copy of nplanes input planes (H × W each) into xph (nplanes · CP floats + slack).
inline void implicit_phase_copy(const Window2d& g, const ImplicitLayout& lay, const float* x, int64_t nplanes,
                                float* xph) {
  // Blocks of rows (of every phase plane) of one input plane: at least 8 blocks, so that a 3-channel stem input
  // does not copy in 2 + 1 planes' time on 2 cores.
  const int64_t R = lay.Hs;
  const int64_t nrb = std::min<int64_t>(R, nplanes >= 8 ? 1 : (8 + nplanes - 1) / nplanes);
  parallel_for(0, nplanes * nrb, 1, [&](int64_t b0, int64_t b1) {
    for (int64_t blk = b0; blk < b1; ++blk) {
      const int64_t pl = blk / nrb, r0 = blk % nrb * R / nrb, r1 = (blk % nrb + 1) * R / nrb;
      for (int64_t a = 0; a < g.sh; ++a)
        for (int64_t b = 0; b < g.sw; ++b) {
          float* d = xph + pl * lay.CP + (a * g.sw + b) * lay.PPs;
          for (int64_t r = r0; r < r1; ++r) implicit_phase_row(g, lay, x + pl * g.H * g.W, a, b, r, d + r * lay.Ws);
        }
    }
  });
  std::fill_n(xph + nplanes * lay.CP, lay.slack, 0.f);
}

// off[k] for k = (c·kh + i)·kw + j: where tap k of padded position 0 lies in the phase copy of a group's channels.
inline void implicit_offsets(const Window2d& g, const ImplicitLayout& lay, int64_t Cg, int64_t* off) {
  for (int64_t c = 0; c < Cg; ++c)
    for (int64_t i = 0; i < g.kh; ++i)
      for (int64_t j = 0; j < g.kw; ++j) {
        const int64_t a = i * g.dh, b = j * g.dw;
        off[(c * g.kh + i) * g.kw + j] =
            c * lay.CP + ((a % g.sh) * g.sw + b % g.sw) * lay.PPs + (a / g.sh) * lay.Ws + b / g.sw;
      }
}

// y = conv(x, w) + bias (implicit_forward_ok), w row-major Cout × K.
// prepadded: x's phase copy already built for this layout (its slack at least this kernel's), or null.
// Small inputs (the stems: 3 channels) take the local copy: each block copies the rows of every phase plane its
// panels read (a band of the plane, halo included) into a per-thread buffer that stays in L2, where the image's
// copy (1.6 MiB for the MPViT stem's 3×256×512 input) went out to memory and was read back, at 2 threads the
// largest part of a forward bound by memory traffic. The kernel reads the same values either way (bitwise
// identical results).
inline void conv_forward_implicit_avx512(const ConvSpec& s, const float* x, const float* w, const float* bias,
                                         float* y, const float* prepadded = nullptr) {
  const Window2d& g = s.g;
  const int64_t G = s.groups, K = s.K, L = g.L();
  const ImplicitLayout lay = implicit_layout(g);
  if (s.N > 1) {  // one image at a time: the padded copy (scratch kept per thread) stays one image large
    ConvSpec one = s;
    one.N = 1;
    for (int64_t n = 0; n < s.N; ++n)
      conv_forward_implicit_avx512(one, x + n * s.C * g.H * g.W, w, bias, y + n * s.Cout * L,
                                   prepadded ? prepadded + n * s.C * lay.CP : nullptr);
    return;
  }
  const int64_t Ws = lay.Ws;
  const int64_t mp = (s.Coutg + kConvMR - 1) / kConvMR;
  float* ap = conv_scratch<float>(size_t(G * mp * K * kConvMR), 2);
  for (int64_t grp = 0; grp < G; ++grp) pack_rows8(w + grp * s.Coutg * K, K, s.Coutg, K, ap + grp * mp * K * kConvMR);
  // Tiles of whole panels over the padded positions, from the sizes only: about tile_cols() positions each, an
  // even number of them once there are at least two panels, and the panels spread over the tiles within one (so
  // that the 2 cores' halves differ by at most a panel, not by the short last tile: 4 % of 3×3 128→128).
  const int64_t Lp = lay.Lp, np = (Lp + kConvNR - 1) / kConvNR;
  const int64_t tp0 = std::max<int64_t>(s.tile_cols(), kConvNR);
  int64_t nt = (Lp + tp0 - 1) / tp0;
  if (np >= 2) nt = (nt + 1) / 2 * 2;
  nt = std::min(nt, np);
  auto tile_range = [&](int64_t ti, int64_t& q0, int64_t& q1) {
    q0 = ti * np / nt * kConvNR, q1 = std::min(Lp, (ti + 1) * np / nt * kConvNR);
  };
  // Local copy: phase rows [q0 / Ws, q0 / Ws + Rl) per block, Rl covering the reads of the last panel (47 lanes
  // past its first position, kw - 1 taps along the row, kh - 1 down) in every block.
  int64_t Rl = 0;
  for (int64_t ti = 0; ti < nt; ++ti) {
    int64_t q0, q1;
    tile_range(ti, q0, q1);
    const int64_t last = q0 + (q1 - 1 - q0) / kConvNR * kConvNR;
    Rl = std::max(Rl, (last + kConvNR - 1 + (g.kw - 1) * g.dw / g.sw) / Ws + (g.kh - 1) * g.dh / g.sh + 1 - q0 / Ws);
  }
  ImplicitLayout lloc = lay;
  lloc.Hs = Rl, lloc.PPs = Rl * Ws, lloc.CP = g.sh * g.sw * lloc.PPs;
  const int64_t lim = conv_local_copy_floats() == 0 ? 65536 : conv_local_copy_floats();
  const bool local = !prepadded && s.Cg * lloc.CP <= lim;
  // Pointwise: the phase copy would be x itself (no padding, one phase), so the kernel reads x in place; only the
  // last panel, whose 48 lanes run past the last position (past the tensor's end for the last image and group),
  // reads a copy of its columns (tail, zero-padded). The live lanes see the same values either way.
  const bool inplace = s.pointwise && !prepadded && !local;
  const float* xpad = prepadded;
  if (!xpad && !local && !inplace) {
    float* buf = conv_scratch<float>(size_t(s.N * s.C * lay.CP + lay.slack), 3);
    implicit_phase_copy(g, lay, x, s.N * s.C, buf);
    xpad = buf;
  }
  std::vector<int64_t> off(static_cast<size_t>(K)), off_tail;
  implicit_offsets(g, local ? lloc : lay, s.Cg, off.data());
  if (inplace)
    for (int64_t c = 0; c < K; ++c) off_tail.push_back(c * kConvNR);
  const int64_t kc = kConvKCi * g.kw;
  parallel_for(0, s.N * G * nt, 1, [&](int64_t b0, int64_t b1) {
    for (int64_t blk = b0; blk < b1; ++blk) {
      const int64_t n = blk / (G * nt), grp = (blk / nt) % G, ti = blk % nt;
      int64_t q0, q1;
      tile_range(ti, q0, q1);
      const float* xg;
      int64_t shift = 0;  // padded position of the buffer's first float
      if (local) {
        float* buf = conv_scratch<float>(size_t(s.Cg * lloc.CP + lay.slack), 7);
        const int64_t r0 = q0 / Ws;
        for (int64_t c = 0; c < s.Cg; ++c)
          for (int64_t a = 0; a < g.sh; ++a)
            for (int64_t b = 0; b < g.sw; ++b) {
              float* d = buf + c * lloc.CP + (a * g.sw + b) * lloc.PPs;
              const float* src = x + (n * s.C + grp * s.Cg + c) * g.H * g.W;
              for (int64_t r = 0; r < Rl; ++r) implicit_phase_row(g, lay, src, a, b, r0 + r, d + r * Ws);
            }
        std::fill_n(buf + s.Cg * lloc.CP, lay.slack, 0.f);
        xg = buf, shift = r0 * Ws;
      } else if (inplace) {
        xg = x + (n * s.C + grp * s.Cg) * L;
      } else {
        xg = xpad + (n * s.C + grp * s.Cg) * lay.CP;
      }
      float* out = y + (n * s.Cout + grp * s.Coutg) * L;
      const float* apg = ap + grp * mp * K * kConvMR;
      for (int64_t P0 = q0; P0 < q1; P0 += kConvNR) {
        const float* bbase = xg + (P0 - shift);
        const int64_t* offs = off.data();
        if (inplace && P0 + kConvNR > L) {
          float* tail = conv_scratch<float>(size_t(K * kConvNR), 7);
          for (int64_t c = 0; c < K; ++c) {
            std::copy(xg + c * L + P0, xg + (c + 1) * L, tail + c * kConvNR);
            std::fill(tail + c * kConvNR + (L - P0), tail + (c + 1) * kConvNR, 0.f);
          }
          bbase = tail, offs = off_tail.data();
        }
        ImplicitStoreMap sm;
        for (int v = 0; v < 3; ++v) {
          const int64_t pos = P0 + 16 * v;
          if (pos >= q1) continue;
          const __mmask16 live = lane_mask(q1 - pos);
          const int64_t oh = pos / Ws, ow = pos - oh * Ws, na = std::min<int64_t>(16, Ws - ow);
          sm.oa[v] = oh * g.Wo + ow;
          sm.ma[v] = live & lane_mask(std::min(na, g.Wo - ow));
          sm.ob[v] = (oh + 1) * g.Wo - na;
          sm.mb[v] = live & __mmask16(~lane_mask(na)) & lane_mask(na + g.Wo);
        }
        for (int64_t d0 = 0; d0 < K; d0 += kc) {
          const int64_t dc = std::min(kc, K - d0);
          const bool last = d0 + dc == K;
          for (int64_t q = 0; q < mp; ++q)
            conv_kernel_8x48_implicit(dc, apg + (q * K + d0) * kConvMR, bbase, offs + d0,
                                      out + q * kConvMR * L, L, std::min(kConvMR, s.Coutg - q * kConvMR), sm, d0 > 0,
                                      bias && last ? bias + grp * s.Coutg + q * kConvMR : nullptr);
        }
      }
    }
  });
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

}  // namespace detail
}  // namespace gatedrccb
#include "conv2d_winograd.hpp"  // 3×3, 5×1, 1×5 stride 1: Winograd on the kernel above
namespace gatedrccb {
namespace detail {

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

// Tiles as conv_spec chooses them (sizes only), for a spec built by hand.
inline void set_default_tiles(ConvSpec& t) {
  const int64_t cols = std::clamp<int64_t>((int64_t(1) << 20) / std::max<int64_t>(t.K, 1), 256, 2048);
  t.rows_per_tile = std::clamp<int64_t>(cols / std::max<int64_t>(t.g.Wo, 1), 1, std::max<int64_t>(t.g.Ho, 1));
  t.tiles = (t.g.Ho + t.rows_per_tile - 1) / t.rows_per_tile;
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

// ---- fp32 weight gradient: outer products over the output positions -----------------------------------------
// gW_g[o][k] = Σ_{n, oh, ow} gY[n][o][oh][ow] · xph_n[off[k] + oh·Ws + ow], xph the zero-padded (phase-split) input
// copy of the implicit forward, off[k] its tap offsets (implicit_offsets). gY is first transposed to gYᵀ (positions ×
// Cp, Cp = C_out/groups rounded up to 16, zero lanes): OV vectors of 16 output channels are loaded per position and
// multiplied by the broadcast input value of each of NB taps, OV·NB accumulators in zmm over a tile of output rows.
// No horizontal sums and no misaligned vector loads (the taps are scalar broadcasts), so the kernel runs at the
// FMA limit (215-221 GFLOP/s of ~224 measured in isolation), where the dot-product form (vectors along the
// positions) lost ~20 % to one horizontal sum per output and tile.
// Work: (tap chunk, channel block) items, each owning its outputs and summing the tiles in order into gWᵀ (K × Cp);
// with fewer than 16 items, 16 position parts instead, each running every item into its own gWᵀ, the parts added
// in order at the end. Everything depends on the sizes only: bitwise identical results for any thread count.

// acc[j·ldacc + 16·i + lane] (+)= Σ_{r < rows, ow < Wo} gyt[(r·Wo + ow)·ldo + 16·i + lane] · xp[j][r·xrow + ow]
// for i < OV, j < NB: gyt at the tile's first position and block's first channel, xp[j] tap j at the tile's first
// row. first: overwrite acc (the part's first tile), else add.
template <int OV, int NB>
inline void wg_outer_kernel(const float* gyt, int64_t ldo, const float* const* xp, int64_t xrow, int64_t rows,
                            int64_t Wo, float* acc, int64_t ldacc, bool first) {
  __m512 s[OV][NB];
#pragma GCC unroll 4
  for (int i = 0; i < OV; ++i)
#pragma GCC unroll 12
    for (int j = 0; j < NB; ++j) s[i][j] = _mm512_setzero_ps();
  for (int64_t r = 0; r < rows; ++r) {
    const float* p[NB];
#pragma GCC unroll 12
    for (int j = 0; j < NB; ++j) p[j] = xp[j] + r * xrow;
    const float* g = gyt + r * Wo * ldo;
    for (int64_t ow = 0; ow < Wo; ++ow, g += ldo) {
      __m512 a[OV];
#pragma GCC unroll 4
      for (int i = 0; i < OV; ++i) a[i] = _mm512_loadu_ps(g + 16 * i);
#pragma GCC unroll 12
      for (int j = 0; j < NB; ++j) {
        const __m512 bj = _mm512_set1_ps(p[j][ow]);
#pragma GCC unroll 4
        for (int i = 0; i < OV; ++i) s[i][j] = _mm512_fmadd_ps(a[i], bj, s[i][j]);
      }
    }
  }
#pragma GCC unroll 12
  for (int j = 0; j < NB; ++j)
#pragma GCC unroll 4
    for (int i = 0; i < OV; ++i) {
      float* d = acc + j * ldacc + 16 * i;
      _mm512_storeu_ps(d, first ? s[i][j] : _mm512_add_ps(_mm512_loadu_ps(d), s[i][j]));
    }
}

using WgOuterFn = void (*)(const float*, int64_t, const float* const*, int64_t, int64_t, int64_t, float*, int64_t,
                           bool);
// NB up to 24 / OV accumulators' worth of taps (12 at most: one pointer register per tap).
template <int OV>
inline WgOuterFn wg_outer_for(int64_t nb) {
  constexpr int kMax = OV == 4 ? 6 : OV == 3 ? 8 : 12;
  switch (std::min<int64_t>(nb, kMax)) {
    case 1: return wg_outer_kernel<OV, 1>;
    case 2: return wg_outer_kernel<OV, 2>;
    case 3: return wg_outer_kernel<OV, 3>;
    case 4: return wg_outer_kernel<OV, 4>;
    case 5: return wg_outer_kernel<OV, 5>;
    case 6: return wg_outer_kernel<OV, 6>;
    case 7: return wg_outer_kernel<OV, kMax < 7 ? kMax : 7>;
    case 8: return wg_outer_kernel<OV, kMax < 8 ? kMax : 8>;
    case 9: return wg_outer_kernel<OV, kMax < 9 ? kMax : 9>;
    case 10: return wg_outer_kernel<OV, kMax < 10 ? kMax : 10>;
    case 11: return wg_outer_kernel<OV, kMax < 11 ? kMax : 11>;
    default: return wg_outer_kernel<OV, kMax>;
  }
}
inline WgOuterFn wg_outer_for(int64_t ov, int64_t nb) {
  switch (ov) {
    case 1: return wg_outer_for<1>(nb);
    case 2: return wg_outer_for<2>(nb);
    case 3: return wg_outer_for<3>(nb);
    default: return wg_outer_for<4>(nb);
  }
}

// The blocking of conv_backward_weight_outer_avx512, from the sizes only: nvec vectorised outputs (C_out/groups, or
// for swapped pointwise convolutions C/groups) × ntaps broadcast ones, over the output positions.
struct WgOuterPlan {
  int64_t Cp = 0, nob = 0, ov_base = 0, ov_rem = 0;  // channel blocks: the first ov_rem have ov_base + 1 vectors
  int64_t nb = 0, ntc = 0, items = 0;                // taps per chunk, chunks, items = chunks × channel blocks
  int64_t tile_rows = 0, tpi = 0, T = 0, P = 1;      // output rows per tile, tiles per image, tiles, parts
  int64_t blocks = 1;                                // P > 1: one per part; else items in blocks of ±1
};
inline WgOuterPlan wg_outer_plan(const ConvSpec& s, int64_t nvec, int64_t ntaps) {
  WgOuterPlan pl;
  const int64_t nv = (nvec + 15) / 16;
  pl.Cp = nv * 16;
  pl.nob = (nv + 3) / 4;
  pl.ov_base = nv / pl.nob, pl.ov_rem = nv % pl.nob;
  const int64_t ovmax = pl.ov_base + (pl.ov_rem > 0);
  pl.nb = ovmax == 4 ? 6 : ovmax == 3 ? 8 : 12;
  pl.ntc = (ntaps + pl.nb - 1) / pl.nb;
  pl.items = pl.ntc * pl.nob;
  // 16 position parts instead (one block each, tiles small enough for >= 4 per part, so that parts differ by
  // <= 25 %) where there are fewer than 16 items, or where 16 partial gWᵀ are small next to the transposed operand
  // (the stems, convf1: few taps over many positions), which each part then transposes tile by tile in cache.
  const int64_t rows = s.N * s.g.Ho;
  pl.P = pl.items < 16 || 16 * 4 * ntaps <= s.N * s.g.L() ? std::min<int64_t>(rows, 16) : 1;
  const int64_t tile = conv_wg_tile_floats() > 0 ? conv_wg_tile_floats() : 98304;
  int64_t tr = tile / pl.Cp / std::max<int64_t>(s.g.Wo, 1);
  if (pl.P > 1) tr = std::min(tr, rows / (4 * pl.P));
  pl.tile_rows = std::clamp<int64_t>(tr, 1, s.g.Ho);
  pl.tpi = (s.g.Ho + pl.tile_rows - 1) / pl.tile_rows;
  pl.T = s.N * pl.tpi;
  pl.P = std::min(pl.P, pl.T);
  pl.blocks = pl.P > 1 ? pl.P : std::min<int64_t>(pl.items, 16);
  return pl;
}

// Weight gradient of any non-depthwise convolution (fp32, AVX-512). Pointwise convolutions read x in place, and
// with fewer input than output channels per group swap the roles: xᵀ is the (smaller) transposed operand, the gY
// planes are broadcast.
inline void conv_backward_weight_outer_avx512(const ConvSpec& s, const float* gy, const float* x, float* gw) {
  const Window2d& g = s.g;
  const int64_t L = g.L(), K = s.K, Ho = g.Ho, Wo = g.Wo;
  const bool swap = s.pointwise && s.Cg < s.Coutg;
  const int64_t nvec = swap ? s.Cg : s.Coutg, ntaps = swap ? s.Coutg : K;
  const WgOuterPlan pl = wg_outer_plan(s, nvec, ntaps);
  const int64_t Cp = pl.Cp;
  // The broadcast operand: tap k of image n, group grp, output row oh, column ow at
  // bsrc + (n·bimg + grp·bgrp) + off[k] + oh·brow + ow.
  const float* bsrc = x;
  int64_t bimg = 0, bgrp = 0, brow = 0;
  std::vector<int64_t> off(static_cast<size_t>(ntaps));
  if (swap) {
    bsrc = gy, bimg = s.Cout * L, bgrp = s.Coutg * L, brow = Wo;
    for (int64_t o = 0; o < ntaps; ++o) off[size_t(o)] = o * L;
  } else if (s.pointwise) {
    bimg = s.C * L, bgrp = s.Cg * L, brow = g.W;
    for (int64_t c = 0; c < ntaps; ++c) off[size_t(c)] = c * L;
  } else {
    const ImplicitLayout lay = implicit_layout(g);
    float* buf = conv_scratch<float>(size_t(s.N * s.C * lay.CP + lay.slack), 3);
    implicit_phase_copy(g, lay, x, s.N * s.C, buf);
    bsrc = buf, bimg = s.C * lay.CP, bgrp = s.Cg * lay.CP, brow = lay.Ws;
    implicit_offsets(g, lay, s.Cg, off.data());
  }
  // The vectorised operand, transposed: [n][l][Cp] from nvec planes of L per image and group.
  const float* vsrc = swap ? x : gy;
  const int64_t vimg = swap ? s.C * L : s.Cout * L, vgrp = nvec * L;
  float* part = conv_scratch<float>(size_t(pl.P * ntaps * Cp), 10);
  for (int64_t grp = 0; grp < s.groups; ++grp) {
    // Positions [l0, l1) of image n of the vectorised operand, transposed into d ([l - l0][Cp], zero lanes).
    const auto transpose_rows = [&](int64_t n, int64_t l0, int64_t l1, float* d) {
      transpose_2d(vsrc + n * vimg + grp * vgrp + l0, L, d, Cp, nvec, l1 - l0);
      if (Cp > nvec)
        for (int64_t l = l0; l < l1; ++l) std::fill_n(d + (l - l0) * Cp + nvec, Cp - nvec, 0.f);
    };
    // Items [i0, i1) on tile t, the transposed operand of the tile at vtile; first: the part's first tile.
    const auto run_items = [&](int64_t t, const float* vtile, int64_t i0, int64_t i1, float* pacc, bool first) {
      const int64_t n = t / pl.tpi, oh0 = (t % pl.tpi) * pl.tile_rows;
      const int64_t rows = std::min(Ho, oh0 + pl.tile_rows) - oh0;
      const float* bn = bsrc + n * bimg + grp * bgrp + oh0 * brow;
      const float* bp[12];
      for (int64_t it = i0; it < i1; ++it) {
        const int64_t tc = it / pl.nob, ob = it % pl.nob;
        const int64_t j0 = tc * pl.nb, nbj = std::min(pl.nb, ntaps - j0);
        const int64_t v0 = ob * pl.ov_base + std::min(ob, pl.ov_rem), ov = pl.ov_base + (ob < pl.ov_rem);
        for (int64_t j = 0; j < nbj; ++j) bp[j] = bn + off[size_t(j0 + j)];
        wg_outer_for(ov, nbj)(vtile + 16 * v0, Cp, bp, brow, rows, Wo, pacc + j0 * Cp + 16 * v0, Cp, first);
      }
    };
    if (pl.P == 1) {
      // Many items: the whole operand transposed once ([n][l][Cp], blocks of 256 positions), then blocks of
      // consecutive items, each over every tile.
      float* vt = conv_scratch<float>(size_t(s.N * L * Cp), 9);
      const int64_t pb = 256, npb = (L + pb - 1) / pb;
      parallel_for(0, s.N * npb, 1, [&](int64_t b0, int64_t b1) {
        for (int64_t b = b0; b < b1; ++b) {
          const int64_t n = b / npb, l0 = (b % npb) * pb;
          transpose_rows(n, l0, std::min(L, l0 + pb), vt + (n * L + l0) * Cp);
        }
      });
      parallel_for(0, pl.blocks, 1, [&](int64_t b0, int64_t b1) {
        const int64_t i0 = b0 * pl.items / pl.blocks, i1 = b1 * pl.items / pl.blocks;
        for (int64_t t = 0; t < pl.T; ++t) {
          const int64_t n = t / pl.tpi, l0 = (t % pl.tpi) * pl.tile_rows * Wo;
          run_items(t, vt + (n * L + l0) * Cp, i0, i1, part, t == 0);
        }
      });
    } else {
      // One block per position part, which transposes its own tiles (into a per-thread buffer) and runs every
      // item on them.
      parallel_for(0, pl.P, 1, [&](int64_t p0, int64_t p1) {
        float* vtile = conv_scratch<float>(size_t(pl.tile_rows * Wo * Cp), 11);
        for (int64_t p = p0; p < p1; ++p) {
          const int64_t t0 = p * pl.T / pl.P, t1 = (p + 1) * pl.T / pl.P;
          for (int64_t t = t0; t < t1; ++t) {
            const int64_t n = t / pl.tpi, l0 = (t % pl.tpi) * pl.tile_rows * Wo;
            transpose_rows(n, l0, std::min(L, l0 + pl.tile_rows * Wo), vtile);
            run_items(t, vtile, 0, pl.items, part + p * ntaps * Cp, t == t0);
          }
        }
      });
    }
    // The parts added in order: gW[o][k] = Σ_p part[p][k][o] (swapped: Σ_p part[p][o][c]).
    float* gwg = gw + grp * s.Coutg * K;
    if (swap) {
      parallel_for(0, s.Coutg, 16, [&](int64_t o0, int64_t o1) {
        for (int64_t o = o0; o < o1; ++o)
          for (int64_t c = 0; c < K; ++c) {
            float v = part[o * Cp + c];
            for (int64_t p = 1; p < pl.P; ++p) v += part[(p * ntaps + o) * Cp + c];
            gwg[o * K + c] = v;
          }
      });
    } else {
      parallel_for(0, s.Coutg, 16, [&](int64_t o0, int64_t o1) {
        for (int64_t k = 0; k < K; ++k)
          for (int64_t o = o0; o < o1; ++o) {
            float v = part[k * Cp + o];
            for (int64_t p = 1; p < pl.P; ++p) v += part[(p * ntaps + k) * Cp + o];
            gwg[o * K + k] = v;
          }
      });
    }
  }
}

}  // namespace detail
}  // namespace gatedrccb
#include "conv2d_winograd_weight.hpp"  // 3×3 stride 1: Winograd weight gradient on the outer-product kernel above
namespace gatedrccb {
namespace detail {
#endif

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

template <class T>
T sum_lanes(const T* acc) {
  T r = 0;
  for (int k = 0; k < 16; ++k) r += acc[k];
  return r;
}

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

// ---- general / pointwise backward ----------------------------------------------------------------------------

// Input gradient. Pointwise: gX_n = Wᵀ gY_n per tile. General: one block per (image, group, chunk of input
// channels) walks the output tiles in order: dcol = W[:, chunk]ᵀ · gY[:, tile], scattered into the chunk's planes.
// A block owns its planes, so the overlap of neighbouring tiles is summed in a fixed order.
template <class T>
void conv_backward_input_gemm(const ConvSpec& s, const T* gy, const T* w, T* gx) {
  const Window2d& g = s.g;
  const int64_t L = g.L(), HW = g.H * g.W, G = s.groups, taps = g.taps();
  if (s.pointwise) {
    const int64_t nt = s.tiles;
    parallel_for(0, s.N * G * nt, 1, [&](int64_t b0, int64_t b1) {
      for (int64_t blk = b0; blk < b1; ++blk) {
        const int64_t n = blk / (G * nt), grp = (blk / nt) % G, ti = blk % nt;
        const int64_t l0 = ti * s.tile_cols(), t = std::min(L, l0 + s.tile_cols()) - l0;
        gemm_serial<T>(true, false, s.Cg, t, s.Coutg, T(1), w + grp * s.Coutg * s.K, s.K,
                       gy + (n * s.Cout + grp * s.Coutg) * L + l0, L, T(0), gx + (n * s.C + grp * s.Cg) * L + l0, L);
      }
    });
    return;
  }
  // Channels per chunk: enough rows (cc·taps >= 64) for an efficient GEMM, few enough for parallel blocks.
  const int64_t cc = std::min<int64_t>(s.Cg, std::max<int64_t>(1, (64 + taps - 1) / taps));
  const int64_t chunks = (s.Cg + cc - 1) / cc;
  parallel_for(0, s.N * G * chunks, 1, [&](int64_t b0, int64_t b1) {
    for (int64_t blk = b0; blk < b1; ++blk) {
      const int64_t n = blk / (G * chunks), grp = (blk / chunks) % G, ch = blk % chunks;
      const int64_t c0 = ch * cc, nc = std::min(s.Cg, c0 + cc) - c0;
      T* planes = gx + (n * s.C + grp * s.Cg + c0) * HW;
      std::fill_n(planes, nc * HW, T(0));
      T* dcol = conv_scratch<T>(size_t(nc * taps * s.tile_cols()), 1);
      for (int64_t ti = 0; ti < s.tiles; ++ti) {
        const int64_t oh0 = ti * s.rows_per_tile, oh1 = std::min(g.Ho, oh0 + s.rows_per_tile);
        const int64_t l0 = oh0 * g.Wo, t = (oh1 - oh0) * g.Wo;
        // dcol (nc·taps × t) = W_g[:, c0·taps ..]ᵀ (stored Coutg × K) · gY_g[:, l0 .. l0+t]
        gemm_serial<T>(true, false, nc * taps, t, s.Coutg, T(1), w + grp * s.Coutg * s.K + c0 * taps, s.K,
                       gy + (n * s.Cout + grp * s.Coutg) * L + l0, L, T(0), dcol, t);
        for (int64_t c = 0; c < nc; ++c) col2im_rows(dcol + c * taps * t, t, g, oh0, oh1, planes + c * HW);
      }
    }
  });
}

// Weight gradient: blocks of consecutive (image, tile) items, one partial gW per block, summed in block order.
template <class T>
void conv_backward_weight_gemm(const ConvSpec& s, const T* gy, const T* x, T* gw) {
  const Window2d& g = s.g;
  const int64_t L = g.L(), HW = g.H * g.W, G = s.groups, nt = s.tiles;
  const int64_t items = s.N * nt;
  const int64_t per = (items + 7) / 8;
  const int64_t nblk = (items + per - 1) / per;  // every block has at least one item (an empty one left stale sums)
  const int64_t wsize = s.Cout * s.K;
  // The calling thread's buffer, kept between calls: fresh pages cost more than the sums on this machine.
  T* partial = conv_scratch<T>(size_t(nblk * wsize), 7);
  parallel_for(0, nblk, 1, [&](int64_t b0, int64_t b1) {
    for (int64_t blk = b0; blk < b1; ++blk) {
      T* acc = partial + blk * wsize;
      const int64_t it0 = blk * per, it1 = std::min(items, it0 + per);
      for (int64_t it = it0; it < it1; ++it) {
        const int64_t n = it / nt, ti = it % nt;
        const int64_t l0 = ti * s.tile_cols(), t = std::min(L, l0 + s.tile_cols()) - l0;
        const T beta = it == it0 ? T(0) : T(1);
        const T* col = nullptr;
        int64_t ldb = L;
        if (!s.pointwise) {
          T* buf = conv_scratch<T>(size_t(s.C * g.taps() * t), 0);
          im2col_tile(x + n * s.C * HW, s.C, g, l0, l0 + t, buf, t);
          col = buf;
          ldb = t;
        }
        for (int64_t grp = 0; grp < G; ++grp) {
          // gW_g (Coutg × K) += gY_g[:, tile] (Coutg × t) · col_g[:, tile]ᵀ (col_g stored K × t)
          const T* B = s.pointwise ? x + (n * s.C + grp * s.Cg) * HW + l0 : col + grp * s.K * t;
          gemm_serial<T>(false, true, s.Coutg, s.K, t, T(1), gy + (n * s.Cout + grp * s.Coutg) * L + l0, L, B, ldb,
                         beta, acc + grp * s.Coutg * s.K, s.K);
        }
      }
    }
  });
  parallel_for(0, wsize, 4096, [&](int64_t a, int64_t b) {
    for (int64_t i = a; i < b; ++i) {
      T v = partial[i];
      for (int64_t blk = 1; blk < nblk; ++blk) v += partial[blk * wsize + i];
      gw[i] = v;
    }
  });
}

// gBias[oc] = Σ_n Σ_l gY[n, oc, l], one block per channel.
template <class T>
void conv_backward_bias(const ConvSpec& s, const T* gy, T* gb) {
  const int64_t L = s.g.L();
  parallel_for(0, s.Cout, 1, [&](int64_t b0, int64_t b1) {
    for (int64_t oc = b0; oc < b1; ++oc) {
      T acc[16] = {};
      for (int64_t n = 0; n < s.N; ++n) {
        const T* g = gy + (n * s.Cout + oc) * L;
        int64_t i = 0;
        for (; i + 16 <= L; i += 16)
          for (int k = 0; k < 16; ++k) acc[k] += g[i + k];
        for (int k = 0; i < L; ++i, ++k) acc[k] += g[i];
      }
      gb[oc] = sum_lanes(acc);
    }
  });
}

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

template <class T>
Tensor<T> conv2d_impl(const Tensor<T>& input, const Tensor<T>& weight, const Tensor<T>& bias, Int2 stride,
                      Int2 padding, Int2 dilation, int64_t groups, ConvPath path) {
  const ConvSpec s = conv_spec(input, weight, bias, stride, padding, dilation, groups, path);
  Tensor<T> x = input.detached_contiguous();
  Tensor<T> w = weight.detached_contiguous();
  Tensor<T> b = bias.defined() ? bias.detached_contiguous() : Tensor<T>();
  Tensor<T> y = Tensor<T>::empty({s.N, s.Cout, s.g.Ho, s.g.Wo});
  if (y.numel() > 0) {
    if (s.depthwise)
      conv_forward_depthwise(s, x.data(), w.data(), b.defined() ? b.data() : nullptr, y.data());
    else if (!use_avx512_forward<T>(s, x.data(), w.data(), b.defined() ? b.data() : nullptr, y.data()))
      conv_forward_gemm(s, x.data(), w.data(), b.defined() ? b.data() : nullptr, y.data());
  }
  if (autograd::should_record<T>({&input, &weight, &bias})) {
    // Keep only what each gradient needs: W for gX, X for gW.
    Tensor<T> xs = weight.requires_grad() ? x : Tensor<T>();
    Tensor<T> ws = input.requires_grad() ? w : Tensor<T>();
    const bool has_bias = bias.defined();
    autograd::record<T>(y, "conv2d", {input, weight, bias}, [s, xs, ws, has_bias](const Tensor<T>& gout,
                                                                                  const std::vector<bool>& need) {
      Tensor<T> gyt = gout.detached_contiguous();
      const T* gy = gyt.data();
      Tensor<T> gx, gw, gb;
      if (need[0]) {
        gx = Tensor<T>::empty({s.N, s.C, s.g.H, s.g.W});
        if (gx.numel() > 0 && s.g.L() == 0) std::fill_n(gx.data(), gx.numel(), T(0));
        else if (s.depthwise) conv_backward_input_depthwise(s, gy, ws.data(), gx.data());
        else if (!use_avx512_backward_input<T>(s, gy, ws.data(), gx.data()))
          conv_backward_input_gemm(s, gy, ws.data(), gx.data());
      }
      if (need[1]) {
        gw = Tensor<T>::empty({s.Cout, s.Cg, s.g.kh, s.g.kw});
        if (s.N == 0) std::fill_n(gw.data(), gw.numel(), T(0));
        else if (s.depthwise) conv_backward_weight_depthwise(s, gy, xs.data(), gw.data());
        else if (!use_avx512_backward_weight<T>(s, gy, xs.data(), gw.data()))
          conv_backward_weight_gemm(s, gy, xs.data(), gw.data());
      }
      if (has_bias && need[2]) {
        gb = Tensor<T>::empty({s.Cout});
        conv_backward_bias(s, gy, gb.data());
      }
      return std::vector<Tensor<T>>{gx, gw, gb};
    });
    autograd::save_versions(y, {xs, ws});
  }
  return y;
}

}  // namespace detail

template <class T>
Tensor<T> conv2d(const Tensor<T>& input, const Tensor<T>& weight, const Tensor<T>& bias = {}, Int2 stride = 1,
                 Int2 padding = 0, Int2 dilation = 1, int64_t groups = 1) {
  return detail::conv2d_impl(input, weight, bias, stride, padding, dilation, groups, detail::ConvPath::Auto);
}

}  // namespace gatedrccb
