#pragma once
// Pictures a person looks at, in the presentation layer (imaging/ is the physics of the sensors; these only draw):
// every function returns 3×H×W RGB in [0, 1] (save with viz::save_rgb). Colourised depth with the turbo colour map,
// the three gated slices colour-coded as R, G, B as in the paper's Fig. 1, absolute-error maps, semantic classes,
// LiDAR over an image and RCCB shown as RGB. contact_sheet.hpp tiles them into one labelled picture.
#include <algorithm>
#include <array>
#include <cmath>
#include <string>
#include <vector>

#include "../core/tensor.hpp"
#include "../imaging/scene.hpp"
#include "../imaging/sensors.hpp"

namespace gatedrccb::viz {

// Turbo colour map (Mikhailov 2019) through its published polynomial approximation; t in [0, 1].
inline std::array<double, 3> turbo(double t) {
  t = std::min(1.0, std::max(0.0, t));
  const double t2 = t * t, t3 = t2 * t, t4 = t3 * t, t5 = t4 * t;
  const double r = 0.13572138 + 4.61539260 * t - 42.66032258 * t2 + 132.13108234 * t3 - 152.94239396 * t4 + 59.28637943 * t5;
  const double g = 0.09140261 + 2.19418839 * t + 4.84296658 * t2 - 14.18503333 * t3 + 4.27729857 * t4 + 2.82956604 * t5;
  const double b = 0.10667330 + 12.64194608 * t - 60.58204836 * t2 + 110.36276771 * t3 - 89.90310912 * t4 + 27.34824973 * t5;
  auto c = [](double v) { return std::min(1.0, std::max(0.0, v)); };
  return {c(r), c(g), c(b)};
}

namespace detail {
inline void check_map(const Tensor<float>& t, const char* op) {
  check(t.defined() && t.dim() == 3 && t.size(0) == 1, op, "expected a 1×H×W map, got ", t.defined() ? t.shape() : Shape{});
}
}  // namespace detail

// Depth [m] -> turbo, near red, far blue (t = 1 − d/max_depth); 0 or non-finite (no data) -> black.
inline Tensor<float> colorize_depth(const Tensor<float>& depth, double max_depth = 160.0) {
  detail::check_map(depth, "colorize_depth");
  const int64_t h = depth.size(1), w = depth.size(2), hw = h * w;
  const std::vector<float> d = depth.to_vector();
  Tensor<float> out = Tensor<float>::zeros({3, h, w});
  for (int64_t i = 0; i < hw; ++i) {
    if (!(d[size_t(i)] > 0) || !std::isfinite(d[size_t(i)])) continue;
    // Inverse-depth-like spacing (square root) so that far structure stays readable.
    const auto c = turbo(1.0 - std::sqrt(std::min(1.0, d[size_t(i)] / max_depth)));
    for (int k = 0; k < 3; ++k) out.data()[k * hw + i] = float(c[size_t(k)]);
  }
  return out;
}

// The three slices (3×H×W in DN or normalised units) as R, G, B: dark level removed, each scaled by the 99.5th
// percentile of all three (so the slices keep their relative brightness), gamma 1/2.2.
inline Tensor<float> slices_rgb(const Tensor<float>& slices, std::array<double, 3> dark = {87, 70, 87}) {
  check(slices.defined() && slices.dim() == 3 && slices.size(0) == 3, "slices_rgb", "expected 3×H×W, got ",
        slices.defined() ? slices.shape() : Shape{});
  const int64_t h = slices.size(1), w = slices.size(2), hw = h * w;
  std::vector<float> v = slices.to_vector();
  double mx = 0;
  for (float x : v) mx = std::max(mx, double(x));
  if (mx <= 1.0) dark = {dark[0] / 1023, dark[1] / 1023, dark[2] / 1023};
  for (int k = 0; k < 3; ++k)
    for (int64_t i = 0; i < hw; ++i) v[size_t(k * hw + i)] = float(std::max(0.0, v[size_t(k * hw + i)] - dark[size_t(k)]));
  std::vector<float> s(v);
  const size_t q = std::min(s.size() - 1, size_t(double(s.size()) * 0.995));
  std::nth_element(s.begin(), s.begin() + long(q), s.end());
  const double scale = s[q] > 0 ? 1.0 / s[q] : 1.0;
  for (float& x : v) x = float(std::pow(std::min(1.0, x * scale), 1.0 / 2.2));
  return Tensor<float>::from_vector({3, h, w}, v);
}

// |pred − gt| where gt > 0, as turbo over [0, max_err] m; no ground truth -> dark grey.
inline Tensor<float> error_map(const Tensor<float>& pred, const Tensor<float>& gt, double max_err = 10.0) {
  detail::check_map(pred, "error_map");
  detail::check_map(gt, "error_map");
  check(pred.shape() == gt.shape(), "error_map", "prediction ", pred.shape(), " and ground truth ", gt.shape(), " differ");
  const int64_t h = gt.size(1), w = gt.size(2), hw = h * w;
  const std::vector<float> p = pred.to_vector(), g = gt.to_vector();
  Tensor<float> out = Tensor<float>::full({3, h, w}, 0.08f);
  for (int64_t i = 0; i < hw; ++i) {
    if (!(g[size_t(i)] > 0)) continue;
    const auto c = turbo(std::abs(double(p[size_t(i)]) - g[size_t(i)]) / max_err);
    for (int k = 0; k < 3; ++k) out.data()[k * hw + i] = float(c[size_t(k)]);
  }
  return out;
}

inline std::array<double, 3> class_colour(int c) {
  static const double pal[imaging::kNumClasses][3] = {
      {0.50, 0.25, 0.50}, {1.00, 1.00, 1.00}, {0.96, 0.14, 0.91}, {0.71, 0.65, 0.71}, {0.27, 0.27, 0.27},
      {0.60, 0.60, 0.60}, {0.86, 0.86, 0.00}, {0.42, 0.56, 0.14}, {0.00, 0.00, 0.56}, {0.86, 0.08, 0.24},
      {1.00, 0.50, 0.00}, {0.27, 0.51, 0.71}, {0.60, 0.98, 0.60}};
  if (c < 0 || c >= imaging::kNumClasses) return {0, 0, 0};
  return {pal[c][0], pal[c][1], pal[c][2]};
}

inline Tensor<float> colorize_classes(const Tensor<float>& cls) {
  detail::check_map(cls, "colorize_classes");
  const int64_t h = cls.size(1), w = cls.size(2), hw = h * w;
  const std::vector<float> c = cls.to_vector();
  Tensor<float> out = Tensor<float>::empty({3, h, w});
  for (int64_t i = 0; i < hw; ++i) {
    const auto col = class_colour(int(c[size_t(i)]));
    for (int k = 0; k < 3; ++k) out.data()[k * hw + i] = float(col[size_t(k)]);
  }
  return out;
}

// A gray image (1×H×W, any range: scaled by its 99th percentile) with LiDAR points drawn as 2×2 turbo dots.
inline Tensor<float> lidar_overlay(const Tensor<float>& gray, const Tensor<float>& lidar, double max_depth = 160.0) {
  detail::check_map(gray, "lidar_overlay");
  detail::check_map(lidar, "lidar_overlay");
  check(gray.shape() == lidar.shape(), "lidar_overlay", "image ", gray.shape(), " and LiDAR ", lidar.shape(), " differ");
  const int64_t h = gray.size(1), w = gray.size(2), hw = h * w;
  std::vector<float> g = gray.to_vector(), s(g);
  const size_t q = std::min(s.size() - 1, size_t(double(s.size()) * 0.99));
  std::nth_element(s.begin(), s.begin() + long(q), s.end());
  const double mn = *std::min_element(g.begin(), g.end()), sc = s[q] > mn ? 1.0 / (s[q] - mn) : 1.0;
  Tensor<float> out = Tensor<float>::empty({3, h, w});
  for (int64_t i = 0; i < hw; ++i)
    for (int k = 0; k < 3; ++k) out.data()[k * hw + i] = float(0.6 * std::min(1.0, (g[size_t(i)] - mn) * sc));
  const std::vector<float> l = lidar.to_vector();
  for (int64_t y = 0; y < h; ++y)
    for (int64_t x = 0; x < w; ++x) {
      const float d = l[size_t(y * w + x)];
      if (!(d > 0)) continue;
      const auto c = turbo(1.0 - std::sqrt(std::min(1.0, d / max_depth)));
      for (int64_t yy = y; yy < std::min(h, y + 2); ++yy)
        for (int64_t xx = x; xx < std::min(w, x + 2); ++xx)
          for (int k = 0; k < 3; ++k) out.data()[k * hw + yy * w + xx] = float(c[size_t(k)]);
    }
  return out;
}

// RCCB (3×H×W tone-mapped R, C, B) -> displayable RGB: undo the Reinhard + gamma tone curve of sensors.hpp,
// recover G from the clear channel in linear light (rccb_to_rgb), tone-map again.
inline Tensor<float> rccb_display(const Tensor<float>& rccb, double clear_gain = 1.3) {
  check(rccb.defined() && rccb.dim() == 3 && rccb.size(0) == 3, "rccb_display", "expected 3×H×W, got ",
        rccb.defined() ? rccb.shape() : Shape{});
  const int64_t hw = rccb.size(1) * rccb.size(2);
  const std::vector<float> v = rccb.to_vector();
  Tensor<float> out = Tensor<float>::empty(rccb.shape());
  auto untone = [](double y) {
    const double a = std::pow(std::min(0.999, std::max(0.0, y)), 2.2);
    return a / (1.0 - a);
  };
  for (int64_t i = 0; i < hw; ++i) {
    const auto rgb = imaging::rccb_to_rgb(untone(v[size_t(i)]), untone(v[size_t(hw + i)]), untone(v[size_t(2 * hw + i)]), clear_gain);
    for (int k = 0; k < 3; ++k) out.data()[k * hw + i] = float(imaging::tone_map(rgb[size_t(k)], 1.0));
  }
  return out;
}

}  // namespace gatedrccb::viz
