// SE(3): exp/log round trips, compose/inverse, Rodrigues against hand values, near-zero and near-π accuracy,
// gradients in double for every element.
#include <doctest/doctest.h>

#include <cmath>

#include <gatedrccb/core.hpp>
#include <gatedrccb/geometry/se3.hpp>
#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/ops/reduce.hpp>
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
// Twists with rotation angles from 0 to near π, in many directions.
TD sample_twists() {
  std::vector<double> v;
  const double angles[] = {0.0, 1e-9, 1e-5, 3e-3, 0.05, 0.0999, 0.1001, 0.5, 1.5, 2.5, 3.0, 3.1, 3.14};
  gr::Generator g(3);
  int i = 0;
  for (double a : angles) {
    double d[3], u[3];
    g.fill_normal<double>(d, 3);
    g.fill_normal<double>(u, 3);
    const double n = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    for (int k = 0; k < 3; ++k) v.push_back(a * d[k] / n);
    for (int k = 0; k < 3; ++k) v.push_back(u[k] * (1 + i % 3));
    ++i;
  }
  return TD::from_vector({int64_t(v.size() / 6), 6}, v);
}
}  // namespace

TEST_CASE("pose_from_axis_angle matches hand-computed rotations") {
  // 90° about z: x -> y.
  TD w = TD::from_vector({2, 3}, {0, 0, M_PI / 2, 0, 0, 0});
  TD t = TD::from_vector({2, 3}, {1, 2, 3, -1, 0, 0});
  TD P = geo::pose_from_axis_angle(w, t);
  CHECK(P.shape() == Shape{2, 4, 4});
  const std::vector<double> expect0 = {0, -1, 0, 1, 1, 0, 0, 2, 0, 0, 1, 3, 0, 0, 0, 1};
  const std::vector<double> expect1 = {1, 0, 0, -1, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  auto p = P.to_vector();
  for (int i = 0; i < 16; ++i) {
    CHECK_CLOSE_ABS(p[size_t(i)], expect0[size_t(i)], 1e-15, 1e-15);
    CHECK(p[size_t(16 + i)] == expect1[size_t(i)]);
  }
  // Float too.
  TF Pf = geo::pose_from_axis_angle(TF::from_vector({1, 3}, {M_PI, 0, 0}), TF::zeros({1, 3}));
  CHECK_CLOSE(Pf.to_vector()[5], -1.0f, 1.2e-7);
  CHECK_GR_ERROR(geo::pose_from_axis_angle(TD::zeros({2, 4}), TD::zeros({2, 3})), "pose_from_axis_angle:", "[2,4]");
  CHECK_GR_ERROR(geo::pose_from_axis_angle(TD::zeros({2, 3}), TD::zeros({3, 3})), "pose_from_axis_angle:", "[3,3]");
}

TEST_CASE("se3_exp: rotation part is orthonormal; pure translation; screw motion by hand") {
  TD xi = sample_twists();
  TD P = geo::se3_exp(xi);
  auto p = P.to_vector();
  for (int64_t n = 0; n < xi.size(0); ++n) {
    const double* R = p.data() + n * 16;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) {
        double s = 0;
        for (int k = 0; k < 3; ++k) s += R[i * 4 + k] * R[j * 4 + k];
        CHECK_CLOSE_ABS(s, i == j ? 1.0 : 0.0, 1e-14, 1e-14);
      }
    CHECK(R[12] == 0.0);
    CHECK(R[15] == 1.0);
  }
  // omega = 0: t = upsilon.
  TD e = geo::se3_exp(TD::from_vector({1, 6}, {0, 0, 0, 1, 2, 3}));
  CHECK(e.to_vector()[3] == 1.0);
  CHECK(e.to_vector()[7] == 2.0);
  // omega = (0,0,θ), upsilon = (0,0,h): a screw along z; t = (0,0,h) for any θ.
  TD s = geo::se3_exp(TD::from_vector({1, 6}, {0, 0, 1.0, 0, 0, 2}));
  CHECK_CLOSE_ABS(s.to_vector()[3], 0, 0, 1e-15);
  CHECK_CLOSE(s.to_vector()[11], 2, 1e-15);
  // omega = (0,0,π/2), upsilon = (1,0,0): t = V u = (sinθ/θ, (1-cosθ)/θ, 0) = (2/π, 2/π, 0).
  TD q = geo::se3_exp(TD::from_vector({1, 6}, {0, 0, M_PI / 2, 1, 0, 0}));
  CHECK_CLOSE(q.to_vector()[3], 2 / M_PI, 1e-14);
  CHECK_CLOSE(q.to_vector()[7], 2 / M_PI, 1e-14);
  CHECK_GR_ERROR(geo::se3_exp(TD::zeros({6})), "se3_exp:", "[6]");
}

