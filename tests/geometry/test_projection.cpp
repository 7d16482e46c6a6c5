// Back-projection, projection, transform_points, warp_grid: hand values, round trips, the identity grid, the fused
// warp_grid against the composed chain, gradients in double for every element, errors.
#include <doctest/doctest.h>

#include <cmath>

#include <gatedrccb/core.hpp>
#include <gatedrccb/geometry/projection.hpp>
#include <gatedrccb/geometry/se3.hpp>
#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/ops/grid_sample.hpp>
#include <gatedrccb/ops/shape_ops.hpp>

#include "gradcheck.hpp"

using gatedrccb::Shape;
using gatedrccb::Tensor;
namespace gr = gatedrccb;
namespace geo = gatedrccb::geometry;
using TD = Tensor<double>;
using TF = Tensor<float>;

namespace {
using gradcheck::max_abs_diff;
TD make_K(double fx, double fy, double cx, double cy, int64_t n = 1) {
  std::vector<double> v;
  for (int64_t i = 0; i < n; ++i) v.insert(v.end(), {fx, 0, cx, 0, fy, cy, 0, 0, 1});
  return TD::from_vector({n, 3, 3}, v);
}
TD positive_depth(const Shape& s, uint64_t seed) { return gradcheck::uniform(s, seed, 2.0, 6.0); }
}  // namespace

TEST_CASE("backproject and project by hand, and their round trip") {
  TD K = make_K(100, 50, 2, 1);
  TD depth = TD::full({1, 1, 2, 3}, 2.0);
  depth.data()[5] = 4.0;  // pixel (u=2, v=1)
  TD P = geo::backproject(depth, K);
  CHECK(P.shape() == Shape{1, 3, 2, 3});
  auto p = P.to_vector();
  // Pixel (u=0, v=0): X = 2 (0-2)/100 = -0.04, Y = 2 (0-1)/50 = -0.04, Z = 2.
  CHECK_CLOSE(p[0], -0.04, 1e-14);
  CHECK_CLOSE(p[6], -0.04, 1e-14);
  CHECK(p[12] == 2.0);
  // Pixel (u=2, v=1), z = 4: X = 0, Y = 0, Z = 4.
  CHECK_CLOSE_ABS(p[5], 0, 0, 1e-15);
  CHECK_CLOSE_ABS(p[11], 0, 0, 1e-15);
  CHECK(p[17] == 4.0);
  TD uv = geo::project(P, K);
  auto q = uv.to_vector();
  for (int64_t v = 0; v < 2; ++v)
    for (int64_t u = 0; u < 3; ++u) {
      CHECK_CLOSE_ABS(q[size_t(v * 3 + u)], double(u), 1e-14, 1e-14);
      CHECK_CLOSE_ABS(q[size_t(6 + v * 3 + u)], double(v), 1e-14, 1e-14);
    }
  // A point behind the camera is thrown far outside.
  TD behind = TD::from_vector({1, 3, 1, 1}, {1, 1, -1});
  CHECK(std::abs(geo::project(behind, K).to_vector()[0]) > 1e6);
}

TEST_CASE("transform_points applies R p + t") {
  TD T = geo::se3_exp(TD::from_vector({1, 6}, {0, 0, M_PI / 2, 1, 2, 3}));
  TD P = TD::from_vector({1, 3, 1, 2}, {1, 0, 0, 1, 0, 0});  // points (1,0,0) and (0,1,0)
  auto y = geo::transform_points(T, P).to_vector();
  auto t = T.to_vector();
  CHECK_CLOSE_ABS(y[0], t[3], 1e-14, 1e-15);       // R (1,0,0) = (0,1,0): x = t_x
  CHECK_CLOSE_ABS(y[2], 1 + t[7], 1e-14, 1e-15);   // y = 1 + t_y
  CHECK_CLOSE_ABS(y[1], -1 + t[3], 1e-14, 1e-15);  // R (0,1,0) = (-1,0,0)
}

