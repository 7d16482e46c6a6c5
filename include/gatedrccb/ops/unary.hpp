#pragma once
// Elementwise maths: exp log sqrt abs pow(x, p) clamp(x, lo, hi) (and clamp_min/clamp_max) sin cos, and the
// broadcasting maximum(a, b) / minimum(a, b). Forward values, NaN/Inf propagation and gradients follow PyTorch 1.13
// (derivatives.yaml), including the values at the kinks:
//   abs'(0) = 0 (sgn), sqrt'(0) = +inf, pow(x, 0)' = 0 everywhere, pow(0, p)' = p * 0^(p-1) (inf for p < 1),
//   clamp passes the gradient where lo <= x <= hi (both bounds inclusive), lo > hi gives hi everywhere with gradient 0
//   (PyTorch does not throw), maximum/minimum split the gradient half/half on ties and give the full gradient to both
//   operands where either is NaN.
#include <cmath>
#include <limits>

#include "kernels.hpp"

namespace gatedrccb {

namespace detail {

// y = f(x); backward keeps x and returns dfg(g, x) per element.
template <class T, class F, class DFG>
Tensor<T> unary_saving_input(const Tensor<T>& x, const char* name, F f, DFG dfg) {
  Tensor<T> out = map(x, f);
  if (autograd::should_record<T>({&x})) {
    Tensor<T> sx = x.detach();
    autograd::record<T>(out, name, {x}, [sx, name, dfg](const Tensor<T>& g, const std::vector<bool>&) {
      return std::vector<Tensor<T>>{map2(g, sx, name, dfg)};
    });
  }
  return out;
}

// y = f(x); backward keeps y and returns dfg(g, y) per element (exp, sqrt, sigmoid, tanh: the derivative is
// cheaper from the result).
template <class T, class F, class DFG>
Tensor<T> unary_saving_output(const Tensor<T>& x, const char* name, F f, DFG dfg) {
  Tensor<T> out = map(x, f);
  if (autograd::should_record<T>({&x})) {
    Tensor<T> sy = out.detach();
    autograd::record<T>(out, name, {x}, [sy, name, dfg](const Tensor<T>& g, const std::vector<bool>&) {
      return std::vector<Tensor<T>>{map2(g, sy, name, dfg)};
    });
  }
  return out;
}

// maximum/minimum: out = pick(a, b) with broadcasting; wa(a, b) / wb(a, b) are the gradient weights in {0, 0.5, 1}.
template <class T, class Pick, class WA, class WB>
Tensor<T> binary_select(const Tensor<T>& a, const Tensor<T>& b, const char* name, Pick pick, WA wa, WB wb) {
  Tensor<T> out = map2(a, b, name, pick);
  if (autograd::should_record<T>({&a, &b})) {
    Tensor<T> sa = a.detach(), sb = b.detach();
    Shape sha = a.shape(), shb = b.shape();
    autograd::record<T>(out, name, {a, b},
                        [sa, sb, sha, shb, name, wa, wb](const Tensor<T>& g, const std::vector<bool>& need) {
                          auto mul = [](T x, T y) { return x * y; };
                          Tensor<T> ga, gb;
                          if (need[0]) ga = sum_to_shape(map2(g, map2(sa, sb, name, wa), name, mul), sha);
                          if (need[1]) gb = sum_to_shape(map2(g, map2(sa, sb, name, wb), name, mul), shb);
                          return std::vector<Tensor<T>>{ga, gb};
                        });
  }
  return out;
}

}  // namespace detail

template <class T>
Tensor<T> exp(const Tensor<T>& x) {
  return detail::unary_saving_output(
      x, "exp", [](T v) { return std::exp(v); }, [](T g, T y) { return g * y; });
}

// log(0) = -inf, log(x < 0) = NaN; the gradient is g / x.
template <class T>
Tensor<T> log(const Tensor<T>& x) {
  return detail::unary_saving_input(
      x, "log", [](T v) { return std::log(v); }, [](T g, T v) { return g / v; });
}

// sqrt(x < 0) = NaN; the gradient g / (2 sqrt(x)) is +inf at 0.
template <class T>
Tensor<T> sqrt(const Tensor<T>& x) {
  return detail::unary_saving_output(
      x, "sqrt", [](T v) { return std::sqrt(v); }, [](T g, T y) { return g / (T(2) * y); });
}

// Gradient g * sgn(x): 0 at x = 0, NaN for NaN x.
template <class T>
Tensor<T> abs(const Tensor<T>& x) {
  GATEDRCCB_PROFILE("abs");
  return detail::unary_saving_input(
      x, "abs", [](T v) { return std::abs(v); },
      [](T g, T v) { return v > T(0) ? g : (v < T(0) ? -g : (v == T(0) ? T(0) : v)); });
}

template <class T>
Tensor<T> sin(const Tensor<T>& x) {
  return detail::unary_saving_input(
      x, "sin", [](T v) { return std::sin(v); }, [](T g, T v) { return g * std::cos(v); });
}

template <class T>
Tensor<T> cos(const Tensor<T>& x) {
  return detail::unary_saving_input(
      x, "cos", [](T v) { return std::cos(v); }, [](T g, T v) { return -g * std::sin(v); });
}

// x^p with a scalar exponent (std::pow semantics: a negative base with a non-integer p gives NaN). As PyTorch the
// gradient is exactly 0 for p = 0 and p * x^(p-1) otherwise; p = 2 and p = 0.5 take exact fast paths.
template <class T>
Tensor<T> pow(const Tensor<T>& x, type_identity_t<T> p) {
  if (p == T(2))
    return detail::unary_saving_input(
        x, "pow", [](T v) { return v * v; }, [](T g, T v) { return g * T(2) * v; });
  if (p == T(0.5))
    return detail::unary_saving_input(
        x, "pow", [](T v) { return std::sqrt(v); }, [](T g, T v) { return g * (T(0.5) / std::sqrt(v)); });
  return detail::unary_saving_input(
      x, "pow", [p](T v) { return std::pow(v, p); },
      [p](T g, T v) { return p == T(0) ? T(0) : g * (p * std::pow(v, p - T(1))); });
}

// min(max(x, lo), hi) as PyTorch: NaN in x stays NaN; lo > hi gives hi everywhere (no error, as PyTorch). The
// gradient passes where lo <= x <= hi (inclusive bounds, PyTorch's clamp_backward) and is 0 elsewhere.
template <class T>
Tensor<T> clamp(const Tensor<T>& x, type_identity_t<T> lo, type_identity_t<T> hi) {
  return detail::unary_saving_input(
      x, "clamp",
      [lo, hi](T v) {
        if (std::isnan(v)) return v;
        return std::min(std::max(v, lo), hi);
      },
      [lo, hi](T g, T v) { return (v >= lo && v <= hi) ? g : T(0); });
}

// max(x, lo); gradient where x >= lo (PyTorch's clamp_min).
template <class T>
Tensor<T> clamp_min(const Tensor<T>& x, type_identity_t<T> lo) {
  return detail::unary_saving_input(
      x, "clamp_min", [lo](T v) { return std::isnan(v) ? v : std::max(v, lo); },
      [lo](T g, T v) { return v >= lo ? g : T(0); });
}

// min(x, hi); gradient where x <= hi (PyTorch's clamp_max).
template <class T>
Tensor<T> clamp_max(const Tensor<T>& x, type_identity_t<T> hi) {
  return detail::unary_saving_input(
      x, "clamp_max", [hi](T v) { return std::isnan(v) ? v : std::min(v, hi); },
      [hi](T g, T v) { return v <= hi ? g : T(0); });
}

// Elementwise maximum with NumPy broadcasting; NaN in either operand gives NaN.
template <class T>
Tensor<T> maximum(const Tensor<T>& a, const Tensor<T>& b) {
  return detail::binary_select(
      a, b, "maximum",
      [](T x, T y) {
        if (std::isnan(x)) return x;
        if (std::isnan(y)) return y;
        return x > y ? x : y;
      },
      // PyTorch: where(a == b, g/2, g).masked_fill(a < b, 0), and the mirror image for b.
      [](T x, T y) { return x == y ? T(0.5) : (x < y ? T(0) : T(1)); },
      [](T x, T y) { return x == y ? T(0.5) : (x > y ? T(0) : T(1)); });
}

// Elementwise minimum with NumPy broadcasting; NaN in either operand gives NaN.
template <class T>
Tensor<T> minimum(const Tensor<T>& a, const Tensor<T>& b) {
  return detail::binary_select(
      a, b, "minimum",
      [](T x, T y) {
        if (std::isnan(x)) return x;
        if (std::isnan(y)) return y;
        return x < y ? x : y;
      },
      [](T x, T y) { return x == y ? T(0.5) : (x > y ? T(0) : T(1)); },
      [](T x, T y) { return x == y ? T(0.5) : (x < y ? T(0) : T(1)); });
}

}  // namespace gatedrccb
