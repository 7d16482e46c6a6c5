#pragma once
// Shape ops: reshape, flatten, permute, transpose, narrow, expand, unsqueeze, squeeze (views that share the input's
// storage where the layout allows: reshape/flatten of contiguous data, and always for the others), and cat, stack,
// split, chunk. All differentiable. A view's backward maps the gradient back onto the input's shape (expand sums it
// over the expanded dims, narrow scatters it into zeros). Gradients are returned contiguous, so the backward of the
// op that produced the input never sees an odd layout it did not ask for.
#include <initializer_list>
#include <vector>

#include "kernels.hpp"
#include "reduce_kernels.hpp"

namespace gatedrccb {

namespace detail {

// `shape` with one -1 resolved against numel(in); throws naming `op` when the element counts cannot match.
inline Shape infer_reshape(const Shape& in, const Shape& shape, const char* op) {
  Shape s = shape;
  int64_t neg = -1, known = 1;
  for (size_t i = 0; i < s.size(); ++i) {
    if (s[i] == -1) {
      if (neg >= 0) fail(op, "only one dim may be -1, got shape ", shape, " for input ", in);
      neg = int64_t(i);
    } else if (s[i] < 0) {
      fail(op, "invalid size ", s[i], " in shape ", shape, " for input ", in);
    } else {
      known *= s[i];
    }
  }
  const int64_t n = shape_numel(in);
  if (neg >= 0) {
    if (known == 0 || n % known != 0)
      fail(op, "shape ", shape, " is invalid for an input of shape ", in, " (", n, " elements)");
    s[size_t(neg)] = n / known;
  } else if (known != n) {
    fail(op, "shape ", shape, " (", known, " elements) is invalid for an input of shape ", in, " (", n, " elements)");
  }
  return s;
}

// Writes src (same shape as the view dst, any layout) into dst's elements; dst must not overlap itself.
template <class T>
void copy_into(const Tensor<T>& dst, const Tensor<T>& src) {
  Tensor<T> c = src.detached_contiguous();
  const T* s = c.data();
  T* d = dst.strided_data();
  for_each_offset(dst, [&](int64_t off, int64_t i) { d[off] = s[i]; });
}

template <class T>
Tensor<T> reshape_impl(const Tensor<T>& x, const Shape& shape, const char* name) {
  const Shape s = infer_reshape(x.shape(), shape, name);
  // A contiguous tensor (size-1 dims may have any stride) has element i at offset + i: a view suffices.
  Tensor<T> base = x.is_contiguous() ? x : x.detached_contiguous();
  Tensor<T> out = Tensor<T>::make_view(base, s, contiguous_strides(s), base.offset());
  if (autograd::should_record<T>({&x})) {
    Shape in = x.shape();
    autograd::record<T>(out, name, {x}, [in, name](const Tensor<T>& g, const std::vector<bool>&) {
      return std::vector<Tensor<T>>{reshape_impl(g, in, name)};
    });
  }
  return out;
}

// Records a view op whose gradient is `back(g)`; out is already built.
template <class T, class Back>
Tensor<T> record_view(Tensor<T> out, const Tensor<T>& x, const char* name, Back back) {
  if (autograd::should_record<T>({&x}))
    autograd::record<T>(out, name, {x}, [back](const Tensor<T>& g, const std::vector<bool>&) {
      return std::vector<Tensor<T>>{back(g)};
    });
  return out;
}

}  // namespace detail

// x with a new shape of the same element count (one dim may be -1). A view when x is contiguous, else a copy.
template <class T>
Tensor<T> reshape(const Tensor<T>& x, const Shape& shape) {
  GATEDRCCB_PROFILE("reshape");
  return detail::reshape_impl(x, shape, "reshape");
}

// Dims start_dim..end_dim merged into one; a 0-dim tensor becomes shape [1] (as PyTorch).
template <class T>
Tensor<T> flatten(const Tensor<T>& x, int64_t start_dim = 0, int64_t end_dim = -1) {
  const Shape& sh = x.shape();
  const int64_t nd = x.dim();
  if (nd == 0) {
    wrap_dim(start_dim, nd, "flatten", sh);
    wrap_dim(end_dim, nd, "flatten", sh);
    return detail::reshape_impl(x, Shape{1}, "flatten");
  }
  const int64_t s = wrap_dim(start_dim, nd, "flatten", sh), e = wrap_dim(end_dim, nd, "flatten", sh);
  if (s > e) fail("flatten", "start_dim ", start_dim, " comes after end_dim ", end_dim, " for shape ", sh);
  Shape out(sh.begin(), sh.begin() + s);
  int64_t m = 1;
  for (int64_t d = s; d <= e; ++d) m *= sh[size_t(d)];
  out.push_back(m);
  out.insert(out.end(), sh.begin() + e + 1, sh.end());
  return detail::reshape_impl(x, out, "flatten");
}

// Dims reordered: out.shape[i] = x.shape[dims[i]]. A view.
template <class T>
Tensor<T> permute(const Tensor<T>& x, const std::vector<int64_t>& dims) {
  GATEDRCCB_PROFILE("permute");
  const Shape& sh = x.shape();
  const int64_t nd = x.dim();
  if (int64_t(dims.size()) != nd)
    fail("permute", "got ", dims.size(), " dims ", Shape(dims), " for a tensor of shape ", sh, " (", nd, " dims)");
  const size_t n = static_cast<size_t>(nd);
  Shape p(n), shape(n), strides(n), inv(n);
  std::vector<bool> seen(size_t(nd), false);
  for (int64_t i = 0; i < nd; ++i) {
    const int64_t d = wrap_dim(dims[size_t(i)], nd, "permute", sh);
    if (seen[size_t(d)]) fail("permute", "dim ", dims[size_t(i)], " repeats in ", Shape(dims), " for shape ", sh);
    seen[size_t(d)] = true;
    p[size_t(i)] = d;
    inv[size_t(d)] = i;
    shape[size_t(i)] = sh[size_t(d)];
    strides[size_t(i)] = x.strides()[size_t(d)];
  }
  Tensor<T> out = Tensor<T>::make_view(x, shape, strides, x.offset());
  return detail::record_view(out, x, "permute", [inv](const Tensor<T>& g) {
    return permute(g, inv).detached_contiguous();
  });
}

// Dims d0 and d1 swapped. A view.
template <class T>
Tensor<T> transpose(const Tensor<T>& x, int64_t dim0, int64_t dim1) {
  const int64_t nd = x.dim();
  const int64_t a = wrap_dim(dim0, nd, "transpose", x.shape()), b = wrap_dim(dim1, nd, "transpose", x.shape());
  if (nd == 0) return permute(x, {});
  std::vector<int64_t> p(static_cast<size_t>(nd));
  for (int64_t i = 0; i < nd; ++i) p[size_t(i)] = i;
  std::swap(p[size_t(a)], p[size_t(b)]);
  return permute(x, p);
}

// Elements start..start+length-1 along dim (start may be negative, counted from the end). A view.
template <class T>
Tensor<T> narrow(const Tensor<T>& x, int64_t dim, int64_t start, int64_t length) {
  GATEDRCCB_PROFILE("narrow");
  const Shape& sh = x.shape();
  if (x.dim() == 0) fail("narrow", "cannot narrow a 0-dim tensor (shape ", sh, ")");
  const int64_t d = wrap_dim(dim, x.dim(), "narrow", sh);
  const int64_t n = sh[size_t(d)];
  if (start < -n || start > n)
    fail("narrow", "start ", start, " is out of range for dim ", dim, " of size ", n, " (shape ", sh, ")");
  if (start < 0) start += n;
  if (length < 0 || start + length > n)
    fail("narrow", "start ", start, " + length ", length, " exceeds dim ", dim, " of size ", n, " (shape ", sh, ")");
  Shape shape = sh;
  shape[size_t(d)] = length;
  Tensor<T> out = Tensor<T>::make_view(x, shape, x.strides(), x.offset() + start * x.strides()[size_t(d)]);
  Shape in = sh;
  return detail::record_view(out, x, "narrow", [in, d, start, length](const Tensor<T>& g) {
    Tensor<T> gx = Tensor<T>::zeros(in);
    detail::copy_into(narrow(gx, d, start, length), g);
    return gx;
  });
}

// x broadcast to `shape` (new leading dims allowed; -1 keeps a dim; only size-1 dims grow). A view with stride 0
// along the grown dims; its gradient is summed back over them.
template <class T>
Tensor<T> expand(const Tensor<T>& x, const Shape& shape) {
  const Shape& sh = x.shape();
  const int64_t nd = x.dim(), nn = int64_t(shape.size());
  if (nn < nd) fail("expand", "target shape ", shape, " has fewer dims than the input ", sh);
  Shape out_shape(static_cast<size_t>(nn)), strides(static_cast<size_t>(nn));
  for (int64_t i = 0; i < nn; ++i) {
    const int64_t j = i - (nn - nd);  // matching input dim, < 0 for a new leading dim
    int64_t s = shape[size_t(i)];
    if (j < 0) {
      if (s < 0) fail("expand", "size ", s, " is not allowed for the new leading dim ", i, " in ", shape, " (input ", sh, ")");
      out_shape[size_t(i)] = s;
      strides[size_t(i)] = 0;
      continue;
    }
    const int64_t have = sh[size_t(j)];
    if (s == -1) s = have;
    if (s < 0) fail("expand", "invalid size ", s, " in target shape ", shape, " (input ", sh, ")");
    if (have == s) {
      strides[size_t(i)] = x.strides()[size_t(j)];
    } else if (have == 1) {
      strides[size_t(i)] = 0;
    } else {
      fail("expand", "cannot expand shape ", sh, " to ", shape, ": dim ", j, " has size ", have, ", not 1");
    }
    out_shape[size_t(i)] = s;
  }
  Tensor<T> out = Tensor<T>::make_view(x, out_shape, strides, x.offset());
  // The gradient is summed over the new leading dims and the grown ones.
  std::vector<bool> grown(static_cast<size_t>(nn), false);
  bool any = false;
  for (int64_t i = 0; i < nn; ++i) {
    const int64_t j = i - (nn - nd);
    grown[size_t(i)] = j < 0 || sh[size_t(j)] != out_shape[size_t(i)];
    any = any || grown[size_t(i)];
  }
  Shape in = sh;
  return detail::record_view(out, x, "expand", [in, grown, any](const Tensor<T>& g) {
    if (!any) return g.detached_contiguous();
    using A = detail::acc_t<T>;
    Tensor<T> r = detail::reduce_dims_fast(
        g, grown, A(0), [](A a, T v) { return a + A(v); }, [](A a, A b) { return a + b; },
        [](A a, int64_t) { return T(a); });
    return Tensor<T>::make_view(r, in, contiguous_strides(in), 0);
  });
}

// A size-1 dim inserted at `dim` (in [-(ndim+1), ndim]). A view.
template <class T>
Tensor<T> unsqueeze(const Tensor<T>& x, int64_t dim) {
  const int64_t nd = x.dim();
  const int64_t d = wrap_dim(dim, nd + 1, "unsqueeze", x.shape());
  Shape shape = x.shape(), strides = x.strides();
  const int64_t st = d < nd ? shape[size_t(d)] * strides[size_t(d)] : 1;
  shape.insert(shape.begin() + d, 1);
  strides.insert(strides.begin() + d, st);
  Tensor<T> out = Tensor<T>::make_view(x, shape, strides, x.offset());
  Shape in = x.shape();
  return detail::record_view(out, x, "unsqueeze", [in](const Tensor<T>& g) { return reshape(g, in); });
}

// Dim `dim` removed if its size is 1 (otherwise the same shape, as PyTorch). A view.
template <class T>
Tensor<T> squeeze(const Tensor<T>& x, int64_t dim) {
  const int64_t nd = x.dim();
  const int64_t d = wrap_dim(dim, nd, "squeeze", x.shape());
  Shape shape = x.shape(), strides = x.strides();
  if (nd > 0 && shape[size_t(d)] == 1) {
    shape.erase(shape.begin() + d);
    strides.erase(strides.begin() + d);
  }
  Tensor<T> out = Tensor<T>::make_view(x, shape, strides, x.offset());
  Shape in = x.shape();
  return detail::record_view(out, x, "squeeze", [in](const Tensor<T>& g) { return reshape(g, in); });
}

// Every size-1 dim removed. A view.
template <class T>
Tensor<T> squeeze(const Tensor<T>& x) {
  Shape shape, strides;
  for (int64_t d = 0; d < x.dim(); ++d)
    if (x.shape()[size_t(d)] != 1) {
      shape.push_back(x.shape()[size_t(d)]);
      strides.push_back(x.strides()[size_t(d)]);
    }
  Tensor<T> out = Tensor<T>::make_view(x, shape, strides, x.offset());
  Shape in = x.shape();
  return detail::record_view(out, x, "squeeze", [in](const Tensor<T>& g) { return reshape(g, in); });
}

// ---- cat / stack / split / chunk ---------------------------------------------------------------------------------

// Tensors joined along an existing dim; all other sizes must match. A new contiguous tensor.
template <class T>
Tensor<T> cat(const std::vector<Tensor<T>>& xs, int64_t dim = 0) {
  GATEDRCCB_PROFILE("cat");
  if (xs.empty()) fail("cat", "needs at least one tensor, got an empty list");
  for (size_t i = 0; i < xs.size(); ++i)
    if (!xs[i].defined()) fail("cat", "tensor ", i, " is undefined");
  const Shape& s0 = xs[0].shape();
  if (s0.empty()) fail("cat", "tensor 0 is 0-dim (shape ", s0, "); 0-dim tensors cannot be concatenated");
  const int64_t nd = int64_t(s0.size());
  const int64_t d = wrap_dim(dim, nd, "cat", s0);
  int64_t total = 0;
  for (size_t i = 0; i < xs.size(); ++i) {
    const Shape& si = xs[i].shape();
    bool ok = int64_t(si.size()) == nd;
    for (int64_t k = 0; ok && k < nd; ++k) ok = k == d || si[size_t(k)] == s0[size_t(k)];
    if (!ok)
      fail("cat", "tensor ", i, " has shape ", si, " but tensor 0 has shape ", s0, " (sizes must match except in dim ",
           d, ")");
    total += si[size_t(d)];
  }
  Shape out_shape = s0;
  out_shape[size_t(d)] = total;
  Tensor<T> out = Tensor<T>::empty(out_shape);
  int64_t outer = 1, inner = 1;
  for (int64_t k = 0; k < d; ++k) outer *= s0[size_t(k)];
  for (int64_t k = d + 1; k < nd; ++k) inner *= s0[size_t(k)];
  T* o = out.data();
  int64_t at = 0;
  for (auto& x : xs) {
    const int64_t len = x.shape()[size_t(d)] * inner;  // elements of one outer row of this input
    if (len > 0) {
      Tensor<T> c = x.detached_contiguous();
      const T* p = c.data();
      parallel_for(0, outer, grain_for(len), [&](int64_t r0, int64_t r1) {
        for (int64_t r = r0; r < r1; ++r) std::copy(p + r * len, p + (r + 1) * len, o + r * total * inner + at * inner);
      });
    }
    at += x.shape()[size_t(d)];
  }
  if (autograd::should_record<T>(xs)) {
    std::vector<int64_t> sizes;
    for (auto& x : xs) sizes.push_back(x.shape()[size_t(d)]);
    autograd::record<T>(out, "cat", xs, [sizes, d](const Tensor<T>& g, const std::vector<bool>& need) {
      std::vector<Tensor<T>> gs(sizes.size());
      int64_t start = 0;
      for (size_t i = 0; i < sizes.size(); ++i) {
        if (need[i]) gs[i] = narrow(g, d, start, sizes[i]).detached_contiguous();
        start += sizes[i];
      }
      return gs;
    });
  }
  return out;
}
template <class T>
Tensor<T> cat(std::initializer_list<Tensor<T>> xs, int64_t dim = 0) {
  return cat(std::vector<Tensor<T>>(xs), dim);
}

// Tensors of one shape joined along a new dim `dim` (in [-(ndim+1), ndim]).
template <class T>
Tensor<T> stack(const std::vector<Tensor<T>>& xs, int64_t dim = 0) {
  if (xs.empty()) fail("stack", "needs at least one tensor, got an empty list");
  for (size_t i = 0; i < xs.size(); ++i)
    if (!xs[i].defined()) fail("stack", "tensor ", i, " is undefined");
  const Shape& s0 = xs[0].shape();
  for (size_t i = 1; i < xs.size(); ++i)
    if (xs[i].shape() != s0) fail("stack", "tensor ", i, " has shape ", xs[i].shape(), " but tensor 0 has shape ", s0);
  const int64_t d = wrap_dim(dim, int64_t(s0.size()) + 1, "stack", s0);
  std::vector<Tensor<T>> us;
  us.reserve(xs.size());
  for (auto& x : xs) us.push_back(unsqueeze(x, d));
  return cat(us, d);
}
template <class T>
Tensor<T> stack(std::initializer_list<Tensor<T>> xs, int64_t dim = 0) {
  return stack(std::vector<Tensor<T>>(xs), dim);
}

namespace detail {
// The pieces of split/chunk: views of x along dim d, with ONE autograd node for all of them (record_multi). Its
// backward writes each piece's gradient into its slice of one tensor (zeros only where a piece got none), where a
// narrow node per piece built one zero-filled full-size gradient per piece and the engine summed them.
template <class T>
std::vector<Tensor<T>> split_views(const Tensor<T>& x, int64_t d, const std::vector<int64_t>& sizes) {
  std::vector<Tensor<T>> out;
  std::vector<int64_t> starts;
  {
    NoGradGuard ng;  // plain views; the one node is recorded below
    int64_t at = 0;
    for (auto s : sizes) {
      out.push_back(narrow(x, d, at, s));
      starts.push_back(at);
      at += s;
    }
  }
  const Shape in = x.shape();
  autograd::record_multi<T>(out, "split", {x},
                            [in, d, starts, sizes](const std::vector<Tensor<T>>& gs, const std::vector<bool>&) {
                              Tensor<T> gx = Tensor<T>::empty(in);
                              for (size_t i = 0; i < gs.size(); ++i) {
                                const Tensor<T> dst = narrow(gx, d, starts[i], sizes[i]);
                                copy_into(dst, gs[i].defined() ? gs[i] : Tensor<T>::zeros(dst.shape()));
                              }
                              return std::vector<Tensor<T>>{gx};
                            });
  return out;
}
}  // namespace detail

// Views of consecutive pieces of `split_size` along dim (the last may be smaller).
template <class T>
std::vector<Tensor<T>> split(const Tensor<T>& x, int64_t split_size, int64_t dim = 0) {
  if (x.dim() == 0) fail("split", "cannot split a 0-dim tensor (shape ", x.shape(), ")");
  const int64_t d = wrap_dim(dim, x.dim(), "split", x.shape());
  const int64_t n = x.shape()[size_t(d)];
  if (split_size < 0 || (split_size == 0 && n != 0))
    fail("split", "split_size must be positive, got ", split_size, " for dim ", dim, " of shape ", x.shape());
  std::vector<int64_t> sizes;
  if (n == 0) sizes.push_back(0);
  for (int64_t s = 0; s < n; s += split_size) sizes.push_back(std::min(split_size, n - s));
  return detail::split_views(x, d, sizes);
}

// Views of pieces with the given sizes along dim (they must add up to the dim's size).
template <class T>
std::vector<Tensor<T>> split(const Tensor<T>& x, const std::vector<int64_t>& sizes, int64_t dim = 0) {
  if (x.dim() == 0) fail("split", "cannot split a 0-dim tensor (shape ", x.shape(), ")");
  const int64_t d = wrap_dim(dim, x.dim(), "split", x.shape());
  int64_t sum = 0;
  for (auto s : sizes) {
    if (s < 0) fail("split", "negative size in ", Shape(sizes), " for shape ", x.shape());
    sum += s;
  }
  if (sum != x.shape()[size_t(d)])
    fail("split", "sizes ", Shape(sizes), " add up to ", sum, " but dim ", dim, " of shape ", x.shape(), " has size ",
         x.shape()[size_t(d)]);
  return detail::split_views(x, d, sizes);
}

// `chunks` views of ceil(size / chunks) along dim, as PyTorch (fewer when the size does not allow that many).
template <class T>
std::vector<Tensor<T>> chunk(const Tensor<T>& x, int64_t chunks, int64_t dim = 0) {
  if (chunks <= 0) fail("chunk", "chunks must be positive, got ", chunks, " for shape ", x.shape());
  if (x.dim() == 0) fail("chunk", "cannot chunk a 0-dim tensor (shape ", x.shape(), ")");
  const int64_t d = wrap_dim(dim, x.dim(), "chunk", x.shape());
  const int64_t n = x.shape()[size_t(d)];
  return split(x, std::max<int64_t>((n + chunks - 1) / chunks, n == 0 ? 0 : 1), d);
}

}  // namespace gatedrccb
