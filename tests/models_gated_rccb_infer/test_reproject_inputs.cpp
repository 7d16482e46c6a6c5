// geometry::reproject_depth_zbuffer (hand cases: identity, a known shift, occlusion, uncovered pixels, batch
// broadcast, thread counts, errors), train::gated_rccb_inputs from hand-built and collated Samples (channel layouts,
// baselines, errors naming the field), and models::depth_in_gated_left on hand-made outputs (area downsampling,
// the z-buffer path for the other targets and its poses).
#include <doctest/doctest.h>

#include <cmath>
#include <cstring>
#include <vector>

#include <gatedrccb/core/parallel.hpp>
#include <gatedrccb/data/collate.hpp>
#include <gatedrccb/geometry/reproject_depth.hpp>
#include <gatedrccb/geometry/se3.hpp>
#include <gatedrccb/models/gated_rccb_infer.hpp>
#include <gatedrccb/ops/pool.hpp>
#include <gatedrccb/train/model_inputs.hpp>

#include "gradcheck.hpp"

namespace gr = gatedrccb;
using TF = gr::Tensor<float>;
using TD = gr::Tensor<double>;
using gr::models::Camera;
using gr::models::GatedRCCBConfig;
using gr::models::Modality;

namespace {

TD K3(double f, double cx, double cy) { return TD::from_vector({1, 3, 3}, {f, 0, cx, 0, f, cy, 0, 0, 1}); }
TD translate(double x, double y = 0, double z = 0) {
  return TD::from_vector({1, 4, 4}, {1, 0, 0, x, 0, 1, 0, y, 0, 0, 1, z, 0, 0, 0, 1});
}
template <class T>
bool same_bits(const gr::Tensor<T>& a, const gr::Tensor<T>& b) {
  const gr::Tensor<T> x = a.contiguous(), y = b.contiguous();
  return x.shape() == y.shape() && std::memcmp(x.data(), y.data(), size_t(x.numel()) * sizeof(T)) == 0;
}

}  // namespace

TEST_CASE("reproject_depth_zbuffer: the identity gives the same depth, every pixel covered") {
  gr::Generator gen(1);
  const TD z = TD::rand({2, 1, 5, 7}, gen) * 10.0 + 1.0;
  const auto r = gr::geometry::reproject_depth_zbuffer(z, K3(8, 3, 2), K3(8, 3, 2), translate(0), gr::Int2{5, 7});
  CHECK(same_bits(r.depth, z));
  CHECK(r.uncovered == std::vector<int64_t>{0, 0});
  CHECK(r.total_uncovered() == 0);
  CHECK(r.valid.to_vector() == std::vector<double>(70, 1.0));
}

TEST_CASE("reproject_depth_zbuffer: a known shift, uncovered pixels counted and 0") {
  // f = 10, a plane at z = 5, the destination 0.5 m to the left of the source (Q = P + (0.5, 0, 0)): every pixel
  // moves by f·0.5/z = 1 px to the right; column 0 of the destination receives nothing.
  const TD z = TD::full({1, 1, 3, 6}, 5.0);
  const auto r = gr::geometry::reproject_depth_zbuffer(z, K3(10, 2.5, 1), K3(10, 2.5, 1), translate(0.5),
                                                       gr::Int2{3, 6});
  const std::vector<double> d = r.depth.to_vector(), v = r.valid.to_vector();
  for (int y = 0; y < 3; ++y)
    for (int x = 0; x < 6; ++x) {
      CAPTURE(y);
      CAPTURE(x);
      CHECK(d[size_t(y * 6 + x)] == (x == 0 ? 0.0 : 5.0));
      CHECK(v[size_t(y * 6 + x)] == (x == 0 ? 0.0 : 1.0));
    }
  CHECK(r.uncovered == std::vector<int64_t>{3});
  // A move along z changes the value written: the destination's z-depth.
  const auto back = gr::geometry::reproject_depth_zbuffer(z, K3(10, 2.5, 1), K3(10, 2.5, 1), translate(0, 0, 1.5),
                                                          gr::Int2{3, 6});
  CHECK(back.depth.to_vector()[size_t(1 * 6 + 2)] == doctest::Approx(6.5));
}

