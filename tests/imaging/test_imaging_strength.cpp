// Checks sized to the effects they must see (tests/README.md, "Tolerances"), imaging layer:
//  - the backward of every forward branch of gated_image (the clip at 1 and at 0, per slice, with one or three
//    ambients) and of the depth clamp of gating_profile / gating_profiles / gated_image (dC/dz = 0 outside
//    [0, 250] m), against the plain double functions of gating.hpp;
//  - the 10-bit sensor of sensors.hpp: exact DN for hand-computed noise-free inputs (round, not floor; the clip at
//    0 and 1023), the mean of many noisy samples of a constant signal (unbiased to 0.15 DN; truncation would be
//    −0.5 DN) and their variance (shot + read + quantisation, to 4 %), Poisson draws at hand-read CDF points and the
//    moments of an inverse-CDF sweep.
#include <doctest/doctest.h>

#include <cmath>
#include <vector>

#include <gatedrccb/imaging/gated_image.hpp>
#include <gatedrccb/imaging/gating.hpp>
#include <gatedrccb/imaging/sensors.hpp>

#include "close.hpp"

using namespace gatedrccb;
using namespace gatedrccb::imaging;

namespace {
using TD = Tensor<double>;

// A rectangular-pulse config whose first gate opens at 3 m and whose last is open at 250 m, so dC/dz is non-zero
// at both ends of the clamp: the clamp, not the profile, must zero it outside [0, 250] m.
GatingConfig open_ends() {
  GatingConfig c = GatingConfig::defaults();
  c.slices[0] = {1.0, 3.0, 20.0, 10.0};
  c.slices[1] = {2.0, 100.0, 20.0, 10.0};
  c.slices[2] = {50.0, 240.0, 20.0, 15.0};
  return c;
}
}  // namespace

TEST_CASE("gating_profile: dC/dz is 0 where z is clamped, although the profile's slope is not 0 there") {
  const GatingConfig c = open_ends();
  double d_in = 0, d_out = 1;
  // At the ends themselves the profiles have a slope: the first gate rises at 0 m (dC/dz = 0.1 by hand: overlap
  // 7/10 rising by 1/10 per metre, β(0) = 1, β'(0) = 0), the last one falls at 250 m.
  gating_profile(c, 0, 0.0, &d_in);
  CHECK_CLOSE(d_in, 0.1, 1e-12);
  gating_profile(c, 2, 250.0, &d_in);
  CHECK(d_in < -1e-5);
  // Outside: the value is the clamped one and the derivative 0.
  CHECK(gating_profile(c, 0, -2.0, &d_out) == gating_profile(c, 0, 0.0));
  CHECK(d_out == 0.0);
  d_out = 1;
  CHECK(gating_profile(c, 2, 260.0, &d_out) == gating_profile(c, 2, 250.0));
  CHECK(d_out == 0.0);
}

