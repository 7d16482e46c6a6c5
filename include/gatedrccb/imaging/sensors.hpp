#pragma once
// Sensor models of the simulator (docs/IMAGING.md): the 10-bit gated imager (active slices and passive HDR captures,
// Poisson shot + Gaussian read noise, dark level, saturation) and the RCCB camera (R/C/B responses with NIR
// leakage, HDR, global tone mapping, noise, raw RCCB mosaic and a bilinear demosaicing step).
// Noise is drawn from Generator::block(pixel index) only, so it does not depend on the thread that shades a pixel.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <vector>

#include "../core/error.hpp"
#include "../core/generator.hpp"
#include "../core/tensor.hpp"
#include "gating.hpp"

namespace gatedrccb::imaging {

struct GatedSensorConfig {
  GatingConfig gating = GatingConfig::defaults();
  double gain_e_per_dn = 4.0;   // conversion gain: electrons per DN (shot-noise variance in DN = signal / gain)
  double read_noise_dn = 2.0;   // Gaussian read noise [DN]
  double passive_dark = 87.0 / 1023.0;
  // Passive HDR captures (paper §3): 21 µs and 108 µs by day, 805 µs and 1745 µs at night.
  std::array<double, 2> exposure_day_us = {21.0, 108.0};
  std::array<double, 2> exposure_night_us = {805.0, 1745.0};
  // Normalised intensity per µs of exposure per unit of NIR radiance (simulator units, see simulator.hpp).
  double passive_gain = 0.0155;
  // Effective ambient integration of one active slice [µs]: Λ = passive_gain · ambient_us · L_nir.
  double ambient_us = 15.0;
  bool noise = true;
};

// Poisson(λ) from one uniform (inversion, exact) for λ < 64, else the normal approximation λ + √λ·n.
inline double poisson_draw(double lambda, double u, double n) {
  if (!(lambda > 0)) return 0;
  if (lambda < 64) {
    double p = std::exp(-lambda), F = p;
    int k = 0;
    while (u > F && k < 400) {
      ++k;
      p *= lambda / k;
      F += p;
    }
    return k;
  }
  return std::max(0.0, std::round(lambda + std::sqrt(lambda) * n));
}

// One 10-bit sample in DN: dark + Poisson(signal)/gain + read noise, rounded, clipped to [0, 1023].
// signal and dark in normalised units (DN/1023); `g` and `index` pick the counter for this pixel and capture.
inline double gated_sample_dn(double signal, double dark, const GatedSensorConfig& cfg, const Generator& g,
                              uint64_t index) {
  double dn = std::max(0.0, signal) * 1023.0;
  if (cfg.noise) {
    const auto w = g.block(index);
    const double u = Generator::to_unit_double(w[0], w[1]);
    const auto nn = Generator::box_muller(g.block(index ^ 0x8000000000000000ull));
    dn = poisson_draw(dn * cfg.gain_e_per_dn, u, nn[0]) / cfg.gain_e_per_dn + cfg.read_noise_dn * nn[1];
  }
  return std::min(1023.0, std::max(0.0, std::round(dn + dark * 1023.0)));
}

struct RccbSensorConfig {
  // Response to 808 nm relative to each channel's visible response (no IR-cut filter: every channel leaks).
  std::array<double, 3> nir_leak = {0.9, 1.0, 0.8};
  double clear_gain = 1.3;  // the clear channel gathers ≈ 30 % more light than a green one (paper §3)
  double read_noise_e = 3.0;
  double e_per_unit_day = 20000.0, e_per_unit_night = 400000.0;  // electrons per radiance unit (exposure)
  double hdr_db = 140.0;    // on-sensor HDR range: linear signals are kept to 10^(140/20) × the noise floor
  double key = 0.18;        // tone mapping: Reinhard with the log-average luminance mapped to `key`
  bool noise = true;
};

// Channel radiances R, C, B from linear scene radiance in R, G, B and at 808 nm.
inline std::array<double, 3> rccb_response(const std::array<double, 3>& rgb, double nir, const RccbSensorConfig& c) {
  return {rgb[0] + c.nir_leak[0] * nir, c.clear_gain * (rgb[0] + rgb[1] + rgb[2]) / 3.0 + c.nir_leak[1] * nir,
          rgb[2] + c.nir_leak[2] * nir};
}

// Shot + read noise on a linear channel value x (scene radiance units); e_per_unit: electrons per radiance unit
// at the capture's exposure (longer exposures at night). HDR: values are kept from the noise floor up to
// 10^(hdr_db/20) × that floor instead of clipping at one full well.
inline double rccb_noisy(double x, double e_per_unit, const RccbSensorConfig& c, const Generator& g, uint64_t index) {
  const double floor = c.read_noise_e / e_per_unit, ceil = floor * std::pow(10.0, c.hdr_db / 20.0);
  if (!c.noise) return std::min(ceil, std::max(0.0, x));
  const auto nn = Generator::box_muller(g.block(index));
  const double e = std::max(0.0, x) * e_per_unit;
  const double v = (e + std::sqrt(e) * nn[0] + c.read_noise_e * nn[1]) / e_per_unit;
  return std::min(ceil, std::max(0.0, v));
}

// Reinhard global operator: y = L·s/(1 + L·s) with s = key / log-average, then sRGB-like gamma, in [0, 1].
inline double tone_map(double x, double scale) {
  const double l = std::max(0.0, x) * scale;
  return std::pow(l / (1.0 + l), 1.0 / 2.2);
}

// RCCB colour filter array, 2×2 tile [R C; C B]: 0 = R, 1 = C, 2 = B at pixel (y, x).
inline int rccb_cfa(int64_t y, int64_t x) { return (y & 1) == 0 ? ((x & 1) == 0 ? 0 : 1) : ((x & 1) == 0 ? 1 : 2); }

// 3×H×W (R, C, B) -> 1×H×W raw mosaic.
template <class T>
Tensor<T> rccb_mosaic(const Tensor<T>& img) {
  check(img.dim() == 3 && img.size(0) == 3, "rccb_mosaic", "expected a 3×H×W image, got ", img.shape());
  const int64_t h = img.size(1), w = img.size(2);
  const Tensor<T> c = img.detached_contiguous();
  Tensor<T> out = Tensor<T>::empty({1, h, w});
  for (int64_t y = 0; y < h; ++y)
    for (int64_t x = 0; x < w; ++x) out.data()[y * w + x] = c.data()[(rccb_cfa(y, x) * h + y) * w + x];
  return out;
}

// 1×H×W raw mosaic -> 3×H×W by bilinear interpolation of each channel's samples in the 3×3 neighbourhood.
template <class T>
Tensor<T> rccb_demosaic(const Tensor<T>& raw) {
  check(raw.dim() == 3 && raw.size(0) == 1, "rccb_demosaic", "expected a 1×H×W mosaic, got ", raw.shape());
  const int64_t h = raw.size(1), w = raw.size(2);
  const Tensor<T> c = raw.detached_contiguous();
  Tensor<T> out = Tensor<T>::empty({3, h, w});
  const T* r = c.data();
  for (int64_t y = 0; y < h; ++y)
    for (int64_t x = 0; x < w; ++x) {
      const int own = rccb_cfa(y, x);
      for (int ch = 0; ch < 3; ++ch) {
        T v;
        if (ch == own) {
          v = r[y * w + x];
        } else {
          double s = 0, n = 0;
          for (int64_t dy = -1; dy <= 1; ++dy)
            for (int64_t dx = -1; dx <= 1; ++dx) {
              const int64_t yy = y + dy, xx = x + dx;
              if (yy < 0 || yy >= h || xx < 0 || xx >= w || rccb_cfa(yy, xx) != ch) continue;
              // 4-neighbours weigh twice the diagonals (bilinear on the CFA lattice).
              const double wt = (dx == 0 || dy == 0) ? 2.0 : 1.0;
              s += wt * double(r[yy * w + xx]), n += wt;
            }
          v = T(n > 0 ? s / n : 0.0);
        }
        out.data()[(ch * h + y) * w + x] = v;
      }
    }
  return out;
}

// For pictures: approximate RGB from RCCB (G = C/clear_gain·3 − R − B, NIR leakage ignored), same units.
inline std::array<double, 3> rccb_to_rgb(double r, double c, double b, double clear_gain = 1.3) {
  return {r, std::max(0.0, 3.0 * c / clear_gain - r - b), b};
}

}  // namespace gatedrccb::imaging
