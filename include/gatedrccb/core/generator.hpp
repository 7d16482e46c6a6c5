#pragma once
// The one source of randomness. Counter-based (Philox4x32-10, Salmon et al., SC'11): the value drawn for element
// i of a request depends only on (seed, stream, offset + i), never on the thread that computes it, so tensors
// filled in parallel blocks are identical for any thread count. Uniform bits are pure integer arithmetic and the
// same on every platform; normals use Box-Muller (std::log/std::cos/std::sin), no std:: distributions.
#include <array>
#include <cmath>
#include <cstdint>
#include <type_traits>

#include "error.hpp"

namespace gatedrccb {

namespace detail {
inline std::array<uint32_t, 4> philox4x32_10(std::array<uint32_t, 4> ctr, std::array<uint32_t, 2> key) {
  constexpr uint32_t M0 = 0xD2511F53u, M1 = 0xCD9E8D57u, W0 = 0x9E3779B9u, W1 = 0xBB67AE85u;
  for (int r = 0; r < 10; ++r) {
    const uint64_t p0 = uint64_t(M0) * ctr[0];
    const uint64_t p1 = uint64_t(M1) * ctr[2];
    ctr = {uint32_t(p1 >> 32) ^ ctr[1] ^ key[0], uint32_t(p1), uint32_t(p0 >> 32) ^ ctr[3] ^ key[1], uint32_t(p0)};
    key[0] += W0;
    key[1] += W1;
  }
  return ctr;
}
// SplitMix64 finaliser: derives stream ids for split().
inline uint64_t mix64(uint64_t z) {
  z += 0x9E3779B97F4A7C15ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}
}  // namespace detail

struct GeneratorState {
  uint64_t seed = 0, stream = 0, offset = 0;
  bool operator==(const GeneratorState& o) const {
    return seed == o.seed && stream == o.stream && offset == o.offset;
  }
};

class Generator {
 public:
  explicit Generator(uint64_t seed = 0, uint64_t stream = 0) : s_{seed, stream, 0} {}

  // Four 32-bit words for counter `index` of this generator's stream (stateless; safe from any thread).
  std::array<uint32_t, 4> block(uint64_t index) const {
    return detail::philox4x32_10({uint32_t(index), uint32_t(index >> 32), uint32_t(s_.stream), uint32_t(s_.stream >> 32)},
                                 {uint32_t(s_.seed), uint32_t(s_.seed >> 32)});
  }
  // Reserves `n` counters and returns the first: a request for n blocks then draws block(base + i), i < n.
  uint64_t reserve(uint64_t n) {
    const uint64_t b = s_.offset;
    s_.offset += n;
    return b;
  }

  // Uniform in [0, 1): 24 random bits for float, 53 for double (from two words).
  static float to_unit_float(uint32_t a) { return float(a >> 8) * (1.0f / 16777216.0f); }
  static double to_unit_double(uint32_t a, uint32_t b) {
    return double((uint64_t(a) << 21) ^ (uint64_t(b) >> 11)) * (1.0 / 9007199254740992.0);
  }

  // Fills out[0..n) with uniforms in [lo, hi) / standard normals; element i depends only on (state, i).
  template <class T>
  void fill_uniform(T* out, int64_t n, T lo = T(0), T hi = T(1));
  template <class T>
  void fill_normal(T* out, int64_t n, T mean = T(0), T stddev = T(1));

  // Scalar draws (advance the state by one counter each).
  double uniform() {
    auto w = block(reserve(1));
    return to_unit_double(w[0], w[1]);
  }
  double normal() {
    auto w = block(reserve(1));
    return box_muller(w)[0];
  }
  // Uniform integer in [0, n) (n >= 1), by rejection so it is exactly uniform.
  uint64_t randint(uint64_t n) {
    check(n >= 1, "Generator::randint", "n must be >= 1");
    const uint64_t lim = UINT64_MAX - UINT64_MAX % n;
    for (;;) {
      auto w = block(reserve(1));
      const uint64_t v = (uint64_t(w[0]) << 32) | w[1];
      if (v < lim) return v % n;
    }
  }

  // An independent generator for sub-task `index` (a frame, an image, a worker): same seed, derived stream.
  Generator split(uint64_t index) const { return Generator(s_.seed, detail::mix64(s_.stream ^ detail::mix64(index + 1))); }

  GeneratorState state() const { return s_; }
  void set_state(const GeneratorState& s) { s_ = s; }
  void manual_seed(uint64_t seed) { s_ = {seed, 0, 0}; }
  uint64_t seed() const { return s_.seed; }

  // Two standard normals from one counter block (Box-Muller; u1 in (0, 1] so log is finite).
  static std::array<double, 2> box_muller(const std::array<uint32_t, 4>& w) {
    const double u1 = 1.0 - to_unit_double(w[0], w[1]);
    const double u2 = to_unit_double(w[2], w[3]);
    const double r = std::sqrt(-2.0 * std::log(u1));
    const double t = 6.283185307179586476925286766559 * u2;
    return {r * std::cos(t), r * std::sin(t)};
  }

 private:
  GeneratorState s_;
};

template <class T>
void Generator::fill_uniform(T* out, int64_t n, T lo, T hi) {
  // One counter per element pair of words: float uses one word, double two; 2 elements per block.
  const uint64_t base = reserve(uint64_t((n + 1) / 2));
  for (int64_t i = 0; i < n; i += 2) {
    auto w = block(base + uint64_t(i / 2));
    for (int64_t j = 0; j < 2 && i + j < n; ++j) {
      const double u = std::is_same_v<T, float> ? double(to_unit_float(w[2 * j])) : to_unit_double(w[2 * j], w[2 * j + 1]);
      out[i + j] = T(lo + (hi - lo) * u);
      if (out[i + j] >= hi) out[i + j] = lo;  // rounding of lo + (hi-lo)*u must not reach hi
    }
  }
}

template <class T>
void Generator::fill_normal(T* out, int64_t n, T mean, T stddev) {
  const uint64_t base = reserve(uint64_t((n + 1) / 2));
  for (int64_t i = 0; i < n; i += 2) {
    auto z = box_muller(block(base + uint64_t(i / 2)));
    out[i] = T(mean + stddev * z[0]);
    if (i + 1 < n) out[i + 1] = T(mean + stddev * z[1]);
  }
}

// The default generator (module initialisation uses it when none is passed). Not thread-safe: seed and draw
// from one thread, or pass your own Generator.
inline Generator& default_generator() {
  static Generator g(0);
  return g;
}
inline void manual_seed(uint64_t seed) { default_generator().manual_seed(seed); }

}  // namespace gatedrccb
