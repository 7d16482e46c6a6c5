// The Gated-RCCB loss for every target camera (include/gatedrccb/train/gated_rccb_step.hpp):
//   - the LiDAR of gated-left splatted into gated-right and into RCCB-left lands where the rig's geometry puts it
//     (a fronto-parallel plane, hand-computed shifts: the columns left uncovered are those on the far side);
//   - through camera_view, the RCCB pair's reprojection term is lower with the depth of the scene than with a
//     depth 0.7× or 1.4× it (the poses and intrinsics are wired the right way round);
//   - one loss on a simulated batch for targets gated-right, rccb-left and rccb-right (and stereo-rccb's rccb-left)
//     has every term it should have, finite and positive, and its backward reaches the parameters;
//   - an RCCB target with the gated reconstruction on is refused, naming losses.c2;
//   - forward(inputs, unimodal, target) of one model equals a model built for that target (same weights);
//   - several views average their terms and add the depth consistency of partner views; bad views are refused;
//   - recompute_update (the update block under ops/checkpoint.hpp) gives the same loss and gradients;
//   - CREStereo's augmentations (augment.hpp) as make_train_batch applies them: the right input only, batches
//     collate, deterministic per position; the Gated-RCCB model refuses them.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include <gatedrccb/core/generator.hpp>
#include <gatedrccb/core/parallel.hpp>
#include <gatedrccb/data/collate.hpp>
#include <gatedrccb/geometry/se3.hpp>
#include <gatedrccb/losses/reprojection.hpp>
#include <gatedrccb/train/gated_rccb_step.hpp>
#include <gatedrccb/train/train_data.hpp>

#include "train_fixture.hpp"

namespace gr = gatedrccb;
namespace tr = gatedrccb::train;
namespace md = gatedrccb::models;
using gr::Tensor;
using namespace traintest;

namespace {

Tensor<float> K_of(double f, double cx, double cy) {
  return Tensor<float>::from_vector({1, 3, 3}, {float(f), 0.f, float(cx), 0.f, float(f), float(cy), 0.f, 0.f, 1.f});
}
Tensor<float> translate_x(double b) {
  Tensor<float> T = gr::geometry::identity_pose<float>(1);
  T.data()[3] = float(b);
  return T;
}

// A 1-sample batch of a plane at z metres in front of gated-left (h×w gated, K_gated f = 50 px), a gated pair with
// baseline b_g and an RCCB-left camera at x = x_c in gated-left at 3× the resolution.
gr::data::Sample<float> plane(int64_t h, int64_t w, double z, double b_g, double x_c) {
  gr::data::Sample<float> s;
  s.K_gated_left = K_of(50, 0.5 * (w - 1), 0.5 * (h - 1));
  s.K_rccb_left = gr::models::scale_intrinsics(s.K_gated_left, 3, 3);
  s.T_gl_gr = translate_x(b_g);
  s.T_gl_cl = translate_x(x_c);
  s.lidar_dense = Tensor<float>::full({1, 1, h, w}, float(z));
  s.lidar_dense_valid = Tensor<float>::ones({1, 1, h, w});
  return s;
}

int64_t covered_in_column(const Tensor<float>& mask, int64_t x) {
  int64_t n = 0;
  for (int64_t y = 0; y < mask.size(2); ++y) n += mask.data()[y * mask.size(3) + x] > 0 ? 1 : 0;
  return n;
}

}  // namespace