TEST_CASE("identity pose with equal intrinsics gives the identity grid (both align_corners)") {
  const int64_t H = 4, W = 5;
  TD K = make_K(7, 8, 2.1, 1.7, 2);
  TD depth = positive_depth({2, 1, H, W}, 5);
  TD I = geo::identity_pose<double>(2);
  for (bool ac : {false, true}) {
    CAPTURE(ac);
    TD g = geo::warp_grid(depth, K, K, I, {H, W}, ac);
    CHECK(g.shape() == Shape{2, H, W, 2});
    auto v = g.to_vector();
    double worst = 0;
    for (int64_t n = 0; n < 2; ++n)
      for (int64_t y = 0; y < H; ++y)
        for (int64_t x = 0; x < W; ++x) {
          const double ex = ac ? 2.0 * x / (W - 1) - 1 : (2.0 * x + 1) / W - 1;
          const double ey = ac ? 2.0 * y / (H - 1) - 1 : (2.0 * y + 1) / H - 1;
          const size_t o = size_t(((n * H + y) * W + x) * 2);
          worst = std::max({worst, std::abs(v[o] - ex), std::abs(v[o + 1] - ey)});
        }
    CHECK(worst < 1e-12);
    // grid_sample with it gives back the image.
    TD img = gradcheck::uniform({2, 3, H, W}, 9);
    TD back = gr::grid_sample(img, g, gr::SampleMode::Bilinear, gr::PaddingMode::Zeros, ac);
    CHECK(max_abs_diff(back, img) < 1e-10);
  }
  // Float works too.
  TF gf = geo::warp_grid(TF::ones({1, 1, 2, 2}), TF::from_vector({1, 3, 3}, {1, 0, 0.5f, 0, 1, 0.5f, 0, 0, 1}),
                         TF::from_vector({1, 3, 3}, {1, 0, 0.5f, 0, 1, 0.5f, 0, 0, 1}), geo::identity_pose<float>(1),
                         {2, 2}, false);
  CHECK(gf.to_vector() == std::vector<float>{-0.5f, -0.5f, 0.5f, -0.5f, -0.5f, 0.5f, 0.5f, 0.5f});
}

TEST_CASE("a pure translation shifts the grid by f·b/z pixels (the stereo disparity)") {
  // Source camera at +b along x of the destination: T_src_dst has t = (-b, 0, 0); x_src = x_dst - f b / z.
  const double f = 10, b = 0.5, z = 2.5;
  TD K = make_K(f, f, 3, 2);
  TD depth = TD::full({1, 1, 4, 6}, z);
  TD T = geo::se3_exp(TD::from_vector({1, 6}, {0, 0, 0, -b, 0, 0}));
  TD pix_dst = geo::project(geo::backproject(depth, K), K);
  TD pix_src = geo::project(geo::transform_points(T, geo::backproject(depth, K)), K);
  auto d = pix_dst.to_vector(), s = pix_src.to_vector();
  for (size_t i = 0; i < 24; ++i) CHECK_CLOSE(d[i] - s[i], f * b / z, 1e-14);
  for (size_t i = 24; i < 48; ++i) CHECK_CLOSE_ABS(d[i] - s[i], 0, 0, 1e-14);
}

TEST_CASE("warp_grid equals the composed chain; deterministic for 1 and 2 threads") {
  const int64_t N = 2, H = 5, W = 7;
  TD depth = positive_depth({N, 1, H, W}, 31);
  TD Kd = make_K(6, 5, 3.2, 2.1, N), Ks = make_K(5.5, 5.2, 3.0, 2.3, 1);
  TD T = geo::se3_exp(gradcheck::uniform({N, 6}, 32, -0.2, 0.2));
  for (bool ac : {false, true}) {
    TD fused = geo::warp_grid(depth, Kd, Ks, T, {6, 8}, ac);
    TD composed = geo::pixels_to_grid(geo::project(geo::transform_points(T, geo::backproject(depth, Kd)), Ks), {6, 8}, ac);
    CHECK(max_abs_diff(fused, composed) < 1e-12);
  }
  // Several pixel blocks: the pose gradient is a sum of per-block partials.
  TF d = TF::full({1, 1, 96, 100}, 3.0f);
  TF Kf = TF::from_vector({1, 3, 3}, {50, 0, 50, 0, 50, 48, 0, 0, 1});
  auto run = [&](int threads) {
    gr::set_num_threads(threads);
    TF xi = TF::from_vector({1, 6}, {0.01f, 0.02f, -0.01f, 0.1f, 0, 0.05f});
    xi.requires_grad_(true);
    TF g = geo::warp_grid(d, Kf, Kf, geo::se3_exp(xi), {96, 100}, false);
    g.backward(TF::ones(g.shape()));
    return xi.grad().to_vector();
  };
  const int before = gr::get_num_threads();
  auto g1 = run(1), g2 = run(2);
  gr::set_num_threads(before);
  CHECK(g1 == g2);
}

