// Cross-spectral matching (models/csm.hpp): registration geometry, PoseNet's zero start, the fusion formulas,
// the whole module's outputs and gradients, errors. Small sizes in double (the suite compiles at -O1 and runs in CI).
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include <gatedrccb/core.hpp>
#include <gatedrccb/geometry/intrinsics.hpp>
#include <gatedrccb/models/csm.hpp>
#include <gatedrccb/ops/reduce.hpp>

#include "gradcheck.hpp"

using gatedrccb::Generator;
using gatedrccb::Shape;
using gatedrccb::Tensor;
namespace gr = gatedrccb;
namespace geo = gatedrccb::geometry;
namespace models = gatedrccb::models;
using TD = Tensor<double>;
using TF = Tensor<float>;
using V = std::vector<TD>;

namespace {

// A 10×8 image's intrinsics (pixel centres at integers).
const geo::Intrinsics kImage(6.0, 6.5, 4.6, 3.4, 10, 8);

TD pose(double wx, double wy, double wz, double tx, double ty, double tz) {
  return geo::pose_from_axis_angle(TD::from_vector({1, 3}, {wx, wy, wz}), TD::from_vector({1, 3}, {tx, ty, tz}));
}

bool has_prefix(const std::string& s, const std::string& p) { return s.compare(0, p.size(), p) == 0; }

template <class M>
bool has_name(M& m, const std::string& prefix) {
  for (auto& kv : m.named_parameters())
    if (has_prefix(kv.first, prefix)) return true;
  return false;
}

template <class M>
void randomise(M& m, uint64_t seed, double std = 0.5) {
  Generator g(seed);
  for (auto& kv : m.named_parameters()) gr::nn::init::normal_(kv.second, 0.0, std, g);
}

double max_abs(const TD& x) {
  double m = 0;
  for (double v : x.to_vector()) m = std::max(m, std::abs(v));
  return m;
}

}  // namespace

TEST_CASE("scale_intrinsics is Intrinsics::scaled for tensors, and scalings compose") {
  const TD K = kImage.matrix<double>(2);
  const TD s = models::scale_intrinsics(K, 0.25, 0.5);
  CHECK(s.shape() == Shape{2, 3, 3});
  const TD e = kImage.scaled(0.25, 0.5).matrix<double>(1);
  for (int64_t b = 0; b < 2; ++b)
    for (int i = 0; i < 9; ++i) CHECK_CLOSE_ABS(s.to_vector()[size_t(b * 9 + i)], e.to_vector()[size_t(i)], 1e-15, 1e-15);
  // Stride 4 then 3x: the same as 3/4 at once; c' = (c + 0.5) s - 0.5.
  const TD twice = models::scale_intrinsics(models::scale_intrinsics(K, 3, 3), 0.25, 0.25);
  const TD once = models::scale_intrinsics(K, 0.75, 0.75);
  CHECK(gradcheck::max_abs_diff(twice, once) < 1e-14);
  CHECK_CLOSE(once.to_vector()[2], (4.6 + 0.5) * 0.75 - 0.5, 1e-15);
  CHECK_GR_ERROR(models::scale_intrinsics(TD::zeros({3, 3}), 1, 1), "scale_intrinsics:", "[3,3]");
  CHECK_GR_ERROR(models::scale_intrinsics(K, 0, 1), "scale_intrinsics:", "positive", "[2,3,3]");
}