TEST_CASE("se3_log(se3_exp(xi)) == xi for angles 0..π, and exp(log(T)) == T") {
  TD xi = sample_twists();
  TD back = geo::se3_log(geo::se3_exp(xi));
  CHECK(back.shape() == xi.shape());
  auto a = xi.to_vector(), b = back.to_vector();
  for (size_t i = 0; i < a.size(); ++i) {
    CAPTURE(i);
    CHECK(std::abs(a[i] - b[i]) < 1e-9 * (1 + std::abs(a[i])));
  }
  TD P = geo::se3_exp(xi);
  CHECK(max_abs_diff(geo::se3_exp(geo::se3_log(P)), P) < 1e-9);
  // Exactly π about x: the axis comes from the symmetric part.
  TD pi = TD::from_vector({1, 16}, {1, 0, 0, 0.5, 0, -1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1});
  TD l = geo::se3_log(gr::reshape(pi, {1, 4, 4}));
  CHECK(std::abs(std::abs(l.to_vector()[0]) - M_PI) < 1e-12);
  CHECK(max_abs_diff(geo::se3_exp(l), gr::reshape(pi, {1, 4, 4})) < 1e-12);
  CHECK_GR_ERROR(geo::se3_log(TD::zeros({2, 3, 4})), "se3_log:", "[2,3,4]");
}

TEST_CASE("near-zero angles: finite, accurate values and gradients") {
  for (double a : {0.0, 1e-12, 1e-8, 1e-4}) {
    CAPTURE(a);
    TD xi = TD::from_vector({1, 6}, {a, -a, 0.5 * a, 1, 2, 3});
    xi.requires_grad_(true);
    TD P = geo::se3_exp(xi);
    auto p = P.to_vector();
    // To second order (θ² = 2.25 a²): R01 = -A w_z + B w_x w_y = -0.5 a (1 - θ²/6) - 0.5 a²,
    // t_x = u_x + B (w × u)_x + C (w (w·u) - θ² u)_x = 1 - 2 a (1 - θ²/12) + (0.5 a² - 2.25 a²) / 6.
    const double th2 = 2.25 * a * a;
    CHECK_CLOSE(p[1], -0.5 * a * (1 - th2 / 6) - 0.5 * a * a, 1e-12);
    CHECK_CLOSE(p[3], 1 - 2 * a * (1 - th2 / 12) - 1.75 * a * a / 6, 1e-14);
    gr::sum(P * P).backward();
    for (double g : xi.grad().to_vector()) CHECK(std::isfinite(g));
    TD l = geo::se3_log(P.detach());
    CHECK(max_abs_diff(l, xi.detach()) < 1e-12);
  }
  // The gradient of R at omega = 0 is the generator: dR/dw_z [1][0] = 1.
  TD w = TD::zeros({1, 3});
  w.requires_grad_(true);
  TD P = geo::pose_from_axis_angle(w, TD::zeros({1, 3}));
  TD sel = TD::zeros({1, 4, 4});
  sel.data()[4] = 1;  // element [1][0]
  P.backward(sel);
  CHECK(w.grad().to_vector() == std::vector<double>{0, 0, 1});
  // log at identity: gradient finite.
  TD I = geo::identity_pose<double>(1);
  I.requires_grad_(true);
  gr::sum(geo::se3_log(I)).backward();
  for (double g : I.grad().to_vector()) CHECK(std::isfinite(g));
}

