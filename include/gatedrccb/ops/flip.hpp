#pragma once
// flip(x, dims): torch.flip. The elements of x in reverse order along every dim in `dims` (negative dims count from
// the end; an empty list copies x unchanged). Returns a new contiguous tensor, as PyTorch does (not a view), for any
// layout of x. Differentiable: the gradient is the flip of the output gradient along the same dims.
// Errors (gatedrccb::Error, message "flip: ..." with the shape): a dim out of range, a dim given twice (also as d and
// d - ndim).
// Work: one pass over the output, rows (all dims but the last) split over threads by parallel_for with the same
// grain as the other copy ops (for_each_offset); a pure copy, so identical for any thread count. Right views of
// stereo pairs flip full images (N×3×540×960) and feature maps along W.
#include <vector>

#include "kernels.hpp"

namespace gatedrccb {

namespace detail {

// The flipped dims of a tensor of shape `sh` as a mask; throws naming "flip".
inline std::vector<bool> flip_mask(const Shape& sh, const std::vector<int64_t>& dims) {
  const int64_t nd = int64_t(sh.size());
  std::vector<bool> flipped(size_t(nd > 0 ? nd : 1), false);
  for (int64_t d : dims) {
    const int64_t w = wrap_dim(d, nd, "flip", sh);
    if (flipped[size_t(w)]) fail("flip", "dim ", d, " appears more than once in dims ", Shape(dims), " for shape ", sh);
    flipped[size_t(w)] = true;
  }
  return flipped;
}

template <class T>
Tensor<T> flip_impl(const Tensor<T>& x, const std::vector<bool>& flipped) {
  const Shape& sh = x.shape();
  const int64_t nd = x.dim();
  Tensor<T> out = Tensor<T>::empty(sh);
  if (x.numel() == 0) return out;
  const T* src = x.strided_data();
  T* o = out.data();
  if (nd == 0) {
    o[0] = src[0];
    return out;
  }
  // The source seen with negated strides along the flipped dims, starting at the last element of each.
  Shape st = x.strides();
  int64_t base = 0;
  for (int64_t d = 0; d < nd; ++d)
    if (flipped[size_t(d)]) {
      base += (sh[size_t(d)] - 1) * st[size_t(d)];
      st[size_t(d)] = -st[size_t(d)];
    }
  const int64_t inner = sh[size_t(nd - 1)], istride = st[size_t(nd - 1)];
  const int64_t rows = x.numel() / inner;
  parallel_for(0, rows, grain_for(inner), [&](int64_t r0, int64_t r1) {
    for (int64_t r = r0; r < r1; ++r) {
      int64_t off = base, rem = r;
      for (int64_t d = nd - 2; d >= 0; --d) {
        off += (rem % sh[size_t(d)]) * st[size_t(d)];
        rem /= sh[size_t(d)];
      }
      T* orow = o + r * inner;
      const T* s = src + off;
      if (istride == 1) {
        for (int64_t i = 0; i < inner; ++i) orow[i] = s[i];
      } else if (istride == -1) {
        for (int64_t i = 0; i < inner; ++i) orow[i] = s[-i];
      } else {
        for (int64_t i = 0; i < inner; ++i) orow[i] = s[i * istride];
      }
    }
  });
  return out;
}

}  // namespace detail

// x reversed along `dims` (torch.flip); a new contiguous tensor.
template <class T>
Tensor<T> flip(const Tensor<T>& x, std::vector<int64_t> dims) {
  GATEDRCCB_PROFILE("flip");
  if (!x.defined()) fail("flip", "input is undefined");
  const std::vector<bool> flipped = detail::flip_mask(x.shape(), dims);
  Tensor<T> out = detail::flip_impl(x, flipped);
  if (autograd::should_record<T>({&x})) {
    autograd::record<T>(out, "flip", {x}, [flipped](const Tensor<T>& g, const std::vector<bool>&) {
      return std::vector<Tensor<T>>{detail::flip_impl(g, flipped)};
    });
  }
  return out;
}

}  // namespace gatedrccb
