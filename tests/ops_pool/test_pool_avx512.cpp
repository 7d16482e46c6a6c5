// The AVX-512 paths of max_pool2d and avg_pool2d (AVX-512 builds): bit for bit the scalar loops
// (detail::pool_avx512_enabled() off) over kernel sizes, strides (1, 2 and avg_pool2d's 4 load rows, max_pool2d's 3
// gathers), paddings, dilations, ceil_mode, count_include_pad and widths around the 16-lane vectors, on inputs full
// of ties, infinities and NaNs: the same maxima and gradient routing (the first maximum of each window, the last
// NaN), the same averages and average gradients.
#include <doctest/doctest.h>

#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/pool.hpp>

using gatedrccb::Int2;
using TF = gatedrccb::Tensor<float>;

#if defined(__AVX512F__)
namespace {

// Values 0..4 (many ties), with -inf, +inf and NaN sprinkled in.
TF tricky(const gatedrccb::Shape& s, uint64_t seed) {
  gatedrccb::Generator gen(seed);
  std::vector<float> u(size_t(gatedrccb::shape_numel(s)));
  gen.fill_uniform<float>(u.data(), int64_t(u.size()), 0.f, 1.f);
  const float inf = std::numeric_limits<float>::infinity(), nan = std::numeric_limits<float>::quiet_NaN();
  for (float& v : u) {
    const float r = v;
    v = r < 0.04f ? -inf : r < 0.06f ? inf : r < 0.08f ? nan : float(int(r * 5.f));
  }
  return TF::from_vector(s, u);
}

bool same_bits(const std::vector<float>& a, const std::vector<float>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0;
}

// op(x) with the vector paths off, then on, each followed by a backward with cotangent gv(i) at output i: both
// outputs and both input gradients must be bitwise the same.
template <class Op, class Cot>
void check_vector_matches_scalar(const TF& x0, const Op& op, const Cot& gv) {
  std::vector<float> y[2], gx[2];
  for (int v = 0; v < 2; ++v) {
    gatedrccb::detail::pool_avx512_enabled() = v == 1;
    TF x = x0.detach().requires_grad_();
    TF out = op(x);
    std::vector<float> g(size_t(out.numel()));
    for (size_t i = 0; i < g.size(); ++i) g[i] = gv(i);
    out.backward(TF::from_vector(out.shape(), g));
    y[v] = out.to_vector(), gx[v] = x.grad().to_vector();
  }
  gatedrccb::detail::pool_avx512_enabled() = true;
  REQUIRE(same_bits(y[0], y[1]));
  REQUIRE(same_bits(gx[0], gx[1]));
}

}  // namespace

TEST_CASE("max_pool2d AVX-512: bit for bit the scalar loop, values and gradient routing") {
  uint64_t seed = 300;
  int runs = 0;
  for (const int64_t k : {1, 2, 3, 4})
    for (const int64_t s : {1, 2, 3})
      for (const int64_t dil : {1, 2})
        for (const bool ceil : {false, true})
          for (int64_t p = 0; p <= k / 2; ++p)
            for (const int64_t W : {1, 7, 16, 17, 34, 47}) {
              const int64_t H = 5 + (W % 3);
              const gatedrccb::Shape xs{2, 3, H, W};
              const int64_t need = dil * (k - 1) + 1;
              if (H + 2 * p < need || W + 2 * p < need) continue;
              const std::string geom = "k" + std::to_string(k) + " s" + std::to_string(s) + " d" +
                                       std::to_string(dil) + " p" + std::to_string(p) + (ceil ? " ceil" : "") +
                                       " W" + std::to_string(W);
              CAPTURE(geom);
              // Distinct cotangents, so that routing to a different tap changes the gradient.
              check_vector_matches_scalar(
                  tricky(xs, seed++), [&](const TF& x) { return gatedrccb::max_pool2d(x, k, s, p, dil, ceil); },
                  [](size_t i) { return float(i + 1); });
              ++runs;
            }
  CHECK(runs > 300);
}
TEST_CASE("avg_pool2d AVX-512: bit for bit the scalar loop, forward and gradient") {
  // Vector forwards for strides 1, 2 and 4 (kw <= 4), the gradient where windows do not overlap (k <= s); the
  // other geometries run the scalar loops both ways.
  uint64_t seed = 700;
  int runs = 0;
  for (const int64_t k : {1, 2, 3, 4})
    for (const int64_t s : {1, 2, 3, 4})
      for (const bool ceil : {false, true})
        for (const bool count_pad : {true, false})
          for (int64_t p = 0; p <= k / 2; ++p)
            for (const int64_t W : {1, 7, 16, 17, 34, 47, 70}) {
              const int64_t H = 5 + (W % 3);
              if (H + 2 * p < k || W + 2 * p < k) continue;
              const std::string geom = "k" + std::to_string(k) + " s" + std::to_string(s) + " p" +
                                       std::to_string(p) + (ceil ? " ceil" : "") + (count_pad ? "" : " no pad count") +
                                       " W" + std::to_string(W);
              CAPTURE(geom);
              // Random values (sums that round), and the ties, infinities and NaNs of tricky() in the second image.
              gatedrccb::Generator gen(seed);
              std::vector<float> xv = TF::rand({1, 3, H, W}, gen).to_vector(), tv = tricky({1, 3, H, W}, seed + 1).to_vector();
              xv.insert(xv.end(), tv.begin(), tv.end());
              seed += 2;
              // Cotangents of both signs (-0 among them) and sizes, so that each divides and rounds.
              check_vector_matches_scalar(
                  TF::from_vector({2, 3, H, W}, xv),
                  [&](const TF& x) { return gatedrccb::avg_pool2d(x, k, s, p, ceil, count_pad); },
                  [](size_t i) { return i % 7 == 3 ? -0.f : float(int(i % 5) - 2) * 1.37f + float(i) * 0.01f; });
              ++runs;
            }
  CHECK(runs > 500);
}
#else
TEST_CASE("pool AVX-512: not compiled in (no AVX-512)") { MESSAGE("the AVX-512 pooling kernels need AVX-512; skipped"); }
#endif
