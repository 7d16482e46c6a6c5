#pragma once
// Activations with PyTorch 1.13's exact forward formulas and backward kernels. Gradients at the kinks, as PyTorch:
//   relu'(0) = 0 (threshold_backward passes where x > 0)
//   leaky_relu'(0) = slope (passes unscaled only where x > 0)
//   elu'(0) = alpha (the x <= 0 branch: alpha * exp(x))
//   hardswish'(-3) = -0.5, hardswish'(3) = 1.5 (the middle branch x/3 + 1/2 covers -3 <= x <= 3)
//   softplus switches to the identity (gradient 1) where beta * x > threshold
#include <cmath>

#include "unary.hpp"

namespace gatedrccb {

template <class T>
Tensor<T> relu(const Tensor<T>& x) {
  GATEDRCCB_PROFILE("relu");
  return detail::unary_saving_output(
      x, "relu", [](T v) { return std::isnan(v) ? v : (v > T(0) ? v : T(0)); },
      [](T g, T y) { return y > T(0) ? g : T(0); });
}

template <class T>
Tensor<T> leaky_relu(const Tensor<T>& x, type_identity_t<T> slope = T(0.01)) {
  return detail::unary_saving_input(
      x, "leaky_relu", [slope](T v) { return v > T(0) ? v : v * slope; },
      [slope](T g, T v) { return v > T(0) ? g : g * slope; });
}

// 1 / (1 + exp(-x)); the gradient g * y * (1 - y).
template <class T>
Tensor<T> sigmoid(const Tensor<T>& x) {
  GATEDRCCB_PROFILE("sigmoid");
  return detail::unary_saving_output(
      x, "sigmoid", [](T v) { return T(1) / (T(1) + std::exp(-v)); },
      [](T g, T y) { return g * (T(1) - y) * y; });
}

// The gradient g * (1 - y^2).
template <class T>
Tensor<T> tanh(const Tensor<T>& x) {
  GATEDRCCB_PROFILE("tanh");
  return detail::unary_saving_output(
      x, "tanh", [](T v) { return std::tanh(v); }, [](T g, T y) { return g * (T(1) - y * y); });
}

// x for x > 0, alpha * (exp(x) - 1) otherwise.
template <class T>
Tensor<T> elu(const Tensor<T>& x, type_identity_t<T> alpha = T(1)) {
  GATEDRCCB_PROFILE("elu");
  return detail::unary_saving_input(
      x, "elu", [alpha](T v) { return v > T(0) ? v : alpha * std::expm1(v); },
      [alpha](T g, T v) { return v <= T(0) ? g * alpha * std::exp(v) : g; });
}

// The exact (erf) form: x * Phi(x) = 0.5 x (1 + erf(x / sqrt 2)); gradient Phi(x) + x * phi(x).
template <class T>
Tensor<T> gelu(const Tensor<T>& x) {
  GATEDRCCB_PROFILE("gelu");
  return detail::unary_saving_input(
      x, "gelu", [](T v) { return T(0.5) * v * (T(1) + std::erf(v * T(M_SQRT1_2))); },
      [](T g, T v) {
        const T cdf = T(0.5) * (T(1) + std::erf(v * T(M_SQRT1_2)));
        const T pdf = T(0.5 * M_2_SQRTPI * M_SQRT1_2) * std::exp(T(-0.5) * v * v);
        return g * (cdf + v * pdf);
      });
}

// x * relu6(x + 3) / 6.
template <class T>
Tensor<T> hardswish(const Tensor<T>& x) {
  return detail::unary_saving_input(
      x, "hardswish", [](T v) { return v * std::min(std::max(v + T(3), T(0)), T(6)) / T(6); },
      [](T g, T v) {
        if (v < T(-3)) return T(0);
        if (v <= T(3)) return g * (v / T(3) + T(0.5));
        return g;
      });
}

// log(1 + exp(beta x)) / beta, the identity where beta x > threshold (PyTorch's defaults beta = 1, threshold = 20).
template <class T>
Tensor<T> softplus(const Tensor<T>& x, type_identity_t<T> beta = T(1), type_identity_t<T> threshold = T(20)) {
  return detail::unary_saving_input(
      x, "softplus",
      [beta, threshold](T v) { return v * beta > threshold ? v : std::log1p(std::exp(v * beta)) / beta; },
      [beta, threshold](T g, T v) {
        if (v * beta > threshold) return g;
        const T z = std::exp(v * beta);
        return g * z / (z + T(1));
      });
}

}  // namespace gatedrccb