TEST_CASE("registration with the identity pose and equal cameras returns the input, border included") {
  // At T = I, K_src = K_dst every pixel maps to itself (q = z p̃, any depth), to rounding: the bilinear sample at
  // an integer coordinate u is src[u] with weight 1 (the right/bottom tap, outside at the border, has weight 0 or
  // a rounding-sized weight on a zero-padded value). So border pixels reproduce the input too, and all are valid.
  const TD K = kImage.matrix<double>(1);
  const TD src = gradcheck::uniform({2, 3, 8, 10}, 1);
  const TD depth = gradcheck::uniform({2, 1, 8, 10}, 2, 1.0, 20.0);
  const auto r = models::register_features_masked(src, depth, K, K, geo::identity_pose<double>(1));
  REQUIRE(r.features.shape() == Shape{2, 3, 8, 10});
  REQUIRE(r.valid.shape() == Shape{2, 1, 8, 10});
  REQUIRE(r.grid.shape() == Shape{2, 8, 10, 2});
  auto f = r.features.to_vector(), s = src.to_vector();
  double interior = 0, border = 0;
  for (int64_t n = 0; n < 2; ++n)
    for (int64_t c = 0; c < 3; ++c)
      for (int64_t v = 0; v < 8; ++v)
        for (int64_t u = 0; u < 10; ++u) {
          const size_t i = size_t(((n * 3 + c) * 8 + v) * 10 + u);
          double& worst = (u == 0 || v == 0 || u == 9 || v == 7) ? border : interior;
          worst = std::max(worst, std::abs(f[i] - s[i]));
        }
  CHECK(interior < 1e-12);
  CHECK(border < 1e-12);
  CHECK(max_abs(r.valid - 1.0) == 0);
  // The unmasked form gives the same features (bitwise).
  CHECK(models::register_features(src, depth, K, K, geo::identity_pose<double>(2)).to_vector() == f);
}

TEST_CASE("registration with a translation t_x shifts features by the disparity f·t_x/z") {
  // p_src = p_dst + (t_x, 0, 0) at constant depth z: u_src = u_dst + fx·t_x/z. fx = 6, z = 3.
  const TD K = kImage.matrix<double>(1);
  const int64_t H = 8, W = 10;
  const TD src = gradcheck::uniform({1, 2, H, W}, 3);
  const TD depth = TD::full({1, 1, H, W}, 3.0);
  auto s = src.to_vector();
  auto at = [&](int64_t c, int64_t v, int64_t u) { return s[size_t((c * H + v) * W + u)]; };
  {
    // t_x = 1: disparity 2 px, an exact shifted copy; the last 2 columns sample at W, W + 1: zero and invalid.
    const auto r = models::register_features_masked(src, depth, K, K, pose(0, 0, 0, 1.0, 0, 0));
    auto f = r.features.to_vector(), m = r.valid.to_vector();
    double worst = 0;
    for (int64_t c = 0; c < 2; ++c)
      for (int64_t v = 0; v < H; ++v)
        for (int64_t u = 0; u < W; ++u) {
          const double want = u + 2 <= W - 1 ? at(c, v, u + 2) : 0.0;
          worst = std::max(worst, std::abs(f[size_t((c * H + v) * W + u)] - want));
          if (c == 0) CHECK(m[size_t(v * W + u)] == (u + 2 <= W - 1 ? 1.0 : 0.0));
        }
    CHECK(worst < 1e-12);
  }
  {
    // t_x = 0.75: 1.5 px, the mean of two neighbours; at u = W - 2 the sample (W - 0.5) keeps half of the last
    // column (zeros padding) and is invalid.
    const auto r = models::register_features_masked(src, depth, K, K, pose(0, 0, 0, 0.75, 0, 0));
    auto f = r.features.to_vector(), m = r.valid.to_vector();
    double worst = 0;
    for (int64_t c = 0; c < 2; ++c)
      for (int64_t v = 0; v < H; ++v)
        for (int64_t u = 0; u < W; ++u) {
          double want = 0;
          if (u + 2 <= W - 1) want = 0.5 * (at(c, v, u + 1) + at(c, v, u + 2));
          else if (u + 1 == W - 1) want = 0.5 * at(c, v, u + 1);
          worst = std::max(worst, std::abs(f[size_t((c * H + v) * W + u)] - want));
          if (c == 0) CHECK(m[size_t(v * W + u)] == (u + 2 <= W - 1 ? 1.0 : 0.0));
        }
    CHECK(worst < 1e-12);
  }
}