TEST_CASE("lidar_in_target: a plane's LiDAR lands shifted by f·b/z in gated-right and by f·x_c/z in RCCB-left") {
  const int64_t h = 8, w = 12;
  // f·b/z = 50·0.4/10 = 2 px: gated-left pixel u lands at u − 2 in gated-right (the right camera sits at +b), so
  // gated-right's last two columns see nothing of the left view; RCCB-left at x = −0.2 m: u + 1 px at the gated
  // resolution, so its first column is uncovered.
  const gr::data::Sample<float> s = plane(h, w, 10.0, 0.4, -0.2);
  const Tensor<float> valid = Tensor<float>::ones({1, 1, h, w});
  for (auto cam : {md::Camera::GatedRight, md::Camera::RccbLeft}) {
    const std::string name = md::to_string(cam);
    CAPTURE(name);
    const auto v = tr::detail::camera_view(s, cam, 3);
    const auto t = tr::detail::lidar_in_target(s, s.lidar_dense, s.lidar_dense_valid, valid, v);
    REQUIRE(t.depth.shape() == gr::Shape{1, 1, h, w});
    for (int64_t x = 0; x < w; ++x) {
      const bool uncovered = cam == md::Camera::GatedRight ? x >= w - 2 : x == 0;
      CAPTURE(x);
      CHECK(covered_in_column(t.mask, x) == (uncovered ? 0 : h));
    }
    for (int64_t i = 0; i < t.depth.numel(); ++i)
      if (t.mask.data()[i] > 0) CHECK(t.depth.data()[i] == doctest::Approx(10.0).epsilon(1e-6));
  }
  // The crop mask removes what it covers.
  Tensor<float> crop = Tensor<float>::ones({1, 1, h, w});
  for (int64_t y = 0; y < h; ++y) crop.data()[y * w + 5] = 0.f;
  const auto v = tr::detail::camera_view(s, md::Camera::GatedRight, 3);
  CHECK(covered_in_column(tr::detail::lidar_in_target(s, s.lidar_dense, s.lidar_dense_valid, crop, v).mask, 5) == 0);
}

TEST_CASE("camera_view: the RCCB pair's reprojection is lowest at the scene's depth") {
  const tr::TrainFrames frames(dataset(4), "train");
  const gr::data::Sample<float> s = gr::data::collate(std::vector<gr::data::Sample<float>>{frames.get(0)});
  const auto cl = tr::detail::camera_view(s, md::Camera::RccbLeft, 3);
  const auto cr = tr::detail::camera_view(s, md::Camera::RccbRight, 3);
  // The scene's depth in RCCB-left: the exact gated-left depth splatted there, nearest-upsampled 3×.
  const Tensor<float> valid = Tensor<float>::ones(s.depth_left.shape());
  const Tensor<float> dv = gr::clamp_max(gr::clamp_min(s.depth_left * 1e6f, 0.f), 1.f);
  const auto z = tr::detail::lidar_in_target(s, s.depth_left, dv, valid, cl);
  const Tensor<float> z3 = tr::detail::upsample_nearest(z.depth, 3), m3 = tr::detail::upsample_nearest(z.mask, 3);
  const Tensor<float> T_cr_cl = gr::geometry::compose(gr::geometry::inverse(cr.T_gl), cl.T_gl);
  auto loss = [&](float k) {
    return double(gr::losses::reprojection_loss(cl.image, cr.image, z3 * k, cl.K, cr.K, T_cr_cl, m3).item());
  };
  const double at = loss(1.f), near = loss(0.7f), far = loss(1.4f);
  MESSAGE("RCCB pair L_p at 0.7x / 1x / 1.4x the depth: " << near << " / " << at << " / " << far);
  CHECK(at < near);
  CHECK(at < far);
}

