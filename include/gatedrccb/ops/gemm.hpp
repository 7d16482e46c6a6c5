#pragma once
// The library's one GEMM, deterministic for any thread count (docs/ARCHITECTURE.md, "Threads and determinism").
//
//   C = alpha * op(A) * op(B) + beta * C,   op(X) = X or X^T,   all matrices ROW-MAJOR:
//   op(A) is m×k, op(B) is k×n, C is m×n. Element (i, j) of a stored matrix X lives at x[i * ldx + j].
//   trans_a: A is stored k×m (lda >= m) and used transposed; otherwise stored m×k (lda >= k). Same for B
//   (stored n×k when trans_b, else k×n). ldc >= n. beta == 0 ignores C's old contents (NaN included), as BLAS.
//
// Determinism: C is cut into tiles whose boundaries depend only on (m, n, k), never on the thread count; each tile
// is one serial Eigen product through Eigen::Map (with strides). Every element of C is computed by the same code
// with the same summation order whether the tiles run on 1 or N threads. Eigen's own threading stays off
// (EIGEN_DONT_PARALLELIZE): its blocking would depend on the thread count.
//
// gemm() spreads the tiles over the library's threads with parallel_for; gemm_serial() runs the same tiles in
// order on the calling thread, for callers that are already inside a parallel block (e.g. one image of a batch
// per block). Both give bitwise-identical results.
#include <algorithm>
#include <atomic>
#include <cstdint>
#include <type_traits>

// GCC 12 reports -Wmaybe-uninitialized inside its own AVX-512 intrinsics once Eigen's kernels are inlined here
// (a known false positive of _mm256_undefined_pd; at -O1 it is reported as -Wuninitialized); it is silenced
// for this header only.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#endif
#include <Eigen/Core>

#include "../core/instances.hpp"
#include "../core/parallel.hpp"
#include "gemm_avx512.hpp"