TEST_CASE("gradients of the registration reach the features, the depth and the pose (double, every element)") {
  // Source at stride 2 (5×4), destination 4×3 of the same image; a generic small pose so that no sample sits on a
  // pixel boundary (where bilinear sampling has a kink). ξ enters as X·exp(ξ), T_src_dst = (X·exp(ξ))⁻¹.
  const TD Ks = models::scale_intrinsics(kImage.matrix<double>(1), 0.5, 0.5);
  const TD Kd = models::scale_intrinsics(kImage.matrix<double>(1), 0.4, 0.375);
  const TD X = pose(0.02, -0.015, 0.01, 0.12, -0.05, 0.03);
  const TD src = gradcheck::uniform({1, 2, 4, 5}, 4);
  const TD depth = gradcheck::uniform({1, 1, 3, 4}, 5, 2.0, 4.0);
  const TD xi = gradcheck::uniform({1, 6}, 6, -0.01, 0.01);
  // Most samples land inside the source, so the check sees the interpolation, not zeros padding.
  const auto r = models::register_features_masked(src, depth, Kd, Ks, geo::inverse(geo::compose(X, geo::se3_exp(xi))));
  CHECK(gr::sum(r.valid).item() >= 8.0);
  gradcheck::check_all({
      {"register_features(src, depth, xi)",
       [Kd, Ks, X](const V& v) {
         const TD T = geo::inverse(geo::compose(X, geo::se3_exp(v[2])));
         return models::register_features(v[0], v[1], Kd, Ks, T);
       },
       {src, depth, xi}},
  });
}

TEST_CASE("PoseNet: ξ = 0 exactly at init, t reaches ξ, and only the head learns at first") {
  Generator gen(7);
  models::PoseNet<double> net(8, 6, 3, gen);
  // Layers 0 and 1 get the time channel, the last one does not.
  std::vector<std::string> names;
  for (auto& kv : net.named_parameters()) names.push_back(kv.first);
  CHECK(names == std::vector<std::string>{"convs.0.weight", "convs.0.bias", "convs.1.weight", "convs.1.bias",
                                          "convs.2.weight", "convs.2.bias", "head.weight", "head.bias"});
  CHECK(net.layers[0]->weight.shape() == Shape{6, 9, 3, 3});
  CHECK(net.layers[1]->weight.shape() == Shape{6, 7, 3, 3});
  CHECK(net.layers[2]->weight.shape() == Shape{6, 6, 3, 3});
  CHECK(net.head->weight.shape() == Shape{6, 6, 1, 1});

  const TD fd = gradcheck::uniform({2, 4, 6, 8}, 8), fr = gradcheck::uniform({2, 4, 6, 8}, 9);
  const TD t = TD::from_vector({2}, {0.01, 0.02});
  const TD xi0 = net.forward(fd, fr, t);
  REQUIRE(xi0.shape() == Shape{2, 6});
  CHECK(max_abs(xi0) == 0.0);  // exactly
  CHECK(net.forward(fd, fr, gr::reshape(t, {2, 1})).shape() == Shape{2, 6});

  // ξ = W_h·pool(h) + b_h: dξ/dW_h = pool(h) ≠ 0, dξ/db_h = 1, but every earlier layer's gradient passes through
  // W_hᵀ = 0, so it is exactly 0 until the head has moved away from 0.
  net.zero_grad();
  const TD cot = gradcheck::uniform({2, 6}, 10);
  gr::sum(net.forward(fd, fr, t) * cot).backward();
  CHECK(max_abs(net.head->weight.grad()) > 1e-6);
  auto gb = net.head->bias.grad().to_vector(), c = cot.to_vector();
  for (int k = 0; k < 6; ++k) CHECK_CLOSE(gb[size_t(k)], c[size_t(k)] + c[size_t(6 + k)], 1e-14);
  for (auto& l : net.layers) {
    if (l->weight.grad().defined()) CHECK(max_abs(l->weight.grad()) == 0.0);
    if (l->bias.grad().defined()) CHECK(max_abs(l->bias.grad()) == 0.0);
  }

  // With a random head, the time offset changes ξ.
  gr::nn::init::normal_(net.head->weight, 0.0, 1.0, gen);
  const TD a = net.forward(fd, fr, TD::from_vector({2}, {0.0, 0.0}));
  const TD b = net.forward(fd, fr, TD::from_vector({2}, {0.02, 0.02}));
  CHECK(gradcheck::max_abs_diff(a, b) > 1e-6);
  // And ξ is differentiable in both feature maps and in t (central differences, every element).
  const TD sd = gradcheck::uniform({1, 4, 4, 4}, 11), sr = gradcheck::uniform({1, 4, 4, 4}, 12);
  gradcheck::check_all({{"PoseNet(f_dst, f_reg, t)", [&net](const V& v) { return net.forward(v[0], v[1], v[2]); },
                         {sd, sr, TD::from_vector({1}, {0.3})}}});
}

