// Generator: Philox known answers, reproducibility, stream independence, state save/restore, distribution sanity.
#include <doctest/doctest.h>

#include <cmath>
#include <gatedrccb/core/generator.hpp>
#include <gatedrccb/core/tensor.hpp>

#include "gradcheck.hpp"

using gatedrccb::Generator;

TEST_CASE("Philox4x32-10 matches the Random123 known-answer vectors") {
  using gatedrccb::detail::philox4x32_10;
  auto a = philox4x32_10({0, 0, 0, 0}, {0, 0});
  CHECK(a == std::array<uint32_t, 4>{0x6627e8d5u, 0xe169c58du, 0xbc57ac4cu, 0x9b00dbd8u});
  auto b = philox4x32_10({0xffffffffu, 0xffffffffu, 0xffffffffu, 0xffffffffu}, {0xffffffffu, 0xffffffffu});
  CHECK(b == std::array<uint32_t, 4>{0x408f276du, 0x41c83b0eu, 0xa20bc7c6u, 0x6d5451fdu});
  auto c = philox4x32_10({0x243f6a88u, 0x85a308d3u, 0x13198a2eu, 0x03707344u}, {0xa4093822u, 0x299f31d0u});
  CHECK(c == std::array<uint32_t, 4>{0xd16cfe09u, 0x94fdccebu, 0x5001e420u, 0x24126ea1u});
}

TEST_CASE("same seed, same numbers; state save and restore resumes the sequence") {
  Generator g1(42), g2(42), g3(43);
  auto a = gatedrccb::Tensor<float>::rand({100}, g1).to_vector();
  auto b = gatedrccb::Tensor<float>::rand({100}, g2).to_vector();
  auto c = gatedrccb::Tensor<float>::rand({100}, g3).to_vector();
  CHECK(a == b);
  CHECK(a != c);
  auto st = g1.state();
  auto next1 = gatedrccb::Tensor<double>::randn({7}, g1).to_vector();
  g2.set_state(st);
  auto next2 = gatedrccb::Tensor<double>::randn({7}, g2).to_vector();
  CHECK(next1 == next2);
  CHECK(g1.state() == g2.state());
}

TEST_CASE("a request of n values equals the first n values of a longer request from the same state") {
  Generator g1(7), g2(7);
  std::vector<double> x(5), y(9);
  g1.fill_uniform<double>(x.data(), 5);
  g2.fill_uniform<double>(y.data(), 9);
  for (int i = 0; i < 5; ++i) CHECK(x[size_t(i)] == y[size_t(i)]);
}

TEST_CASE("split streams differ from each other and from the parent, reproducibly") {
  Generator g(5);
  auto s0 = g.split(0), s1 = g.split(1), s0b = g.split(0);
  CHECK(s0.block(0) == s0b.block(0));
  CHECK(s0.block(0) != s1.block(0));
  CHECK(s0.block(0) != g.block(0));
}

TEST_CASE("uniform and normal moments are plausible; uniform stays in [lo, hi)") {
  Generator g(123);
  const int n = 200000;
  std::vector<float> u(n);
  std::vector<double> z(n);
  g.fill_uniform<float>(u.data(), n, -2.0f, 3.0f);
  g.fill_normal<double>(z.data(), n);
  double mu = 0, mz = 0, vz = 0;
  int outside = 0;
  for (int i = 0; i < n; ++i) {
    outside += !(u[size_t(i)] >= -2.0f && u[size_t(i)] < 3.0f);
    mu += u[size_t(i)];
    mz += z[size_t(i)];
  }
  mu /= n;
  mz /= n;
  for (int i = 0; i < n; ++i) vz += (z[size_t(i)] - mz) * (z[size_t(i)] - mz);
  vz /= n;
  CHECK(outside == 0);
  CHECK_CLOSE_ABS(mu, 0.5, 0, 0.015);  // mean of U(-2,3); sd of the mean 1.44/√n = 0.0032: 4.7 σ
  CHECK(std::abs(mz) < 0.01);
  CHECK_CLOSE_ABS(vz, 1.0, 0, 0.016);  // sd of the sample variance √(2/n) = 0.0032: 5 σ
}

TEST_CASE("randint is in range and covers it") {
  Generator g(9);
  std::vector<int> seen(6, 0);
  for (int i = 0; i < 600; ++i) {
    auto v = g.randint(6);
    REQUIRE(v < 6);
    seen[size_t(v)]++;
  }
  for (int c : seen) CHECK(c > 50);
  CHECK_GR_ERROR(g.randint(0), "Generator::randint:");
}