TEST_CASE("reproject_depth_zbuffer: occlusion keeps the nearer point; invalid and behind-camera points are dropped") {
  // Row 0: u = 0 at z = 2.5 moves 2 px, u = 1 at z = 5 moves 1 px: both land on x = 2, the nearer (2.5) wins, in
  // either source order.
  std::vector<double> a(6, 0.0);
  a[0] = 2.5, a[1] = 5.0;
  const auto r = gr::geometry::reproject_depth_zbuffer(TD::from_vector({1, 1, 1, 6}, a), K3(10, 2.5, 0),
                                                       K3(10, 2.5, 0), translate(0.5), gr::Int2{1, 6});
  CHECK(r.depth.to_vector() == std::vector<double>{0, 0, 2.5, 0, 0, 0});
  CHECK(r.uncovered == std::vector<int64_t>{5});
  std::vector<double> b(6, 0.0);
  b[3] = 5.0, b[4] = 2.5;  // u = 3 -> 4, u = 4 -> 6 (outside): only one lands
  b[5] = -1.0;             // no value
  const auto r2 = gr::geometry::reproject_depth_zbuffer(TD::from_vector({1, 1, 1, 6}, b), K3(10, 2.5, 0),
                                                        K3(10, 2.5, 0), translate(0.5), gr::Int2{1, 6});
  CHECK(r2.depth.to_vector() == std::vector<double>{0, 0, 0, 0, 5.0, 0});
  // NaN and infinite source depths carry no value; points that end up behind the camera are dropped.
  const TD bad = TD::from_vector({1, 1, 1, 3}, {std::nan(""), INFINITY, 1.0});
  const auto r3 = gr::geometry::reproject_depth_zbuffer(bad, K3(10, 1, 0), K3(10, 1, 0), translate(0, 0, -2),
                                                        gr::Int2{1, 3});
  CHECK(r3.uncovered == std::vector<int64_t>{3});
}

TEST_CASE("reproject_depth_zbuffer: per-image poses, shared intrinsics, another size, any thread count") {
  gr::Generator gen(5);
  const TD z = TD::rand({3, 1, 24, 40}, gen) * 20.0 + 2.0;
  const TD T3 = gr::geometry::compose(
      gr::geometry::se3_exp(TD::from_vector({3, 6}, {0.01, -0.02, 0.005, 0.3, 0.01, 0.0, 0, 0, 0, 0.76, 0, 0,
                                                     -0.01, 0.0, 0.02, 0.2, -0.05, 0.1})),
      translate(0));
  const TD Kd = gr::models::scale_intrinsics(K3(30, 19.5, 11.5), 0.5, 0.5);
  const int before = gr::get_num_threads();
  gr::set_num_threads(1);
  const auto one = gr::geometry::reproject_depth_zbuffer(z, K3(30, 19.5, 11.5), Kd, T3, gr::Int2{12, 20});
  gr::set_num_threads(3);
  const auto three = gr::geometry::reproject_depth_zbuffer(z, K3(30, 19.5, 11.5), Kd, T3, gr::Int2{12, 20});
  gr::set_num_threads(before);
  CHECK(same_bits(one.depth, three.depth));
  CHECK(one.uncovered == three.uncovered);
  CHECK(one.depth.shape() == gr::Shape{3, 1, 12, 20});
  // Image 1 (a pure 0.76 m shift) equals that image alone with its own pose.
  const auto alone = gr::geometry::reproject_depth_zbuffer(gr::narrow(z, 0, 1, 1), K3(30, 19.5, 11.5), Kd,
                                                           gr::narrow(T3, 0, 1, 1), gr::Int2{12, 20});
  CHECK(same_bits(alone.depth, gr::narrow(one.depth, 0, 1, 1)));
  CHECK(alone.uncovered[0] == one.uncovered[1]);
  // Float and double agree on which pixels are covered here (no ties at rounding boundaries in this case).
  int64_t holes = 0;
  for (double v : one.valid.to_vector()) holes += v == 0;
  CHECK(holes == one.total_uncovered());
}

