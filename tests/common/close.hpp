#pragma once
// Relative-tolerance comparisons for doctest, instead of a bare doctest::Approx.
//
// Why: doctest's Approx(e) passes when |a - e| < eps * (scale + max(|a|, |e|)) with eps = 1.19e-5 and scale = 1 by
// default, so for |e| << 1 it is an *absolute* tolerance of 1.2e-5: Approx(1e-6) accepts 0, Approx(0.004) accepts
// 0.00401, and a dropped epsilon of 1e-6 in a formula is invisible. The checks here say what they accept:
//
//   CHECK_CLOSE(actual, expected, rtol)              |a - e| <= rtol * |e|
//   CHECK_CLOSE_ABS(actual, expected, rtol, atol)    |a - e| <= atol + rtol * |e|   (use atol where e can be 0)
//   CHECK_CLOSE_OR_BOTH_NAN(actual, expected, rtol, atol)   the same, and NaN vs NaN passes
//   CHECK_ALL_CLOSE(actual_seq, expected_seq, rtol, atol)   element-wise over two sequences (std::vector, ...):
//                                                   one assertion, reports how many elements are out and the worst
//   REQUIRE_CLOSE, REQUIRE_CLOSE_ABS, REQUIRE_CLOSE_OR_BOTH_NAN, REQUIRE_ALL_CLOSE   abort the test case instead
//
// Both values are compared in double (a float result is converted exactly). NaN in either value fails (unless the
// _OR_BOTH_NAN form is used and both are NaN); an infinity passes only against the same infinity. A failure prints
// both values at full precision (%.17g), the difference, the relative difference and the tolerance, e.g.
//   values: CHECK( actual 0.0040000399999999998 vs expected 0.0040000000000000001: |diff| 4e-08 (rel 1e-05)
//                  > tol 4e-15 = atol 0 + rtol 1e-12 * |expected| )
//
// Sizing rtol: exact hand-computed doubles 1e-12 or tighter; a float result against a double definition a few float
// ulps (1e-6 .. 1e-5 depending on how many roundings it went through); the tolerance must be smaller than the effect
// the check is meant to see (say why in a comment where it is loose).
#include <doctest/doctest.h>

#include <cmath>
#include <cstddef>
#include <cstdio>
#include <limits>
#include <ostream>
#include <type_traits>