TEST_CASE("CSMFusion of two equal inputs is F ⊙ a_u(F), for any a_m") {
  // Equal inputs: F_u^d = F_u^r = F·a, a = a_u(F); F̄ = 2F·a/(2a + ε); F̂ = F·a·a_m(F̄) + F·a·(1 − a_m(F̄)) = F·a,
  // whatever a_m and ε do to F̄ (the blend weights sum to 1).
  Generator gen(13);
  models::CSMFusion<double> fusion(8, true, 4, gr::nn::AttentionNorm::Group, 1e-6, gen);
  randomise(fusion, 14);
  const TD F = gradcheck::uniform({2, 8, 3, 4}, 15);
  const auto p = fusion.forward_parts(F, F);
  const TD a = fusion.a_u->forward(F);
  CHECK(p.gate_dst.to_vector() == a.to_vector());
  CHECK(p.gate_reg.to_vector() == a.to_vector());
  CHECK(gradcheck::rel_err(p.mean, 2.0 * F * a / (2.0 * a + 1e-6)) < 1e-14);
  CHECK(gradcheck::rel_err(p.fused, F * a) < 1e-12);
  CHECK(gradcheck::rel_err(fusion.forward(F, F), F * a) < 1e-12);
  // Another a_m: the same result.
  randomise(*fusion.a_m, 16, 2.0);
  CHECK(gradcheck::rel_err(fusion.forward(F, F), F * a) < 1e-12);
}

TEST_CASE("CSMFusion follows the formula on distinct inputs; the 1×1 path replaces it when attention is off") {
  Generator gen(17);
  models::CSMFusion<double> fusion(8, true, 4, gr::nn::AttentionNorm::Group, 1e-6, gen);
  randomise(fusion, 18);
  const TD fd = gradcheck::uniform({1, 8, 3, 4}, 19), fr = gradcheck::uniform({1, 8, 3, 4}, 20);
  const TD ad = fusion.a_u->forward(fd), ar = fusion.a_u->forward(fr);
  const TD mean = (fd * ad + fr * ar) / (ad + ar + 1e-6);
  const TD am = fusion.a_m->forward(mean);
  CHECK(gradcheck::rel_err(fusion.forward(fd, fr), fd * ad * am + fr * ar * (1.0 - am)) < 1e-14);
  CHECK(has_name(fusion, "a_u.local_att.0."));
  CHECK(has_name(fusion, "a_m.global_att.1."));
  CHECK_FALSE(has_name(fusion, "proj."));

  models::CSMFusion<double> plain(8, false, 4, gr::nn::AttentionNorm::Group, 1e-6, gen);
  std::vector<std::string> names;
  for (auto& kv : plain.named_parameters()) names.push_back(kv.first);
  CHECK(names == std::vector<std::string>{"proj.weight", "proj.bias"});
  CHECK(plain.proj->weight.shape() == Shape{8, 16, 1, 1});
  CHECK(plain.a_u == nullptr);
  CHECK(gradcheck::rel_err(plain.forward(fd, fr), gr::conv2d(gr::cat({fd, fr}, 1), plain.proj->weight, plain.proj->bias)) <
        1e-14);
}