TEST_CASE("reproject_depth_zbuffer: errors name the argument") {
  const TD z = TD::ones({1, 1, 2, 2});
  CHECK_GR_ERROR(gr::geometry::reproject_depth_zbuffer(TD(), K3(1, 0, 0), K3(1, 0, 0), translate(0), gr::Int2{2, 2}),
                 "reproject_depth_zbuffer", "depth_src is undefined");
  CHECK_GR_ERROR(gr::geometry::reproject_depth_zbuffer(TD::ones({1, 2, 2, 2}), K3(1, 0, 0), K3(1, 0, 0), translate(0),
                                                       gr::Int2{2, 2}),
                 "depth_src [1,2,2,2]", "N×1×h×w");
  CHECK_GR_ERROR(gr::geometry::reproject_depth_zbuffer(z, TD::ones({2, 3, 3}), K3(1, 0, 0), translate(0),
                                                       gr::Int2{2, 2}),
                 "K_src must be 1×3×3");
  CHECK_GR_ERROR(gr::geometry::reproject_depth_zbuffer(z, K3(1, 0, 0), K3(1, 0, 0), TD::ones({1, 3, 3}),
                                                       gr::Int2{2, 2}),
                 "T_dst_src must be");
  CHECK_GR_ERROR(gr::geometry::reproject_depth_zbuffer(z, K3(1, 0, 0), K3(1, 0, 0), translate(0), gr::Int2{0, 2}),
                 "dst_size 0x2");
  CHECK_GR_ERROR(gr::geometry::reproject_depth_zbuffer(z, TD::zeros({1, 3, 3}), K3(1, 0, 0), translate(0),
                                                       gr::Int2{2, 2}),
                 "singular");
}

namespace {

// One sample as this project's reader returns it: gated 4×6, RCCB 8×12, slices 0.1/0.2/0.3, passive 0.4/0.5.
gr::data::Sample<float> hand_sample(float shift = 0) {
  gr::data::Sample<float> s;
  s.ids = {"000007"};
  auto plane = [](int64_t c, int64_t h, int64_t w, std::vector<float> v) {
    std::vector<float> d;
    for (int64_t k = 0; k < c; ++k) d.insert(d.end(), size_t(h * w), v[size_t(k)]);
    return TF::from_vector({c, h, w}, d);
  };
  s.gated_left = plane(3, 4, 6, {0.1f + shift, 0.2f, 0.3f});
  s.gated_right = plane(3, 4, 6, {0.6f, 0.7f, 0.8f});
  s.passive_left = plane(2, 4, 6, {0.4f, 0.5f});
  s.passive_right = plane(2, 4, 6, {0.9f, 1.0f});
  s.rccb_left = plane(3, 8, 12, {0.1f, 0.1f, 0.1f});
  s.rccb_right = plane(3, 8, 12, {0.2f, 0.2f, 0.2f});
  s.K_gated_left = TF::from_vector({3, 3}, {5, 0, 2.5f, 0, 5, 1.5f, 0, 0, 1});
  s.K_gated_right = s.K_gated_left;
  s.K_rccb_left = TF::from_vector({3, 3}, {10, 0, 5.5f, 0, 10, 3.5f, 0, 0, 1});
  s.K_rccb_right = s.K_rccb_left;
  s.T_gl_gr = TF::from_vector({4, 4}, {1, 0, 0, 0.76f, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1});
  // RCCB-left slightly rotated and 0.2 m to the side; RCCB-right 0.5 m further along RCCB-left's own x axis.
  const TF X = gr::reshape(gr::geometry::se3_exp(TF::from_vector({1, 6}, {0.01f, -0.02f, 0.03f, 0.2f, 0.01f, 0})),
                           {4, 4});
  s.T_gl_cl = X.contiguous();
  s.T_gl_cr = gr::reshape(gr::geometry::compose(gr::unsqueeze(X, 0),
                                                TF::from_vector({1, 4, 4}, {1, 0, 0, 0.5f, 0, 1, 0, 0, 0, 0, 1, 0, 0,
                                                                            0, 0, 1})),
                          {4, 4})
                  .contiguous();
  s.time_offset = TF::scalar(0.015f);
  return s;
}

std::vector<float> channel_values(const TF& img) {  // the first pixel of each channel of image 0
  std::vector<float> v;
  const TF c = img.contiguous();
  const int64_t hw = c.size(2) * c.size(3);
  for (int64_t k = 0; k < c.size(1); ++k) v.push_back(c.data()[k * hw]);
  return v;
}

}  // namespace