TEST_CASE("compose and inverse") {
  TD xi = sample_twists();
  TD P = geo::se3_exp(xi);
  const int64_t N = xi.size(0);
  TD I = geo::identity_pose<double>(N);
  CHECK(max_abs_diff(geo::compose(P, geo::inverse(P)), I) < 1e-12);
  CHECK(max_abs_diff(geo::compose(geo::inverse(P), P), I) < 1e-12);
  CHECK(max_abs_diff(geo::inverse(geo::inverse(P)), P) < 1e-12);
  // exp(a)·exp(b) for commuting twists (same axis, no translation) = exp(a + b).
  TD a = TD::from_vector({1, 6}, {0, 0, 0.3, 0, 0, 0}), b = TD::from_vector({1, 6}, {0, 0, 0.4, 0, 0, 0});
  CHECK(max_abs_diff(geo::compose(geo::se3_exp(a), geo::se3_exp(b)), geo::se3_exp(a + b)) < 1e-14);
  // A point through T_a_b then T_b_a comes back; compose order: (A·B) p = A (B p).
  TD T1 = geo::se3_exp(TD::from_vector({1, 6}, {0, 0, M_PI / 2, 0, 0, 0}));  // rotate 90° about z
  TD T2 = geo::se3_exp(TD::from_vector({1, 6}, {0, 0, 0, 1, 0, 0}));         // translate +x
  auto c = geo::compose(T1, T2).to_vector();                                  // translate then rotate
  CHECK_CLOSE_ABS(c[3], 0, 0, 1e-15);
  CHECK_CLOSE(c[7], 1, 1e-15);
  // Broadcast of a single pose.
  CHECK(geo::compose(T1, P).shape() == Shape{N, 4, 4});
  CHECK(max_abs_diff(geo::compose(I, geo::identity_pose<double>(1)), I) == 0);
  CHECK_GR_ERROR(geo::compose(P, TD::zeros({2, 4, 4})), "compose:", "[2,4,4]");
  CHECK_GR_ERROR(geo::inverse(TD::zeros({4, 4})), "inverse:", "[4,4]");
}

TEST_CASE("gradients of the SE(3) maps (double, every element)") {
  using V = std::vector<TD>;
  using gradcheck::uniform;
  // Angles away from the branch thresholds and from π; one batch with a tiny angle (Taylor branch).
  TD xi = uniform({3, 6}, 21);
  TD xs = TD::from_vector({2, 6}, {1e-3, -2e-3, 5e-4, 0.3, -0.2, 0.1, 0, 0, 0, 1, 2, 3});
  TD w = uniform({3, 3}, 22), t = uniform({3, 3}, 23);
  TD P = geo::se3_exp(uniform({3, 6}, 24)).detach();
  TD Ps = geo::se3_exp(xs).detach();
  TD Pb = geo::se3_exp(TD::from_vector({1, 6}, {0, 2.6, 0, 1, 1, 1})).detach();  // large angle, c < 0
  gradcheck::check_all({
      {"pose_from_axis_angle", [](const V& v) { return geo::pose_from_axis_angle(v[0], v[1]); }, {w, t}},
      {"pose_from_axis_angle tiny", [](const V& v) { return geo::pose_from_axis_angle(v[0], v[1]); },
       {TD::from_vector({2, 3}, {1e-4, 0, -1e-4, 0, 0, 0}), uniform({2, 3}, 25)}},
      {"se3_exp", [](const V& v) { return geo::se3_exp(v[0]); }, {xi}},
      {"se3_exp tiny angles", [](const V& v) { return geo::se3_exp(v[0]); }, {xs}},
      {"se3_exp of a non-contiguous view",
       [](const V& v) { return geo::se3_exp(gr::transpose(v[0], 0, 1)); }, {uniform({6, 2}, 26)}},
      {"se3_log", [](const V& v) { return geo::se3_log(v[0]); }, {P}},
      {"se3_log tiny angles", [](const V& v) { return geo::se3_log(v[0]); }, {Ps}},
      {"se3_log large angle", [](const V& v) { return geo::se3_log(v[0]); }, {Pb}},
      {"log(exp(xi))", [](const V& v) { return geo::se3_log(geo::se3_exp(v[0])); }, {xi}},
      {"compose", [](const V& v) { return geo::compose(v[0], v[1]); }, {P, geo::se3_exp(xi).detach()}},
      {"compose broadcast", [](const V& v) { return geo::compose(v[0], v[1]); }, {Pb, P}},
      {"inverse", [](const V& v) { return geo::inverse(v[0]); }, {P}},
      {"inverse of composed", [](const V& v) { return geo::compose(geo::inverse(geo::se3_exp(v[0])), geo::se3_exp(v[1])); },
       {xi, uniform({3, 6}, 27)}},
  });
}
