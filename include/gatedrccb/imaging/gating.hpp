#pragma once
// The gating model C_k(z) of paper Eq. 1, I^k(z) = α·C_k(z) + Λ + D^k, with
//   C_k(z) = ∫ g_k(t − ξ_k) · p_k(t − 2z/c) · β(z) dt,   β(z) = exp(−2σz) / (z² + z0²).
// g_k: a rectangular gate opened at delay ξ_k for τ_g; p_k: a laser pulse of duration τ_p (rectangular, or
// Gaussian with standard deviation τ_p). Everything is written in range units (metres, x·c/2): a return from range
// z occupies [z, z + w_p] and the gate [r_k, r_k + w_g], so for a rectangular pulse the overlap is a trapezoid in z
// with corners r−w_p, r, r+w_g−w_p, r+w_g (normalised to a plateau of 1). z0 (1 m) keeps 1/z² finite at z → 0;
// it changes C by < 11 % at 3 m and < 0.01 % beyond 100 m. σ = 0 in clear air; fog raises it (σ in 1/m).
//
// Units (docs/IMAGING.md, the project's one convention): C_k is in normalised intensity (DN/1023) per unit NIR albedo α,
// so I_k = clip(α·C_k(z) + Λ + D_k, 0, 1). Gated2Gated's measured profiles are in DN per unit of its "2·albedo"
// (docs/GATED.md, "Gated2Gated's forward model"), i.e. C_k^here = 2·C_k^DN / 1023: kDnToUnit converts.
//
// Defaults: fitted to the measured profile samples of docs/GATED.md between 3 and 100 m by
// imaging/gating_fit.hpp (Nelder-Mead on the squared error in DN, see there); reproduce with
// `build/examples/fit_gating_profiles`. Behaviour past 100 m (where no measurement exists): slice 0 is closed
// (from 56.9 m), slice 1 falls linearly (in z²·C) to 0 at 147.4 m, slice 2 is on its plateau until 116.5 m and its
// gate closes at 168.8 m; beyond that only dark level and ambient remain. The model is evaluated on 0–250 m.
//
// A user with a real camera can plug in measured profiles instead: degree-6 Chebyshev coefficients per slice, as
// Gated2Gated ships them (argument = depth in metres, clamped to [0.1, 100] m, value in DN per 2·albedo).
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <string>

#include "../core/error.hpp"

namespace gatedrccb::imaging {

inline constexpr double kDnToUnit = 2.0 / 1023.0;  // Gated2Gated DN per (2·albedo) -> DN/1023 per albedo
inline constexpr int kNumSlices = 3;
inline constexpr double kMaxRange = 250.0;        // the analytic model's (and the simulator's) range [m]

enum class PulseShape { rectangular, gaussian };

// One slice k, in range units (metres): gate opens at r = c·ξ_k/2 and stays open w_g = c·τ_g/2; the pulse lasts
// w_p = c·τ_p/2 (rectangular) or has standard deviation w_p (Gaussian). amplitude: C at the plateau × (z² + z0²).
struct GateSlice {
  double amplitude = 0;  // [DN/1023 · m² per unit albedo]
  double delay_m = 0;    // r_k
  double gate_m = 0;     // w_g
  double pulse_m = 0;    // w_p
};

struct GatingConfig {
  std::array<GateSlice, kNumSlices> slices{};
  PulseShape pulse = PulseShape::rectangular;
  double z0 = 1.0;     // near-range regulariser of the 1/z² fall-off [m]
  double sigma = 0.0;  // atmospheric attenuation [1/m]; β = exp(−2σz)/(z²+z0²)
  // Dark levels D_k in normalised units (87, 70, 87 DN, docs/GATED.md).
  std::array<double, kNumSlices> dark = {87.0 / 1023.0, 70.0 / 1023.0, 87.0 / 1023.0};
  // Measured alternative: when set, C_k(z) = kDnToUnit · Σ_i cheb[k][i]·T_i(clamp(z, 0.1, 100)) (then × exp(−2σz)).
  bool use_chebyshev = false;
  std::array<std::array<double, 7>, kNumSlices> cheb{};