TEST_CASE("gradients of CSMFusion (double, every element)") {
  Generator gen(21);
  models::CSMFusion<double> group(8, true, 4, gr::nn::AttentionNorm::Group, 1e-6, gen);
  models::CSMFusion<double> none(8, true, 4, gr::nn::AttentionNorm::None, 1e-6, gen);
  models::CSMFusion<double> plain(8, false, 4, gr::nn::AttentionNorm::None, 1e-6, gen);
  randomise(group, 22);
  randomise(none, 23);
  const TD fd = gradcheck::uniform({1, 8, 3, 4}, 24), fr = gradcheck::uniform({1, 8, 3, 4}, 25);
  gradcheck::check_all({
      {"CSMFusion attention, GroupNorm", [&group](const V& v) { return group.forward(v[0], v[1]); }, {fd, fr}},
      {"CSMFusion attention, no norm", [&none](const V& v) { return none.forward(v[0], v[1]); }, {fd, fr}},
      {"CSMFusion 1x1", [&plain](const V& v) { return plain.forward(v[0], v[1]); }, {fd, fr}},
  });
}

namespace {

struct Scene {
  TD f_dst, f_src, depth, K_dst, K_src, X, t;
};

// Two items: targets 6×8 (the image at 0.8×0.75), sources at stride 2 (4×5) of the same 10×8 image.
Scene scene() {
  Scene s;
  s.f_dst = gradcheck::uniform({2, 8, 6, 8}, 30);
  s.f_src = gradcheck::uniform({2, 8, 4, 5}, 31);
  s.depth = gradcheck::uniform({2, 1, 6, 8}, 32, 3.0, 6.0);
  s.K_dst = models::scale_intrinsics(kImage.matrix<double>(2), 0.8, 0.75);
  s.K_src = models::scale_intrinsics(kImage.matrix<double>(1), 0.5, 0.5);
  s.X = pose(0.01, 0.02, -0.01, -0.2, 0.03, 0.01);
  s.t = TD::from_vector({2}, {0.005, 0.015});
  return s;
}

}  // namespace

TEST_CASE("CrossSpectralMatching: shapes, the zero start, and no PoseNet without pose refinement") {
  Generator gen(33);
  const Scene s = scene();
  models::CrossSpectralMatching<double> csm(8, true, true, 16, 4, gr::nn::AttentionNorm::Group, gen);
  const auto o = csm.forward(s.f_dst, s.f_src, s.depth, s.K_dst, s.K_src, s.X, s.t);
  CHECK(o.fused.shape() == Shape{2, 8, 6, 8});
  CHECK(o.registered.shape() == Shape{2, 8, 6, 8});
  CHECK(o.coarse.shape() == Shape{2, 8, 6, 8});
  CHECK(o.valid.shape() == Shape{2, 1, 6, 8});
  CHECK(o.xi.shape() == Shape{2, 6});
  CHECK(o.X_refined.shape() == Shape{2, 4, 4});
  // ξ = 0 exactly at init, so X̃ = X and the refined registration is the coarse one.
  CHECK(max_abs(o.xi) == 0.0);
  CHECK(gradcheck::max_abs_diff(o.X_refined, gr::expand(s.X, {2, 4, 4})) == 0.0);
  CHECK(o.registered.to_vector() == o.coarse.to_vector());
  // The registration is X⁻¹ applied to the source (the header's convention).
  CHECK(o.coarse.to_vector() == models::register_features(s.f_src, s.depth, s.K_dst, s.K_src, geo::inverse(s.X)).to_vector());
  CHECK(has_name(csm, "posenet.convs.0."));
  CHECK(has_name(csm, "posenet.head."));
  CHECK(has_name(csm, "fusion.a_u."));

  models::CrossSpectralMatching<double> off(8, false, false, 16, 4, gr::nn::AttentionNorm::Group, gen);
  CHECK(off.posenet == nullptr);
  CHECK_FALSE(has_name(off, "posenet."));
  CHECK(has_name(off, "fusion.proj."));
  const auto q = off.forward(s.f_dst, s.f_src, s.depth, s.K_dst, s.K_src, s.X, TD());  // t unused
  CHECK(q.fused.shape() == Shape{2, 8, 6, 8});
  CHECK(q.xi.shape() == Shape{2, 6});
  CHECK(max_abs(q.xi) == 0.0);
  CHECK(q.X_refined.shape() == Shape{2, 4, 4});
  CHECK(q.registered.to_vector() == o.coarse.to_vector());
}

