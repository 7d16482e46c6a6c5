// The Gated-RCCB network's geometry: pre-correlation warping against the target's own correlation, the mirrored
// cameras of right targets and the pose between the right cameras of two rectified pairs.
#include <doctest/doctest.h>

#include <gatedrccb/geometry/projection.hpp>

#include "gated_rccb_fixture.hpp"
#include "gradcheck.hpp"

using namespace grt;
using TD = gr::Tensor<double>;

TEST_CASE("pcw_correlation: a secondary pair equal to the target (same features, calibration, identity pose) "
          "gives the target's correlation") {
  gr::Generator gen(7);
  const int64_t N = 1, C = 8, H = 6, W = 10;
  const TD left = TD::randn({N, C, H, W}, gen), right = TD::randn({N, C, H, W}, gen);
  // A disparity field of 0.5..3.5 px, flow x = −d, flow y = 0.
  const TD d = TD::rand({N, 1, H, W}, gen) * 3.0 + 0.5;
  const TD flow = gr::cat({-d, TD::zeros({N, 1, H, W})}, 1);
  const TD K = TD::from_vector({1, 3, 3}, {7.0, 0, 4.5, 0, 7.0, 2.5, 0, 0, 1});
  const TD b = TD::full({1}, 0.5);
  const TD depth = gr::models::focal_x(K) * gr::reshape(b, {1, 1, 1, 1}) / d;
  const TD I = TD::from_vector({1, 4, 4}, {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1});
  const TD offsets = TD::randn({N, 18, H, W}, gen) * 0.3;
  const auto prep = gr::prepare_correlation_right(right);
  for (auto win : {gr::CorrelationWindow{1, 9, 1}, gr::CorrelationWindow{3, 3, 1}}) {
    const TD ref = gr::group_correlation(left, prep, flow, offsets, win, 4, gr::CorrelationMode::Sample);
    const TD pcw = gr::models::pcw_correlation(left, prep, depth, K, K, I, b, offsets, win, 4);
    REQUIRE(pcw.shape() == ref.shape());
    CHECK(gradcheck::max_abs_diff(pcw, ref) < 1e-10);
  }
}

TEST_CASE("mirror_intrinsics and mirror_pose: the mirrored camera sees the mirrored image") {
  // A point seen at column u by K is seen at column W − 1 − u by the mirrored camera of the mirrored point.
  const TD K = TD::from_vector({1, 3, 3}, {50.0, 0, 30.25, 0, 48.0, 20.5, 0, 0, 1});
  const TD Km = gr::models::mirror_intrinsics(K, 64);
  CHECK(Km.data()[2] == doctest::Approx(63 - 30.25));
  CHECK(Km.data()[0] == 50.0);
  CHECK(Km.data()[5] == 20.5);
  const double X = 0.7, Y = -0.2, Z = 5.0;
  const double u = 50.0 * X / Z + 30.25, um = 50.0 * (-X) / Z + Km.data()[2];
  CHECK(um == doctest::Approx(63 - u));
  // M·X·M for a rotation about y by θ and a translation t: the mirrored motion of mirrored points.
  const double c = std::cos(0.1), s = std::sin(0.1);
  const TD P = TD::from_vector({1, 4, 4}, {c, 0, s, 0.3, 0, 1, 0, -0.1, -s, 0, c, 0.05, 0, 0, 0, 1});
  const TD Pm = gr::models::mirror_pose(P);
  const double p[3] = {X, Y, Z}, pm[3] = {-X, Y, Z};
  for (int r = 0; r < 3; ++r) {
    double q = P.data()[4 * r + 3], qm = Pm.data()[4 * r + 3];
    for (int k = 0; k < 3; ++k) {
      q += P.data()[4 * r + k] * p[k];
      qm += Pm.data()[4 * r + k] * pm[k];
    }
    CHECK(qm == doctest::Approx(r == 0 ? -q : q));
  }
}

TEST_CASE("right_pair_pose: T(−b_dst)·X·T(+b_src) maps right-camera points of one pair to the other's") {
  const double c = std::cos(0.05), s = std::sin(0.05);
  const TD X = TD::from_vector({1, 4, 4}, {c, -s, 0, 0.2, s, c, 0, 0.01, 0, 0, 1, -0.02, 0, 0, 0, 1});
  const TD b_dst = TD::full({1}, 0.76), b_src = TD::full({2}, 0.5);
  const TD Xr = gr::models::right_pair_pose(X, b_dst, b_src);
  REQUIRE(Xr.shape() == gr::Shape{2, 4, 4});
  // A point in the source-right frame: p_src_left = p + (b_src, 0, 0); p_dst_left = X·p_src_left;
  // p_dst_right = p_dst_left − (b_dst, 0, 0).
  const double p[3] = {1.0, -0.5, 8.0};
  const double pl[3] = {p[0] + 0.5, p[1], p[2]};
  for (int r = 0; r < 3; ++r) {
    double want = X.data()[4 * r + 3] - (r == 0 ? 0.76 : 0.0), got = Xr.data()[4 * r + 3];
    for (int k = 0; k < 3; ++k) {
      want += X.data()[4 * r + k] * pl[k];
      got += Xr.data()[4 * r + k] * p[k];
    }
    CHECK(got == doctest::Approx(want).epsilon(1e-12));
  }
  CHECK_GR_ERROR(gr::models::right_pair_pose(X, TD::full({3}, 1.0), b_src), "right_pair_pose", "[1,4,4]");
}

TEST_CASE("GatedRCCBStereo: a right target is the left target of the mirrored, swapped inputs") {
  GatedRCCBConfig c = tiny_config();
  c.modality = gr::models::Modality::StereoGated;
  c.full_resolution = c.pose_refinement = c.attention_fusion = false;
  auto in = random_inputs(1, 12, 20, 2, 9);
  auto left_model = make_model(c, 4);
  c.target = gr::models::Camera::GatedRight;
  auto right_model = make_model(c, 4);
  left_model->eval();
  right_model->eval();
  auto o_right = run_model(*right_model, in);
  auto m = in;
  m.gated_left = gr::flip(in.gated_right, {3});
  m.gated_right = gr::flip(in.gated_left, {3});
  m.K_gated = gr::models::mirror_intrinsics(in.K_gated, 20);
  auto o_left = run_model(*left_model, m);
  CHECK(same_bits(o_right.disparities[0], gr::flip(o_left.disparities[0], {3})));
  CHECK(same_bits(o_right.albedo, gr::flip(o_left.albedo, {3})));
}
