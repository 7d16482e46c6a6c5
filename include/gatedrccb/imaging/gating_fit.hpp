#pragma once
// Fitting the analytic gating model (imaging/gating.hpp) to measured range-intensity profiles: the samples of
// Gated2Gated's measured degree-6 Chebyshev profiles (docs/GATED.md "Measured profiles", 3–100 m, the only range where the
// measurement means anything), by Nelder-Mead on the squared error in DN, per slice, with deterministic restarts.
// The defaults in gating.hpp are this routine's output; examples/fit_gating_profiles.cpp prints them.
#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <vector>

#include "gating.hpp"

namespace gatedrccb::imaging {

// docs/GATED.md, "Measured profiles": z [m] and C_k(z) in DN per (2·albedo), slices 0, 1, 2.
inline constexpr std::array<double, 14> kMeasuredZ = {3, 5, 10, 15, 20, 25, 30, 40, 50, 60, 70, 80, 90, 100};
inline constexpr std::array<std::array<double, 14>, 3> kMeasuredC = {{
    {2049.9, 1723.3, 1116.5, 729.3, 484.9, 329.7, 227.8, 104.5, 34.2, 1.6, -1.5, 3.3, -3.5, 13.6},
    {988.9, 869.6, 681.4, 592.5, 551.3, 525.6, 498.0, 415.5, 312.0, 222.7, 161.9, 113.0, 58.2, 45.8},
    {-1.5, -1.9, 0.7, 3.5, 4.1, 2.7, 1.1, 6.7, 34.6, 82.3, 130.1, 153.2, 147.3, 168.6},
}};

// Minimises f from x0 (initial simplex: x0 + step_i·e_i). Plain Nelder-Mead (reflection 1, expansion 2,
// contraction 0.5, shrink 0.5); deterministic.
inline std::vector<double> nelder_mead(const std::function<double(const std::vector<double>&)>& f,
                                       std::vector<double> x0, const std::vector<double>& step, int iters,
                                       double* fbest = nullptr) {
  const size_t n = x0.size();
  std::vector<std::vector<double>> s(n + 1, x0);
  for (size_t i = 0; i < n; ++i) s[i + 1][i] += step[i];
  std::vector<double> fs(n + 1);
  for (size_t i = 0; i <= n; ++i) fs[i] = f(s[i]);
  std::vector<size_t> order(n + 1);
  auto point = [&](const std::vector<double>& c, const std::vector<double>& w, double t) {
    std::vector<double> r(n);
    for (size_t i = 0; i < n; ++i) r[i] = c[i] + t * (w[i] - c[i]);
    return r;
  };
  for (int it = 0; it < iters; ++it) {
    for (size_t i = 0; i <= n; ++i) order[i] = i;
    std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) { return fs[a] < fs[b]; });
    std::vector<std::vector<double>> s2;
    std::vector<double> f2;
    for (size_t i : order) s2.push_back(s[i]), f2.push_back(fs[i]);
    s.swap(s2), fs.swap(f2);
    std::vector<double> c(n, 0.0);
    for (size_t i = 0; i < n; ++i)
      for (size_t j = 0; j < n; ++j) c[j] += s[i][j] / double(n);
    const auto xr = point(c, s[n], -1.0);
    const double fr = f(xr);
    if (fr < fs[0]) {
      const auto xe = point(c, s[n], -2.0);
      const double fe = f(xe);
      if (fe < fr) s[n] = xe, fs[n] = fe;
      else s[n] = xr, fs[n] = fr;
    } else if (fr < fs[n - 1]) {
      s[n] = xr, fs[n] = fr;
    } else {
      const auto xc = point(c, s[n], 0.5);
      const double fc = f(xc);
      if (fc < fs[n]) {
        s[n] = xc, fs[n] = fc;
      } else {
        for (size_t i = 1; i <= n; ++i) {
          s[i] = point(s[0], s[i], 0.5);
          fs[i] = f(s[i]);
        }
      }
    }
  }
  size_t b = size_t(std::min_element(fs.begin(), fs.end()) - fs.begin());
  if (fbest) *fbest = fs[b];
  return s[b];
}

struct GatingFit {
  GatingConfig config;                 // amplitudes in normalised units (kDnToUnit applied)
  std::array<double, 3> rms_dn{};      // per slice, DN
  double rms_dn_all = 0;               // over all 42 samples, DN
};

// Fits amplitude, delay, gate width and pulse width of each slice (z0 fixed, σ = 0) to the §1.2 samples.
// Where C_a − C_b changes sign in [lo, hi] (bisection; NaN when it does not).
inline double profile_crossing(const GatingConfig& c, int a, int b, double lo, double hi) {
  auto g = [&](double z) { return gating_profile(c, a, z) - gating_profile(c, b, z); };
  double ga = g(lo);
  if (!(ga * g(hi) < 0)) return NAN;
  for (int it = 0; it < 50; ++it) {
    const double m = 0.5 * (lo + hi), gm = g(m);
    if ((gm < 0) == (ga < 0)) lo = m, ga = gm;
    else hi = m;
  }
  return 0.5 * (lo + hi);
}

