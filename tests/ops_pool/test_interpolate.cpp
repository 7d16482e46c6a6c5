// interpolate: PyTorch's source-index rules (align_corners true/false, the clamp at 0, nearest's floor), hand
// values at the corners, gradients in double for up- and downsampling, errors.
#include <doctest/doctest.h>

#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/interpolate.hpp>

#include "gradcheck.hpp"

using gatedrccb::Int2;
using gatedrccb::InterpMode;
using gatedrccb::Shape;
using TD = gatedrccb::Tensor<double>;
using TF = gatedrccb::Tensor<float>;

namespace {
void check_close(const std::vector<float>& a, const std::vector<float>& b) {
  CHECK_ALL_CLOSE(a, b, 1e-6, 1e-7);  // atol: some expected values are 0
}
}  // namespace

TEST_CASE("interpolate bilinear, align_corners=false: PyTorch's corners and half-pixel centres") {
  TF x = TF::from_vector({1, 1, 2, 2}, {0, 1, 2, 3});
  // Source index max((o + 0.5)/2 - 0.5, 0) = 0, 0.25, 0.75, 1.25 (-> clamped tap): the corners copy the input.
  check_close(gatedrccb::interpolate(x, 4, InterpMode::Bilinear, false).to_vector(),
              {0, 0.25f, 0.75f, 1, 0.5f, 0.75f, 1.25f, 1.5f, 1.5f, 1.75f, 2.25f, 2.5f, 2, 2.25f, 2.75f, 3});
  // Downsampling 4 -> 2 samples at 0.5 and 2.5.
  TF r = TF::from_vector({1, 1, 1, 4}, {0, 1, 2, 3});
  check_close(gatedrccb::interpolate(r, Int2(1, 2), InterpMode::Bilinear, false).to_vector(), {0.5f, 2.5f});
  // To one pixel: source 1.5, the mean of the middle two.
  check_close(gatedrccb::interpolate(r, Int2(1, 1), InterpMode::Bilinear, false).to_vector(), {1.5f});
  // Same size: identity.
  check_close(gatedrccb::interpolate(r, Int2(1, 4), InterpMode::Bilinear, false).to_vector(), {0, 1, 2, 3});
}

TEST_CASE("interpolate bilinear, align_corners=true: corners aligned, scale (in-1)/(out-1)") {
  TF x = TF::from_vector({1, 1, 2, 2}, {0, 1, 2, 3});
  check_close(gatedrccb::interpolate(x, 3, InterpMode::Bilinear, true).to_vector(), {0, 0.5f, 1, 1, 1.5f, 2, 2, 2.5f, 3});
  TF r = TF::from_vector({1, 1, 1, 4}, {0, 1, 2, 3});
  // 4 -> 3: sources 0, 1.5, 3.
  check_close(gatedrccb::interpolate(r, Int2(1, 3), InterpMode::Bilinear, true).to_vector(), {0, 1.5f, 3});
  // out == 1: scale 0, the first pixel.
  check_close(gatedrccb::interpolate(r, Int2(1, 1), InterpMode::Bilinear, true).to_vector(), {0});
}

TEST_CASE("interpolate nearest: floor(o * in / out)") {
  TF r = TF::from_vector({1, 1, 1, 3}, {10, 20, 30});
  check_close(gatedrccb::interpolate(r, Int2(1, 6), InterpMode::Nearest, false).to_vector(), {10, 10, 20, 20, 30, 30});
  // 3 -> 5: 0, 0.6, 1.2, 1.8, 2.4 floored.
  check_close(gatedrccb::interpolate(r, Int2(1, 5), InterpMode::Nearest, false).to_vector(), {10, 10, 20, 20, 30});
  TF f = TF::from_vector({1, 1, 1, 5}, {1, 2, 3, 4, 5});
  // 5 -> 3: 0, 1.67, 3.33.
  check_close(gatedrccb::interpolate(f, Int2(1, 3), InterpMode::Nearest, false).to_vector(), {1, 2, 4});
  CHECK(gatedrccb::interpolate(TF::ones({2, 3, 4, 5}), Int2(7, 2), InterpMode::Nearest, false).shape() ==
        Shape{2, 3, 7, 2});
}

TEST_CASE("interpolate gradients: both modes, both align_corners, up and down, sizes 1") {
  TD x = gradcheck::uniform({2, 2, 3, 4}, 21), o = gradcheck::uniform({1, 1, 1, 1}, 22),
     big = gradcheck::uniform({1, 2, 7, 6}, 23);
  using V = std::vector<TD>;
  std::vector<gradcheck::Case> cs;
  for (bool ac : {false, true}) {
    cs.push_back({ac ? "bilinear up ac" : "bilinear up", [ac](const V& v) { return gatedrccb::interpolate(v[0], Int2(7, 9), InterpMode::Bilinear, ac); }, {x}});
    cs.push_back({ac ? "bilinear down ac" : "bilinear down", [ac](const V& v) { return gatedrccb::interpolate(v[0], Int2(3, 2), InterpMode::Bilinear, ac); }, {big}});
    cs.push_back({ac ? "bilinear mixed ac" : "bilinear mixed", [ac](const V& v) { return gatedrccb::interpolate(v[0], Int2(5, 3), InterpMode::Bilinear, ac); }, {big}});
    cs.push_back({ac ? "bilinear to 1 ac" : "bilinear to 1", [ac](const V& v) { return gatedrccb::interpolate(v[0], 1, InterpMode::Bilinear, ac); }, {x}});
    cs.push_back({ac ? "bilinear from 1 ac" : "bilinear from 1", [ac](const V& v) { return gatedrccb::interpolate(v[0], Int2(3, 2), InterpMode::Bilinear, ac); }, {o}});
  }
  cs.push_back({"nearest up", [](const V& v) { return gatedrccb::interpolate(v[0], Int2(6, 10), InterpMode::Nearest, false); }, {x}});
  cs.push_back({"nearest down", [](const V& v) { return gatedrccb::interpolate(v[0], Int2(3, 4), InterpMode::Nearest, false); }, {big}});
  cs.push_back({"nearest from 1", [](const V& v) { return gatedrccb::interpolate(v[0], 3, InterpMode::Nearest, false); }, {o}});
  gradcheck::check_all(cs);
}

TEST_CASE("interpolate: bad arguments name the op and the shape") {
  TF x = TF::zeros({1, 3, 4, 4});
  CHECK_GR_ERROR(gatedrccb::interpolate(x, 8, InterpMode::Nearest, true), "interpolate:", "align_corners", "Nearest");
  CHECK_GR_ERROR(gatedrccb::interpolate(TF::zeros({3, 4, 4}), 8, InterpMode::Bilinear, false), "interpolate:", "[3,4,4]");
  CHECK_GR_ERROR(gatedrccb::interpolate(x, Int2(0, 3), InterpMode::Bilinear, false), "interpolate:", "size", "[1,3,4,4]");
}