TEST_CASE("gradients of backproject, transform_points, project, warp_grid (double, every element)") {
  using V = std::vector<TD>;
  const int64_t N = 2, H = 3, W = 4;
  TD depth = positive_depth({N, 1, H, W}, 41);
  TD Kd = make_K(4, 3.5, 1.6, 1.1, N), Ks = make_K(3.8, 3.6, 1.4, 0.9, N);
  TD K1 = make_K(4, 3.5, 1.6, 1.1, 1);
  TD xi = gradcheck::uniform({N, 6}, 42, -0.2, 0.2);
  TD T = geo::se3_exp(xi).detach();
  TD P = geo::backproject(depth, Kd).detach();
  // K with skew and a non-trivial last row in the gradient check (the maps are defined for any invertible K).
  TD Kskew = TD::from_vector({1, 3, 3}, {4, 0.3, 1.6, 0.1, 3.5, 1.1, 0.01, 0.02, 1});
  gradcheck::Tol loose;
  loose.rtol = 1e-5;
  loose.atol = 1e-6;
  gradcheck::check_all({
      {"backproject", [](const V& v) { return geo::backproject(v[0], v[1]); }, {depth, Kd}},
      {"backproject shared K", [](const V& v) { return geo::backproject(v[0], v[1]); }, {depth, Kskew}},
      {"backproject non-contiguous depth",
       [](const V& v) { return geo::backproject(gr::transpose(v[0], 2, 3), v[1]); }, {gradcheck::uniform({N, 1, W, H}, 43, 1, 3), K1}},
      {"transform_points", [](const V& v) { return geo::transform_points(v[0], v[1]); }, {T, P}},
      {"transform_points shared pose", [](const V& v) { return geo::transform_points(v[0], v[1]); },
       {geo::se3_exp(gradcheck::uniform({1, 6}, 44)).detach(), P}},
      {"project", [](const V& v) { return geo::project(v[0], v[1]); }, {P, Ks}},
      {"project shared K with skew", [](const V& v) { return geo::project(v[0], v[1]); }, {P, Kskew}},
      {"pixels_to_grid", [](const V& v) { return geo::pixels_to_grid(v[0], {5, 6}, false); }, {gradcheck::uniform({N, 2, H, W}, 45)}},
      {"pixels_to_grid align_corners", [](const V& v) { return geo::pixels_to_grid(v[0], {5, 6}, true); },
       {gradcheck::uniform({N, 2, H, W}, 46)}},
      {"warp_grid in depth and pose (through se3_exp)",
       [Kd, Ks](const V& v) { return geo::warp_grid(v[0], Kd, Ks, geo::se3_exp(v[1]), {4, 5}, false); }, {depth, xi}},
      {"warp_grid align_corners, every input",
       [](const V& v) { return geo::warp_grid(v[0], v[1], v[2], v[3], {4, 5}, true); }, {depth, Kd, Ks, T}, {}, loose},
      {"warp_grid shared K and pose",
       [](const V& v) { return geo::warp_grid(v[0], v[1], v[2], v[3], {3, 4}, false); },
       {depth, Kskew, K1, geo::se3_exp(gradcheck::uniform({1, 6}, 47, -0.1, 0.1)).detach()}, {}, loose},
      {"warp_grid through pose_from_axis_angle",
       [Kd](const V& v) { return geo::warp_grid(v[0], Kd, Kd, geo::pose_from_axis_angle(v[1], v[2]), {3, 4}, false); },
       {depth, gradcheck::uniform({N, 3}, 48, -0.3, 0.3), gradcheck::uniform({N, 3}, 49, -0.2, 0.2)}},
  });
}

TEST_CASE("projection errors name the op and the shapes") {
  TD K = make_K(1, 1, 0, 0, 2);
  CHECK_GR_ERROR(geo::backproject(TD::ones({2, 2, 3, 3}), K), "backproject:", "depth", "[2,2,3,3]");
  CHECK_GR_ERROR(geo::backproject(TD::ones({3, 1, 3, 3}), K), "backproject:", "K", "[2,3,3]");
  CHECK_GR_ERROR(geo::backproject(TD::ones({2, 1, 3, 3}), TD::zeros({2, 3, 3})), "backproject:", "singular");
  CHECK_GR_ERROR(geo::project(TD::ones({2, 3, 3}), K), "project:", "[2,3,3]");
  CHECK_GR_ERROR(geo::transform_points(TD::ones({2, 3, 4}), TD::ones({2, 3, 1, 1})), "transform_points:", "pose", "[2,3,4]");
  CHECK_GR_ERROR(geo::warp_grid(TD::ones({2, 1, 3, 3}), K, K, geo::identity_pose<double>(3), {3, 3}, false),
                 "warp_grid:", "T_src_dst", "[3,4,4]");
  CHECK_GR_ERROR(geo::warp_grid(TD::ones({2, 1, 3, 3}), K, K, geo::identity_pose<double>(2), {0, 3}, false),
                 "warp_grid:", "src_size");
}
