#pragma once
// Pictures a person looks at (all return 3×H×W RGB in [0, 1]; save with io::save_png8 after ×255, or use
// save_rgb): colourised depth with the turbo colour map, the three gated slices colour-coded as R, G, B as in the
// paper's Fig. 1, absolute-error maps, semantic classes, LiDAR over an image, and a labelled contact sheet of one
// simulated frame from all four cameras plus its ground truth.
#include <algorithm>
#include <array>
#include <cmath>
#include <string>
#include <vector>

#include <stb_easy_font.h>

#include "../core/tensor.hpp"
#include "../io/image.hpp"
#include "scene.hpp"
#include "sensors.hpp"
#include "simulator.hpp"

namespace gatedrccb::imaging {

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
  static const double pal[kNumClasses][3] = {
      {0.50, 0.25, 0.50}, {1.00, 1.00, 1.00}, {0.96, 0.14, 0.91}, {0.71, 0.65, 0.71}, {0.27, 0.27, 0.27},
      {0.60, 0.60, 0.60}, {0.86, 0.86, 0.00}, {0.42, 0.56, 0.14}, {0.00, 0.00, 0.56}, {0.86, 0.08, 0.24},
      {1.00, 0.50, 0.00}, {0.27, 0.51, 0.71}, {0.60, 0.98, 0.60}};
  if (c < 0 || c >= kNumClasses) return {0, 0, 0};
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
    const auto rgb = rccb_to_rgb(untone(v[size_t(i)]), untone(v[size_t(hw + i)]), untone(v[size_t(2 * hw + i)]), clear_gain);
    for (int k = 0; k < 3; ++k) out.data()[k * hw + i] = float(tone_map(rgb[size_t(k)], 1.0));
  }
  return out;
}

// Area-average / nearest resize of a C×H×W image to C×h×w (for tiles of different resolutions).
inline Tensor<float> resize_area(const Tensor<float>& img, int64_t oh, int64_t ow) {
  check(img.defined() && img.dim() == 3 && oh > 0 && ow > 0, "resize_area", "expected C×H×W and a positive size");
  const int64_t c = img.size(0), h = img.size(1), w = img.size(2);
  const std::vector<float> v = img.to_vector();
  Tensor<float> out = Tensor<float>::empty({c, oh, ow});
  for (int64_t k = 0; k < c; ++k)
    for (int64_t y = 0; y < oh; ++y)
      for (int64_t x = 0; x < ow; ++x) {
        const int64_t y0 = y * h / oh, y1 = std::max(y0 + 1, (y + 1) * h / oh);
        const int64_t x0 = x * w / ow, x1 = std::max(x0 + 1, (x + 1) * w / ow);
        double s = 0;
        for (int64_t yy = y0; yy < y1; ++yy)
          for (int64_t xx = x0; xx < x1; ++xx) s += v[size_t((k * h + yy) * w + xx)];
        out.data()[(k * oh + y) * ow + x] = float(s / double((y1 - y0) * (x1 - x0)));
      }
  return out;
}

// Writes `text` into a 3×H×W image at (x, y) with stb_easy_font (white on a dark box), `size` pixels per font unit.
inline void draw_label(Tensor<float>& img, const std::string& text, int64_t x0, int64_t y0, int size = 1) {
  const int64_t h = img.size(1), w = img.size(2), hw = h * w;
  std::vector<char> buf(text.size() * 300 + 64);
  std::string t = text;
  const int quads = stb_easy_font_print(0, 0, &t[0], nullptr, buf.data(), int(buf.size()));
  const int tw = stb_easy_font_width(&t[0]) * size, th = 8 * size;
  for (int64_t y = y0; y < std::min(h, y0 + th + 3); ++y)
    for (int64_t x = x0; x < std::min(w, x0 + tw + 4); ++x)
      for (int k = 0; k < 3; ++k) img.data()[k * hw + y * w + x] *= 0.35f;
  for (int q = 0; q < quads; ++q) {
    const float* vtx = reinterpret_cast<const float*>(buf.data() + q * 64);
    const float qx0 = vtx[0], qy0 = vtx[1], qx1 = vtx[8], qy1 = vtx[9];  // vertices 0 and 2 (16 bytes each)
    for (int64_t y = y0 + 2 + int64_t(std::min(qy0, qy1) * size); y < y0 + 2 + int64_t(std::max(qy0, qy1) * size); ++y)
      for (int64_t x = x0 + 2 + int64_t(std::min(qx0, qx1) * size); x < x0 + 2 + int64_t(std::max(qx0, qx1) * size); ++x)
        if (y >= 0 && y < h && x >= 0 && x < w)
          for (int k = 0; k < 3; ++k) img.data()[k * hw + y * w + x] = 1.0f;
  }
}

