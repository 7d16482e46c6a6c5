#pragma once
// Internal elementwise and reduction kernels shared by the functional ops (no autograd here): map over one
// tensor, map over two with NumPy broadcasting, and reduction over a set of dims. Work is split with
// parallel_for into blocks that depend only on the sizes; every output element is computed by one block in a fixed
// order, so results are the same for any thread count.
#include <vector>

#include "../core/profiler.hpp"
#include "../core/tensor.hpp"

namespace gatedrccb {
namespace detail {

constexpr int64_t kElemGrain = 16384;  // elements per block of a cheap elementwise kernel

// out[i] = f(x[i]) over any layout of x; out is a new contiguous tensor of x's shape.
template <class T, class F>
Tensor<T> map(const Tensor<T>& x, F f) {
  Tensor<T> out = Tensor<T>::empty(x.shape());
  T* o = out.data();
  if (x.is_contiguous()) {
    const T* p = x.data();
    parallel_for(0, out.numel(), kElemGrain, [&](int64_t a, int64_t b) {
      for (int64_t i = a; i < b; ++i) o[i] = f(p[i]);
    });
  } else {
    const T* p = x.strided_data();
    for_each_offset(x, [&](int64_t off, int64_t i) { o[i] = f(p[off]); });
  }
  return out;
}

// Strides of `t` seen as a tensor of the (broadcast) shape `out`: 0 along dims it is broadcast over.
template <class T>
Shape broadcast_strides(const Tensor<T>& t, const Shape& out) {
  const size_t nd = out.size(), td = size_t(t.dim());
  Shape st(nd, 0);
  for (size_t i = 0; i < td; ++i) {
    const size_t o = nd - td + i;
    st[o] = t.shape()[i] == 1 ? 0 : t.strides()[i];
  }
  return st;
}

// out = f(a, b) with NumPy broadcasting.
template <class T, class F>
Tensor<T> map2(const Tensor<T>& a, const Tensor<T>& b, const char* op, F f) {
  GATEDRCCB_PROFILE(op);
  const Shape out_shape = broadcast_shapes(a.shape(), b.shape(), op);
  Tensor<T> out = Tensor<T>::empty(out_shape);
  T* o = out.data();
  const int64_t n = out.numel();
  if (n == 0) return out;
  const bool a_full = a.shape() == out_shape && a.is_contiguous();
  const bool b_full = b.shape() == out_shape && b.is_contiguous();
  if (a_full && b_full) {
    const T* pa = a.data();
    const T* pb = b.data();
    parallel_for(0, n, kElemGrain, [&](int64_t s, int64_t e) {
      for (int64_t i = s; i < e; ++i) o[i] = f(pa[i], pb[i]);
    });
    return out;
  }
  if (a_full && b.numel() == 1) {
    const T* pa = a.data();
    const T vb = b.item();
    parallel_for(0, n, kElemGrain, [&](int64_t s, int64_t e) {
      for (int64_t i = s; i < e; ++i) o[i] = f(pa[i], vb);
    });
    return out;
  }
  if (b_full && a.numel() == 1) {
    const T va = a.item();
    const T* pb = b.data();
    parallel_for(0, n, kElemGrain, [&](int64_t s, int64_t e) {
      for (int64_t i = s; i < e; ++i) o[i] = f(va, pb[i]);
    });
    return out;
  }
  const Shape sa = broadcast_strides(a, out_shape), sb = broadcast_strides(b, out_shape);
  const int64_t nd = int64_t(out_shape.size());
  const int64_t inner = out_shape[size_t(nd - 1)];
  const int64_t ia = sa[size_t(nd - 1)], ib = sb[size_t(nd - 1)];
  const T* pa = a.strided_data();
  const T* pb = b.strided_data();
  parallel_for(0, n / inner, grain_for(inner), [&](int64_t r0, int64_t r1) {
    for (int64_t r = r0; r < r1; ++r) {
      int64_t oa = 0, ob = 0, rem = r;
      for (int64_t d = nd - 2; d >= 0; --d) {
        const int64_t idx = rem % out_shape[size_t(d)];
        rem /= out_shape[size_t(d)];
        oa += idx * sa[size_t(d)];
        ob += idx * sb[size_t(d)];
      }
      T* orow = o + r * inner;
      for (int64_t i = 0; i < inner; ++i) orow[i] = f(pa[oa + i * ia], pb[ob + i * ib]);
    }
  });
  return out;
}

// Accumulator type of sums: double for float (accurate and still deterministic), T otherwise.
template <class T>
using acc_t = std::conditional_t<std::is_same_v<T, float>, double, T>;

// Reduces x over the dims with reduce[d] == true. The result has x's shape with those dims set to 1 (keepdim
// form). For each output element the reduced elements are visited in row-major order:
//   acc = init; acc = step(acc, x) for each; out = finish(acc, count).
template <class T, class Acc, class Step, class Finish>
Tensor<T> reduce_dims(const Tensor<T>& x, const std::vector<bool>& reduce, Acc init, Step step, Finish finish) {
  const Shape& sh = x.shape();
  const Shape& st = x.strides();
  const int64_t nd = int64_t(sh.size());
  Shape out_shape = sh;
  Shape kept_sizes, kept_strides, red_sizes, red_strides;
  for (int64_t d = 0; d < nd; ++d) {
    if (reduce[size_t(d)]) {
      out_shape[size_t(d)] = 1;
      if (sh[size_t(d)] != 1) {
        red_sizes.push_back(sh[size_t(d)]);
        red_strides.push_back(st[size_t(d)]);
      }
    } else {
      kept_sizes.push_back(sh[size_t(d)]);
      kept_strides.push_back(st[size_t(d)]);
    }
  }
  Tensor<T> out = Tensor<T>::empty(out_shape);
  T* o = out.data();
  const T* p = x.strided_data();
  const int64_t nout = out.numel();
  const int64_t nred = shape_numel(red_sizes);
  if (nout == 0) return out;
  const int64_t nr = int64_t(red_sizes.size());
  const int64_t inner = nr ? red_sizes[size_t(nr - 1)] : 1;
  const int64_t istride = nr ? red_strides[size_t(nr - 1)] : 0;
  const int64_t outer = nr ? (inner ? nred / inner : 0) : 1;  // a size-0 reduced dim: no element to visit
  const int64_t nk = int64_t(kept_sizes.size());
  parallel_for(0, nout, grain_for(std::max<int64_t>(nred, 1)), [&](int64_t j0, int64_t j1) {
    for (int64_t j = j0; j < j1; ++j) {
      int64_t base = 0, rem = j;
      for (int64_t d = nk - 1; d >= 0; --d) {
        base += (rem % kept_sizes[size_t(d)]) * kept_strides[size_t(d)];
        rem /= kept_sizes[size_t(d)];
      }
      Acc acc = init;
      for (int64_t r = 0; r < outer; ++r) {
        int64_t off = base, rr = r;
        for (int64_t d = nr - 2; d >= 0; --d) {
          off += (rr % red_sizes[size_t(d)]) * red_strides[size_t(d)];
          rr /= red_sizes[size_t(d)];
        }
        for (int64_t i = 0; i < inner; ++i) acc = step(acc, p[off + i * istride]);
      }
      o[j] = finish(acc, nred);
    }
  });
  return out;
}

// Sum of a gradient over the dims it was broadcast along, back to `shape` (which broadcasts to g's shape).
template <class T>
Tensor<T> sum_to_shape(const Tensor<T>& g, const Shape& shape) {
  if (g.shape() == shape) return g;
  const int64_t nd = g.dim(), sd = int64_t(shape.size());
  std::vector<bool> red(size_t(nd), false);
  for (int64_t d = 0; d < nd; ++d) {
    const int64_t s = d < nd - sd ? 1 : shape[size_t(d - (nd - sd))];
    red[size_t(d)] = s == 1 && g.shape()[size_t(d)] != 1;
    if (d < nd - sd) red[size_t(d)] = true;
  }
  Tensor<T> r = reduce_dims(g, red, acc_t<T>(0), [](acc_t<T> a, T v) { return a + v; },
                            [](acc_t<T> a, int64_t) { return T(a); });
  // Drop the leading dims that `shape` does not have: a view of contiguous data.
  return Tensor<T>::make_view(r, shape, contiguous_strides(shape), r.offset());
}

}  // namespace detail
}  // namespace gatedrccb