TEST_CASE("gated_rccb_inputs: gated channel layouts 5, 4 and 3, calibration and baselines") {
  GatedRCCBConfig c = GatedRCCBConfig::cpu();
  const auto s = hand_sample();
  const auto in = gr::train::gated_rccb_inputs(s, c);
  CHECK(in.gated_left.shape() == gr::Shape{1, 5, 4, 6});
  CHECK(channel_values(in.gated_left) == std::vector<float>{0.1f, 0.2f, 0.3f, 0.4f, 0.5f});
  CHECK(channel_values(in.gated_right) == std::vector<float>{0.6f, 0.7f, 0.8f, 0.9f, 1.0f});
  CHECK(in.rccb_left.shape() == gr::Shape{1, 3, 8, 12});
  CHECK(in.rccb_right.shape() == gr::Shape{1, 3, 8, 12});
  CHECK(in.K_gated.shape() == gr::Shape{1, 3, 3});
  CHECK(in.K_rccb.to_vector() == s.K_rccb_left.to_vector());
  CHECK(in.X_rccb_to_gated.to_vector() == s.T_gl_cl.to_vector());
  CHECK(in.baseline_gated.to_vector() == std::vector<float>{0.76f});
  REQUIRE(in.baseline_rccb.numel() == 1);
  CHECK(in.baseline_rccb.to_vector()[0] == doctest::Approx(0.5f).epsilon(1e-5));
  CHECK(in.time_offset.to_vector() == std::vector<float>{0.015f});
  c.gated_channels = 4;
  CHECK(channel_values(gr::train::gated_rccb_inputs(s, c).gated_left) == std::vector<float>{0.1f, 0.2f, 0.3f, 0.5f});
  c.gated_channels = 3;
  auto s3 = s;
  s3.passive_left = s3.passive_right = TF();
  CHECK(channel_values(gr::train::gated_rccb_inputs(s3, c).gated_left) == std::vector<float>{0.1f, 0.2f, 0.3f});
}

TEST_CASE("gated_rccb_inputs: a collated batch keeps its N; fields the modality reads must be there") {
  const auto b = gr::data::collate<float>({hand_sample(0), hand_sample(0.05f)});
  GatedRCCBConfig c = GatedRCCBConfig::cpu();
  const auto in = gr::train::gated_rccb_inputs(b, c);
  CHECK(in.gated_left.shape() == gr::Shape{2, 5, 4, 6});
  CHECK(in.gated_left.contiguous().data()[5 * 24] == doctest::Approx(0.15f));  // image 1, channel 0
  CHECK(in.K_gated.shape() == gr::Shape{2, 3, 3});
  CHECK(in.baseline_gated.shape() == gr::Shape{2});
  CHECK(in.time_offset.shape() == gr::Shape{2});

  auto s = hand_sample();
  s.rccb_right = TF();
  CHECK_GR_ERROR(gr::train::gated_rccb_inputs(s, c), "gated_rccb_inputs", "modality stereo-rccb-gated",
                 "needs rccb_right");
  s = hand_sample();
  s.passive_left = TF();
  CHECK_GR_ERROR(gr::train::gated_rccb_inputs(s, c), "gated_channels = 5", "needs passive_left");
  s = hand_sample();
  s.T_gl_gr = TF();
  CHECK_GR_ERROR(gr::train::gated_rccb_inputs(s, c), "needs T_gl_gr");
  s = hand_sample();
  s.T_gl_cl = TF();
  CHECK_GR_ERROR(gr::train::gated_rccb_inputs(s, c), "needs T_gl_cl");
  s = hand_sample();
  s.K_rccb_left = TF();
  CHECK_GR_ERROR(gr::train::gated_rccb_inputs(s, c), "needs K_rccb_left");
  s = hand_sample();
  s.T_gl_gr.data()[3] = -0.76f;
  CHECK_GR_ERROR(gr::train::gated_rccb_inputs(s, c), "T_gl_gr", "positive baseline");
  c.gated_channels = 6;
  CHECK_GR_ERROR(gr::train::gated_rccb_inputs(hand_sample(), c), "gated_channels = 6");
  // stereo-gated reads no RCCB: a sample without it is fine, and the right gated image is required.
  GatedRCCBConfig g = GatedRCCBConfig::cpu();
  g.modality = Modality::StereoGated;
  g.full_resolution = g.pose_refinement = g.attention_fusion = false;
  s = hand_sample();
  s.rccb_left = s.rccb_right = s.K_rccb_left = s.T_gl_cl = s.T_gl_cr = TF();
  const auto ig = gr::train::gated_rccb_inputs(s, g);
  CHECK_FALSE(ig.rccb_left.defined());
  CHECK_FALSE(ig.baseline_rccb.defined());
  s.gated_right = TF();
  CHECK_GR_ERROR(gr::train::gated_rccb_inputs(s, g), "modality stereo-gated", "needs gated_right");
}