// Joint refinement of all 12 parameters: squared error in DN plus a penalty that keeps the brightest-slice
// crossovers within ±0.75 m of the measured 18.2 m and ±1.5 m of 73.9 m (half the tolerances docs/IMAGING.md allows).
inline void refine_with_crossovers(GatingFit& fit, double weight, int iters) {
  const GatingConfig base = fit.config;
  auto unpack = [&](const std::vector<double>& p) {
    GatingConfig c = base;
    for (size_t k = 0; k < 3; ++k)
      c.slices[k] = {p[4 * k] * kDnToUnit, p[4 * k + 1], std::abs(p[4 * k + 2]) + 1e-3, std::abs(p[4 * k + 3]) + 1e-3};
    return c;
  };
  auto sse = [&](const GatingConfig& c) {
    double e = 0;
    for (size_t k = 0; k < 3; ++k)
      for (size_t i = 0; i < kMeasuredZ.size(); ++i) {
        const double r = gating_profile(c, int(k), kMeasuredZ[i]) / kDnToUnit - kMeasuredC[k][i];
        e += r * r;
      }
    return e;
  };
  auto objective = [&](const std::vector<double>& p) {
    const GatingConfig c = unpack(p);
    const double x01 = profile_crossing(c, 0, 1, 5.0, 40.0), x12 = profile_crossing(c, 1, 2, 50.0, 95.0);
    if (!(x01 == x01) || !(x12 == x12)) return 1e30;
    const double e01 = std::max(0.0, std::abs(x01 - 18.2) - 0.75), e12 = std::max(0.0, std::abs(x12 - 73.9) - 1.5);
    return sse(c) + weight * (e01 * e01 + e12 * e12);
  };
  std::vector<double> x;
  for (const GateSlice& s : base.slices) {
    x.push_back(s.amplitude / kDnToUnit), x.push_back(s.delay_m), x.push_back(s.gate_m), x.push_back(s.pulse_m);
  }
  for (int round = 0; round < 4; ++round) {
    std::vector<double> step;
    for (size_t k = 0; k < 3; ++k)
      step.push_back(0.05 * x[4 * k]), step.push_back(2.0), step.push_back(3.0), step.push_back(3.0);
    x = nelder_mead(objective, x, step, iters);
  }
  fit.config = unpack(x);
  double total = 0;
  for (size_t k = 0; k < 3; ++k) {
    double e = 0;
    for (size_t i = 0; i < kMeasuredZ.size(); ++i) {
      const double r = gating_profile(fit.config, int(k), kMeasuredZ[i]) / kDnToUnit - kMeasuredC[k][i];
      e += r * r;
    }
    fit.rms_dn[k] = std::sqrt(e / double(kMeasuredZ.size()));
    total += e;
  }
  fit.rms_dn_all = std::sqrt(total / double(3 * kMeasuredZ.size()));
}

// crossover_penalty > 0: then a joint refinement that enforces the measured crossovers (refine_with_crossovers).
inline GatingFit fit_gating_defaults(PulseShape shape = PulseShape::rectangular, double crossover_penalty = 1e7,
                                     int restarts = 24, int iters = 3000) {
  GatingFit out;
  out.config.pulse = shape;
  // Starting points read off z²·C_k (docs/GATED.md: z²C peaks near 27 m, 60 m; slice 2 still rising).
  const std::array<std::array<double, 4>, 3> init = {{{2.1e5, 25, 35, 25}, {8.0e5, 45, 55, 45}, {1.8e6, 95, 100, 55}}};
  double total = 0;
  for (int k = 0; k < 3; ++k) {
    auto model_err = [&](const std::vector<double>& p) {
      GateSlice s{p[0], p[1], std::abs(p[2]) + 1e-3, std::abs(p[3]) + 1e-3};
      double e = 0;
      for (size_t i = 0; i < kMeasuredZ.size(); ++i) {
        const double z = kMeasuredZ[i];
        const double m = s.amplitude * gate_overlap(s, shape, z) * falloff(z, 0.0, out.config.z0);
        const double r = m - kMeasuredC[size_t(k)][i];
        e += r * r;
      }
      return e;
    };
    double best_f = INFINITY;
    std::vector<double> best;
    for (int r = 0; r < restarts; ++r) {
      std::vector<double> x0(init[size_t(k)].begin(), init[size_t(k)].end());
      // Deterministic spread of starting points: ±40 % on every parameter, a fixed low-discrepancy pattern.
      for (size_t j = 0; j < 4 && r > 0; ++j) {
        const double u = std::fmod(0.6180339887 * double(r * 4 + int(j) + 1), 1.0);
        x0[j] *= 0.6 + 0.8 * u;
      }
      std::vector<double> step = {0.2 * x0[0], 5.0, 8.0, 8.0};
      double fv;
      auto x = nelder_mead(model_err, x0, step, iters, &fv);
      x = nelder_mead(model_err, x, {0.05 * x[0], 1.0, 2.0, 2.0}, iters, &fv);  // restart from the optimum
      if (fv < best_f) best_f = fv, best = x;
    }
    out.config.slices[size_t(k)] = {best[0] * kDnToUnit, best[1], std::abs(best[2]) + 1e-3, std::abs(best[3]) + 1e-3};
    out.rms_dn[size_t(k)] = std::sqrt(best_f / double(kMeasuredZ.size()));
    total += best_f;
  }
  out.rms_dn_all = std::sqrt(total / double(3 * kMeasuredZ.size()));
  if (crossover_penalty > 0) refine_with_crossovers(out, crossover_penalty, iters * 4);
  return out;
}

}  // namespace gatedrccb::imaging
