// imaging/gating.hpp + gated_image.hpp: the fitted defaults against the measured samples, the crossovers docs/IMAGING.md
// requires, value ranges over 0–250 m, dC/dz against central differences, the Tensor ops' gradients, errors.
#include <doctest/doctest.h>

#include <cmath>

#include <gatedrccb/imaging/gated_image.hpp>
#include <gatedrccb/imaging/gating.hpp>
#include <gatedrccb/imaging/gating_fit.hpp>

#include "gradcheck.hpp"

using namespace gatedrccb;
using namespace gatedrccb::imaging;

TEST_CASE("defaults: brightest slice 0->1 at 18.2 +- 1.5 m and 1->2 at 73.9 +- 3 m") {
  const GatingConfig c = GatingConfig::defaults();
  int n = 0;
  const auto xs = brightest_crossovers(c, n);
  REQUIRE(n == 2);
  CHECK(xs[0].from == 0);
  CHECK(xs[0].to == 1);
  CHECK(std::abs(xs[0].z - 18.2) <= 1.5);
  CHECK(xs[1].from == 1);
  CHECK(xs[1].to == 2);
  CHECK(std::abs(xs[1].z - 73.9) <= 3.0);
  CHECK(brightest_slice(c, 5) == 0);
  CHECK(brightest_slice(c, 40) == 1);
  CHECK(brightest_slice(c, 95) == 2);
}

TEST_CASE("defaults follow the measured samples of docs/GATED.md (RMS as documented)") {
  const GatingConfig c = GatingConfig::defaults();
  double e = 0;
  for (size_t k = 0; k < 3; ++k)
    for (size_t i = 0; i < kMeasuredZ.size(); ++i) {
      const double r = gating_profile(c, int(k), kMeasuredZ[i]) / kDnToUnit - kMeasuredC[k][i];
      e += r * r;
    }
  const double rms = std::sqrt(e / 42.0);
  CHECK_CLOSE(rms, kDefaultFitRmsDn, 1e-5);  // the stored defaults give the documented 71.629 to its 5 digits
  CHECK(rms < 80.0);
  // Hand-read points of the table: slice 0 at 3 m ≈ 2050 DN, slice 1 at 50 m ≈ 312 DN, slice 2 at 90 m ≈ 147 DN
  // (loose on purpose: the fit passes near, not through, the measured samples).
  CHECK_CLOSE(gating_profile(c, 0, 3) / kDnToUnit, 2049.9, 0.05);
  CHECK_CLOSE(gating_profile(c, 1, 50) / kDnToUnit, 312.0, 0.4);
  CHECK_CLOSE(gating_profile(c, 2, 90) / kDnToUnit, 147.3, 0.1);
}

TEST_CASE("the fitting routine reproduces the stored defaults") {
  const GatingFit f = fit_gating_defaults(PulseShape::rectangular);
  const GatingConfig d = GatingConfig::defaults();
  CHECK_CLOSE(f.rms_dn_all, kDefaultFitRmsDn, 0.01);
  // The optimum is flat: a slice's delay trades against its gate and pulse widths with almost no change in the
  // error, and compiler flags (-O1 vs -O3 summation order) move the Nelder-Mead path to another point of that
  // valley (a delay 17 m away at the same 71.6 DN, with error moved between slices: slice 2 at 10.6 instead of
  // 7.5 DN). So the refit is compared by what it fits at the measured samples, not by its parameters: the total
  // error to 1 % (above), and each slice within 1.5x of the stored fit's error.
  for (int k = 0; k < 3; ++k) {
    double e_fit = 0, e_def = 0;
    for (size_t i = 0; i < kMeasuredZ.size(); ++i) {
      const double m = kMeasuredC[size_t(k)][i];
      e_fit += std::pow(gating_profile(f.config, k, kMeasuredZ[i]) / kDnToUnit - m, 2);
      e_def += std::pow(gating_profile(d, k, kMeasuredZ[i]) / kDnToUnit - m, 2);
    }
    CHECK(std::sqrt(e_fit / double(kMeasuredZ.size())) <= std::sqrt(e_def / double(kMeasuredZ.size())) * 1.5 + 2.0);
  }
  int n = 0;
  const auto xs = brightest_crossovers(f.config, n);
  CHECK(n == 2);
  CHECK(std::abs(xs[0].z - 18.2) <= 1.5);
  CHECK(std::abs(xs[1].z - 73.9) <= 3.0);
}