// Tiles (each 3×h×w after resize to the first tile's size) in a grid of `cols` columns, with labels.
inline Tensor<float> tile_grid(const std::vector<Tensor<float>>& tiles, const std::vector<std::string>& labels, int64_t cols) {
  check(!tiles.empty() && cols >= 1, "tile_grid", "need at least one tile");
  const int64_t th = tiles[0].size(1), tw = tiles[0].size(2), gap = 2;
  const int64_t rows = (int64_t(tiles.size()) + cols - 1) / cols;
  const int64_t H = rows * th + (rows - 1) * gap, W = cols * tw + (cols - 1) * gap;
  Tensor<float> out = Tensor<float>::full({3, H, W}, 1.0f);
  const int label_size = tw >= 600 ? 2 : 1;
  for (size_t i = 0; i < tiles.size(); ++i) {
    Tensor<float> t = tiles[i].size(1) == th && tiles[i].size(2) == tw ? tiles[i] : resize_area(tiles[i], th, tw);
    if (i < labels.size() && !labels[i].empty()) draw_label(t, labels[i], 2, 2, label_size);
    const int64_t oy = int64_t(i) / cols * (th + gap), ox = int64_t(i) % cols * (tw + gap);
    const std::vector<float> v = t.to_vector();
    for (int k = 0; k < 3; ++k)
      for (int64_t y = 0; y < th; ++y)
        for (int64_t x = 0; x < tw; ++x) out.data()[(k * H + oy + y) * W + ox + x] = v[size_t((k * th + y) * tw + x)];
  }
  return out;
}

// One frame from all four cameras with its ground truth: RCCB left/right, gated slices left/right (Fig. 1
// colours), passive long exposure left / right, exact depth and classes, sparse and accumulated LiDAR.
inline Tensor<float> contact_sheet(const FrameData& f, double max_depth = 160.0) {
  const int64_t h = f.gated_left.size(1), w = f.gated_left.size(2), hw = h * w;
  auto passive = [&](const Tensor<float>& p) {
    std::vector<float> v(p.data() + hw, p.data() + 2 * hw);
    return Tensor<float>::from_vector({1, h, w}, v);
  };
  auto gray3 = [&](const Tensor<float>& g) { return lidar_overlay(g, Tensor<float>::zeros({1, h, w})); };
  const std::string cond = std::string(f.night ? "night" : "day") + (f.fog > 0 ? " fog" : "");
  std::vector<Tensor<float>> tiles = {rccb_display(f.rccb_left), rccb_display(f.rccb_right),
                                      slices_rgb(f.gated_left), slices_rgb(f.gated_right),
                                      gray3(passive(f.passive_left)), gray3(passive(f.passive_right)),
                                      colorize_depth(f.depth_left, max_depth), colorize_classes(f.semantic_left),
                                      lidar_overlay(passive(f.passive_left), f.lidar_sparse, max_depth),
                                      colorize_depth(f.lidar_dense, max_depth)};
  std::vector<std::string> labels = {"RCCB left (" + cond + ")", "RCCB right", "gated left: slices 0/1/2 as R/G/B",
                                     "gated right: slices as RGB", "gated left passive (long exposure)",
                                     "gated right passive (long)", "exact depth (turbo, 0-160 m)", "semantic classes",
                                     "sparse LiDAR (VLS-128-like)", "accumulated LiDAR (<= 220 m)"};
  return tile_grid(tiles, labels, 2);
}

// Saves a 3×H×W image in [0, 1] as an 8-bit PNG.
inline void save_rgb(const std::string& path, const Tensor<float>& img) {
  std::vector<float> v = img.to_vector();
  for (float& x : v) x = std::min(255.f, std::max(0.f, x * 255.f));
  io::save_png8(path, Tensor<float>::from_vector(img.shape(), v));
}

}  // namespace gatedrccb::imaging
