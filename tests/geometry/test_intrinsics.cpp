// Intrinsics (scaling, cropping), plumb-bob distortion and undistortion, rectification grids, depth <-> disparity,
// quaternion poses.
#include <doctest/doctest.h>

#include <cmath>

#include <gatedrccb/core.hpp>
#include <gatedrccb/geometry/disparity.hpp>
#include <gatedrccb/geometry/intrinsics.hpp>
#include <gatedrccb/geometry/se3.hpp>

#include "gradcheck.hpp"

using gatedrccb::Shape;
using gatedrccb::Tensor;
namespace gr = gatedrccb;
namespace geo = gatedrccb::geometry;
using TD = Tensor<double>;
using TF = Tensor<float>;

namespace {
// The Gated Stereo left camera (docs/GATED.md, "Calibration files").
const geo::Intrinsics kLeft(2327.21974, 2321.645198, 668.001905, 261.468935, 1280, 720);
const geo::Distortion kLeftD = geo::Distortion::from_vector({0.299878, -0.841031, -0.001465, 0.004877, 0});
}  // namespace

TEST_CASE("Intrinsics from K / P, matrix, projection round trip") {
  auto k = geo::Intrinsics::from_K({100, 0, 50, 0, 120, 40, 0, 0, 1}, 101, 81);
  CHECK(k.fx == 100);
  CHECK(k.fy == 120);
  CHECK(k.cy == 40);
  auto p = geo::Intrinsics::from_K({2401.08, 0, 703.05, -1833.12, 0, 2401.08, 263.59, 0, 0, 0, 1, 0});
  CHECK(p.cx == 703.05);
  CHECK(p.fy == 2401.08);
  TD M = k.matrix<double>(2);
  CHECK(M.shape() == Shape{2, 3, 3});
  CHECK(M.to_vector()[9 + 2] == 50);
  auto X = k.backproject(7, 9, 3.5);
  auto uv = k.project(X[0], X[1], X[2]);
  CHECK_CLOSE(uv[0], 7, 1e-14);
  CHECK_CLOSE(uv[1], 9, 1e-14);
  CHECK_GR_ERROR(geo::Intrinsics::from_K({100, 1, 50, 0, 120, 40, 0, 0, 1}), "Intrinsics::from_K:", "skew");
  CHECK_GR_ERROR(geo::Intrinsics::from_K({1, 2, 3}), "Intrinsics::from_K:", "got 3");
}

TEST_CASE("scaling follows the pixel-centre convention; cropping shifts the principal point") {
  geo::Intrinsics k(100, 80, 49.5, 29.5, 100, 60);  // principal point at the image centre
  auto h = k.resized(50, 30);
  CHECK(h.fx == 50);
  CHECK(h.fy == 40);
  CHECK(h.cx == 24.5);  // still the centre of a 50-px row: (50 - 1) / 2
  CHECK(h.cy == 14.5);
  CHECK(h.width == 50);
  // A point's pixel in the half-size image is (u + 0.5) / 2 - 0.5.
  auto uv = k.project(0.3, -0.2, 2.0), uv2 = h.project(0.3, -0.2, 2.0);
  CHECK_CLOSE(uv2[0], (uv[0] + 0.5) / 2 - 0.5, 1e-14);
  CHECK_CLOSE(uv2[1], (uv[1] + 0.5) / 2 - 0.5, 1e-14);
  auto c = k.cropped(10, 5, 80, 50);
  CHECK(c.cx == 39.5);
  CHECK(c.cy == 24.5);
  CHECK_GR_ERROR(k.cropped(30, 0, 80, 50), "Intrinsics::cropped:", "exceeds");
  CHECK_GR_ERROR(geo::Intrinsics(1, 1, 0, 0).resized(10, 10), "Intrinsics::resized:", "unknown");
  CHECK_GR_ERROR(k.scaled(0, 1), "Intrinsics::scaled:", "positive");
}

