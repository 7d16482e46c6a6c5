#pragma once
// A scalar map (disparity, or any quantity) coloured with the turbo map over a given range, and a scale bar under a
// picture: the colour ramp from the low value (left) to the high value (right), tick marks, and the values of the
// ends and the middle tick written with stb_easy_font (draw_label, contact_sheet.hpp). Returns 3×H×W RGB in [0, 1]
// like the rest of viz/ (save with viz::save_rgb).
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include <stb_easy_font.h>

#include "../core/tensor.hpp"
#include "colorize.hpp"
#include "contact_sheet.hpp"

namespace gatedrccb::viz {

// The smallest and largest finite value of a map and how many values are finite (lo = hi = 0 when none is).
struct ValueRange {
  double lo = 0, hi = 0;
  int64_t finite = 0;
};

inline ValueRange finite_range(const Tensor<float>& map) {
  check(map.defined(), "finite_range", "undefined tensor");
  ValueRange r;
  for (float v : map.to_vector()) {
    if (!std::isfinite(v)) continue;
    if (r.finite == 0) r.lo = r.hi = v;
    r.lo = std::min(r.lo, double(v)), r.hi = std::max(r.hi, double(v));
    ++r.finite;
  }
  return r;
}

// 1×H×W or H×W -> 3×H×W turbo: t = (v − lo)/(hi − lo) clipped to [0, 1], so `hi` is red and `lo` dark blue (for a
// disparity: near is red, as colorize_depth draws it). Non-finite values (no data) are black; hi <= lo colours
// every finite value with the middle of the map.
inline Tensor<float> colorize_range(const Tensor<float>& map, double lo, double hi) {
  check(map.defined() && (map.dim() == 2 || (map.dim() == 3 && map.size(0) == 1)), "colorize_range",
        "expected a 1×H×W or H×W map, got ", map.defined() ? map.shape() : Shape{});
  const int64_t h = map.size(map.dim() - 2), w = map.size(map.dim() - 1), hw = h * w;
  const std::vector<float> v = map.to_vector();
  Tensor<float> out = Tensor<float>::zeros({3, h, w});
  float* o = out.data();
  const double span = hi - lo;
  for (int64_t i = 0; i < hw; ++i) {
    const double x = v[size_t(i)];
    if (!std::isfinite(x)) continue;
    const auto c = turbo(span > 0 ? (x - lo) / span : 0.5);
    for (int k = 0; k < 3; ++k) o[k * hw + i] = float(c[size_t(k)]);
  }
  return out;
}

namespace detail {
inline std::string format_value(double v, int decimals) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.*f", std::max(0, std::min(6, decimals)), v);
  return buf;
}
inline int64_t text_width(const std::string& s, int size) {
  std::string t = s;
  return int64_t(stb_easy_font_width(&t[0])) * size + 4;  // draw_label's box is 4 pixels wider than the glyphs
}
}  // namespace detail

// Height in pixels of the strip add_scale_bar appends to a picture of width `w`.
inline int64_t scale_bar_height(int64_t w) {
  const int64_t s = w >= 600 ? 2 : 1;
  return 4 + 8 * s + 3 * s + 8 * s + 3 + 3;  // margin, ramp, ticks, label box, margin
}

// `img` (3×H×W) with a strip of scale_bar_height(W) rows under it: the turbo ramp lo (left) .. hi (right) over the
// width less a 4-pixel margin, `ticks` >= 2 white tick marks evenly spaced with the ends included, and the values of
// the two ends (and of the middle tick when `ticks` is odd) in `decimals` decimals wherever they fit without
// overlapping. Labels that do not fit the width are left out; the ramp and ticks are always drawn.
inline Tensor<float> add_scale_bar(const Tensor<float>& img, double lo, double hi, int ticks = 5, int decimals = 1) {
  check(img.defined() && img.dim() == 3 && img.size(0) == 3, "add_scale_bar", "expected a 3×H×W image, got ",
        img.defined() ? img.shape() : Shape{});
  check(ticks >= 2, "add_scale_bar", "ticks must be >= 2, got ", ticks);
  const int64_t H = img.size(1), W = img.size(2), bar = scale_bar_height(W), HO = H + bar;
  const int s = W >= 600 ? 2 : 1;
  Tensor<float> out = Tensor<float>::full({3, HO, W}, 0.1f);
  const std::vector<float> v = img.to_vector();
  float* o = out.data();
  for (int k = 0; k < 3; ++k) std::copy(v.begin() + k * H * W, v.begin() + (k + 1) * H * W, o + k * HO * W);
  const int64_t x0 = std::min<int64_t>(4, W - 1), x1 = std::max<int64_t>(x0, W - 1 - 4);
  const int64_t ramp_y = H + 4, tick_y = ramp_y + 8 * s, label_y = tick_y + 3 * s;
  auto put = [&](int64_t y, int64_t x, const std::array<double, 3>& c) {
    for (int k = 0; k < 3; ++k) o[(k * HO + y) * W + x] = float(c[size_t(k)]);
  };
  for (int64_t x = x0; x <= x1; ++x) {
    const auto c = turbo(x1 > x0 ? double(x - x0) / double(x1 - x0) : 0.5);
    for (int64_t y = ramp_y; y < tick_y; ++y) put(y, x, c);
  }
  std::vector<int64_t> tick_x;
  for (int t = 0; t < ticks; ++t) {
    const int64_t x = x0 + int64_t(std::llround(double(t) * double(x1 - x0) / double(ticks - 1)));
    tick_x.push_back(x);
    for (int64_t y = ramp_y - 1; y < label_y; ++y)
      if (y >= H) put(y, x, {1.0, 1.0, 1.0});
  }
  // Labels: the low end left-aligned at x0, the high end right-aligned at x1, the middle one centred on its tick.
  const std::string tl = detail::format_value(lo, decimals), th = detail::format_value(hi, decimals);
  const int64_t wl = detail::text_width(tl, s), wh = detail::text_width(th, s);
  const bool ends_fit = wl + wh + 4 <= W;
  if (ends_fit) {
    draw_label(out, tl, x0 > 2 ? x0 - 2 : 0, label_y, s);
    draw_label(out, th, std::max<int64_t>(0, x1 + 2 - wh), label_y, s);
  }
  if (ends_fit && ticks % 2 == 1) {
    const std::string tm = detail::format_value(0.5 * (lo + hi), decimals);
    const int64_t wm = detail::text_width(tm, s), xm = tick_x[size_t(ticks / 2)] - wm / 2;
    if (xm >= x0 + wl + 4 && xm + wm + 4 <= x1 + 2 - wh) draw_label(out, tm, xm, label_y, s);
  }
  return out;
}

}  // namespace gatedrccb::viz
