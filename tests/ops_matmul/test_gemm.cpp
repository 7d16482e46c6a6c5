// detail::gemm against a naive triple loop: every transpose combination, padded leading dimensions, alpha/beta,
// k = 0, sizes that make several tiles; bitwise equality of gemm and gemm_serial and of 1 and 2 threads.
#include <doctest/doctest.h>

#include <cmath>
#include <vector>

#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/gemm.hpp>

#include "gradcheck.hpp"

namespace gr = gatedrccb;

namespace {

template <class T>
std::vector<T> random_vec(size_t n, uint64_t seed) {
  gr::Generator g(seed);
  std::vector<T> v(n);
  if (n) g.fill_uniform<T>(v.data(), int64_t(n), T(-1), T(1));
  return v;
}

// The reference: plain loops in long double.
template <class T>
void naive(bool ta, bool tb, int64_t m, int64_t n, int64_t k, T alpha, const T* a, int64_t lda, const T* b,
           int64_t ldb, T beta, T* c, int64_t ldc) {
  for (int64_t i = 0; i < m; ++i)
    for (int64_t j = 0; j < n; ++j) {
      long double s = 0;
      for (int64_t p = 0; p < k; ++p) {
        const T av = ta ? a[p * lda + i] : a[i * lda + p];
        const T bv = tb ? b[j * ldb + p] : b[p * ldb + j];
        s += (long double)av * bv;
      }
      const long double old = beta == T(0) ? 0.0L : (long double)beta * c[i * ldc + j];
      c[i * ldc + j] = T((long double)alpha * s + old);
    }
}

template <class T>
void check_one(bool ta, bool tb, int64_t m, int64_t n, int64_t k, T alpha, T beta, int64_t pad, double tol) {
  const int64_t lda = (ta ? m : k) + pad, ldb = (tb ? k : n) + pad, ldc = n + pad;
  const int64_t arows = ta ? k : m, brows = tb ? n : k;
  auto a = random_vec<T>(size_t(arows * lda), 1);
  auto b = random_vec<T>(size_t(brows * ldb), 2);
  auto c0 = random_vec<T>(size_t(m * ldc), 3);
  if (beta == T(0))  // beta == 0 must ignore the old contents, NaN included
    for (auto& v : c0) v = std::nan("");
  auto ref = c0, got = c0;
  if (beta == T(0))
    for (auto& v : ref) v = T(0);
  naive(ta, tb, m, n, k, alpha, a.data(), lda, b.data(), ldb, beta, ref.data(), ldc);
  gr::detail::gemm(ta, tb, m, n, k, alpha, a.data(), lda, b.data(), ldb, beta, got.data(), ldc);
  double worst = 0;
  for (int64_t i = 0; i < m; ++i)
    for (int64_t j = 0; j < n; ++j) {
      const double d = std::abs(double(got[size_t(i * ldc + j)]) - double(ref[size_t(i * ldc + j)]));
      worst = std::isnan(d) ? 1e30 : std::max(worst, d);
    }
  // The padding columns of C must be untouched.
  bool pad_ok = true;
  for (int64_t i = 0; i < m; ++i)
    for (int64_t j = n; j < ldc; ++j) {
      const T x = got[size_t(i * ldc + j)], y = c0[size_t(i * ldc + j)];
      pad_ok = pad_ok && (x == y || (std::isnan(x) && std::isnan(y)));
    }
  CAPTURE(ta);
  CAPTURE(tb);
  CAPTURE(m);
  CAPTURE(n);
  CAPTURE(k);
  CAPTURE(alpha);
  CAPTURE(beta);
  CAPTURE(pad);
  CHECK(worst <= tol * std::max<int64_t>(k, 1));
  CHECK(pad_ok);
}

}  // namespace

TEST_CASE("gemm matches a naive product for every transpose, stride, alpha and beta") {
  const int64_t sizes[][3] = {{1, 1, 1}, {3, 5, 7}, {17, 33, 9}, {64, 1, 64}, {1, 200, 30}, {130, 70, 0}};
  for (auto& s : sizes)
    for (bool ta : {false, true})
      for (bool tb : {false, true})
        for (int64_t pad : {0, 3}) {
          check_one<double>(ta, tb, s[0], s[1], s[2], 1.0, 0.0, pad, 1e-15);
          check_one<double>(ta, tb, s[0], s[1], s[2], -0.5, 1.0, pad, 1e-15);
          check_one<double>(ta, tb, s[0], s[1], s[2], 2.0, 0.25, pad, 1e-15);
          check_one<float>(ta, tb, s[0], s[1], s[2], 1.0f, 0.0f, pad, 1e-6);
        }
}