TEST_CASE("plumb-bob distortion by hand and undistortion round trips") {
  geo::Distortion d;
  d.k1 = 0.1;
  auto r = d.distort(0.5, 0.0);  // 0.5 (1 + 0.1 · 0.25)
  CHECK_CLOSE(r[0], 0.5125, 1e-15);
  CHECK(r[1] == 0.0);
  geo::Distortion t;
  t.p1 = 0.01;
  t.p2 = 0.02;
  auto q = t.distort(0.2, 0.1);  // r² = 0.05: x += 2·0.01·0.02 + 0.02(0.05 + 0.08), y += 0.01(0.05 + 0.02) + 2·0.02·0.02
  CHECK_CLOSE(q[0], 0.2 + 0.0004 + 0.0026, 1e-14);
  CHECK_CLOSE(q[1], 0.1 + 0.0007 + 0.0008, 1e-14);
  // Over the whole 1280×720 image of the real left camera: undistort(distort(p)) = p to 1e-9 px.
  std::vector<double> pts;
  for (int v = 0; v <= 720; v += 90)
    for (int u = 0; u <= 1280; u += 160) pts.insert(pts.end(), {double(u), double(v)});
  TD P = TD::from_vector({int64_t(pts.size() / 2), 2}, pts);
  TD back = geo::undistort_points(geo::distort_points(P, kLeft, kLeftD), kLeft, kLeftD);
  auto a = P.to_vector(), b = back.to_vector();
  double worst = 0;
  for (size_t i = 0; i < a.size(); ++i) worst = std::max(worst, std::abs(a[i] - b[i]));
  CHECK(worst < 1e-9);
  // The principal point does not move.
  TD pp = TD::from_vector({1, 2}, {kLeft.cx, kLeft.cy});
  CHECK_CLOSE(geo::distort_points(pp, kLeft, kLeftD).to_vector()[0], kLeft.cx, 1e-15);
  CHECK(geo::Distortion::from_vector({0.2}).k1 == 0.2);
  CHECK_GR_ERROR(geo::Distortion::from_vector({0, 0, 0, 0, 0, 0.1}), "Distortion::from_vector:", "plumb_bob");
  CHECK_GR_ERROR(geo::distort_points(TD::zeros({3}), kLeft, kLeftD), "distort_points:", "[3]");
}

TEST_CASE("rectification grid: identity without distortion, distort_points with it") {
  geo::Intrinsics k(5, 5, 2, 1.5, 5, 4);
  for (bool ac : {false, true}) {
    TD g = geo::rectification_grid<double>(k, geo::Distortion{}, {}, k, {4, 5}, {4, 5}, ac);
    CHECK(g.shape() == Shape{1, 4, 5, 2});
    auto v = g.to_vector();
    // atol: the grid's centre column/row is 0.
    for (int64_t y = 0; y < 4; ++y)
      for (int64_t x = 0; x < 5; ++x) {
        CHECK_CLOSE_ABS(v[size_t((y * 5 + x) * 2)], ac ? 2.0 * x / 4 - 1 : (2.0 * x + 1) / 5 - 1, 1e-14, 1e-15);
        CHECK_CLOSE_ABS(v[size_t((y * 5 + x) * 2 + 1)], ac ? 2.0 * y / 3 - 1 : (2.0 * y + 1) / 4 - 1, 1e-14, 1e-15);
      }
  }
  // With the real distortion, the grid points at the distorted pixel (un-normalised here).
  TD g = geo::rectification_grid<double>(kLeft, kLeftD, {1, 0, 0, 0, 1, 0, 0, 0, 1}, kLeft, {720, 1280}, {720, 1280}, false);
  TD pix = TD::from_vector({1, 2}, {100, 50});
  auto d = geo::distort_points(pix, kLeft, kLeftD).to_vector();
  const size_t o = size_t((50 * 1280 + 100) * 2);
  CHECK_CLOSE(((g.to_vector()[o] + 1) * 1280 - 1) / 2, d[0], 1e-12);
  CHECK_CLOSE(((g.to_vector()[o + 1] + 1) * 720 - 1) / 2, d[1], 1e-12);
  // A rectification rotation R: the output ray r maps to Rᵀ r in the raw frame. 90° about z swaps axes.
  geo::Intrinsics s(1, 1, 0, 0);
  TD gr90 = geo::rectification_grid<double>(s, geo::Distortion{}, {0, -1, 0, 1, 0, 0, 0, 0, 1}, s, {1, 2}, {2, 2}, true);
  // Output pixel (u=1, v=0): ray (1, 0, 1) -> Rᵀ ray = (0, -1, 1) -> raw pixel (0, -1) -> normalised (-1, -3).
  CHECK_CLOSE(gr90.to_vector()[2], -1, 1e-15);
  CHECK_CLOSE(gr90.to_vector()[3], -3, 1e-15);
  CHECK_GR_ERROR(geo::rectification_grid<double>(k, geo::Distortion{}, {1, 0}, k, {4, 5}, {4, 5}, false),
                 "rectification_grid:", "R");
}

