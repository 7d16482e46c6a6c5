#pragma once
// A labelled contact sheet of one simulated frame (all four cameras plus its ground truth), and the tiling and
// text drawing it is made of (stb_easy_font; labels are white on a darkened box).
#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include <stb_easy_font.h>

#include "../core/tensor.hpp"
#include "../imaging/simulator.hpp"
#include "colorize.hpp"

namespace gatedrccb::viz {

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
inline Tensor<float> contact_sheet(const imaging::FrameData& f, double max_depth = 160.0) {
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

}  // namespace gatedrccb::viz
