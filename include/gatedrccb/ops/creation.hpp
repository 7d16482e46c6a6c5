#pragma once
// Tensor factories beyond Tensor<T>'s own: arange, linspace (not differentiable: they have no tensor input) and
// meshgrid (ij indexing; differentiable views of its inputs). Templated on T: arange<float>(5).
#include <cmath>
#include <initializer_list>
#include <vector>

#include "shape_ops.hpp"

namespace gatedrccb {

// 0, 1, ..., n-1.
template <class T>
Tensor<T> arange(int64_t n) {
  check(n >= 0, "arange", "n must be >= 0, got ", n);
  Tensor<T> out = Tensor<T>::empty({n});
  T* o = out.data();
  for (int64_t i = 0; i < n; ++i) o[i] = T(i);
  return out;
}

// start, start+step, ... while < end (> end for a negative step); ceil((end-start)/step) values, as PyTorch.
template <class T>
Tensor<T> arange(type_identity_t<T> start, type_identity_t<T> end, type_identity_t<T> step = T(1)) {
  if (!(step != T(0)) || !std::isfinite(double(step)) || !std::isfinite(double(start)) || !std::isfinite(double(end)))
    fail("arange", "start ", start, ", end ", end, ", step ", step, ": step must be non-zero and all finite");
  if ((step > 0 && end < start) || (step < 0 && end > start))
    fail("arange", "step ", step, " has the wrong sign for start ", start, " and end ", end);
  const int64_t n = int64_t(std::ceil((double(end) - double(start)) / double(step)));
  Tensor<T> out = Tensor<T>::empty({n});
  T* o = out.data();
  for (int64_t i = 0; i < n; ++i) o[i] = T(double(start) + double(i) * double(step));
  return out;
}

// n values evenly from a to b inclusive; computed from both ends (as PyTorch) so the last value is exactly b.
template <class T>
Tensor<T> linspace(type_identity_t<T> a, type_identity_t<T> b, int64_t n) {
  check(n >= 0, "linspace", "number of steps must be >= 0, got ", n);
  Tensor<T> out = Tensor<T>::empty({n});
  T* o = out.data();
  if (n == 1) o[0] = a;
  if (n > 1) {
    const double step = (double(b) - double(a)) / double(n - 1);
    const int64_t half = n / 2;
    for (int64_t i = 0; i < n; ++i)
      o[i] = i < half ? T(double(a) + step * double(i)) : T(double(b) - step * double(n - 1 - i));
  }
  return out;
}

// For 1-D (or 0-dim) x_0..x_{k-1} of sizes n_0..n_{k-1}: k tensors of shape n_0×...×n_{k-1}, the i-th varying
// along dim i ("ij" indexing). Expanded views of the inputs (they share storage; write to a copy).
template <class T>
std::vector<Tensor<T>> meshgrid(const std::vector<Tensor<T>>& xs) {
  if (xs.empty()) fail("meshgrid", "needs at least one tensor, got an empty list");
  Shape full;
  for (size_t i = 0; i < xs.size(); ++i) {
    if (!xs[i].defined()) fail("meshgrid", "tensor ", i, " is undefined");
    if (xs[i].dim() > 1) fail("meshgrid", "tensor ", i, " has shape ", xs[i].shape(), "; expected 0-dim or 1-D");
    full.push_back(xs[i].numel());
  }
  std::vector<Tensor<T>> out;
  for (size_t i = 0; i < xs.size(); ++i) {
    Shape s(xs.size(), 1);
    s[i] = full[i];
    out.push_back(expand(reshape(xs[i], s), full));
  }
  return out;
}
template <class T>
std::vector<Tensor<T>> meshgrid(std::initializer_list<Tensor<T>> xs) {
  return meshgrid(std::vector<Tensor<T>>(xs));
}

}  // namespace gatedrccb