TEST_CASE("CrossSpectralMatching: one backward gives every parameter a finite gradient") {
  const Scene s = scene();
  for (bool refine : {true, false}) {
    CAPTURE(refine);
    Generator gen(40);
    models::CrossSpectralMatching<double> csm(8, refine, true, 16, 4, gr::nn::AttentionNorm::Group, gen);
    for (int pass = 0; pass < 2; ++pass) {
      CAPTURE(pass);
      // pass 0 at init (PoseNet's head 0: its earlier layers get exactly 0), pass 1 with a random head (all move).
      if (pass == 1 && refine) gr::nn::init::normal_(csm.posenet->head->weight, 0.0, 0.5, gen);
      csm.zero_grad();
      TD depth = s.depth.clone().requires_grad_(true);
      const auto o = csm.forward(s.f_dst, s.f_src, depth, s.K_dst, s.K_src, s.X, s.t);
      gr::sum(o.fused * gradcheck::uniform(o.fused.shape(), 41)).backward();
      for (auto& kv : csm.named_parameters()) {
        CAPTURE(kv.first);
        const TD g = kv.second.grad();
        REQUIRE(g.defined());
        bool finite = true;
        for (double v : g.to_vector()) finite = finite && std::isfinite(v);
        CHECK(finite);
        const bool early_posenet = has_prefix(kv.first, "posenet.convs.");
        if (pass == 0 && early_posenet) CHECK(max_abs(g) == 0.0);
        else CHECK(max_abs(g) > 0.0);
      }
      REQUIRE(depth.grad().defined());
      CHECK(max_abs(depth.grad()) > 0.0);
    }
  }
}

TEST_CASE("CrossSpectralMatching in float runs and agrees with double") {
  const Scene s = scene();
  Generator gd(50), gf(51);
  models::CrossSpectralMatching<double> md(8, true, true, 16, 4, gr::nn::AttentionNorm::Group, gd);
  models::CrossSpectralMatching<float> mf(8, true, true, 16, 4, gr::nn::AttentionNorm::Group, gf);
  gr::nn::init::normal_(md.posenet->head->weight, 0.0, 0.5, gd);  // so that ξ ≠ 0 and the refined warp differs
  // The float model gets the double model's weights, rounded.
  auto pd = md.named_parameters();
  auto pf = mf.named_parameters();
  REQUIRE(pd.size() == pf.size());
  for (size_t i = 0; i < pd.size(); ++i) {
    REQUIRE(pd[i].first == pf[i].first);
    auto v = pd[i].second.to_vector();
    for (size_t k = 0; k < v.size(); ++k) pf[i].second.data()[k] = float(v[k]);
  }
  using gradcheck::cast;
  const auto od = md.forward(s.f_dst, s.f_src, s.depth, s.K_dst, s.K_src, s.X, s.t);
  const auto of = mf.forward(cast<float>(s.f_dst), cast<float>(s.f_src), cast<float>(s.depth), cast<float>(s.K_dst),
                             cast<float>(s.K_src), cast<float>(s.X), cast<float>(s.t));
  // Float arithmetic through two warps, PoseNet and the gates: a few float ulps per layer.
  CHECK(max_abs(od.xi) > 1e-6);
  CHECK(gradcheck::rel_err(of.xi, od.xi) < 1e-4);
  CHECK(gradcheck::rel_err(of.fused, od.fused) < 1e-4);
}

