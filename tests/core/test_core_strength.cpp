// Checks sized to the effects they must see (tests/README.md, "Tolerances"), core layer:
//  - Generator: the documented counter/key layout of block() (index in counter words 0-1, stream in 2-3, seed in
//    the key) with all 64 bits of each in use, the uniform and normal conversions at hand-computed words, which
//    words of a block each fill uses, and that consecutive requests reserve disjoint counters;
//  - autograd: a gradient never aliases the caller's grad_output (a leaf's first gradient, and two gradients of one
//    node summed), and a non-contiguous gradient accumulates into an existing one;
//  - nn::init: the default Conv2d/Linear initialisation draws the weight then the bias, each U(−b, b) with
//    b = 1/sqrt(fan_in), value for value against the generator.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdint>
#include <vector>

#include <gatedrccb/core.hpp>
#include <gatedrccb/nn/init.hpp>
#include <gatedrccb/ops/arithmetic.hpp>

#include "close.hpp"

using gatedrccb::Generator;
using gatedrccb::Tensor;
using gatedrccb::detail::philox4x32_10;

TEST_CASE("Generator::block: counter = (index lo, index hi, stream lo, stream hi), key = (seed lo, seed hi)") {
  // Every 32-bit half differs, so a dropped or shifted half changes the words (Philox itself is checked against
  // the Random123 known answers in test_generator.cpp).
  const Generator g(0x0123456789abcdefull, 0xfedcba9876543210ull);
  CHECK(g.block(0x1122334455667788ull) ==
        philox4x32_10({0x55667788u, 0x11223344u, 0x76543210u, 0xfedcba98u}, {0x89abcdefu, 0x01234567u}));
  CHECK(g.block(5) == philox4x32_10({5u, 0u, 0x76543210u, 0xfedcba98u}, {0x89abcdefu, 0x01234567u}));
  const Generator h(7);  // stream 0
  CHECK(h.block(0) == philox4x32_10({0u, 0u, 0u, 0u}, {7u, 0u}));
}

TEST_CASE("uniform conversions at hand-computed words; Box-Muller's u1 is in (0, 1]") {
  using G = Generator;
  CHECK(G::to_unit_double(0x80000000u, 0) == 0.5);
  CHECK(G::to_unit_double(0, 0x800u) == std::ldexp(1.0, -53));  // the lowest of the 53 bits is b's bit 11
  CHECK(G::to_unit_double(0xffffffffu, 0xffffffffu) == 1.0 - std::ldexp(1.0, -53));
  CHECK(G::to_unit_double(0, 0x7ffu) == 0.0);
  CHECK(G::to_unit_float(0xffffffffu) == 1.0f - std::ldexp(1.0f, -24));
  CHECK(G::to_unit_float(0x100u) == std::ldexp(1.0f, -24));
  CHECK(G::to_unit_float(0xffu) == 0.0f);
  // u1 = 1 − 0.75 = 0.25, u2 = 0.125: r = sqrt(−2 ln 0.25) = 2 sqrt(ln 2), angle π/4: both = sqrt(2 ln 2).
  const auto z = G::box_muller({0xc0000000u, 0, 0x20000000u, 0});
  CHECK_CLOSE(z[0], 1.1774100225154747, 1e-15);
  CHECK_CLOSE(z[1], 1.1774100225154747, 1e-15);
  // Words 0, 0: u1 = 1, so r = 0 and both normals are 0 (finite, not log(0)).
  const auto o = G::box_muller({0, 0, 0x40000000u, 0});
  CHECK(o[0] == 0.0);
  CHECK(o[1] == 0.0);
}