TEST_CASE("value ranges over 0–250 m: finite, >= 0, the last gate closes, fog attenuates") {
  GatingConfig c = GatingConfig::defaults();
  for (double z = 0; z <= 250; z += 0.25)
    for (int k = 0; k < 3; ++k) {
      const double v = gating_profile(c, k, z);
      CHECK(std::isfinite(v));
      CHECK(v >= 0);
    }
  CHECK(gating_profile(c, 0, 80) == 0);
  CHECK(gating_profile(c, 2, 200) == 0);
  CHECK(gating_profile(c, 2, 120) > 0);
  CHECK(gating_profile(c, 0, 300) == gating_profile(c, 0, 250));  // clamped
  GatingConfig fog = c;
  fog.sigma = 0.01;
  CHECK_CLOSE(gating_profile(fog, 1, 50), gating_profile(c, 1, 50) * std::exp(-1.0), 1e-14);
  // Near range stays finite (z0 regulariser).
  CHECK(gating_profile(c, 0, 0.0) < 1e4);
}

TEST_CASE("dC_k/dz matches central differences (rectangular, Gaussian pulse, fog, Chebyshev)") {
  std::vector<GatingConfig> cfgs = {GatingConfig::defaults()};
  GatingConfig g = GatingConfig::defaults();
  g.pulse = PulseShape::gaussian;
  g.slices[0].pulse_m = 4;
  g.slices[1].pulse_m = 9;
  g.slices[2].pulse_m = 17;
  g.sigma = 0.004;
  cfgs.push_back(g);
  std::array<std::array<double, 7>, 3> ch = {{{1000, -20, 0.5, 0.01, 0, 0, 0}, {500, 3, -0.1, 0.001, 1e-5, 0, 0},
                                             {10, 1, 0.01, 0, 0, 1e-8, 1e-11}}};
  cfgs.push_back(GatingConfig::from_chebyshev(ch));
  for (const auto& c : cfgs)
    for (int k = 0; k < 3; ++k)
      for (double z = 2.3; z < 240; z += 3.7) {
        double d;
        const double v = gating_profile(c, k, z, &d);
        const double h = 1e-5;
        const double num = (gating_profile(c, k, z + h) - gating_profile(c, k, z - h)) / (2 * h);
        CHECK(std::abs(d - num) <= 1e-5 * (std::abs(v) + std::abs(d)) + 1e-9);
      }
}

TEST_CASE("Chebyshev profiles evaluate the polynomial on metres, clamped to [0.1, 100]") {
  std::array<std::array<double, 7>, 3> ch{};
  ch[0] = {1, 2, 0, 0, 0, 0, 0};  // 1 + 2z
  ch[1] = {0, 0, 1, 0, 0, 0, 0};  // T2 = 2z² − 1
  const GatingConfig c = GatingConfig::from_chebyshev(ch);
  CHECK_CLOSE(gating_profile(c, 0, 10) / kDnToUnit, 21, 1e-14);
  CHECK_CLOSE(gating_profile(c, 1, 3) / kDnToUnit, 17, 1e-14);
  CHECK_CLOSE(gating_profile(c, 0, 150) / kDnToUnit, 201, 1e-14);  // clamped at 100 m
}

TEST_CASE("gating_profiles / gated_image forward values") {
  const GatingConfig c = GatingConfig::defaults();
  auto z = Tensor<double>::from_vector({1, 1, 1, 3}, {10, 50, 90});
  auto p = gating_profiles(z, c);
  CHECK(p.shape() == Shape{1, 3, 1, 3});
  auto v = p.to_vector();
  CHECK_CLOSE(v[1 * 3 + 1], gating_profile(c, 1, 50), 1e-14);
  auto a = Tensor<double>::from_vector({1, 1, 1, 3}, {0.5, 0.2, 0.0});
  auto l = Tensor<double>::from_vector({1, 1, 1, 3}, {0.05, 0.1, 2.0});
  auto img = gated_image(z, a, l, c).to_vector();
  CHECK_CLOSE(img[0], std::min(1.0, 0.5 * gating_profile(c, 0, 10) + 0.05 + 87.0 / 1023), 1e-14);
  CHECK_CLOSE(img[1 * 3 + 1], 0.2 * gating_profile(c, 1, 50) + 0.1 + 70.0 / 1023, 1e-14);
  CHECK(img[2] == 1.0);  // saturation
}