TEST_CASE("gating_profiles and gated_image backward at clamped depths and through the clip, per slice") {
  const GatingConfig c = open_ends();
  // Pixels: clamped below, rising first gate, clamped above, falling last gate; then albedo and ambient that
  // saturate slice 0 only (pixel 4), put every slice below 0 (5, 7) or above 1 (6).
  const std::vector<double> z = {-2.0, 0.5, 260.0, 249.5, 5.0, 8.0, 245.0, 110.0};
  const std::vector<double> a = {0.5, 0.5, 0.02, 0.02, 30.0, 0.05, 0.02, 0.3};
  const std::vector<double> l = {0.1, 0.1, 0.1, 0.1, 0.2, -0.3, 1.5, -0.2};
  const int64_t n = int64_t(z.size());
  auto go = TD::empty({1, 3, 1, n});
  for (int64_t k = 0; k < 3; ++k)
    for (int64_t i = 0; i < n; ++i) go.data()[k * n + i] = 1.0 + 0.25 * double(k) + 0.125 * double(i);

  // gating_profiles: gz = Σ_k go_k dC_k/dz.
  {
    auto zt = TD::from_vector({1, 1, 1, n}, z);
    zt.requires_grad_();
    gating_profiles(zt, c).backward(go);
    const auto gz = zt.grad().to_vector();
    for (int64_t i = 0; i < n; ++i) {
      CAPTURE(i);
      double want = 0;
      for (int k = 0; k < 3; ++k) {
        double d;
        gating_profile(c, k, z[size_t(i)], &d);
        want += go.data()[k * n + i] * d;
      }
      CHECK_CLOSE(gz[size_t(i)], want, 1e-14);
      if (i == 0 || i == 2) CHECK(gz[size_t(i)] == 0.0);
      if (i == 1 || i == 3) CHECK(gz[size_t(i)] != 0.0);
    }
  }
  // gated_image with one ambient and with three: the clip passes the gradient only strictly inside (0, 1).
  for (int ca : {1, 3}) {
    CAPTURE(ca);
    std::vector<double> lv(size_t(ca * n));
    for (int k = 0; k < ca; ++k)
      for (int64_t i = 0; i < n; ++i) lv[size_t(k * n + i)] = l[size_t(i)] + 0.05 * k;
    auto zt = TD::from_vector({1, 1, 1, n}, z), at = TD::from_vector({1, 1, 1, n}, a),
         lt = TD::from_vector({1, ca, 1, n}, lv);
    zt.requires_grad_();
    at.requires_grad_();
    lt.requires_grad_();
    const auto img = gated_image(zt, at, lt, c);
    img.backward(go);
    const auto gz = zt.grad().to_vector(), ga = at.grad().to_vector(), gl = lt.grad().to_vector();
    int above = 0, below = 0, inside = 0;
    for (int64_t i = 0; i < n; ++i) {
      CAPTURE(i);
      double wz = 0, wa = 0, wl1 = 0;
      for (int k = 0; k < 3; ++k) {
        double d;
        const double ck = gating_profile(c, k, z[size_t(i)], &d);
        const double v = a[size_t(i)] * ck + lv[size_t((ca == 3 ? k : 0) * n + i)] + c.dark[size_t(k)];
        const double out = img.data()[k * n + i];
        CHECK_CLOSE(out, std::min(1.0, std::max(0.0, v)), 1e-14);
        const bool pass = v > 0 && v < 1;
        above += v > 1, below += v < 0, inside += pass;
        const double g = pass ? go.data()[k * n + i] : 0.0;
        wz += g * a[size_t(i)] * d;
        wa += g * ck;
        wl1 += g;
        if (ca == 3) CHECK(gl[size_t(k * n + i)] == g);
      }
      CHECK_CLOSE(gz[size_t(i)], wz, 1e-14);
      CHECK_CLOSE(ga[size_t(i)], wa, 1e-14);
      if (ca == 1) CHECK(gl[size_t(i)] == wl1);
      if (i == 0 || i == 2) CHECK(gz[size_t(i)] == 0.0);
    }
    // The cases reach every branch: saturated, below zero and passing slices.
    CHECK(above >= 3);
    CHECK(below >= 3);
    CHECK(inside >= 6);
  }
}

TEST_CASE("a NaN depth or albedo passes through gating_profiles and gated_image instead of being clipped") {
  const GatingConfig c = GatingConfig::defaults();
  const double nan = std::nan("");
  const auto z = TD::from_vector({1, 1, 1, 3}, {nan, 30.0, 30.0});
  const auto a = TD::from_vector({1, 1, 1, 3}, {0.5, nan, 0.5});
  const auto l = TD::from_vector({1, 1, 1, 3}, {0.1, 0.1, 0.1});
  const auto p = gating_profiles(z, c), img = gated_image(z, a, l, c);
  for (int64_t k = 0; k < 3; ++k) {
    CAPTURE(k);
    CHECK(std::isnan(p.data()[k * 3 + 0]));
    CHECK(std::isnan(img.data()[k * 3 + 0]));
    CHECK(std::isnan(img.data()[k * 3 + 1]));
    CHECK(std::isfinite(img.data()[k * 3 + 2]));
  }
}

TEST_CASE("RCCB sensor by hand: the NIR leakage per channel, the clear gain, the HDR ceiling without noise") {
  const RccbSensorConfig c;  // leak (0.9, 1.0, 0.8), clear gain 1.3, read noise 3 e-, 140 dB
  const auto r = rccb_response({0.1, 0.2, 0.3}, 0.5, c);
  CHECK_CLOSE(r[0], 0.1 + 0.45, 1e-15);
  CHECK_CLOSE(r[1], 1.3 * 0.6 / 3.0 + 0.5, 1e-15);
  CHECK_CLOSE(r[2], 0.3 + 0.4, 1e-15);
  RccbSensorConfig q = c;
  q.noise = false;
  const Generator g(1);
  // Noise floor 3 e- / 20000 e- per unit = 1.5e-4; 140 dB = 10^7 in amplitude: the ceiling is 1500 units.
  CHECK_CLOSE(rccb_noisy(2000.0, 20000.0, q, g, 0), 1500.0, 1e-12);
  CHECK(rccb_noisy(1400.0, 20000.0, q, g, 0) == 1400.0);
  CHECK(rccb_noisy(-0.5, 20000.0, q, g, 0) == 0.0);
}

