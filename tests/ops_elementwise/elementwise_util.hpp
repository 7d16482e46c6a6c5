#pragma once
// Small helpers shared by the elementwise op tests.
#include <doctest/doctest.h>

#include <cmath>
#include <initializer_list>
#include <limits>
#include <vector>

#include <gatedrccb/core.hpp>

namespace ew_test {

using gatedrccb::Tensor;
using TD = Tensor<double>;
using TF = Tensor<float>;
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

inline TD vec(std::vector<double> v) {
  const int64_t n = int64_t(v.size());
  return TD::from_vector({n}, v);
}

// Element-by-element comparison; NaN matches NaN, infinities must match exactly.
// Note: GCC 12.2 at -O3 with AVX-512 (-march=native here) miscompiles some constant std::vector<double> initialisers
// such as {1, 1, 0, 0} into a broadcast {1, 1, 1, 1} (SLP vectorisation; -fno-tree-slp-vectorize, -O2 or
// -march=x86-64-v3 avoid it). Taking the expected values as an initializer_list in a function that is not inlined
// keeps them in a constant array and sidesteps it.
template <class T>
void check_values(const Tensor<T>& t, std::initializer_list<double> want_list, double tol = 1e-12);

template <class T>
void check_values(const Tensor<T>& t, const std::vector<double>& want, double tol = 1e-12) {
  auto got = t.to_vector();
  REQUIRE(got.size() == want.size());
  for (size_t i = 0; i < want.size(); ++i) {
    const double g = double(got[i]), w = want[i];
    bool ok;
    if (std::isnan(w))
      ok = std::isnan(g);
    else if (std::isinf(w))
      ok = g == w;
    else
      ok = std::abs(g - w) <= tol * std::max(1.0, std::abs(w));
    CHECK_MESSAGE(ok, "element " << i << ": got " << g << ", want " << w << " (all: " << t << ")");
  }
}

template <class T>
__attribute__((noinline)) void check_values(const Tensor<T>& t, std::initializer_list<double> want_list, double tol) {
  check_values(t, std::vector<double>(want_list.begin(), want_list.end()), tol);
}

// The gradient of sum(f(x)) with respect to x (a fresh leaf copy of x).
template <class F>
TD grad_of_sum(const TD& x0, F f) {
  TD x = x0.clone();
  x.requires_grad_(true);
  TD y = f(x);
  y.backward(TD::ones(y.shape()));
  return x.grad();
}

// Moves every element at least `margin` away from each of `kinks` (keeps its side), so finite differences never
// straddle a kink (ggml excludes kinks the same way).
inline TD away_from(TD t, std::vector<double> kinks, double margin = 0.05) {
  double* p = t.data();
  for (int64_t i = 0; i < t.numel(); ++i)
    for (double k : kinks)
      if (std::abs(p[i] - k) < margin) p[i] = p[i] >= k ? k + margin : k - margin;
  return t;
}

// The transpose of a contiguous 2-D tensor as a strided view (no autograd), for layout tests.
template <class T>
Tensor<T> transposed_view(const Tensor<T>& t) {
  return Tensor<T>::make_view(t, {t.size(1), t.size(0)}, {t.strides()[1], t.strides()[0]}, t.offset());
}

}  // namespace ew_test
