#pragma once
// Comparisons gt lt ge le eq ne (tensor-tensor with NumPy broadcasting, and tensor-scalar) returning masks of 0 and 1
// in the same scalar type T; they are not differentiable (the result never requires grad). NaN compares false
// (ne: true), as IEEE and PyTorch.
// where(cond, a, b): cond non-zero (NaN included, as PyTorch's float->bool) picks a, else b; cond, a and b broadcast
// together; differentiable in a and b (each gets the cotangent where it was picked, summed back to its shape), never
// in cond.
#include "kernels.hpp"

namespace gatedrccb {

namespace detail {

// A mask from a binary predicate; map2 gives a fresh tensor without a graph node.
template <class T, class P>
Tensor<T> compare_mask(const Tensor<T>& a, const Tensor<T>& b, const char* name, P pred) {
  return map2(a, b, name, [pred](T x, T y) { return pred(x, y) ? T(1) : T(0); });
}

template <class T, class P>
Tensor<T> compare_mask_scalar(const Tensor<T>& a, T s, P pred) {
  return map(a, [pred, s](T x) { return pred(x, s) ? T(1) : T(0); });
}

// out = f(c, a, b) with NumPy broadcasting over all three operands.
template <class T, class F>
Tensor<T> map3_broadcast(const Tensor<T>& c, const Tensor<T>& a, const Tensor<T>& b, const char* op, F f) {
  Shape out_shape;
  try {
    out_shape = broadcast_shapes(broadcast_shapes(c.shape(), a.shape(), op), b.shape(), op);
  } catch (const Error&) {
    fail(op, "shapes ", c.shape(), ", ", a.shape(), " and ", b.shape(), " cannot be broadcast together");
  }
  Tensor<T> out = Tensor<T>::empty(out_shape);
  T* o = out.data();
  const int64_t n = out.numel();
  if (n == 0) return out;
  auto full = [&](const Tensor<T>& t) { return t.shape() == out_shape && t.is_contiguous(); };
  if (full(c) && full(a) && full(b)) {
    const T *pc = c.data(), *pa = a.data(), *pb = b.data();
    parallel_for(0, n, kElemGrain, [&](int64_t s, int64_t e) {
      for (int64_t i = s; i < e; ++i) o[i] = f(pc[i], pa[i], pb[i]);
    });
    return out;
  }
  const int64_t nd = int64_t(out_shape.size());  // >= 1 here: 0-dim operands are contiguous and take the path above
  const Shape sc = broadcast_strides(c, out_shape), sa = broadcast_strides(a, out_shape),
              sb = broadcast_strides(b, out_shape);
  const int64_t inner = out_shape[size_t(nd - 1)];
  const int64_t ic = sc[size_t(nd - 1)], ia = sa[size_t(nd - 1)], ib = sb[size_t(nd - 1)];
  const T *pc = c.strided_data(), *pa = a.strided_data(), *pb = b.strided_data();
  parallel_for(0, n / inner, grain_for(inner), [&](int64_t r0, int64_t r1) {
    for (int64_t r = r0; r < r1; ++r) {
      int64_t oc = 0, oa = 0, ob = 0, rem = r;
      for (int64_t d = nd - 2; d >= 0; --d) {
        const int64_t idx = rem % out_shape[size_t(d)];
        rem /= out_shape[size_t(d)];
        oc += idx * sc[size_t(d)];
        oa += idx * sa[size_t(d)];
        ob += idx * sb[size_t(d)];
      }
      T* orow = o + r * inner;
      for (int64_t i = 0; i < inner; ++i) orow[i] = f(pc[oc + i * ic], pa[oa + i * ia], pb[ob + i * ib]);
    }
  });
  return out;
}

}  // namespace detail

#define GATEDRCCB_COMPARE_OP(NAME, EXPR)                                                    \
  template <class T>                                                                        \
  Tensor<T> NAME(const Tensor<T>& a, const Tensor<T>& b) {                                  \
    return detail::compare_mask(a, b, #NAME, [](T x, T y) { return EXPR; });                \
  }                                                                                         \
  template <class T>                                                                        \
  Tensor<T> NAME(const Tensor<T>& a, type_identity_t<T> s) {                                \
    return detail::compare_mask_scalar(a, T(s), [](T x, T y) { return EXPR; });             \
  }

GATEDRCCB_COMPARE_OP(gt, x > y)
GATEDRCCB_COMPARE_OP(lt, x < y)
GATEDRCCB_COMPARE_OP(ge, x >= y)
GATEDRCCB_COMPARE_OP(le, x <= y)
GATEDRCCB_COMPARE_OP(eq, x == y)
GATEDRCCB_COMPARE_OP(ne, x != y)

#undef GATEDRCCB_COMPARE_OP

template <class T>
Tensor<T> where(const Tensor<T>& cond, const Tensor<T>& a, const Tensor<T>& b) {
  Tensor<T> out = detail::map3_broadcast(cond, a, b, "where", [](T c, T x, T y) { return c != T(0) ? x : y; });
  if (autograd::should_record<T>({&a, &b})) {
    Tensor<T> sc = cond.detach();
    Shape sha = a.shape(), shb = b.shape();
    autograd::record<T>(out, "where", {a, b}, [sc, sha, shb](const Tensor<T>& g, const std::vector<bool>& need) {
      // g has the broadcast shape, which contains cond's: map2 keeps g's shape.
      Tensor<T> ga, gb;
      if (need[0])
        ga = detail::sum_to_shape(detail::map2(g, sc, "where", [](T gv, T c) { return c != T(0) ? gv : T(0); }), sha);
      if (need[1])
        gb = detail::sum_to_shape(detail::map2(g, sc, "where", [](T gv, T c) { return c != T(0) ? T(0) : gv; }), shb);
      return std::vector<Tensor<T>>{ga, gb};
    });
  }
  return out;
}

// where with a scalar branch (PyTorch's where(cond, x, 0.0)).
template <class T>
Tensor<T> where(const Tensor<T>& cond, const Tensor<T>& a, type_identity_t<T> b) {
  return where(cond, a, Tensor<T>::scalar(b));
}
template <class T>
Tensor<T> where(const Tensor<T>& cond, type_identity_t<T> a, const Tensor<T>& b) {
  return where(cond, Tensor<T>::scalar(a), b);
}

}  // namespace gatedrccb