namespace gr_close {

// The outcome of one comparison: converts to bool for doctest, streams its explanation for doctest's "values:".
struct Verdict {
  bool ok = true;
  double actual = 0, expected = 0, rtol = 0, atol = 0;
  bool nan_equal = false;
  // Sequence comparisons: element count, number of elements out of tolerance, index of the worst, size mismatch.
  bool sequence = false;
  std::size_t size_a = 0, size_e = 0, n_bad = 0, worst = 0;
  explicit operator bool() const { return ok; }
};

inline bool within(double a, double e, double rtol, double atol, bool nan_equal) {
  if (std::isnan(a) || std::isnan(e)) return nan_equal && std::isnan(a) && std::isnan(e);
  if (std::isinf(a) || std::isinf(e)) return a == e;
  return std::fabs(a - e) <= atol + rtol * std::fabs(e);
}

// How far outside its tolerance a pair is (<= 0: inside); for picking the worst element of a sequence.
inline double excess(double a, double e, double rtol, double atol, bool nan_equal) {
  if (within(a, e, rtol, atol, nan_equal)) return 0;
  const double tol = atol + rtol * std::fabs(e);
  const double d = std::fabs(a - e);
  if (std::isnan(d) || std::isinf(d)) return std::numeric_limits<double>::infinity();
  return tol > 0 ? d / tol : std::numeric_limits<double>::max();
}

inline std::ostream& operator<<(std::ostream& os, const Verdict& v) {
  char buf[512];
  if (v.sequence) {
    if (v.size_a != v.size_e) {
      std::snprintf(buf, sizeof buf, "sizes differ: actual has %zu elements, expected %zu", v.size_a, v.size_e);
      return os << buf;
    }
    std::snprintf(buf, sizeof buf, "%zu of %zu elements out of tolerance; worst at [%zu]: ", v.n_bad, v.size_a,
                  v.worst);
    os << buf;
  }
  const double d = std::fabs(v.actual - v.expected);
  const double tol = v.atol + v.rtol * std::fabs(v.expected);
  std::snprintf(buf, sizeof buf,
                "actual %.17g vs expected %.17g: |diff| %.6g (rel %.3g) %s tol %.3g = atol %.3g + rtol %.3g * |expected|%s",
                v.actual, v.expected, d, v.expected != 0 && std::isfinite(v.expected) ? d / std::fabs(v.expected) : d, v.ok ? "<=" : ">", tol,
                v.atol, v.rtol, v.nan_equal ? " (NaN == NaN allowed)" : "");
  return os << buf;
}

template <class A, class E>
Verdict compare(const A& actual, const E& expected, double rtol, double atol, bool nan_equal) {
  static_assert(std::is_arithmetic<A>::value && std::is_arithmetic<E>::value,
                "CHECK_CLOSE compares numbers; use CHECK_ALL_CLOSE for sequences");
  Verdict v;
  v.actual = double(actual);
  v.expected = double(expected);
  v.rtol = rtol;
  v.atol = atol;
  v.nan_equal = nan_equal;
  v.ok = within(v.actual, v.expected, rtol, atol, nan_equal);
  return v;
}

template <class SA, class SE>
Verdict compare_all(const SA& actual, const SE& expected, double rtol, double atol, bool nan_equal) {
  Verdict v;
  v.sequence = true;
  v.rtol = rtol;
  v.atol = atol;
  v.nan_equal = nan_equal;
  v.size_a = std::size_t(actual.size());
  v.size_e = std::size_t(expected.size());
  if (v.size_a != v.size_e) {
    v.ok = false;
    return v;
  }
  double worst = -1;
  for (std::size_t i = 0; i < v.size_a; ++i) {
    const double a = double(actual[i]), e = double(expected[i]);
    const double x = excess(a, e, rtol, atol, nan_equal);
    if (x > 0) ++v.n_bad;
    if (x > worst) {
      worst = x;
      v.worst = i;
      v.actual = a;
      v.expected = e;
    }
  }
  v.ok = v.n_bad == 0;
  return v;
}

}  // namespace gr_close

#define CHECK_CLOSE(actual, expected, rtol) CHECK(::gr_close::compare((actual), (expected), (rtol), 0.0, false))
#define CHECK_CLOSE_ABS(actual, expected, rtol, atol) \
  CHECK(::gr_close::compare((actual), (expected), (rtol), (atol), false))
#define CHECK_CLOSE_OR_BOTH_NAN(actual, expected, rtol, atol) \
  CHECK(::gr_close::compare((actual), (expected), (rtol), (atol), true))
#define CHECK_ALL_CLOSE(actual, expected, rtol, atol) \
  CHECK(::gr_close::compare_all((actual), (expected), (rtol), (atol), false))
#define REQUIRE_CLOSE(actual, expected, rtol) REQUIRE(::gr_close::compare((actual), (expected), (rtol), 0.0, false))
#define REQUIRE_CLOSE_ABS(actual, expected, rtol, atol) \
  REQUIRE(::gr_close::compare((actual), (expected), (rtol), (atol), false))
#define REQUIRE_CLOSE_OR_BOTH_NAN(actual, expected, rtol, atol) \
  REQUIRE(::gr_close::compare((actual), (expected), (rtol), (atol), true))
#define REQUIRE_ALL_CLOSE(actual, expected, rtol, atol) \
  REQUIRE(::gr_close::compare_all((actual), (expected), (rtol), (atol), false))