TEST_CASE("CSM errors name the op and the shapes") {
  const TD K = kImage.matrix<double>(1), I = geo::identity_pose<double>(1);
  const TD src = TD::zeros({2, 3, 4, 5}), depth = TD::ones({1, 1, 3, 4});
  CHECK_GR_ERROR(models::register_features(src, depth, K, K, I), "register_features:", "[2,3,4,5]", "[1,1,3,4]");
  CHECK_GR_ERROR(models::register_features(TD::zeros({1, 3, 1, 5}), depth, K, K, I), "register_features:", "[1,3,1,5]", "2×2");
  CHECK_GR_ERROR(models::register_features(TD::zeros({1, 3, 4, 5}), TD::ones({1, 2, 3, 4}), K, K, I), "register_features:",
                 "depth", "[1,2,3,4]");
  CHECK_GR_ERROR(models::register_features(TD::zeros({1, 3, 4, 5}), depth, TD::zeros({1, 4, 4}), K, I),
                 "register_features:", "K_dst", "[1,4,4]");
  CHECK_GR_ERROR(models::register_features(TD::zeros({1, 3, 4, 5}), depth, K, K, TD::zeros({3, 4, 4})),
                 "register_features:", "T_src_dst", "[3,4,4]");

  Generator gen(60);
  models::PoseNet<double> net(8, 4, 2, gen);
  const TD f = TD::zeros({1, 4, 4, 4});
  CHECK_GR_ERROR(net.forward(f, TD::zeros({1, 4, 4, 5}), TD::zeros({1})), "PoseNet:", "[1,4,4,4]", "[1,4,4,5]");
  CHECK_GR_ERROR(net.forward(TD::zeros({1, 3, 4, 4}), TD::zeros({1, 3, 4, 4}), TD::zeros({1})), "PoseNet:", "[1,3,4,4]",
                 "in_channels=8");
  CHECK_GR_ERROR(net.forward(f, f, TD::zeros({3})), "PoseNet:", "t", "[3]");
  CHECK_GR_ERROR(models::PoseNet<double>(8, 4, 0, gen), "PoseNet:", "downsamples");

  models::CSMFusion<double> fusion(8, true, 4, gr::nn::AttentionNorm::None, 1e-6, gen);
  CHECK_GR_ERROR(fusion.forward(TD::zeros({1, 8, 3, 4}), TD::zeros({1, 8, 3, 5})), "CSMFusion:", "[1,8,3,4]", "[1,8,3,5]");
  CHECK_GR_ERROR(fusion.forward(TD::zeros({1, 4, 3, 4}), TD::zeros({1, 4, 3, 4})), "CSMFusion:", "[1,4,3,4]");

  const Scene s = scene();
  models::CrossSpectralMatching<double> csm(8, true, true, 8, 4, gr::nn::AttentionNorm::None, gen);
  CHECK_GR_ERROR(csm.forward(s.f_dst, s.f_src, TD::ones({2, 1, 6, 7}), s.K_dst, s.K_src, s.X, s.t),
                 "CrossSpectralMatching:", "depth", "[2,1,6,7]", "[2,8,6,8]");
  CHECK_GR_ERROR(csm.forward(s.f_dst, TD::zeros({2, 4, 4, 5}), s.depth, s.K_dst, s.K_src, s.X, s.t),
                 "CrossSpectralMatching:", "f_src", "[2,4,4,5]");
  CHECK_GR_ERROR(csm.forward(s.f_dst, s.f_src, s.depth, s.K_dst, s.K_src, TD::zeros({2, 3, 4}), s.t),
                 "CrossSpectralMatching:", "X", "[2,3,4]");
  CHECK_GR_ERROR(csm.forward(s.f_dst, s.f_src, s.depth, s.K_dst, s.K_src, s.X, TD::zeros({5})), "PoseNet:", "t", "[5]");
}
