#pragma once
// Shapes, strides, dims and broadcasting: the index arithmetic every op shares.
#include <array>
#include <cstdint>
#include <type_traits>
#include <vector>

#include "error.hpp"

namespace gatedrccb {

// Scalar arguments are not deduced, so x / 255.0 and clamp(x, 0, 1) compile for Tensor<float>.
template <class T>
struct type_identity {
  using type = T;
};
template <class T>
using type_identity_t = typename type_identity<T>::type;

// A pair argument (kernel size, stride, padding, ...), as PyTorch's "int or tuple".
struct Int2 {
  int64_t h = 0, w = 0;
  Int2() = default;
  Int2(int64_t v) : h(v), w(v) {}  // NOLINT: implicit like PyTorch's int-or-tuple
  Int2(int64_t h_, int64_t w_) : h(h_), w(w_) {}
  Int2(const std::array<int64_t, 2>& a) : h(a[0]), w(a[1]) {}  // NOLINT
  int64_t operator[](int i) const { return i == 0 ? h : w; }
  bool operator==(const Int2& o) const { return h == o.h && w == o.w; }
};

inline int64_t shape_numel(const Shape& s) {
  int64_t n = 1;
  for (auto d : s) n *= d;
  return n;
}

inline Shape contiguous_strides(const Shape& s) {
  Shape st(s.size());
  int64_t acc = 1;
  for (size_t i = s.size(); i-- > 0;) {
    st[i] = acc;
    acc *= s[i] > 0 ? s[i] : 1;
  }
  return st;
}

// A dim in [-ndim, ndim) mapped to [0, ndim); throws naming the op otherwise.
inline int64_t wrap_dim(int64_t dim, int64_t ndim, const char* op, const Shape& shape) {
  const int64_t n = ndim > 0 ? ndim : 1;  // a 0-dim tensor accepts dim 0 / -1 as PyTorch does
  if (dim < -n || dim >= n)
    fail(op, "dim ", dim, " is out of range for a tensor of shape ", shape, " (", ndim, " dims)");
  return dim < 0 ? dim + n : dim;
}

// NumPy broadcasting of two shapes.
inline Shape broadcast_shapes(const Shape& a, const Shape& b, const char* op) {
  const size_t n = std::max(a.size(), b.size());
  Shape r(n);
  for (size_t i = 0; i < n; ++i) {
    const int64_t da = i < n - a.size() ? 1 : a[i - (n - a.size())];
    const int64_t db = i < n - b.size() ? 1 : b[i - (n - b.size())];
    if (da != db && da != 1 && db != 1)
      fail(op, "shapes ", a, " and ", b, " cannot be broadcast together");
    r[i] = da == 1 ? db : da;
  }
  return r;
}

}  // namespace gatedrccb
