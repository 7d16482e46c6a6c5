#pragma once
// Reductions: sum, mean, amax over all elements, one dim or several dims (keepdim), and norm (L2 of all elements).
// Sums accumulate in double for float (acc_t) and are deterministic: a full sum cuts the data into fixed blocks of
// kSumBlock elements (boundaries from the size only), sums each block with a fixed lane order, and adds the block
// partials in block order; a reduction over dims uses reduce_dims_fast (reduce_kernels.hpp), whose order of
// operations per output depends only on the shape.
// Deviation from PyTorch (docs/API.md): an empty dims list throws instead of reducing everything. (A braced `{}` as the
// dims argument selects the one-dim overload with dim 0, as C++ overload rules go: pass std::vector<int64_t>{}.)
#include <cmath>
#include <limits>
#include <vector>

#include "reduce_kernels.hpp"
#include "shape_ops.hpp"

namespace gatedrccb {

namespace detail {

constexpr int64_t kSumBlock = 8192;  // elements per partial of a full reduction

// sum of f(p[i]) for i < n in acc_t<T>, deterministic for any thread count.
template <class T, class F>
acc_t<T> blocked_sum(const T* p, int64_t n, F f) {
  using A = acc_t<T>;
  const int64_t nb = num_blocks(0, n, kSumBlock);
  if (nb == 0) return A(0);
  auto block = [&](int64_t a, int64_t b) {
    // 8 independent lanes (vectorisable), combined in a fixed order.
    A lane[8] = {0, 0, 0, 0, 0, 0, 0, 0};
    int64_t i = a;
    for (; i + 8 <= b; i += 8)
      for (int k = 0; k < 8; ++k) lane[k] += A(f(p[i + k]));
    for (; i < b; ++i) lane[0] += A(f(p[i]));
    return ((lane[0] + lane[1]) + (lane[2] + lane[3])) + ((lane[4] + lane[5]) + (lane[6] + lane[7]));
  };
  if (nb == 1) return block(0, n);
  std::vector<A> part(static_cast<size_t>(nb));
  parallel_for(0, nb, 1, [&](int64_t b0, int64_t b1) {
    for (int64_t b = b0; b < b1; ++b) part[size_t(b)] = block(b * kSumBlock, std::min(n, (b + 1) * kSumBlock));
  });
  A s = 0;
  for (auto v : part) s += v;
  return s;
}

// Reduced-dim flags for `dims` (each wrapped, no repeats); throws naming `op` on an empty list or a bad dim.
inline std::vector<bool> reduce_flags(const Shape& sh, const std::vector<int64_t>& dims, const char* op) {
  if (dims.empty())
    fail(op, "empty dims list for a tensor of shape ", sh, " (deviation from PyTorch: call ", op,
         "(x) to reduce every element)");
  const int64_t nd = int64_t(sh.size());
  std::vector<bool> red(size_t(nd), false);
  std::vector<bool> seen(size_t(std::max<int64_t>(nd, 1)), false);
  for (auto dim : dims) {
    const int64_t d = wrap_dim(dim, nd, op, sh);
    if (seen[size_t(d)]) fail(op, "dim ", dim, " repeats in ", Shape(dims), " for shape ", sh);
    seen[size_t(d)] = true;
    if (nd > 0) red[size_t(d)] = true;
  }
  return red;
}

inline Shape reduced_shape(const Shape& sh, const std::vector<bool>& red, bool keepdim) {
  Shape out;
  for (size_t d = 0; d < sh.size(); ++d) {
    if (!red[d])
      out.push_back(sh[d]);
    else if (keepdim)
      out.push_back(1);
  }
  return out;
}

inline int64_t reduced_count(const Shape& sh, const std::vector<bool>& red) {
  int64_t n = 1;
  for (size_t d = 0; d < sh.size(); ++d)
    if (red[d]) n *= sh[d];
  return n;
}

// g (the reduced shape, with or without keepdim) materialised as a contiguous tensor of `full` shape.
template <class T>
Tensor<T> broadcast_back(const Tensor<T>& g, const Shape& full, const std::vector<bool>& red) {
  Tensor<T> gk = reshape(g, reduced_shape(full, red, true));
  return expand(gk, full).detached_contiguous();
}

// Sums (or means: divided by the count in the accumulator's precision) over the flagged dims, keepdim-shaped.
template <class T>
Tensor<T> sum_dims(const Tensor<T>& x, const std::vector<bool>& red, bool mean) {
  using A = acc_t<T>;
  return reduce_dims_fast(
      x, red, A(0), [](A a, T v) { return a + A(v); }, [](A a, A b) { return a + b; },
      [mean](A a, int64_t n) { return T(mean ? a / A(n) : a); });
}

template <class T>
Tensor<T> full_sum(const Tensor<T>& x, const char* name, bool mean) {
  Tensor<T> c = x.detached_contiguous();
  const int64_t n = c.numel();
  acc_t<T> s = blocked_sum(c.data(), n, [](T v) { return v; });
  if (mean) s /= acc_t<T>(n);  // 0/0 = NaN for an empty tensor, as PyTorch
  Tensor<T> out = Tensor<T>::scalar(T(s));
  if (autograd::should_record<T>({&x})) {
    Shape in = x.shape();
    const T scale = mean ? T(1) / T(n) : T(1);
    autograd::record<T>(out, name, {x}, [in, scale](const Tensor<T>& g, const std::vector<bool>&) {
      return std::vector<Tensor<T>>{Tensor<T>::full(in, g.item() * scale)};
    });
  }
  return out;
}

template <class T>
Tensor<T> sum_impl(const Tensor<T>& x, const std::vector<bool>& red, bool keepdim, const char* name, bool mean) {
  const Shape& sh = x.shape();
  const int64_t cnt = reduced_count(sh, red);
  const T scale = mean ? T(1) / T(cnt) : T(1);
  Tensor<T> r = sum_dims(x, red, mean);
  Tensor<T> out = Tensor<T>::make_view(r, reduced_shape(sh, red, keepdim),
                                       contiguous_strides(reduced_shape(sh, red, keepdim)), 0);
  if (mean && cnt == 0) std::fill_n(out.data(), out.numel(), std::numeric_limits<T>::quiet_NaN());
  if (autograd::should_record<T>({&x})) {
    Shape in = sh;
    autograd::record<T>(out, name, {x}, [in, red, scale](const Tensor<T>& g, const std::vector<bool>&) {
      Tensor<T> gx = broadcast_back(g, in, red);  // may share g's storage: scale out of place
      if (scale != T(1)) gx = map(gx, [scale](T v) { return v * scale; });
      return std::vector<Tensor<T>>{gx};
    });
  }
  return out;
}

template <class T>
Tensor<T> amax_impl(const Tensor<T>& x, const std::vector<bool>& red, bool keepdim) {
  const Shape& sh = x.shape();
  for (size_t d = 0; d < sh.size(); ++d)
    if (red[d] && sh[d] == 0)
      fail("amax", "cannot reduce dim ", d, " of size 0 (shape ", sh, "): the maximum of nothing is undefined");
  // NaN wins, as in PyTorch.
  auto pick = [](T a, T v) { return (v > a || std::isnan(v)) && !std::isnan(a) ? v : a; };
  Tensor<T> r = reduce_dims_fast(x, red, -std::numeric_limits<T>::infinity(), pick, pick, [](T a, int64_t) { return a; });
  const Shape os = reduced_shape(sh, red, keepdim);
  Tensor<T> out = Tensor<T>::make_view(r, os, contiguous_strides(os), 0);
  if (autograd::should_record<T>({&x})) {
    Tensor<T> xs = x.detach(), rk = r;  // rk: the keepdim-shaped maxima
    autograd::record<T>(out, "amax", {x}, [xs, rk, red](const Tensor<T>& g, const std::vector<bool>&) {
      // The gradient is split evenly among the elements equal to the maximum (PyTorch's amax rule).
      Tensor<T> mask = map2(xs, rk, "amax", [](T v, T m) { return v == m ? T(1) : T(0); });
      Tensor<T> cnt = sum_dims(mask, red, false);
      Tensor<T> share = map2(reshape(g, rk.shape()), cnt, "amax", [](T gv, T c) { return gv / c; });
      return std::vector<Tensor<T>>{map2(mask, share, "amax", [](T m, T s) { return m * s; })};
    });
  }
  return out;
}

}  // namespace detail

// Sum of every element: a 0-dim tensor.
template <class T>
Tensor<T> sum(const Tensor<T>& x) {
  GATEDRCCB_PROFILE("sum");
  return detail::full_sum(x, "sum", false);
}
// Mean of every element: a 0-dim tensor (NaN for an empty tensor).
template <class T>
Tensor<T> mean(const Tensor<T>& x) {
  GATEDRCCB_PROFILE("mean");
  return detail::full_sum(x, "mean", true);
}

template <class T>
Tensor<T> sum(const Tensor<T>& x, const std::vector<int64_t>& dims, bool keepdim = false) {
  GATEDRCCB_PROFILE("sum");
  return detail::sum_impl(x, detail::reduce_flags(x.shape(), dims, "sum"), keepdim, "sum", false);
}
template <class T>
Tensor<T> sum(const Tensor<T>& x, int64_t dim, bool keepdim = false) {
  return sum(x, std::vector<int64_t>{dim}, keepdim);
}
template <class T>
Tensor<T> mean(const Tensor<T>& x, const std::vector<int64_t>& dims, bool keepdim = false) {
  GATEDRCCB_PROFILE("mean");
  return detail::sum_impl(x, detail::reduce_flags(x.shape(), dims, "mean"), keepdim, "mean", true);
}
template <class T>
Tensor<T> mean(const Tensor<T>& x, int64_t dim, bool keepdim = false) {
  return mean(x, std::vector<int64_t>{dim}, keepdim);
}

// Maximum over dims; ties share the gradient evenly.
template <class T>
Tensor<T> amax(const Tensor<T>& x, const std::vector<int64_t>& dims, bool keepdim = false) {
  return detail::amax_impl(x, detail::reduce_flags(x.shape(), dims, "amax"), keepdim);
}
template <class T>
Tensor<T> amax(const Tensor<T>& x, int64_t dim, bool keepdim = false) {
  return amax(x, std::vector<int64_t>{dim}, keepdim);
}
// Maximum of every element: a 0-dim tensor.
template <class T>
Tensor<T> amax(const Tensor<T>& x) {
  return detail::amax_impl(x, std::vector<bool>(size_t(x.dim()), true), false);
}

// L2 norm of every element, sqrt(sum x²): a 0-dim tensor. Its gradient x / norm is 0 where the norm is 0 (PyTorch).
template <class T>
Tensor<T> norm(const Tensor<T>& x) {
  Tensor<T> c = x.detached_contiguous();
  const T nv = T(std::sqrt(detail::blocked_sum(c.data(), c.numel(), [](T v) { return detail::acc_t<T>(v) * v; })));
  Tensor<T> out = Tensor<T>::scalar(nv);
  if (autograd::should_record<T>({&x})) {
    Tensor<T> xs = x.detach();
    autograd::record<T>(out, "norm", {x}, [xs, nv](const Tensor<T>& g, const std::vector<bool>&) {
      const T k = nv == T(0) ? T(0) : g.item() / nv;
      return std::vector<Tensor<T>>{detail::map(xs, [k](T v) { return v * k; })};
    });
  }
  return out;
}

}  // namespace gatedrccb
