#pragma once
// + - * / between tensors (NumPy broadcasting) and with scalars on either side, and unary minus.
// Gradients of broadcast operands are summed back over the broadcast dims.
#include "kernels.hpp"

namespace gatedrccb {

namespace detail {
template <class T>
using Grads = std::vector<Tensor<T>>;
}  // namespace detail

template <class T>
Tensor<T> operator+(const Tensor<T>& a, const Tensor<T>& b) {
  Tensor<T> out = detail::map2(a, b, "add", [](T x, T y) { return x + y; });
  if (autograd::should_record<T>({&a, &b})) {
    Shape sa = a.shape(), sb = b.shape();
    autograd::record<T>(out, "add", {a, b}, [sa, sb](const Tensor<T>& g, const std::vector<bool>& need) {
      return detail::Grads<T>{need[0] ? detail::sum_to_shape(g, sa) : Tensor<T>(),
                              need[1] ? detail::sum_to_shape(g, sb) : Tensor<T>()};
    });
  }
  return out;
}

template <class T>
Tensor<T> operator-(const Tensor<T>& a, const Tensor<T>& b) {
  Tensor<T> out = detail::map2(a, b, "sub", [](T x, T y) { return x - y; });
  if (autograd::should_record<T>({&a, &b})) {
    Shape sa = a.shape(), sb = b.shape();
    autograd::record<T>(out, "sub", {a, b}, [sa, sb](const Tensor<T>& g, const std::vector<bool>& need) {
      Tensor<T> gb;
      if (need[1]) gb = detail::map(detail::sum_to_shape(g, sb), [](T v) { return -v; });
      return detail::Grads<T>{need[0] ? detail::sum_to_shape(g, sa) : Tensor<T>(), gb};
    });
  }
  return out;
}

template <class T>
Tensor<T> operator*(const Tensor<T>& a, const Tensor<T>& b) {
  Tensor<T> out = detail::map2(a, b, "mul", [](T x, T y) { return x * y; });
  if (autograd::should_record<T>({&a, &b})) {
    // Keep only the operand each gradient needs.
    Tensor<T> sa = b.requires_grad() ? a.detach() : Tensor<T>();
    Tensor<T> sb = a.requires_grad() ? b.detach() : Tensor<T>();
    Shape sha = a.shape(), shb = b.shape();
    autograd::record<T>(out, "mul", {a, b}, [sa, sb, sha, shb](const Tensor<T>& g, const std::vector<bool>& need) {
      auto mul = [](T x, T y) { return x * y; };
      return detail::Grads<T>{need[0] ? detail::sum_to_shape(detail::map2(g, sb, "mul", mul), sha) : Tensor<T>(),
                              need[1] ? detail::sum_to_shape(detail::map2(g, sa, "mul", mul), shb) : Tensor<T>()};
    });
    autograd::save_versions(out, {sa, sb});
  }
  return out;
}

template <class T>
Tensor<T> operator/(const Tensor<T>& a, const Tensor<T>& b) {
  Tensor<T> out = detail::map2(a, b, "div", [](T x, T y) { return x / y; });
  if (autograd::should_record<T>({&a, &b})) {
    Tensor<T> sa = b.requires_grad() ? a.detach() : Tensor<T>();
    Tensor<T> sb = b.detach();
    Shape sha = a.shape(), shb = b.shape();
    autograd::record<T>(out, "div", {a, b}, [sa, sb, sha, shb](const Tensor<T>& g, const std::vector<bool>& need) {
      Tensor<T> ga, gb;
      if (need[0]) ga = detail::sum_to_shape(detail::map2(g, sb, "div", [](T x, T y) { return x / y; }), sha);
      if (need[1]) {
        // d(a/b)/db = -a / b^2
        Tensor<T> q = detail::map2(sa, sb, "div", [](T x, T y) { return -x / (y * y); });
        gb = detail::sum_to_shape(detail::map2(g, q, "div", [](T x, T y) { return x * y; }), shb);
      }
      return detail::Grads<T>{ga, gb};
    });
    autograd::save_versions(out, {sa, sb});
  }
  return out;
}

template <class T>
Tensor<T> operator-(const Tensor<T>& a) {
  Tensor<T> out = detail::map(a, [](T x) { return -x; });
  if (autograd::should_record<T>({&a}))
    autograd::record<T>(out, "neg", {a}, [](const Tensor<T>& g, const std::vector<bool>&) {
      return detail::Grads<T>{detail::map(g, [](T v) { return -v; })};
    });
  return out;
}

// ---- with scalars ------------------------------------------------------------------------------------------------

namespace detail {
// y = f(x) for a scalar-affine f with constant derivative `slope`.
template <class T, class F>
Tensor<T> scalar_affine(const Tensor<T>& x, const char* name, F f, T slope) {
  Tensor<T> out = map(x, f);
  if (autograd::should_record<T>({&x}))
    autograd::record<T>(out, name, {x}, [slope](const Tensor<T>& g, const std::vector<bool>&) {
      return Grads<T>{map(g, [slope](T v) { return v * slope; })};
    });
  return out;
}
}  // namespace detail

template <class T>
Tensor<T> operator+(const Tensor<T>& a, type_identity_t<T> s) {
  return detail::scalar_affine(a, "add_scalar", [s](T x) { return x + s; }, T(1));
}
template <class T>
Tensor<T> operator+(type_identity_t<T> s, const Tensor<T>& a) {
  return detail::scalar_affine(a, "add_scalar", [s](T x) { return s + x; }, T(1));
}
template <class T>
Tensor<T> operator-(const Tensor<T>& a, type_identity_t<T> s) {
  return detail::scalar_affine(a, "sub_scalar", [s](T x) { return x - s; }, T(1));
}
template <class T>
Tensor<T> operator-(type_identity_t<T> s, const Tensor<T>& a) {
  return detail::scalar_affine(a, "rsub_scalar", [s](T x) { return s - x; }, T(-1));
}
template <class T>
Tensor<T> operator*(const Tensor<T>& a, type_identity_t<T> s) {
  return detail::scalar_affine(a, "mul_scalar", [s](T x) { return x * s; }, s);
}
template <class T>
Tensor<T> operator*(type_identity_t<T> s, const Tensor<T>& a) {
  return detail::scalar_affine(a, "mul_scalar", [s](T x) { return s * x; }, s);
}
template <class T>
Tensor<T> operator/(const Tensor<T>& a, type_identity_t<T> s) {
  return detail::scalar_affine(a, "div_scalar", [s](T x) { return x / s; }, T(1) / s);
}
template <class T>
Tensor<T> operator/(type_identity_t<T> s, const Tensor<T>& a) {
  Tensor<T> out = detail::map(a, [s](T x) { return s / x; });
  if (autograd::should_record<T>({&a})) {
    Tensor<T> sa = a.detach();
    autograd::record<T>(out, "rdiv_scalar", {a}, [sa, s](const Tensor<T>& g, const std::vector<bool>&) {
      return detail::Grads<T>{detail::map2(g, sa, "rdiv_scalar", [s](T gv, T x) { return -gv * s / (x * x); })};
    });
  }
  return out;
}

}  // namespace gatedrccb