TEST_CASE("depth <-> disparity") {
  const double f = 2401.082713, b = 0.76346;
  TD z = TD::from_vector({4}, {3, 160, 0, -1});
  auto d = geo::disparity_from_depth(z, f, b).to_vector();
  // rtol 1e-3: the document's values are rounded to 3-4 digits (f·b/z itself is checked by the round trip).
  CHECK_CLOSE(d[0], 611.0, 1e-3);  // docs/GATED.md: about 611 px at 3 m
  CHECK_CLOSE(d[1], 11.46, 1e-3);  // and 11.5 px at 160 m
  CHECK(d[2] == 0);
  CHECK(d[3] == 0);
  auto zz = geo::depth_from_disparity(geo::disparity_from_depth(z, f, b), f, b).to_vector();
  CHECK_CLOSE(zz[0], 3, 1e-14);
  CHECK_CLOSE(zz[1], 160, 1e-14);
  CHECK(zz[2] == 0);
  TF nan = geo::depth_from_disparity(TF::from_vector({1}, {NAN}), 10.0, 1.0);
  CHECK(std::isnan(nan.item()));
  CHECK_GR_ERROR(geo::depth_from_disparity(z, -1.0, 1.0), "depth_from_disparity:", "positive");
  using V = std::vector<TD>;
  gradcheck::check_all({
      {"disparity_from_depth", [](const V& v) { return geo::disparity_from_depth(v[0], 2.0, 0.5); },
       {gradcheck::uniform({2, 3}, 1, 0.5, 3)}},
      {"depth_from_disparity", [](const V& v) { return geo::depth_from_disparity(v[0], 3.0, 0.5); },
       {TD::from_vector({3}, {0.7, 1.3, 2.5})}},
  });
  // Invalid (non-positive) entries get gradient 0 (central differences are meaningless across the jump at 0).
  TD x = TD::from_vector({3}, {0.5, 0, -2});
  x.requires_grad_(true);
  geo::depth_from_disparity(x, 2.0, 1.0).backward(TD::ones({3}));
  CHECK(x.grad().to_vector() == std::vector<double>{-8, 0, 0});
}

TEST_CASE("pose_from_quaternion") {
  // 90° about z: q = (0, 0, sin 45°, cos 45°).
  TD P = geo::pose_from_quaternion<double>(0, 0, std::sqrt(0.5), std::sqrt(0.5), 1, 2, 3);
  TD E = geo::pose_from_axis_angle(TD::from_vector({1, 3}, {0, 0, M_PI / 2}), TD::from_vector({1, 3}, {1, 2, 3}));
  auto p = P.to_vector(), e = E.to_vector();
  // atol: entries that are 0 come out as cos(π/2) = 6e-17 or 1 − 2·0.5000000000000001.
  for (size_t i = 0; i < 16; ++i) CHECK_CLOSE_ABS(p[i], e[i], 1e-14, 1e-15);
  // Not normalised on input: same result.
  TD Q = geo::pose_from_quaternion<double>(0, 0, 2, 2, 1, 2, 3);
  CHECK_CLOSE(Q.to_vector()[1], -1, 1e-15);
  CHECK_GR_ERROR(geo::pose_from_quaternion<double>(0, 0, 0, 0, 0, 0, 0), "pose_from_quaternion:");
}
