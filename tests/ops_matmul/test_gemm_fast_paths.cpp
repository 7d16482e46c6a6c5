// The AVX-512 sgemm kernel (gemm_avx512.hpp, AVX-512 builds) called directly, in float against a long double
// product, on the edges of its blocking: 12×32 micro-tiles whose last panel has 1..31 columns (both halves of the
// 32-wide store: 1..15, exactly 16, 17..31) and 1..11 rows, depths below, at and around the 256-deep k slices and
// three slices, every transpose, alpha and beta (beta = 0 over a NaN-filled C), padded leading dimensions; and the
// same product computed as four tiles at row / column offsets inside C (as detail::gemm's tiling and a batch of
// products hand it tiles), which must give the same bits as one tile.
// This TU includes the kernel alone: detail::gemm (Eigen) costs ~9 s more compile time, and test_gemm.cpp already
// checks it against a naive product; on a build without AVX-512 there is nothing to run here.
//
// Tolerance: |got - exact| <= 1e-6 · (|alpha| Σ_p |a_ip b_pj| + |beta c_ij|), 16 float ulps of the sum of the terms'
// magnitudes (the float accumulation error of a k-term dot product is about sqrt(k)·6e-8 of that sum). A missing,
// repeated or misplaced term moves an element by about one term (~0.3 for values in [-1, 1)), and an element left
// unwritten keeps its NaN (beta = 0) or its old value.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <vector>

#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/gemm_avx512.hpp>

namespace gr = gatedrccb;

#if GATEDRCCB_HAS_AVX512_SGEMM
namespace {

std::vector<float> rand_vec(size_t n, uint64_t seed) {
  gr::Generator g(seed);
  std::vector<float> v(n);
  if (n) g.fill_uniform<float>(v.data(), int64_t(n), -1.f, 1.f);
  return v;
}

// Every element of C (m×n inside ldc) against alpha op(A) op(B) + beta C0 in long double; C's padding columns must
// be untouched.
void check_product(const std::vector<float>& c, bool ta, bool tb, int64_t m, int64_t n, int64_t k, float alpha,
                   const std::vector<float>& a, int64_t lda, const std::vector<float>& b, int64_t ldb, float beta,
                   const std::vector<float>& c0, int64_t ldc) {
  size_t bad = 0, pad_bad = 0;
  double worst = 0, worst_got = 0, worst_want = 0;
  for (int64_t i = 0; i < m; ++i) {
    for (int64_t j = 0; j < n; ++j) {
      long double s = 0, mag = 0;
      for (int64_t p = 0; p < k; ++p) {
        const long double t = (long double)(ta ? a[size_t(p * lda + i)] : a[size_t(i * lda + p)]) *
                              (tb ? b[size_t(j * ldb + p)] : b[size_t(p * ldb + j)]);
        s += t;
        mag += std::fabs(t);
      }
      const long double old = beta == 0.f ? 0.0L : (long double)beta * c0[size_t(i * ldc + j)];
      const double want = double((long double)alpha * s + old);
      const double bound = double(1e-6L * (std::fabs((long double)alpha) * mag + std::fabs(old)));
      const double got = c[size_t(i * ldc + j)], d = std::abs(got - want);
      const double x = std::isnan(d) ? std::numeric_limits<double>::infinity() : d / bound;
      if (!(x <= 1)) ++bad;
      if (!(x <= worst)) worst = x, worst_got = got, worst_want = want;
    }
    for (int64_t j = n; j < ldc; ++j)
      if (std::memcmp(&c[size_t(i * ldc + j)], &c0[size_t(i * ldc + j)], sizeof(float)) != 0) ++pad_bad;
  }
  CHECK_MESSAGE(bad == 0, bad << " of " << m * n << " elements outside the bound; worst " << worst_got << " vs "
                              << worst_want << " (" << worst << "× the bound)");
  CHECK_MESSAGE(pad_bad == 0, pad_bad << " padding elements of C written");
}

}  // namespace

TEST_CASE("AVX-512 sgemm kernel in float: ragged micro-tiles, k slices, transposes, alpha, beta, tile offsets") {
  // n: last 32-wide panel of 17, 20, 31, 15, 16, 1 columns (and full ones); m: last 12-row panel of 1, 11, 5, 8, 9
  // rows (and full ones); k: 24 .. 600.
  struct Size {
    int64_t m, n, k;
  };
  const Size sizes[] = {{13, 17, 160}, {12, 52, 257}, {23, 63, 150}, {37, 47, 130}, {25, 48, 64}, {17, 33, 96},
                        {24, 32, 300}, {29, 95, 24}, {41, 20, 200}, {8, 16, 256}, {9, 18, 600}};
  uint64_t seed = 1;
  for (const Size& s : sizes)
    for (const bool ta : {false, true})
      for (const bool tb : {false, true})
        for (int variant = 0; variant < 2; ++variant) {
          // variant 0: alpha 1, beta 0 over a NaN-filled C, no padding; 1: alpha -0.75, beta 0.5, padded strides.
          const float alpha = variant ? -0.75f : 1.f, beta = variant ? 0.5f : 0.f;
          const int64_t pad = variant ? 3 : 0;
          const int64_t lda = (ta ? s.m : s.k) + pad, ldb = (tb ? s.k : s.n) + pad, ldc = s.n + pad;
          const auto a = rand_vec(size_t((ta ? s.k : s.m) * lda), seed++);
          const auto b = rand_vec(size_t((tb ? s.n : s.k) * ldb), seed++);
          auto c0 = rand_vec(size_t(s.m * ldc), seed++);
          if (beta == 0.f)
            for (int64_t i = 0; i < s.m; ++i)
              for (int64_t j = 0; j < s.n; ++j) c0[size_t(i * ldc + j)] = std::numeric_limits<float>::quiet_NaN();
          CAPTURE(s.m);
          CAPTURE(s.n);
          CAPTURE(s.k);
          CAPTURE(ta);
          CAPTURE(tb);
          CAPTURE(variant);
          std::vector<float> one = c0;
          gr::detail::sgemm_avx512_tile(ta, tb, 0, s.m, 0, s.n, s.k, alpha, a.data(), lda, b.data(), ldb, beta,
                                        one.data(), ldc);
          check_product(one, ta, tb, s.m, s.n, s.k, alpha, a, lda, b, ldb, beta, c0, ldc);
          // Four tiles: rows split at i0 (not a multiple of 12), columns at j0 = 16; each element's sum runs in the
          // same k slices in the same order, so the bits equal the one-tile product's.
          const int64_t i0 = s.m / 2, j0 = 16;
          std::vector<float> tiled = c0;
          for (const int64_t r0 : {int64_t(0), i0})
            for (const int64_t q0 : {int64_t(0), j0}) {
              const int64_t mm = r0 == 0 ? i0 : s.m - i0, nn = q0 == 0 ? std::min(j0, s.n) : s.n - j0;
              if (mm > 0 && nn > 0)
                gr::detail::sgemm_avx512_tile(ta, tb, r0, mm, q0, nn, s.k, alpha, a.data(), lda, b.data(), ldb, beta,
                                              tiled.data(), ldc);
            }
          CHECK(std::memcmp(tiled.data(), one.data(), one.size() * sizeof(float)) == 0);
        }
}
#else
TEST_CASE("AVX-512 sgemm kernel: not compiled in (no AVX-512)") {
  MESSAGE("the AVX-512 sgemm needs AVX-512; float gemm runs Eigen here (tested in test_gemm.cpp)");
}
#endif
