#pragma once
// Hand-written AVX-512 single-precision GEMM for one tile of detail::gemm (compile-time dispatch: only when the
// compiler targets AVX-512F; otherwise, and for double, gemm.hpp uses Eigen).
//
// Goto/BLIS structure, all matrices row-major as in gemm.hpp:
//   for each KC-deep slice of k: pack op(B) slice into NR-wide panels, for each MC-high block of rows: pack
//   op(A) into MR-high panels, then a 12×32 register micro-kernel (24 zmm accumulators) per panel pair.
// The sum over k for an element runs in fixed KC slices in index order, so its rounding depends only on k — never
// on the tile it belongs to or on the thread count (docs/ARCHITECTURE.md, "Threads and determinism").
#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <new>

#include "../core/scratch.hpp"

#if defined(__AVX512F__)
#include <immintrin.h>
#define GATEDRCCB_HAS_AVX512_SGEMM 1
#else
#define GATEDRCCB_HAS_AVX512_SGEMM 0
#endif

namespace gatedrccb {
namespace detail {

#if GATEDRCCB_HAS_AVX512_SGEMM

constexpr int64_t kSgMR = 12, kSgNR = 32;          // micro-tile: 12 rows × 2 zmm
constexpr int64_t kSgKC = 256, kSgMC = 144, kSgNC = 4096;  // A block 144 KiB (L2), B slice 4 MiB (L3)

// A per-thread, 64-byte aligned scratch buffer that only grows (core/scratch.hpp; no allocation per call: on this
// project's VMs fresh pages are very expensive).
struct SgemmScratch;
inline float* sgemm_scratch(int which, size_t n) { return thread_scratch<SgemmScratch, float>(which, n); }

// Packs rows [i0, i0+mc) × depth [p0, p0+kc) of op(A) into MR-high panels: panel r holds, for each p, MR values.
// Rows past mc are zero.
inline void sgemm_pack_a(bool trans, const float* a, int64_t lda, int64_t i0, int64_t mc, int64_t p0, int64_t kc,
                         float* dst) {
  for (int64_t ir = 0; ir < mc; ir += kSgMR) {
    const int64_t mr = std::min(kSgMR, mc - ir);
    float* d = dst + ir * kc;
    if (!trans) {
      for (int64_t p = 0; p < kc; ++p) {
        for (int64_t i = 0; i < mr; ++i) d[p * kSgMR + i] = a[(i0 + ir + i) * lda + p0 + p];
        for (int64_t i = mr; i < kSgMR; ++i) d[p * kSgMR + i] = 0.0f;
      }
    } else {  // stored k×m: row p of storage holds op(A)(·, p)
      for (int64_t p = 0; p < kc; ++p) {
        const float* s = a + (p0 + p) * lda + i0 + ir;
        for (int64_t i = 0; i < mr; ++i) d[p * kSgMR + i] = s[i];
        for (int64_t i = mr; i < kSgMR; ++i) d[p * kSgMR + i] = 0.0f;
      }
    }
  }
}

// Packs depth [p0, p0+kc) × columns [j0, j0+nc) of op(B) into NR-wide panels: panel c holds, for each p, NR values.
inline void sgemm_pack_b(bool trans, const float* b, int64_t ldb, int64_t p0, int64_t kc, int64_t j0, int64_t nc,
                         float* dst) {
  for (int64_t jr = 0; jr < nc; jr += kSgNR) {
    const int64_t nr = std::min(kSgNR, nc - jr);
    float* d = dst + jr * kc;
    if (!trans) {
      for (int64_t p = 0; p < kc; ++p) {
        const float* s = b + (p0 + p) * ldb + j0 + jr;
        if (nr == kSgNR) {
          _mm512_store_ps(d + p * kSgNR, _mm512_loadu_ps(s));
          _mm512_store_ps(d + p * kSgNR + 16, _mm512_loadu_ps(s + 16));
        } else {
          for (int64_t j = 0; j < nr; ++j) d[p * kSgNR + j] = s[j];
          for (int64_t j = nr; j < kSgNR; ++j) d[p * kSgNR + j] = 0.0f;
        }
      }
    } else {  // stored n×k
      for (int64_t j = 0; j < kSgNR; ++j) {
        if (j < nr) {
          const float* s = b + (j0 + jr + j) * ldb + p0;
          for (int64_t p = 0; p < kc; ++p) d[p * kSgNR + j] = s[p];
        } else {
          for (int64_t p = 0; p < kc; ++p) d[p * kSgNR + j] = 0.0f;
        }
      }
    }
  }
}

// acc(12×32) = Apanel · Bpanel over kc; then C = alpha·acc + beta·C on the mr×nr corner (first slice) or
// C += alpha·acc (later slices: beta = 1, alpha kept).
inline void sgemm_micro(int64_t kc, const float* ap, const float* bp, float* c, int64_t ldc, int64_t mr, int64_t nr,
                        float alpha, float beta) {
  __m512 acc[kSgMR][2];
#pragma GCC unroll 12
  for (int i = 0; i < kSgMR; ++i) acc[i][0] = acc[i][1] = _mm512_setzero_ps();
  for (int64_t p = 0; p < kc; ++p) {
    const __m512 b0 = _mm512_load_ps(bp + p * kSgNR), b1 = _mm512_load_ps(bp + p * kSgNR + 16);
    const float* a = ap + p * kSgMR;
#pragma GCC unroll 12
    for (int i = 0; i < kSgMR; ++i) {
      const __m512 av = _mm512_set1_ps(a[i]);
      acc[i][0] = _mm512_fmadd_ps(av, b0, acc[i][0]);
      acc[i][1] = _mm512_fmadd_ps(av, b1, acc[i][1]);
    }
  }
  const __m512 va = _mm512_set1_ps(alpha), vb = _mm512_set1_ps(beta);
  const __mmask16 m0 = nr >= 16 ? __mmask16(0xFFFF) : __mmask16((1u << nr) - 1);
  const __mmask16 m1 = nr >= 32 ? __mmask16(0xFFFF) : nr <= 16 ? __mmask16(0) : __mmask16((1u << (nr - 16)) - 1);
  // Fixed trip count so that acc stays in registers (a runtime index would force it to the stack).
#pragma GCC unroll 12
  for (int i = 0; i < kSgMR; ++i) {
    if (i >= mr) break;
    float* ci = c + i * ldc;
    __m512 r0 = _mm512_mul_ps(va, acc[i][0]), r1 = _mm512_mul_ps(va, acc[i][1]);
    if (beta != 0.0f) {  // beta == 0 must not read C (it may hold NaN)
      r0 = _mm512_fmadd_ps(vb, _mm512_maskz_loadu_ps(m0, ci), r0);
      r1 = _mm512_fmadd_ps(vb, _mm512_maskz_loadu_ps(m1, ci + 16), r1);
    }
    _mm512_mask_storeu_ps(ci, m0, r0);
    _mm512_mask_storeu_ps(ci + 16, m1, r1);
  }
}

// C[i0:i0+mm, j0:j0+nn] = alpha · op(A) op(B) + beta · C over the whole depth k (k > 0).
inline void sgemm_avx512_tile(bool trans_a, bool trans_b, int64_t i0, int64_t mm, int64_t j0, int64_t nn, int64_t k,
                              float alpha, const float* a, int64_t lda, const float* b, int64_t ldb, float beta,
                              float* c, int64_t ldc) {
  const int64_t nc_max = std::min(kSgNC, (nn + kSgNR - 1) / kSgNR * kSgNR);
  const int64_t mc_max = std::min(kSgMC, (mm + kSgMR - 1) / kSgMR * kSgMR);
  float* bpack = sgemm_scratch(0, size_t(std::min(kSgKC, k) * nc_max));
  float* apack = sgemm_scratch(1, size_t(std::min(kSgKC, k) * mc_max));
  for (int64_t jc = 0; jc < nn; jc += kSgNC) {
    const int64_t nc = std::min(kSgNC, nn - jc);
    for (int64_t pc = 0; pc < k; pc += kSgKC) {
      const int64_t kc = std::min(kSgKC, k - pc);
      const float be = pc == 0 ? beta : 1.0f;
      sgemm_pack_b(trans_b, b, ldb, pc, kc, j0 + jc, nc, bpack);
      for (int64_t ic = 0; ic < mm; ic += kSgMC) {
        const int64_t mc = std::min(kSgMC, mm - ic);
        sgemm_pack_a(trans_a, a, lda, i0 + ic, mc, pc, kc, apack);
        for (int64_t jr = 0; jr < nc; jr += kSgNR) {
          const int64_t nr = std::min(kSgNR, nc - jr);
          for (int64_t ir = 0; ir < mc; ir += kSgMR) {
            const int64_t mr = std::min(kSgMR, mc - ir);
            sgemm_micro(kc, apack + ir * kc, bpack + jr * kc, c + (i0 + ic + ir) * ldc + j0 + jc + jr, ldc, mr, nr,
                        alpha, be);
          }
        }
      }
    }
  }
}

#endif  // GATEDRCCB_HAS_AVX512_SGEMM

}  // namespace detail
}  // namespace gatedrccb
