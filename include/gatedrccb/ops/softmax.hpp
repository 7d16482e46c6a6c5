#pragma once
// softmax(x, dim) and log_softmax(x, dim) along any dim (negative counts from the end) of any layout. Numerically
// stable: each line subtracts its maximum before exp; sums accumulate in double for float. A line that is all -inf
// gives NaN, as PyTorch. Backward is one fused pass per line:
//   softmax:      dx = y * (g - sum_j g_j y_j)
//   log_softmax:  dx = g - exp(y) * sum_j g_j
// The tensor is seen as outer × n × inner (n = size of dim); work is split over (outer, block of inner) pairs, so
// the block boundaries depend only on the shape.
#include <cmath>
#include <limits>
#include <vector>

#include "../core/instances.hpp"
#include "kernels.hpp"

namespace gatedrccb {

namespace detail {

struct SoftmaxLines {
  int64_t outer = 1, n = 1, inner = 1;
};

inline SoftmaxLines softmax_lines(const Shape& s, int64_t d) {
  SoftmaxLines l;
  for (int64_t i = 0; i < int64_t(s.size()); ++i) {
    if (i < d) l.outer *= s[size_t(i)];
    else if (i == d) l.n = s[size_t(i)];
    else l.inner *= s[size_t(i)];
  }
  return l;
}

constexpr int64_t kSoftmaxInnerChunk = 64;  // inner positions processed together (contiguous in memory)

// Calls body(base, i0, i1) for every (outer index, chunk of inner positions); base = o * n * inner.
template <class F>
void softmax_for_each_chunk(const SoftmaxLines& l, F body) {
  const int64_t chunk = std::min(l.inner, kSoftmaxInnerChunk);
  const int64_t nchunks = (l.inner + chunk - 1) / chunk;
  const int64_t units = l.outer * nchunks;
  parallel_for(0, units, grain_for(l.n * chunk), [&](int64_t u0, int64_t u1) {
    for (int64_t u = u0; u < u1; ++u) {
      const int64_t o = u / nchunks, c = u % nchunks;
      const int64_t i0 = c * chunk, i1 = std::min(l.inner, i0 + chunk);
      body(o * l.n * l.inner, i0, i1);
    }
  });
}

template <class T>
Tensor<T> softmax_forward(const Tensor<T>& x, int64_t d, bool log) {
  const Tensor<T> xc = x.detached_contiguous();
  Tensor<T> out = Tensor<T>::empty(x.shape());
  if (x.numel() == 0) return out;
  const SoftmaxLines l = softmax_lines(x.shape(), d);
  const T* px = xc.data();
  T* po = out.data();
  using A = acc_t<T>;
  softmax_for_each_chunk(l, [&](int64_t base, int64_t i0, int64_t i1) {
    const int64_t w = i1 - i0;
    std::vector<T> mx(size_t(w), -std::numeric_limits<T>::infinity());
    std::vector<A> sum(size_t(w), A(0));
    for (int64_t j = 0; j < l.n; ++j) {
      const T* row = px + base + j * l.inner + i0;
      for (int64_t i = 0; i < w; ++i) {
        // A NaN must stick so that it propagates to the whole line, as PyTorch.
        const T v = row[i];
        if (v > mx[size_t(i)] || std::isnan(v)) mx[size_t(i)] = v;
      }
    }
    for (int64_t j = 0; j < l.n; ++j) {
      const T* row = px + base + j * l.inner + i0;
      T* orow = po + base + j * l.inner + i0;
      for (int64_t i = 0; i < w; ++i) {
        const T e = std::exp(row[i] - mx[size_t(i)]);
        if (!log) orow[i] = e;
        sum[size_t(i)] += A(e);
      }
    }
    for (int64_t j = 0; j < l.n; ++j) {
      const T* row = px + base + j * l.inner + i0;
      T* orow = po + base + j * l.inner + i0;
      for (int64_t i = 0; i < w; ++i) {
        if (log)
          orow[i] = T(A(row[i]) - A(mx[size_t(i)]) - std::log(sum[size_t(i)]));
        else
          orow[i] = T(A(orow[i]) / sum[size_t(i)]);
      }
    }
  });
  return out;
}

// Fused backward: y is the forward result (softmax or log_softmax), g the cotangent, both x's shape.
template <class T>
Tensor<T> softmax_backward(const Tensor<T>& g_in, const Tensor<T>& y, int64_t d, bool log) {
  const Tensor<T> g = g_in.detached_contiguous();
  Tensor<T> dx = Tensor<T>::empty(y.shape());
  if (y.numel() == 0) return dx;
  const SoftmaxLines l = softmax_lines(y.shape(), d);
  const T* pg = g.data();
  const T* py = y.data();
  T* pd = dx.data();
  using A = acc_t<T>;
  softmax_for_each_chunk(l, [&](int64_t base, int64_t i0, int64_t i1) {
    const int64_t w = i1 - i0;
    std::vector<A> s(size_t(w), A(0));
    for (int64_t j = 0; j < l.n; ++j) {
      const int64_t off = base + j * l.inner + i0;
      for (int64_t i = 0; i < w; ++i) s[size_t(i)] += log ? A(pg[off + i]) : A(pg[off + i]) * A(py[off + i]);
    }
    for (int64_t j = 0; j < l.n; ++j) {
      const int64_t off = base + j * l.inner + i0;
      for (int64_t i = 0; i < w; ++i) {
        const T gi = pg[off + i], yi = py[off + i];
        pd[off + i] = log ? T(A(gi) - A(std::exp(yi)) * s[size_t(i)]) : T(A(yi) * (A(gi) - s[size_t(i)]));
      }
    }
  });
  return dx;
}

template <class T>
Tensor<T> softmax_impl(const Tensor<T>& x, int64_t dim, bool log) {
  const char* name = log ? "log_softmax" : "softmax";
  const int64_t d = wrap_dim(dim, x.dim(), name, x.shape());
  Tensor<T> out = softmax_forward(x, d, log);
  if (autograd::should_record<T>({&x})) {
    Tensor<T> sy = out.detach();
    autograd::record<T>(out, name, {x}, [sy, d, log](const Tensor<T>& g, const std::vector<bool>&) {
      return std::vector<Tensor<T>>{softmax_backward(g, sy, d, log)};
    });
  }
  return out;
}

}  // namespace detail

template <class T>
Tensor<T> softmax(const Tensor<T>& x, int64_t dim) {
  GATEDRCCB_PROFILE("softmax");
  return detail::softmax_impl(x, dim, false);
}

template <class T>
Tensor<T> log_softmax(const Tensor<T>& x, int64_t dim) {
  return detail::softmax_impl(x, dim, true);
}

}  // namespace gatedrccb

// The specialisations the compiled component instantiates once (core/instances.hpp).
#define GATEDRCCB_SOFTMAX_INSTANCES(X, T) \
  X Tensor<T> softmax<T>(const Tensor<T>&, int64_t);                                                           \
  X Tensor<T> log_softmax<T>(const Tensor<T>&, int64_t);
namespace gatedrccb {
GATEDRCCB_EXTERN_INSTANCES(GATEDRCCB_SOFTMAX_INSTANCES)
}  // namespace gatedrccb