TEST_CASE("gemm on sizes that make several tiles (rows split and columns split)") {
  // m >= n splits rows, otherwise columns; both are several tiles at these sizes.
  CHECK(gr::detail::gemm_tiling(300, 70, 200).row_tiles > 1);
  CHECK(gr::detail::gemm_tiling(70, 300, 200).col_tiles > 1);
  CHECK(gr::detail::gemm_tiling(8, 8, 8).tiles() == 1);
  for (bool ta : {false, true})
    for (bool tb : {false, true}) {
      check_one<float>(ta, tb, 300, 70, 200, 1.0f, 0.0f, 5, 1e-6);
      check_one<float>(ta, tb, 70, 300, 200, 1.5f, 1.0f, 0, 1e-6);
      check_one<double>(ta, tb, 257, 129, 65, 1.0, 0.5, 1, 1e-15);
    }
}

TEST_CASE("gemm tiling depends only on the sizes; tiles are aligned") {
  for (int64_t m : {1, 7, 64, 100, 513, 2048})
    for (int64_t n : {1, 9, 64, 300, 1024, 8192})
      for (int64_t k : {1, 27, 576}) {
        auto t = gr::detail::gemm_tiling(m, n, k);
        CHECK(t.tm * t.row_tiles >= m);
        CHECK(t.tn * t.col_tiles >= n);
        CHECK(t.tm * (t.row_tiles - 1) < m);
        CHECK(t.tn * (t.col_tiles - 1) < n);
        if (t.row_tiles > 1) CHECK(t.tm % 8 == 0);
        if (t.col_tiles > 1) CHECK(t.tn % 16 == 0);
        if (t.tiles() > 1) CHECK(t.tiles() % 2 == 0);
      }
}

TEST_CASE("gemm gives bitwise the same result for 1 and 2 threads and in its serial variant") {
  const int64_t m = 600, n = 200, k = 300;
  REQUIRE(gr::detail::gemm_tiling(m, n, k).tiles() > 1);
  auto a = random_vec<float>(size_t(m * k), 4), b = random_vec<float>(size_t(k * n), 5);
  const int before = gr::get_num_threads();
  std::vector<float> c1(size_t(m * n)), c2(size_t(m * n)), cs(size_t(m * n));
  gr::set_num_threads(1);
  gr::detail::gemm(false, false, m, n, k, 1.0f, a.data(), k, b.data(), n, 0.0f, c1.data(), n);
  gr::set_num_threads(2);
  const auto calls = gr::detail::multi_block_calls().load();
  gr::detail::gemm(false, false, m, n, k, 1.0f, a.data(), k, b.data(), n, 0.0f, c2.data(), n);
  CHECK(gr::detail::multi_block_calls().load() > calls);
  gr::detail::gemm_serial(false, false, m, n, k, 1.0f, a.data(), k, b.data(), n, 0.0f, cs.data(), n);
  gr::set_num_threads(before);
  CHECK(c1 == c2);
  CHECK(c1 == cs);
}

TEST_CASE("float gemm on the AVX-512 kernel's edges: partial micro-tiles, several k slices and column blocks") {
  // 12×32 micro-tiles, k in slices of 256, columns in blocks of 4096 (gemm_avx512.hpp); Eigen where not built.
  for (bool ta : {false, true})
    for (bool tb : {false, true}) {
      check_one<float>(ta, tb, 37, 75, 600, 0.5f, 0.75f, 3, 1e-6);
      check_one<float>(ta, tb, 13, 33, 257, 1.0f, 0.0f, 0, 1e-6);
      check_one<float>(ta, tb, 25, 4200, 20, 1.0f, 1.0f, 1, 1e-6);
      check_one<float>(ta, tb, 150, 40, 513, -2.0f, 0.0f, 0, 1e-6);
    }
}