TEST_CASE("depth_in_gated_left: a gated-left target at s× is area-downsampled, at 1× kept") {
  GatedRCCBConfig c = GatedRCCBConfig::cpu();
  c.resolution_ratio = 2;
  gr::Generator gen(2);
  gr::models::GatedRCCBOutput<float> out;
  out.depth = TF::rand({2, 1, 8, 12}, gen) + 1.f;
  gr::models::GatedRCCBInputs<float> in;
  in.gated_left = TF::zeros({2, 5, 4, 6});
  const auto a = gr::models::depth_in_gated_left(out, in, c);
  CHECK(a.method == "area 2x2");
  CHECK(same_bits(a.depth, gr::avg_pool2d(out.depth, gr::Int2{2, 2})));
  CHECK(a.uncovered == std::vector<int64_t>{0, 0});
  CHECK(a.valid.shape() == gr::Shape{2, 1, 4, 6});
  const auto keep = gr::models::depth_in_gated_left(out, in, c, gr::Int2{8, 12});
  CHECK(keep.method == "as predicted");
  CHECK(same_bits(keep.depth, out.depth));
  CHECK(gr::models::depth_in_gated_left(out, in, c, gr::Int2{5, 7}).method == "bilinear");
}

TEST_CASE("depth_in_gated_left: other targets go through the z-buffer with T_gl_gr, X, X·T(b_rccb)") {
  GatedRCCBConfig c = GatedRCCBConfig::cpu();
  const auto s = hand_sample();
  const auto in = gr::train::gated_rccb_inputs(s, c);
  gr::models::GatedRCCBOutput<float> out;
  out.depth = TF::full({1, 1, 8, 12}, 4.f);
  out.K_target = in.K_rccb;
  const gr::Int2 g{4, 6};
  auto direct = [&](const TF& T) { return gr::geometry::reproject_depth_zbuffer(out.depth, in.K_rccb, in.K_gated, T, g); };
  c.target = Camera::RccbLeft;
  const auto l = gr::models::depth_in_gated_left(out, in, c);
  CHECK(l.method == "z-buffer from rccb-left");
  CHECK(same_bits(l.depth, direct(in.X_rccb_to_gated).depth));
  CHECK(l.uncovered == direct(in.X_rccb_to_gated).uncovered);
  c.target = Camera::RccbRight;
  const TF Tcr = gr::geometry::compose(in.X_rccb_to_gated, TF::from_vector({1, 4, 4}, {1, 0, 0, in.baseline_rccb.to_vector()[0],
                                                                                    0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1}));
  CHECK(same_bits(gr::models::depth_in_gated_left(out, in, c).depth, direct(Tcr).depth));
  c.target = Camera::GatedRight;
  out.K_target = gr::models::scale_intrinsics(in.K_gated, 2, 2);
  out.depth = TF::full({1, 1, 8, 12}, 4.f);
  const auto r = gr::models::depth_in_gated_left(out, in, c);
  const auto rd = gr::geometry::reproject_depth_zbuffer(
      out.depth, out.K_target, in.K_gated, TF::from_vector({1, 4, 4}, {1, 0, 0, 0.76f, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1}), g);
  CHECK(same_bits(r.depth, rd.depth));
  // The 0.76 m baseline at f = 5 and z = 4 moves by ~0.95 px: the left column of gated-left stays uncovered.
  CHECK(r.uncovered == std::vector<int64_t>{4});
  auto no_x = in;
  no_x.X_rccb_to_gated = TF();
  c.target = Camera::RccbLeft;
  CHECK_GR_ERROR(gr::models::depth_in_gated_left(out, no_x, c), "depth_in_gated_left", "target rccb-left",
                 "X_rccb_to_gated is needed");
}