TEST_CASE("gated_rccb_loss: targets gated-right, rccb-left, rccb-right give their terms and gradients") {
  gr::set_num_threads(2);
  const tr::TrainFrames frames(dataset(4), "train");
  struct Case {
    md::Modality modality;
    md::Camera target;
    bool pair, cross, recon;
  };
  for (const Case& k : {Case{md::Modality::StereoRccbGated, md::Camera::GatedRight, true, true, true},
                        Case{md::Modality::StereoRccbGated, md::Camera::RccbLeft, true, true, false},
                        Case{md::Modality::StereoRccbGated, md::Camera::RccbRight, true, true, false},
                        Case{md::Modality::StereoRccb, md::Camera::RccbLeft, true, false, false},
                        Case{md::Modality::RccbGated, md::Camera::RccbLeft, false, true, false}}) {
    const std::string name = std::string(md::to_string(k.modality)) + " -> " + md::to_string(k.target);
    CAPTURE(name);
    tr::RunConfig c = tiny(1);
    auto& g = c.model.gated_rccb;
    g.modality = k.modality;
    g.target = k.target;
    if (!md::is_gated(k.target)) c.losses.c2 = 0;
    if (k.modality != md::Modality::StereoRccbGated && k.modality != md::Modality::RccbGated) {
      g.full_resolution = g.pose_refinement = g.attention_fusion = false;
    }
    if (k.modality == md::Modality::StereoRccb) g.albedo_head = false, c.losses.cs_training = false;
    c.validate();
    gr::Generator gen(11);
    md::GatedRCCBStereo<float> model(g, gen);
    model.train();
    const tr::TrainBatch b = tr::make_train_batch(frames, c, 0, 1);
    const tr::StepLoss L = tr::gated_rccb_loss(model, b, c, frames.gating(), true);
    auto term = [&](const std::string& n) {
      for (const auto& t : L.terms)
        if (t.first == n) return t.second;
      FAIL("no term " << n);
      return 0.0;
    };
    for (const auto& t : L.terms) CHECK_MESSAGE(std::isfinite(t.second), t.first);
    CHECK(term("lidar") > 0);
    CHECK((term("reproj_pair") > 0) == k.pair);
    CHECK((term("reproj_cross") > 0) == k.cross);
    CHECK((term("recon") > 0) == k.recon);
    L.total.backward();
    int64_t with_grad = 0, finite = 0;
    for (auto& p : model.named_parameters()) {
      const Tensor<float> gp = p.second.grad();
      if (!gp.defined()) continue;
      ++with_grad;
      bool ok = true;
      for (float e : gp.contiguous().to_vector()) ok = ok && std::isfinite(e);
      finite += ok ? 1 : 0;
    }
    CHECK(with_grad > 0);
    CHECK(finite == with_grad);
  }
}

TEST_CASE("check_trainable: an RCCB target with the gated reconstruction on is refused") {
  tr::RunConfig c = tiny(1);
  c.model.gated_rccb.target = md::Camera::RccbLeft;
  c.losses.c2 = 1;
  const std::string e = error_of([&] { tr::check_trainable(c); });
  CHECK(contains(e, "losses.c2"));
  CHECK(contains(e, "gated view"));
  c.losses.views = {md::Camera::RccbLeft, md::Camera::GatedLeft};  // a gated view makes the reconstruction possible
  CHECK(error_of([&] { tr::check_trainable(c); }).empty());
  c.losses.views = {md::Camera::RccbLeft};
  CHECK(contains(error_of([&] { tr::check_trainable(c); }), "gated view"));  // RCCB views only: refused again
  c.losses.c2 = 0;
  CHECK(error_of([&] { tr::check_trainable(c); }).empty());
}

TEST_CASE("make_train_batch: CREStereo's augmentations change the right input only, and the batches collate") {
  tr::RunConfig c = tr::run_config_preset("crestereo");
  c.data.crop = {32, 64};
  c.data.batch = 2;
  c.data.augment = {true, false, true, true, true};  // flip, (no photometric), scale, right_shift, occlusion
  c.data.split = "train";
  c.validate();
  const tr::TrainFrames frames(dataset(4), "train");
  int64_t changed = 0, unchanged = 0;
  for (int64_t pos = 0; pos < 16; pos += 2) {
    const tr::TrainBatch b = tr::make_train_batch(frames, c, pos, 2);
    REQUIRE(b.input.gated_left.dim() == 4);
    CHECK(b.input.gated_left.size(0) == 2);
    CHECK(b.input.gated_left.size(2) == 32);
    CHECK(b.input.gated_left.size(3) == 64);
    CHECK(b.input.gated_left.to_vector() == b.clean.gated_left.to_vector());
    CHECK_FALSE(b.clean.lidar_dense.defined());  // dropped with the flip on, from every sample
    const Tensor<float> ri = b.input.gated_right.contiguous(), rc = b.clean.gated_right.contiguous();
    const int64_t per = ri.numel() / 2;
    for (int64_t n = 0; n < 2; ++n) {
      bool same = true;
      for (int64_t i = 0; i < per; ++i) same = same && ri.data()[n * per + i] == rc.data()[n * per + i];
      (same ? unchanged : changed) += 1;
    }
  }
  MESSAGE(changed << " of 16 right inputs jittered or occluded");
  CHECK(changed > 0);
  CHECK(unchanged > 0);
  // The same positions give the same bits (the randomness is the position's).
  CHECK(tr::make_train_batch(frames, c, 6, 2).input.gated_right.to_vector() ==
        tr::make_train_batch(frames, c, 6, 2).input.gated_right.to_vector());
  // Gated-RCCB refuses them.
  tr::RunConfig g = tiny(1);
  g.data.augment.flip = true;
  const std::string e = error_of([&] { g.validate(); });
  CHECK(contains(e, "data.augment.flip"));
  CHECK(contains(e, "crestereo"));
}

