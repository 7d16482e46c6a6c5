#pragma once
// dropout(x, p, training, gen): each element is kept with probability 1 - p and scaled by 1 / (1 - p) (PyTorch).
// drop_path(x, p, training, gen): stochastic depth as in timm: one keep/drop decision per sample (dim 0), kept
// samples scaled by 1 / (1 - p); p = 1 drops everything (timm does not divide by a keep probability of 0).
// Both return x itself when not training or p == 0.
//
// Masks come from Generator::block by element index (element i uses word i % 4 of counter block base + i / 4), so
// they do not depend on the thread count or on how the work is split; each call reserves its counters, so two
// calls draw different masks and a generator restored with set_state() draws the same mask again.
#include <cstdint>

#include "kernels.hpp"

namespace gatedrccb {
namespace detail {

// Uniform in [0, 1) from one 32-bit word, in double so that p is honoured to 2^-32.
inline double unit_from_word(uint32_t w) { return double(w) * (1.0 / 4294967296.0); }

// out[i] = x[i] * m[i] where m = 0 or scale, with m returned for the backward pass.
template <class T>
Tensor<T> apply_mask(const char* op, const Tensor<T>& x, const Tensor<T>& mask) {
  Tensor<T> out = map2(x, mask, op, [](T a, T m) { return a * m; });
  if (autograd::should_record<T>({&x})) {
    Tensor<T> m = mask;
    const Shape xs = x.shape();
    autograd::record<T>(out, op, {x}, [m, xs](const Tensor<T>& g, const std::vector<bool>&) {
      return std::vector<Tensor<T>>{sum_to_shape(map2(g, m, "dropout", [](T a, T b) { return a * b; }), xs)};
    });
  }
  return out;
}

}  // namespace detail

template <class T>
Tensor<T> dropout(const Tensor<T>& x, type_identity_t<T> p, bool training, Generator& gen) {
  if (!(p >= 0 && p <= 1)) fail("dropout", "probability has to be between 0 and 1, but got ", p, " (input ", x.shape(), ")");
  if (!training || p == 0) return x;
  const int64_t n = x.numel();
  Tensor<T> mask = Tensor<T>::empty(x.shape());
  T* m = mask.data();
  const double keep = 1.0 - double(p);
  const T scale = p == 1 ? T(0) : T(1.0 / keep);
  const uint64_t base = gen.reserve(uint64_t((n + 3) / 4));
  // Blocks of a multiple of 4 elements, so each counter block is read by one block of work.
  parallel_for(0, n, 16384, [&](int64_t a, int64_t b) {
    for (int64_t i = a; i < b; i += 4) {
      const auto w = gen.block(base + uint64_t(i / 4));
      for (int64_t j = 0; j < 4 && i + j < b; ++j) m[i + j] = detail::unit_from_word(w[size_t(j)]) < keep ? scale : T(0);
    }
  });
  return detail::apply_mask("dropout", x, mask);
}

template <class T>
Tensor<T> drop_path(const Tensor<T>& x, type_identity_t<T> p, bool training, Generator& gen) {
  if (!(p >= 0 && p <= 1))
    fail("drop_path", "probability has to be between 0 and 1, but got ", p, " (input ", x.shape(), ")");
  if (!training || p == 0) return x;
  if (x.dim() == 0) fail("drop_path", "input of shape ", x.shape(), " has no sample dim");
  const int64_t n = x.size(0);
  Shape ms(size_t(x.dim()), 1);
  ms[0] = n;
  Tensor<T> mask = Tensor<T>::empty(ms);
  T* m = mask.data();
  const double keep = 1.0 - double(p);
  const T scale = p == 1 ? T(0) : T(1.0 / keep);
  const uint64_t base = gen.reserve(uint64_t((n + 3) / 4));
  for (int64_t i = 0; i < n; ++i) {
    const auto w = gen.block(base + uint64_t(i / 4));
    m[i] = detail::unit_from_word(w[size_t(i % 4)]) < keep ? scale : T(0);
  }
  return detail::apply_mask("drop_path", x, mask);
}

}  // namespace gatedrccb