TEST_CASE("10-bit sensor without noise: exact DN by hand, rounded to nearest, clipped to [0, 1023]") {
  GatedSensorConfig cfg;
  cfg.noise = false;
  const Generator g(1);
  auto dn = [&](double signal_dn, double dark_dn) { return gated_sample_dn(signal_dn / 1023.0, dark_dn / 1023.0, cfg, g, 0); };
  CHECK(dn(100.4, 0) == 100.0);
  CHECK(dn(100.6, 0) == 101.0);  // truncation would give 100
  CHECK(dn(0.3, 87) == 87.0);
  CHECK(dn(0.7, 87) == 88.0);
  CHECK(dn(12.2, 70.4) == 83.0);  // 82.6 -> 83
  CHECK(dn(-5.0, 70) == 70.0);    // a negative signal is no signal
  CHECK(dn(0, 0) == 0.0);
  CHECK(dn(1022.6, 0) == 1023.0);
  CHECK(dn(1500.0, 87) == 1023.0);  // saturation at 1023, not 1024
  CHECK(dn(2046.0, 0) == 1023.0);
}

TEST_CASE("10-bit sensor with noise: the mean of many samples of a constant signal is unbiased, the variance is "
          "shot + read + quantisation") {
  GatedSensorConfig cfg;  // gain 4 e-/DN, read noise 2 DN
  const Generator g = Generator(77).split(3);
  const int n = 20000;
  struct Case {
    double signal_dn, dark_dn;  // 100 DN: 400 e-, the normal branch; 5 DN: 20 e-, the Poisson inversion
  };
  for (Case c : {Case{100.0, 50.0}, Case{5.0, 87.0}}) {
    CAPTURE(c.signal_dn);
    double s = 0, s2 = 0;
    for (int i = 0; i < n; ++i) {
      const double v = gated_sample_dn(c.signal_dn / 1023.0, c.dark_dn / 1023.0, cfg, g, uint64_t(i));
      s += v;
      s2 += v * v;
    }
    const double mean = s / n, var = s2 / n - mean * mean;
    // Shot noise signal/gain DN², read noise², rounding 1/12; the mean's standard error is sqrt(var/n) < 0.04 DN,
    // so 0.15 DN is ~4 standard errors and a third of the −0.5 DN of truncation.
    const double want_var = c.signal_dn / cfg.gain_e_per_dn + cfg.read_noise_dn * cfg.read_noise_dn + 1.0 / 12.0;
    CHECK(std::abs(mean - (c.signal_dn + c.dark_dn)) < 0.15);
    CHECK(std::abs(var / want_var - 1.0) < 0.04);  // ~4 standard errors of a variance from 20000 samples
  }
}

TEST_CASE("Poisson draws: hand-read CDF points, the normal branch, and the moments of an inverse-CDF sweep") {
  // λ = 2: F(0) = e^-2 = 0.1353, F(1) = 0.4060, F(2) = 0.6767, F(5) = 0.9834, F(6) = 0.9955.
  CHECK(poisson_draw(2.0, 0.1, 0.0) == 0);
  CHECK(poisson_draw(2.0, 0.2, 0.0) == 1);
  CHECK(poisson_draw(2.0, 0.5, 0.0) == 2);
  CHECK(poisson_draw(2.0, 0.99, 0.0) == 6);
  CHECK(poisson_draw(0.0, 0.9, 1.0) == 0);
  CHECK(poisson_draw(-1.0, 0.9, 1.0) == 0);
  // λ >= 64: round(λ + sqrt(λ)·n), at least 0.
  CHECK(poisson_draw(100.0, 0.5, 0.0) == 100);
  CHECK(poisson_draw(100.0, 0.5, 1.26) == 113);
  CHECK(poisson_draw(100.0, 0.5, -1.0) == 90);
  CHECK(poisson_draw(64.0, 0.5, -9.0) == 0);
  // u swept over (0, 1) in 100000 equal steps: mean and variance λ to ~1e-4 (the sweep is a quadrature).
  for (double lam : {0.7, 3.7, 40.0}) {
    CAPTURE(lam);
    const int n = 100000;
    double s = 0, s2 = 0;
    for (int i = 0; i < n; ++i) {
      const double k = poisson_draw(lam, (i + 0.5) / n, 0.0);
      s += k;
      s2 += k * k;
    }
    const double mean = s / n, var = s2 / n - mean * mean;
    CHECK(std::abs(mean - lam) < 2e-3 * lam);
    CHECK(std::abs(var - lam) < 5e-3 * lam);
  }
}