  // The fitted defaults (see the file comment).
  static GatingConfig defaults();
  // Measured profiles instead of the analytic model; coefficient i of slice k is coeffs[k][i].
  static GatingConfig from_chebyshev(const std::array<std::array<double, 7>, kNumSlices>& coeffs) {
    GatingConfig c = defaults();
    c.use_chebyshev = true;
    c.cheb = coeffs;
    return c;
  }
  void validate(const char* op = "GatingConfig") const {
    check(z0 > 0 && std::isfinite(z0), op, ": z0 must be > 0, got ", z0);
    check(sigma >= 0 && std::isfinite(sigma), op, ": sigma must be >= 0, got ", sigma);
    for (int k = 0; k < kNumSlices; ++k) {
      const GateSlice& s = slices[size_t(k)];
      check(std::isfinite(s.amplitude) && s.amplitude >= 0, op, ": slice ", k, " amplitude must be >= 0");
      check(std::isfinite(s.delay_m), op, ": slice ", k, " delay must be finite");
      check(s.gate_m > 0 && s.pulse_m > 0, op, ": slice ", k, " gate and pulse widths must be > 0, got ", s.gate_m,
            ", ", s.pulse_m);
      check(dark[size_t(k)] >= 0 && dark[size_t(k)] < 1, op, ": slice ", k, " dark level must be in [0, 1)");
    }
  }
};

// Fitted by imaging/gating_fit.hpp (fit_gating_defaults, rectangular pulse, z0 = 1 m, σ = 0, with the crossover
// penalty) to docs/GATED.md's measured profiles, 3–100 m. Reproduce: build/examples/fit_gating_profiles (prints these).
// RMS error over the 42 samples: 71.6 DN (slice 0: 28.3, slice 1: 120.6, slice 2: 7.5 DN; the trapezoid's linear
// rising edge cannot follow slice 1's convex rise over 3–50 m). Brightest slice 0→1 at 18.95 m, 1→2 at 72.40 m.
// (A Gaussian pulse fits to 50.0 DN RMS but leaves slice 2's gate open for ever; see SIMULATOR.md.)
// Trapezoid corners (start of rise / plateau / plateau end / zero) [m]: slice 0: 1.4 / 15.1 / 43.1 / 56.9,
// slice 1: 2.1 / 72.3 / 77.3 / 147.4, slice 2: 47.7 / 100.0 / 116.5 / 168.8; beyond 168.8 m every C_k is 0.
inline constexpr double kDefaultFitRmsDn = 71.629;
inline GatingConfig GatingConfig::defaults() {
  GatingConfig c;
  c.pulse = PulseShape::rectangular;
  c.slices[0] = {kDnToUnit * 172103.149, 15.1475844, 41.7029001, 13.7852225};
  c.slices[1] = {kDnToUnit * 717574.537, 77.2971255, 70.1296618, 75.1666789};
  c.slices[2] = {kDnToUnit * 1520486.47, 116.497477, 52.2665387, 68.764016};
  return c;
}

namespace detail {
inline double std_normal_cdf(double x) { return 0.5 * std::erfc(-x * 0.70710678118654752440); }
inline double std_normal_pdf(double x) { return 0.39894228040143267794 * std::exp(-0.5 * x * x); }
}  // namespace detail

// Overlap of the pulse return from range z with gate k, in [0, 1]; *d receives d overlap / dz.
inline double gate_overlap(const GateSlice& s, PulseShape shape, double z, double* d = nullptr) {
  if (shape == PulseShape::rectangular) {
    const double lo_z = z, lo_g = s.delay_m, hi_z = z + s.pulse_m, hi_g = s.delay_m + s.gate_m;
    const double lo = std::max(lo_z, lo_g), hi = std::min(hi_z, hi_g);
    const double norm = 1.0 / std::min(s.pulse_m, s.gate_m);
    if (hi <= lo) {
      if (d) *d = 0;
      return 0;
    }
    if (d) *d = ((hi_z < hi_g ? 1.0 : 0.0) - (lo_z > lo_g ? 1.0 : 0.0)) * norm;
    return (hi - lo) * norm;
  }
  // Gaussian pulse of std w_p centred at z: the fraction of it inside [r, r + w_g].
  const double a = (s.delay_m + s.gate_m - z) / s.pulse_m, b = (s.delay_m - z) / s.pulse_m;
  if (d) *d = (-detail::std_normal_pdf(a) + detail::std_normal_pdf(b)) / s.pulse_m;
  return detail::std_normal_cdf(a) - detail::std_normal_cdf(b);
}

// β(z) = exp(−2σz)/(z² + z0²); *d receives dβ/dz.
inline double falloff(double z, double sigma, double z0, double* d = nullptr) {
  const double q = z * z + z0 * z0, e = std::exp(-2.0 * sigma * z);
  if (d) *d = e * (-2.0 * sigma / q - 2.0 * z / (q * q));
  return e / q;
}

// Σ_i c_i T_i(x) and its derivative (Chebyshev polynomials of the first kind on the raw argument).
inline double chebyshev_value(const std::array<double, 7>& c, double x, double* d = nullptr) {
  double t0 = 1, t1 = x, d0 = 0, d1 = 1;
  double v = c[0] * t0 + c[1] * t1, dv = c[1] * d1;
  for (int i = 2; i < 7; ++i) {
    const double t2 = 2 * x * t1 - t0, d2 = 2 * t1 + 2 * x * d1 - d0;
    v += c[size_t(i)] * t2;
    dv += c[size_t(i)] * d2;
    t0 = t1, t1 = t2, d0 = d1, d1 = d2;
  }
  if (d) *d = dv;
  return v;
}

// C_k(z) in normalised units per unit albedo; z is clamped to [0, kMaxRange] (the derivative is 0 outside).
// *dz receives dC_k/dz. Plain double function for the simulator; gating_profiles() is the Tensor op.
inline double gating_profile(const GatingConfig& cfg, int k, double z, double* dz = nullptr) {
  check(k >= 0 && k < kNumSlices, "gating_profile", ": slice index ", k, " outside [0, 3)");
  if (!(z == z)) {  // NaN passes through
    if (dz) *dz = z;
    return z;
  }
  bool clamped = false;
  if (z < 0) z = 0, clamped = true;
  if (z > kMaxRange) z = kMaxRange, clamped = true;
  double v, d;
  if (cfg.use_chebyshev) {
    const bool inside = z >= 0.1 && z <= 100.0;
    const double zc = std::min(std::max(z, 0.1), 100.0);
    double dc;
    const double c = chebyshev_value(cfg.cheb[size_t(k)], zc, &dc) * kDnToUnit;
    const double e = std::exp(-2.0 * cfg.sigma * z);
    v = c * e;
    d = (inside ? dc * kDnToUnit : 0.0) * e - 2.0 * cfg.sigma * v;
  } else {
    const GateSlice& s = cfg.slices[size_t(k)];
    double dov, db;
    const double ov = gate_overlap(s, cfg.pulse, z, &dov);
    const double b = falloff(z, cfg.sigma, cfg.z0, &db);
    v = s.amplitude * ov * b;
    d = s.amplitude * (dov * b + ov * db);
  }
  if (dz) *dz = clamped ? 0.0 : d;
  return v;
}

// The slice with the largest C_k(z) (ties: the lower index).
inline int brightest_slice(const GatingConfig& cfg, double z) {
  int best = 0;
  double bv = gating_profile(cfg, 0, z);
  for (int k = 1; k < kNumSlices; ++k) {
    const double v = gating_profile(cfg, k, z);
    if (v > bv) bv = v, best = k;
  }
  return best;
}

// Ranges in [lo, hi] where the brightest slice changes, scanned at `step` metres and refined by bisection.
// Returns up to 4 crossovers as (z, from, to).
struct Crossover {
  double z;
  int from, to;
};
inline std::array<Crossover, 4> brightest_crossovers(const GatingConfig& cfg, int& count, double lo = 3.0,
                                                     double hi = 100.0, double step = 0.05) {
  std::array<Crossover, 4> out{};
  count = 0;
  int prev = brightest_slice(cfg, lo);
  for (double z = lo + step; z <= hi + 1e-9 && count < 4; z += step) {
    const int b = brightest_slice(cfg, z);
    if (b != prev) {
      double a = z - step, c = z;
      for (int it = 0; it < 40; ++it) {
        const double m = 0.5 * (a + c);
        (brightest_slice(cfg, m) == prev ? a : c) = m;
      }
      out[size_t(count++)] = {0.5 * (a + c), prev, b};
      prev = b;
    }
  }
  return out;
}

}  // namespace gatedrccb::imaging