TEST_CASE("fills read the documented words of each block; consecutive requests use disjoint counters") {
  Generator g(11, 3);
  std::vector<float> f(5);
  g.fill_uniform<float>(f.data(), 5, -1.0f, 3.0f);
  CHECK(g.state().offset == 3);  // two floats per block
  const Generator ref(11, 3);
  for (int i = 0; i < 5; ++i) {
    CAPTURE(i);
    const auto w = ref.block(uint64_t(i / 2));
    const double u = double(Generator::to_unit_float(w[size_t(2 * (i % 2))]));  // words 0 and 2
    CHECK(f[size_t(i)] == float(-1.0f + (3.0f - -1.0f) * u));
  }
  std::vector<double> d(4);
  g.fill_uniform<double>(d.data(), 4);  // blocks 3 and 4: words (0, 1) and (2, 3)
  CHECK(g.state().offset == 5);
  for (int i = 0; i < 4; ++i) {
    const auto w = ref.block(uint64_t(3 + i / 2));
    const size_t j = size_t(2 * (i % 2));
    CHECK(d[size_t(i)] == Generator::to_unit_double(w[j], w[j + 1]));
  }
  std::vector<double> nrm(3);
  g.fill_normal<double>(nrm.data(), 3, 1.0, 2.0);  // blocks 5 and 6
  CHECK(g.state().offset == 7);
  const auto z5 = Generator::box_muller(ref.block(5)), z6 = Generator::box_muller(ref.block(6));
  CHECK(nrm[0] == 1.0 + 2.0 * z5[0]);
  CHECK(nrm[1] == 1.0 + 2.0 * z5[1]);
  CHECK(nrm[2] == 1.0 + 2.0 * z6[0]);
  // Scalar draws take one counter each.
  CHECK(g.uniform() == Generator::to_unit_double(ref.block(7)[0], ref.block(7)[1]));
  CHECK(g.normal() == Generator::box_muller(ref.block(8))[0]);
  CHECK(g.state().offset == 9);
  // Two requests of 4 and 6 doubles equal one request of 10.
  Generator a(5), b(5);
  std::vector<double> x(10), y(10);
  a.fill_uniform<double>(x.data(), 4);
  a.fill_uniform<double>(x.data() + 4, 6);
  b.fill_uniform<double>(y.data(), 10);
  CHECK(x == y);
}

TEST_CASE("autograd: a leaf's gradient never aliases the caller's grad_output") {
  auto x = Tensor<float>::from_vector({3}, {0, 0, 0});
  x.requires_grad_();
  const auto go = Tensor<float>::from_vector({3}, {1, 2, 3});
  x.clone().backward(go);  // clone's backward hands grad_output through unchanged
  x.clone().backward(go);  // accumulates into x.grad
  CHECK(x.grad().to_vector() == std::vector<float>{2, 4, 6});
  CHECK(go.to_vector() == std::vector<float>{1, 2, 3});
  x.zero_grad();
  CHECK(go.to_vector() == std::vector<float>{1, 2, 3});
  // A leaf as the root: its gradient is a copy too.
  auto r = Tensor<float>::from_vector({3}, {0, 0, 0});
  r.requires_grad_();
  r.backward(go);
  r.backward(go);
  CHECK(r.grad().to_vector() == std::vector<float>{2, 4, 6});
  CHECK(go.to_vector() == std::vector<float>{1, 2, 3});
}

TEST_CASE("autograd: two gradients of one node are summed into a new buffer, not into grad_output") {
  auto x = Tensor<double>::from_vector({2}, {1, 2});
  x.requires_grad_();
  auto y = x * 2.0;
  auto z = y + y;  // add's backward returns grad_output itself for both operands
  const auto go = Tensor<double>::from_vector({2}, {1, 10});
  z.backward(go);
  CHECK(go.to_vector() == std::vector<double>{1, 10});
  CHECK(x.grad().to_vector() == std::vector<double>{4, 40});
}

TEST_CASE("autograd: a non-contiguous gradient accumulates into an existing one") {
  auto x = Tensor<float>::zeros({3, 2});
  x.requires_grad_();
  const auto t = Tensor<float>::from_vector({2, 3}, {1, 2, 3, 4, 5, 6});
  const auto tt = Tensor<float>::make_view(t, {3, 2}, {1, 3}, 0);  // the transpose: [[1,4],[2,5],[3,6]]
  REQUIRE_FALSE(tt.is_contiguous());
  x.backward(tt);
  x.backward(tt);
  CHECK(x.grad().to_vector() == std::vector<float>{2, 8, 4, 10, 6, 12});
}

TEST_CASE("nn::init: Conv2d/Linear default init draws the weight, then the bias, U(-b, b) with b = 1/sqrt(fan_in)") {
  namespace init = gatedrccb::nn::init;
  Generator g(3), ref(3);
  auto w = Tensor<float>::empty({4, 3, 3, 3});  // fan_in 27: kaiming a = sqrt 5 gives sqrt(1/3)·sqrt(3/27)
  auto b = Tensor<float>::empty({4});
  init::reset_conv_linear(w, b, g);
  const double bound = 1.0 / std::sqrt(27.0);
  std::vector<float> wr(108), br(4);
  ref.fill_uniform<float>(wr.data(), 108, float(-bound), float(bound));
  ref.fill_uniform<float>(br.data(), 4, float(-bound), float(bound));
  // The weight's bound is gain·sqrt(3/fan_in) in the code, 1/sqrt(27) here: equal up to rounding (1 float ulp).
  const auto wv = w.to_vector();
  for (size_t i = 0; i < wv.size(); ++i) CHECK(std::abs(wv[i] - wr[i]) <= 2e-7 * bound);
  CHECK(b.to_vector() == br);  // the bias bound is 1/sqrt(fan_in) in both
  CHECK(g.state() == ref.state());
}
