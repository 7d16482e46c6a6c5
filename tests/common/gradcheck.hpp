#pragma once
// Gradient-check harness (after dlib's test_layer): in double, a random output cotangent c, f = <op(x), c>, and
// central differences of f for every element of every differentiable input, compared with what backward()
// accumulated. Each input's gradient is pre-filled with random values before backward, so the check also proves
// that backward *adds* into an existing gradient instead of overwriting it. Tensor::empty() fills fresh buffers
// with NaN in test builds (GATEDRCCB_POISON_EMPTY), so an element a kernel forgot to write fails too.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <initializer_list>
#include <sstream>
#include <string>
#include <vector>

#include <gatedrccb/core.hpp>

#include "close.hpp"  // CHECK_CLOSE & co.: relative-tolerance checks (use them instead of a bare doctest::Approx)

namespace gradcheck {

using gatedrccb::Tensor;
using TensorD = Tensor<double>;
using Fn = std::function<TensorD(const std::vector<TensorD>&)>;

struct Tol {
  double eps = 1e-6;   // finite-difference step
  double atol = 1e-7;  // |analytic - numeric| <= atol + rtol * |numeric|
  double rtol = 1e-5;
};

struct Case {
  std::string name;
  Fn f;
  std::vector<TensorD> inputs;
  std::vector<bool> differentiable = {};  // empty: all inputs
  Tol tol = {};
};

inline double dot(const TensorD& a, const TensorD& b) {
  auto va = a.to_vector(), vb = b.to_vector();
  double s = 0;
  for (size_t i = 0; i < va.size(); ++i) s += va[i] * vb[i];
  return s;
}

// Runs the check; reports through doctest. Returns true when every element agreed.
inline bool check_case(const Case& c, uint64_t seed = 0x5eed) {
  gatedrccb::Generator gen(seed);
  std::vector<TensorD> xs;
  for (size_t i = 0; i < c.inputs.size(); ++i) {
    TensorD x = c.inputs[i].defined() ? c.inputs[i].detach().clone() : TensorD();
    const bool diff = c.differentiable.empty() || c.differentiable[i];
    if (x.defined() && diff) x.requires_grad_(true);
    xs.push_back(x);
  }
  TensorD y = c.f(xs);
  REQUIRE_MESSAGE(y.defined(), c.name << ": op returned an undefined tensor");
  TensorD cot = TensorD::randn(y.shape(), gen);
  std::vector<TensorD> prefill(xs.size());
  for (size_t i = 0; i < xs.size(); ++i)
    if (xs[i].defined() && xs[i].requires_grad()) {
      prefill[i] = TensorD::randn(xs[i].shape(), gen);
      xs[i].set_grad(prefill[i]);
    }
  bool any = false;
  for (auto& x : xs) any = any || (x.defined() && x.requires_grad());
  REQUIRE_MESSAGE(any, c.name << ": no differentiable input");
  REQUIRE_MESSAGE(y.requires_grad(), c.name << ": output does not require grad although an input does");
  y.backward(cot);

  bool ok = true;
  gatedrccb::NoGradGuard ng;
  for (size_t i = 0; i < xs.size(); ++i) {
    if (!xs[i].defined() || !xs[i].requires_grad()) continue;
    TensorD g = xs[i].grad();
    REQUIRE_MESSAGE(g.defined(), c.name << ": input " << i << " got no gradient");
    auto gv = g.to_vector(), pv = prefill[i].to_vector();
    // Perturb a private copy of input i, element by element.
    std::vector<TensorD> probe = xs;
    for (auto& p : probe)
      if (p.defined()) p = p.detach();
    TensorD xi = xs[i].detach().clone();
    probe[i] = xi;
    double* d = xi.data();
    double worst = 0;
    int64_t worst_at = -1;
    double worst_a = 0, worst_n = 0;
    for (int64_t k = 0; k < xi.numel(); ++k) {
      const double orig = d[k];
      d[k] = orig + c.tol.eps;
      const double fp = dot(c.f(probe), cot);
      d[k] = orig - c.tol.eps;
      const double fm = dot(c.f(probe), cot);
      d[k] = orig;
      const double num = (fp - fm) / (2 * c.tol.eps);
      const double ana = gv[size_t(k)] - pv[size_t(k)];
      const double err = std::abs(ana - num) - (c.tol.atol + c.tol.rtol * std::abs(num));
      if (!(err <= 0) && (worst_at < 0 || !(err <= worst))) {
        worst = err;
        worst_at = k;
        worst_a = ana;
        worst_n = num;
      }
    }
    if (worst_at >= 0) {
      ok = false;
      FAIL_CHECK(c.name << ": input " << i << " " << gatedrccb::shape_str(xi.shape()) << " element " << worst_at
                        << ": backward " << worst_a << " vs central difference " << worst_n);
    }
  }
  CHECK_MESSAGE(ok, c.name);
  return ok;
}

inline void check_all(const std::vector<Case>& cases) {
  for (auto& c : cases) {
    CAPTURE(c.name);
    check_case(c);
  }
}

// Largest |a - b| over all elements (same element count required).
inline double max_abs_diff(const TensorD& a, const TensorD& b) {
  auto x = a.to_vector(), y = b.to_vector();
  REQUIRE(x.size() == y.size());
  double m = 0;
  for (size_t i = 0; i < x.size(); ++i) m = std::max(m, std::abs(x[i] - y[i]));
  return m;
}

// max |a - b| / max |b| over all elements: relative to the largest reference value, with no floor (a tensor of small
// values is held to the same relative standard as one of large values). NaN gives NaN (fails every `<` check); a
// reference of all zeros is a test bug (REQUIRE).
template <class A>
double rel_err(const Tensor<A>& a, const TensorD& b) {
  auto va = a.to_vector();
  auto vb = b.to_vector();
  REQUIRE(va.size() == vb.size());
  double m = 0, e = 0;
  for (size_t i = 0; i < vb.size(); ++i) {
    m = std::max(m, std::abs(vb[i]));
    const double d = std::abs(double(va[i]) - vb[i]);
    if (!(d <= e)) e = d;
  }
  REQUIRE(m > 0);
  return e / m;
}

// x converted element by element to T (float inputs from a double case, or back); undefined stays undefined.
template <class T, class U>
Tensor<T> cast(const Tensor<U>& x) {
  if (!x.defined()) return Tensor<T>();
  auto v = x.to_vector();
  return Tensor<T>::from_vector(x.shape(), std::vector<T>(v.begin(), v.end()));
}

// 0, 1, 2, ... in row-major order: values that make every element of a shape op's result identifiable.
template <class T>
Tensor<T> iota(const gatedrccb::Shape& s) {
  std::vector<T> v(size_t(gatedrccb::shape_numel(s)));
  for (size_t i = 0; i < v.size(); ++i) v[i] = T(i);
  return Tensor<T>::from_vector(s, v);
}

// Random double tensor in [lo, hi).
inline TensorD uniform(const gatedrccb::Shape& s, uint64_t seed, double lo = -1, double hi = 1) {
  gatedrccb::Generator g(seed);
  TensorD t = TensorD::empty(s);
  g.fill_uniform<double>(t.data(), t.numel(), lo, hi);
  return t;
}

}  // namespace gradcheck

// Asserts that `expr` throws gatedrccb::Error whose message contains every given fragment (op name, shapes, ...).
// Fragments may be string literals or std::strings; a failure prints the message and the missing fragment as text.
#define CHECK_GR_ERROR(expr, ...)                                                                     \
  do {                                                                                                \
    bool gr_thrown_ = false;                                                                          \
    try {                                                                                             \
      (void)(expr);                                                                                   \
    } catch (const gatedrccb::Error& e_) {                                                            \
      gr_thrown_ = true;                                                                              \
      const std::string msg_ = e_.what();                                                             \
      for (const std::string& frag_ : std::initializer_list<std::string>{__VA_ARGS__}) {              \
        const bool message_contains_fragment_ = msg_.find(frag_) != std::string::npos;                \
        CHECK_MESSAGE(message_contains_fragment_, "message '" << msg_ << "' lacks '" << frag_ << "'"); \
      }                                                                                               \
    }                                                                                                 \
    CHECK_MESSAGE(gr_thrown_, #expr " did not throw gatedrccb::Error");                               \
  } while (0)