TEST_CASE("GatedRCCBStereo::forward(target): one model predicts any camera of its modality, as a model built for it") {
  gr::set_num_threads(2);
  const tr::TrainFrames frames(dataset(4), "train");
  tr::RunConfig c = tiny(1);
  const tr::TrainBatch b = tr::make_train_batch(frames, c, 0, 1);
  const auto in = tr::gated_rccb_inputs(b.input, c.model.gated_rccb);
  for (auto cam : {md::Camera::GatedRight, md::Camera::RccbLeft, md::Camera::RccbRight}) {
    const std::string name = md::to_string(cam);
    CAPTURE(name);
    gr::Generator ga(5), gb(5);
    md::GatedRCCBConfig cb = c.model.gated_rccb;
    cb.target = cam;
    md::GatedRCCBStereo<float> a(c.model.gated_rccb, ga), other(cb, gb);
    a.eval();
    other.eval();
    const auto pa = a.forward(in, false, cam), pb = other.forward(in);
    REQUIRE(pa.depth.shape() == pb.depth.shape());
    CHECK(pa.depth.to_vector() == pb.depth.to_vector());
  }
  md::GatedRCCBConfig mono = c.model.gated_rccb;
  mono.modality = md::Modality::MonoGated;
  mono.full_resolution = mono.pose_refinement = mono.attention_fusion = false;
  gr::Generator g(1);
  md::GatedRCCBStereo<float> m(mono, g);
  const std::string e = error_of([&] { m.forward(in, false, md::Camera::RccbLeft); });
  CHECK(contains(e, "rccb-left"));
  CHECK(tr::unimodal_view(c.model.gated_rccb, 0) == md::Camera::GatedLeft);
  CHECK(tr::unimodal_view(c.model.gated_rccb, 1) == md::Camera::RccbLeft);
  CHECK(tr::unimodal_view(c.model.gated_rccb, 2) == md::Camera::GatedLeft);
}

