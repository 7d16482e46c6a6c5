#pragma once
// Weights and images both sides of the parity test compute exactly (scripts/crestereo_fixtures.py writes the same
// formulas in Python): every value is a small integer times a power of two, exact in float16 and float32, so the
// fixture needs no weight file. For state_dict tensor p (0-based, in state_dict order) and flat element e:
//   h = (e·2654435761 + (p+1)·97531) mod 2³²;  h = ((h ^ (h >> 15))·2246822519) mod 2³²;  h = h ^ (h >> 13)
//   u = (h mod 2049) − 1024
//   "norm" weights 1 + ((h mod 257) − 128)·2⁻⁹; "norm" biases u·2⁻¹³; tensors of ≥ 2 dims u·2^−(10+k) with k the
//   smallest integer with 4^k ≥ fan_in (numel / size(0)); other (bias) vectors u·2⁻¹⁴.
// Images: P(c, y, x) = (7x² + 3y² + 5xy + 85c + 11x + 13y) mod 256; left = P(c, y, x), right = P(c, y, x + 4).
#include <cmath>
#include <cstdint>
#include <string>

#include <gatedrccb/core/tensor.hpp>

namespace formula {

inline uint32_t hash(int64_t p, int64_t e) {
  uint64_t h = (uint64_t(e) * 2654435761ull + uint64_t(p + 1) * 97531ull) & 0xffffffffull;
  h = ((h ^ (h >> 15)) * 2246822519ull) & 0xffffffffull;
  h = h ^ (h >> 13);
  return uint32_t(h);
}

inline double value(const std::string& name, const gatedrccb::Shape& shape, int64_t p, int64_t e) {
  const uint32_t h = hash(p, e);
  const double u = double(int64_t(h % 2049u) - 1024);
  auto ends = [&](const char* s) {
    const std::string t(s);
    return name.size() >= t.size() && name.compare(name.size() - t.size(), t.size(), t) == 0;
  };
  const bool norm = name.find("norm") != std::string::npos;
  if (norm && ends(".weight")) return 1.0 + double(int64_t(h % 257u) - 128) * std::ldexp(1.0, -9);
  if (norm && ends(".bias")) return u * std::ldexp(1.0, -13);
  if (shape.size() >= 2) {
    int64_t numel = 1;
    for (int64_t s : shape) numel *= s;
    const int64_t fan_in = numel / shape[0];
    int k = 0;
    for (int64_t q = 1; q < fan_in; q *= 4) ++k;
    return u * std::ldexp(1.0, -(10 + k));
  }
  return u * std::ldexp(1.0, -14);
}

// Writes the formula into every tensor of the module's state_dict (in place, as loading does).
template <class M>
void set_weights(M& module) {
  int64_t p = 0;
  for (auto& kv : module.state_dict()) {
    using T = typename M::value_type;
    T* d = kv.second.data();
    for (int64_t e = 0; e < kv.second.numel(); ++e) d[e] = T(value(kv.first, kv.second.shape(), p, e));
    kv.second.bump_version();
    ++p;
  }
}

template <class T>
gatedrccb::Tensor<T> image(int64_t H, int64_t W, int64_t shift) {
  gatedrccb::Tensor<T> t = gatedrccb::Tensor<T>::empty({1, 3, H, W});
  T* d = t.data();
  for (int64_t c = 0; c < 3; ++c)
    for (int64_t y = 0; y < H; ++y)
      for (int64_t x0 = 0; x0 < W; ++x0) {
        const int64_t x = x0 + shift;
        d[(c * H + y) * W + x0] = T((7 * x * x + 3 * y * y + 5 * x * y + 85 * c + 11 * x + 13 * y) % 256);
      }
  return t;
}

}  // namespace formula