namespace gatedrccb {
namespace detail {

// How C is tiled: tiles of tm rows × tn columns (the last row/column of tiles may be smaller).
struct GemmTiling {
  int64_t tm = 0, tn = 0;
  int64_t row_tiles = 1, col_tiles = 1;
  int64_t tiles() const { return row_tiles * col_tiles; }
};

// Multiply-adds up to which one tile does it all (a thread fork costs about as much as this much work).
constexpr int64_t kGemmSerialMacs = int64_t(1) << 18;
// Tiles of a larger product. Two equal tiles keep the machine's 2 cores balanced under the static schedule of
// parallel_for; more tiles only add packing (each tile repacks its whole operand panels: at 1 thread 8 row tiles of
// a 128×1152·1152×8192 product ran at 0.42× one tile, 2 column tiles at 0.98×; bench_matmul --explore).
constexpr int64_t kGemmTiles = 2;
constexpr int64_t kGemmRowMult = 8;   // Eigen's register block along the rows of a row-major C is 4 or 8 rows
constexpr int64_t kGemmColMult = 16;  // one 16-float AVX-512 register (64 bytes, a cache line)

inline int64_t round_up(int64_t x, int64_t mult) { return (x + mult - 1) / mult * mult; }

// Tiling from the sizes only. Splitting the rows of C makes every tile repack all of op(B) (k×n); splitting the
// columns makes every tile repack all of op(A) (m×k). So the rows are split when m >= n (op(B) is the smaller
// panel), otherwise the columns.
inline GemmTiling gemm_tiling(int64_t m, int64_t n, int64_t k) {
  GemmTiling t;
  t.tm = m;
  t.tn = n;
  const int64_t macs = m * n * std::max<int64_t>(k, 1);
  if (m <= 0 || n <= 0 || macs <= kGemmSerialMacs) return t;
  const bool rows_ok = m >= kGemmTiles * kGemmRowMult, cols_ok = n >= kGemmTiles * kGemmColMult;
  if (rows_ok && (m >= n || !cols_ok)) {
    t.tm = round_up((m + kGemmTiles - 1) / kGemmTiles, kGemmRowMult);
    t.row_tiles = (m + t.tm - 1) / t.tm;
  } else if (cols_ok) {
    t.tn = round_up((n + kGemmTiles - 1) / kGemmTiles, kGemmColMult);
    t.col_tiles = (n + t.tn - 1) / t.tn;
  }
  return t;
}

// The hand-written AVX-512 kernel (gemm_avx512.hpp) takes float tiles from this size on; smaller ones go to
// Eigen, whose coefficient-based path is better for tiny products. A switch for benchmarks (A/B in one process).
inline std::atomic<bool>& own_sgemm_enabled() {
  static std::atomic<bool> on{true};
  return on;
}
inline bool use_own_sgemm(int64_t mm, int64_t nn, int64_t k) {
  return own_sgemm_enabled().load(std::memory_order_relaxed) && mm >= 8 && nn >= 16 && k >= 8 &&
         mm * nn * k >= (int64_t(1) << 15);
}

// One tile: C[i0:i0+mm, j0:j0+nn] of the product, by Eigen on the calling thread.
template <class T>
void gemm_tile(bool trans_a, bool trans_b, int64_t i0, int64_t mm, int64_t j0, int64_t nn, int64_t k, T alpha,
               const T* a, int64_t lda, const T* b, int64_t ldb, T beta, T* c, int64_t ldc) {
  using Mat = Eigen::Matrix<T, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  using Stride = Eigen::OuterStride<>;
  using CMap = Eigen::Map<const Mat, Eigen::Unaligned, Stride>;
  Eigen::Map<Mat, Eigen::Unaligned, Stride> C(c + i0 * ldc + j0, mm, nn, Stride(ldc));
  if (k == 0) {
    if (beta == T(0))
      C.setZero();
    else
      C *= beta;
    return;
  }
#if GATEDRCCB_HAS_AVX512_SGEMM
  if constexpr (std::is_same_v<T, float>) {
    if (use_own_sgemm(mm, nn, k)) {
      sgemm_avx512_tile(trans_a, trans_b, i0, mm, j0, nn, k, alpha, a, lda, b, ldb, beta, c, ldc);
      return;
    }
  }
#endif
  // A tile of op(A) is rows i0.. of A, or columns i0.. of the stored k×m matrix; likewise for B.
  const CMap A = trans_a ? CMap(a + i0, k, mm, Stride(lda)) : CMap(a + i0 * lda, mm, k, Stride(lda));
  const CMap B = trans_b ? CMap(b + j0 * ldb, nn, k, Stride(ldb)) : CMap(b + j0, k, nn, Stride(ldb));
  auto run = [&](const auto& opA, const auto& opB) {
    if (beta == T(0)) {
      if (alpha == T(1))
        C.noalias() = opA * opB;
      else
        C.noalias() = alpha * opA * opB;
    } else {
      if (beta != T(1)) C *= beta;
      if (alpha == T(1))
        C.noalias() += opA * opB;
      else
        C.noalias() += alpha * opA * opB;
    }
  };
  if (trans_a && trans_b)
    run(A.transpose(), B.transpose());
  else if (trans_a)
    run(A.transpose(), B);
  else if (trans_b)
    run(A, B.transpose());
  else
    run(A, B);
}

template <class T>
void gemm_run_tile(const GemmTiling& t, int64_t idx, bool trans_a, bool trans_b, int64_t m, int64_t n, int64_t k,
                   T alpha, const T* a, int64_t lda, const T* b, int64_t ldb, T beta, T* c, int64_t ldc) {
  const int64_t ti = idx / t.col_tiles, tj = idx % t.col_tiles;
  const int64_t i0 = ti * t.tm, j0 = tj * t.tn;
  gemm_tile(trans_a, trans_b, i0, std::min(t.tm, m - i0), j0, std::min(t.tn, n - j0), k, alpha, a, lda, b, ldb,
            beta, c, ldc);
}

// The product over an explicit tiling (benchmarks compare tilings with it), tiles spread over the threads.
template <class T>
void gemm_tiled(const GemmTiling& t, bool trans_a, bool trans_b, int64_t m, int64_t n, int64_t k, T alpha,
                const T* a, int64_t lda, const T* b, int64_t ldb, T beta, T* c, int64_t ldc) {
  if (m <= 0 || n <= 0) return;
  parallel_for(0, t.tiles(), 1, [&](int64_t s, int64_t e) {
    for (int64_t idx = s; idx < e; ++idx)
      gemm_run_tile(t, idx, trans_a, trans_b, m, n, k, alpha, a, lda, b, ldb, beta, c, ldc);
  });
}

// C = alpha * op(A) op(B) + beta * C (row-major; see the top of this file), tiles spread over the threads.
template <class T>
void gemm(bool trans_a, bool trans_b, int64_t m, int64_t n, int64_t k, T alpha, const T* a, int64_t lda, const T* b,
          int64_t ldb, T beta, T* c, int64_t ldc) {
  if (m <= 0 || n <= 0) return;
  gemm_tiled(gemm_tiling(m, n, k), trans_a, trans_b, m, n, k, alpha, a, lda, b, ldb, beta, c, ldc);
}

// The same product, same tiles, run in order on the calling thread (bitwise equal to gemm()).
template <class T>
void gemm_serial(bool trans_a, bool trans_b, int64_t m, int64_t n, int64_t k, T alpha, const T* a, int64_t lda,
                 const T* b, int64_t ldb, T beta, T* c, int64_t ldc) {
  if (m <= 0 || n <= 0) return;
  const GemmTiling t = gemm_tiling(m, n, k);
  for (int64_t idx = 0; idx < t.tiles(); ++idx)
    gemm_run_tile(t, idx, trans_a, trans_b, m, n, k, alpha, a, lda, b, ldb, beta, c, ldc);
}

}  // namespace detail
}  // namespace gatedrccb

#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif

// The specialisations the compiled component instantiates once (core/instances.hpp).
#define GATEDRCCB_GEMM_INSTANCES(X, T) \
  X void detail::gemm_tile<T>(bool, bool, int64_t, int64_t, int64_t, int64_t, int64_t, T, const T*, int64_t,      \
                              const T*, int64_t, T, T*, int64_t);                                              \
  X void detail::gemm<T>(bool, bool, int64_t, int64_t, int64_t, T, const T*, int64_t, const T*, int64_t, T, T*,   \
                         int64_t);                                                                              \
  X void detail::gemm_serial<T>(bool, bool, int64_t, int64_t, int64_t, T, const T*, int64_t, const T*, int64_t, T, \
                                T*, int64_t);
namespace gatedrccb {
GATEDRCCB_EXTERN_INSTANCES(GATEDRCCB_GEMM_INSTANCES)
}  // namespace gatedrccb