TEST_CASE("gated_rccb_loss: several views average their terms and add the depth consistency of partner views") {
  gr::set_num_threads(2);
  const tr::TrainFrames frames(dataset(4), "train");
  tr::RunConfig c = tiny(1);
  const tr::TrainBatch b = tr::make_train_batch(frames, c, 0, 1);
  gr::Generator gen(11);
  md::GatedRCCBStereo<float> model(c.model.gated_rccb, gen);
  model.train();
  auto term = [](const tr::StepLoss& L, const std::string& n) {
    for (const auto& t : L.terms)
      if (t.first == n) return t.second;
    return -1.0;
  };
  const tr::StepLoss one = tr::gated_rccb_loss(model, b, c, frames.gating(), {md::Camera::GatedLeft}, false);
  CHECK(term(one, "consistency") == 0.0);
  const tr::StepLoss three = tr::gated_rccb_loss(
      model, b, c, frames.gating(), {md::Camera::GatedLeft, md::Camera::GatedRight, md::Camera::RccbLeft}, false);
  CHECK(term(three, "consistency") > 0.0);
  CHECK(term(three, "consistency") < 1.0);  // |z − z'| / (z + z') lies in [0, 1)
  CHECK(term(three, "reproj") == doctest::Approx(term(three, "reproj_pair") + term(three, "reproj_cross") +
                                                 term(three, "consistency")));
  // Eval-mode-free check of the averaging: the LiDAR term of three views is the mean of the three single-view terms.
  double mean = 0;
  for (auto cam : {md::Camera::GatedLeft, md::Camera::GatedRight, md::Camera::RccbLeft})
    mean += term(tr::gated_rccb_loss(model, b, c, frames.gating(), {cam}, false), "lidar") / 3;
  CHECK(term(three, "lidar") == doctest::Approx(mean).epsilon(1e-5));
  // A view the modality cannot predict, or listed twice, is refused by the configuration.
  tr::RunConfig v = c;
  v.losses.views = {md::Camera::GatedLeft, md::Camera::GatedLeft};
  CHECK(contains(error_of([&] { v.validate(); }), "twice"));
  v.model.gated_rccb.modality = md::Modality::StereoGated;
  v.model.gated_rccb.full_resolution = v.model.gated_rccb.pose_refinement = false;
  v.model.gated_rccb.attention_fusion = false;
  v.losses.cs_training = false;
  v.losses.views = {md::Camera::RccbLeft};
  const std::string e = error_of([&] { v.validate(); });
  CHECK(contains(e, "losses.views"));
  CHECK(contains(e, "rccb-left"));
}

TEST_CASE("recompute_update: the same loss and gradients with the update block recomputed in backward") {
  gr::set_num_threads(2);
  const tr::TrainFrames frames(dataset(4), "train");
  tr::RunConfig c = tiny(1);
  const tr::TrainBatch b = tr::make_train_batch(frames, c, 0, 1);
  std::vector<std::vector<float>> grads[2];
  double loss[2] = {0, 0};
  for (int r = 0; r < 2; ++r) {
    gr::Generator gen(11);
    md::GatedRCCBStereo<float> model(c.model.gated_rccb, gen);
    model.recompute_update = r == 1;
    model.train();
    const tr::StepLoss L = tr::gated_rccb_loss(model, b, c, frames.gating(), true);
    loss[r] = L.terms[0].second;
    L.total.backward();
    for (auto& p : model.named_parameters()) {
      grads[r].push_back(p.second.grad().defined() ? p.second.grad().contiguous().to_vector() : std::vector<float>{});
    }
  }
  CHECK(loss[0] == loss[1]);  // the forward is the same computation
  REQUIRE(grads[0].size() == grads[1].size());
  // Per tensor: the largest difference over the tensor's largest gradient (float sums in another order differ by a
  // few ulps of the large terms), floored at 1e-4 of the largest gradient of the model: the biases in front of a
  // normalisation have a gradient that is 0 up to rounding (1e-7 .. 1e-9 here), whose own ratio means nothing.
  double G = 0;
  for (const auto& g : grads[0])
    for (float e : g) G = std::max(G, double(std::abs(e)));
  double worst = 0;
  size_t with = 0;
  for (size_t i = 0; i < grads[0].size(); ++i) {
    REQUIRE(grads[0][i].size() == grads[1][i].size());
    with += grads[0][i].empty() ? 0 : 1;
    double dmax = 0, gmax = 0;
    for (size_t k = 0; k < grads[0][i].size(); ++k) {
      dmax = std::max(dmax, std::abs(double(grads[0][i][k]) - grads[1][i][k]));
      gmax = std::max(gmax, std::abs(double(grads[0][i][k])));
    }
    if (!grads[0][i].empty()) worst = std::max(worst, dmax / std::max(gmax, 1e-4 * G));
  }
  MESSAGE("largest gradient difference (relative, per tensor): " << worst << ", over " << with
                                                                 << " parameters with a gradient; largest gradient " << G);
  CHECK(with > 10);
  // The summation order of a shared weight's gradient differs, nothing else: ~1e-4 here (a few ulps of the largest
  // gradients, ~100, summed in another order); a lost or doubled contribution would be of the order of 1.
  CHECK(worst < 1e-3);
}