TEST_CASE("gradients of gating_profiles and gated_image in z, albedo and ambient") {
  GatingConfig c = GatingConfig::defaults();
  c.pulse = PulseShape::gaussian;  // smooth everywhere: no kinks for the finite differences
  c.slices[0].pulse_m = 4, c.slices[1].pulse_m = 9, c.slices[2].pulse_m = 17;
  auto z = Tensor<double>::from_vector({2, 1, 2, 2}, {5, 12, 20, 33, 47, 61, 75, 88});
  auto a = Tensor<double>::from_vector({2, 1, 2, 2}, {0.01, 0.02, 0.05, 0.1, 0.2, 0.3, 0.25, 0.4});
  auto l1 = Tensor<double>::full({2, 1, 2, 2}, 0.05);
  auto l3 = Tensor<double>::full({2, 3, 2, 2}, 0.02);
  gradcheck::Tol tol;
  tol.atol = 1e-6;
  tol.rtol = 1e-4;
  CHECK(gradcheck::check_case({"gating_profiles", [c](const std::vector<gradcheck::TensorD>& x) { return gating_profiles(x[0], c); },
                               {z}, {}, tol}));
  CHECK(gradcheck::check_case({"gated_image/1", [c](const std::vector<gradcheck::TensorD>& x) {
                                 return gated_image(x[0], x[1], x[2], c);
                               }, {z, a, l1}, {}, tol}));
  CHECK(gradcheck::check_case({"gated_image/3", [c](const std::vector<gradcheck::TensorD>& x) {
                                 return gated_image(x[0], x[1], x[2], c);
                               }, {z, a, l3}, {}, tol}));
}

TEST_CASE("bad arguments throw with the op name and shapes") {
  auto z = Tensor<float>::ones({1, 2, 3, 3});
  CHECK_GR_ERROR(gating_profiles(z), "gating_profiles:", "[1,2,3,3]");
  auto z1 = Tensor<float>::ones({1, 1, 3, 3});
  CHECK_GR_ERROR(gated_image(z1, Tensor<float>::ones({1, 1, 3, 2}), z1), "gated_image:", "[1,1,3,2]");
  CHECK_GR_ERROR(gated_image(z1, z1, Tensor<float>::ones({1, 2, 3, 3})), "gated_image:", "[1,2,3,3]");
  GatingConfig bad = GatingConfig::defaults();
  bad.slices[1].gate_m = 0;
  CHECK_GR_ERROR(gating_profiles(z1, bad), "gating_profiles:", "slice 1");
}

#include <gatedrccb/imaging/ratio_depth.hpp>

TEST_CASE("ratio_depth recovers the range of noise-free slices, whatever the albedo and ambient") {
  const GatedSensorConfig s;
  const GatingConfig& g = s.gating;
  const std::vector<double> zs = {5, 12, 25, 40, 60, 80, 100, 130};
  const int64_t n = int64_t(zs.size());
  Tensor<float> sl = Tensor<float>::empty({3, 1, n}), pl = Tensor<float>::empty({2, 1, n});
  for (int64_t i = 0; i < n; ++i) {
    const double alpha = 0.1 + 0.05 * double(i), L = 0.02 * double(i) * (i > 3 ? 8 : 1);
    const double lam = s.passive_gain * s.ambient_us * L;
    pl.data()[i] = float(std::round((s.passive_dark + s.passive_gain * 21.0 * L) * 1023.0));
    // The long capture saturates for the brighter half: the short one must take over.
    pl.data()[n + i] = float(std::min(1023.0, (s.passive_dark + s.passive_gain * 108.0 * L) * 1023.0));
    for (int k = 0; k < 3; ++k)
      sl.data()[k * n + i] = float(std::min(1.0, alpha * gating_profile(g, k, zs[size_t(i)]) + lam + g.dark[size_t(k)]) * 1023.0);
  }
  RatioDepthOptions o;
  o.min_signal = 1e-4;
  const auto d = ratio_depth(sl, pl, {21.0, 108.0}, s, o).to_vector();
  // 0.5 %: the short passive capture is rounded to whole DN, which moves the ambient estimate (0.2 % at most here).
  for (int64_t i = 0; i < n; ++i) CHECK_CLOSE(d[size_t(i)], zs[size_t(i)], 0.005);
  CHECK_GR_ERROR(ratio_depth(Tensor<float>::zeros({2, 1, 3}), pl, {21.0, 108.0}), "ratio_depth:", "[2,1,3]");
}
