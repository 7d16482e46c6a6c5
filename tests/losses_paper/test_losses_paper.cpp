// The paper's losses (include/gatedrccb/losses/: ssim, reprojection, gated_reconstruction, lidar_loss): the
// identities SSIM(x, x) = 1 and L_p(x, x) = 0, a hand-computed 3×3 SSIM, a synthetic textured plane seen by two
// cameras (true depth beats wrong depths), the gated image formation against the plain-double profiles, the SNR mask
// and the LiDAR weights on hand cases, gradients in double of every loss in every differentiable input, and the
// errors for non-finite inputs and bad shapes.
#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <vector>

#include <gatedrccb/losses/gated_reconstruction.hpp>
#include <gatedrccb/losses/lidar_loss.hpp>
#include <gatedrccb/losses/reprojection.hpp>
#include <gatedrccb/losses/ssim.hpp>

#include "gradcheck.hpp"

namespace gr = gatedrccb;
namespace L = gatedrccb::losses;
using TD = gr::Tensor<double>;
using TF = gr::Tensor<float>;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

TD intrinsics(double f, double cx, double cy) { return TD::from_vector({1, 3, 3}, {f, 0, cx, 0, f, cy, 0, 0, 1}); }

// T_src_dst of a camera at +b along x of the destination, rotated by `yaw` radians about y.
TD pose_right(double b, double yaw = 0) {
  const double c = std::cos(yaw), s = std::sin(yaw);
  return TD::from_vector({1, 4, 4}, {c, 0, s, -b, 0, 1, 0, 0, -s, 0, c, 0, 0, 0, 0, 1});
}

TD with_value(TD t, int64_t i, double v) {
  t = t.clone();
  t.data()[i] = v;
  return t;
}

double max_abs(const TD& t) {
  double m = 0;
  for (double v : t.to_vector()) m = std::max(m, std::abs(v));
  return m;
}

// A slanted textured plane Z − kY = Z0 (in the destination camera's frame) seen by the destination camera and by
// a camera at +b along x (no rotation), both with intrinsics (f, cx, cy), rendered analytically: each pixel's ray
// meets the plane, and the texture is a smooth function of the hit point's (X, Y) (wavelengths ~10–16 px, so
// bilinear resampling is accurate to well below the effect of a wrong depth).
struct PlanePair {
  int64_t H = 24, W = 32;
  double f = 24, cx = 15.5, cy = 11.5, b = 0.4, Z0 = 5, k = 0.3;
  TD dst, src, depth_dst, depth_src, K, T;

  static double texture(double X, double Y) {
    const double pi = 3.14159265358979323846;
    return 0.5 + 0.2 * std::sin(2 * pi * X / 2.6) + 0.15 * std::cos(2 * pi * Y / 2.2 + 0.3) +
           0.08 * std::sin(2 * pi * (X + Y) / 3.4);
  }
  explicit PlanePair(double slope = 0.3) : k(slope) {
    std::vector<double> vd(size_t(H * W)), vs(size_t(H * W)), zd(size_t(H * W)), zs(size_t(H * W));
    for (int64_t v = 0; v < H; ++v)
      for (int64_t u = 0; u < W; ++u) {
        const double rx = (double(u) - cx) / f, ry = (double(v) - cy) / f;
        const double s = Z0 / (1 - k * ry);  // both cameras: ray o + s·(rx, ry, 1) meets the plane at s (o_Y = o_Z = 0)
        const size_t i = size_t(v * W + u);
        zd[i] = s;
        vd[i] = texture(s * rx, s * ry);
        zs[i] = s;
        vs[i] = texture(b + s * rx, s * ry);
      }
    dst = TD::from_vector({1, 1, H, W}, vd);
    src = TD::from_vector({1, 1, H, W}, vs);
    depth_dst = TD::from_vector({1, 1, H, W}, zd);
    depth_src = TD::from_vector({1, 1, H, W}, zs);
    K = intrinsics(f, cx, cy);
    T = pose_right(b);
  }
};

}  // namespace

// ---------------------------------------------------------------------------------------------------------- SSIM

TEST_CASE("ssim: SSIM(x, x) = 1 and L_p(x, x) = 0 exactly, in double and float") {
  const TD x = gradcheck::uniform({2, 3, 5, 6}, 11, 0, 1);
  const TD s = L::ssim(x, x);
  CHECK(s.shape() == gr::Shape{2, 3, 5, 6});
  CHECK(max_abs(s - 1.0) == 0.0);
  const TD p = L::photometric(x, x);
  CHECK(p.shape() == gr::Shape{2, 1, 5, 6});
  CHECK(max_abs(p) == 0.0);
  CHECK(L::photometric_loss(x, x).item() == 0.0);
  const TF xf = gradcheck::cast<float>(x);
  CHECK(max_abs(gradcheck::cast<double>(L::ssim(xf, xf)) - 1.0) == 0.0);
  CHECK(L::photometric_loss(xf, xf).item() == 0.0f);
  // A different image scores worse than itself.
  const TD y = gradcheck::uniform({2, 3, 5, 6}, 12, 0, 1);
  CHECK(L::photometric_loss(x, y).item() > 0.05);
}

TEST_CASE("ssim: a hand-computed 3×3 case (centre window without padding, corner window reflected)") {
  // a(r, c) = (3r + c)/10 and its transpose b(r, c) = (3c + r)/10.
  std::vector<double> va(9), vb(9);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) {
      va[size_t(3 * r + c)] = (3 * r + c) / 10.0;
      vb[size_t(3 * r + c)] = (3 * c + r) / 10.0;
    }
  const TD a = TD::from_vector({1, 1, 3, 3}, va), b = TD::from_vector({1, 1, 3, 3}, vb);
  const double C1 = 1e-4, C2 = 9e-4;
  const std::vector<double> s = L::ssim(a, b).to_vector();
  // Centre: the whole image; μ_a = μ_b = 0.4, σ_a² = σ_b² = 0.06/0.9 = 1/15, E[ab] = 0.2, σ_ab = 0.04. With
  // μ_a = μ_b the luminance factor is 1: SSIM = (2σ_ab + C2)/(σ_a² + σ_b² + C2).
  CHECK_CLOSE(s[4], (0.08 + C2) / (2.0 / 15 + C2), 1e-12);
  // Corner (0, 0): reflection gives rows and columns {1, 0, 1}: a's window {.4 .3 .4; .1 0 .1; .4 .3 .4}, b's its
  // transpose; μ = 2.4/9, E[a²] = 0.84/9, σ² = 0.84/9 − (2.4/9)² , E[ab] = 0.76/9, σ_ab = E[ab] − μ².
  const double mu = 2.4 / 9, var = 0.84 / 9 - mu * mu, cov = 0.76 / 9 - mu * mu;
  CHECK_CLOSE(cov, 0.12 / 9, 1e-12);  // 0.76/9 − 0.64/9: the window arithmetic above
  CHECK_CLOSE(var, 0.2 / 9, 1e-12);
  CHECK_CLOSE(s[0], (2 * cov + C2) / (2 * var + C2), 1e-12);
  // A luminance difference: b + 0.1 shifts μ_b by 0.1 at the centre (σ unchanged).
  const std::vector<double> s2 = L::ssim(a, b + 0.1).to_vector();
  CHECK_CLOSE(s2[4], (2 * 0.4 * 0.5 + C1) * (0.08 + C2) / ((0.16 + 0.25 + C1) * (2.0 / 15 + C2)), 1e-12);
  // L_p at the centre: a = b there, so only the SSIM part: 0.85·(1 − SSIM)/2.
  const std::vector<double> p = L::photometric(a, b).to_vector();
  CHECK_CLOSE(p[4], 0.85 * (1 - s[4]) / 2, 1e-12);
  // Pixel (0, 1): a = 0.1, b = 0.3 -> the L1 part 0.15·0.2 on top.
  CHECK_CLOSE(p[1], 0.85 * (1 - s[1]) / 2 + 0.15 * 0.2, 1e-12);
}

TEST_CASE("photometric: channels are averaged after the per-channel distance; masked means") {
  const TD a = gradcheck::uniform({1, 2, 4, 5}, 21, 0, 1), b = gradcheck::uniform({1, 2, 4, 5}, 22, 0, 1);
  const TD p = L::photometric(a, b);
  const TD p0 = L::photometric(gr::narrow(a, 1, 0, 1), gr::narrow(b, 1, 0, 1));
  const TD p1 = L::photometric(gr::narrow(a, 1, 1, 1), gr::narrow(b, 1, 1, 1));
  CHECK(gradcheck::max_abs_diff(p, (p0 + p1) * 0.5) < 1e-15);
  // Masked mean: Σ m·x / Σ m over the batch; soft weights; an all-zero mask gives 0 and a zero gradient.
  const TD m = TD::from_vector({1, 1, 4, 5}, {1, 0, 0.5, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 2});
  const std::vector<double> pv = p.to_vector();
  CHECK_CLOSE(L::photometric_loss(a, b, m).item(), (pv[0] + 0.5 * pv[2] + 2 * pv[19]) / 3.5, 1e-13);
  CHECK_CLOSE(L::photometric_loss(a, b).item(), L::masked_mean(p).item(), 1e-15);
  TD ar = a.detach().clone();
  ar.requires_grad_(true);
  TD zero = L::photometric_loss(ar, b, TD::zeros({1, 1, 4, 5}));
  CHECK(zero.item() == 0.0);
  zero.backward();
  REQUIRE(ar.grad().defined());
  CHECK(max_abs(ar.grad()) == 0.0);
}

TEST_CASE("ssim / photometric: gradients in both images (double, central differences)") {
  const TD a = gradcheck::uniform({1, 2, 4, 5}, 31, 0, 1), b = gradcheck::uniform({1, 2, 4, 5}, 32, 0, 1);
  const TD m = gradcheck::uniform({1, 1, 4, 5}, 33, 0, 1);
  gradcheck::check_all({
      {"ssim", [](const std::vector<TD>& x) { return L::ssim(x[0], x[1]); }, {a, b}},
      {"photometric", [](const std::vector<TD>& x) { return L::photometric(x[0], x[1]); }, {a, b}},
      {"photometric_loss (soft mask)", [m](const std::vector<TD>& x) { return L::photometric_loss(x[0], x[1], m); },
       {a, b}},
  });
}

// ---------------------------------------------------------------------------------------------------- reprojection

TEST_CASE("warp_by_depth: a constant 2-px disparity shifts the image and marks the columns seen from outside") {
  const int64_t H = 4, W = 7;
  const double f = 10, b = 0.5, z = f * b / 2;  // disparity f·b/z = 2 px
  const TD src = gradcheck::uniform({1, 2, H, W}, 41, 0, 1);
  const L::WarpedView<double> w =
      L::warp_by_depth(src, TD::full({1, 1, H, W}, z), intrinsics(f, 3, 1.5), intrinsics(f, 3, 1.5), pose_right(b));
  REQUIRE(w.image.shape() == gr::Shape{1, 2, H, W});
  REQUIRE(w.valid.shape() == gr::Shape{1, 1, H, W});
  const std::vector<double> s = src.to_vector(), o = w.image.to_vector(), v = w.valid.to_vector();
  for (int64_t c = 0; c < 2; ++c)
    for (int64_t y = 0; y < H; ++y)
      for (int64_t x = 0; x < W; ++x) {
        CAPTURE(c);
        CAPTURE(y);
        CAPTURE(x);
        const double expect = x >= 2 ? s[size_t((c * H + y) * W + x - 2)] : 0.0;
        CHECK_CLOSE_ABS(o[size_t((c * H + y) * W + x)], expect, 0, 1e-12);
        if (c == 0) CHECK(v[size_t(y * W + x)] == (x >= 2 ? 1.0 : 0.0));
      }
  // A target that is this shift of the source (its first two columns unseen, here random): the reprojection loss
  // is 0, because the SSIM windows that would see the zeros of the unseen columns (column 2's) are eroded away;
  // L_p over the raw valid mask charges column 2 for them.
  std::vector<double> t = gradcheck::uniform({1, 2, H, W}, 42, 0, 1).to_vector();
  for (int64_t c = 0; c < 2; ++c)
    for (int64_t y = 0; y < H; ++y)
      for (int64_t x = 2; x < W; ++x) t[size_t((c * H + y) * W + x)] = s[size_t((c * H + y) * W + x - 2)];
  const TD target = TD::from_vector({1, 2, H, W}, t);
  const TD K = intrinsics(f, 3, 1.5);
  CHECK(L::reprojection_loss(target, src, TD::full({1, 1, H, W}, z), K, K, pose_right(b)).item() < 1e-12);
  CHECK(L::photometric_loss(target, w.image, w.valid).item() > 1e-3);
}

TEST_CASE("reprojection_loss: a synthetic textured plane: the true depth beats every wrong one") {
  const PlanePair s;
  // Rendered independently in both views; the true depth warps the source onto the target up to bilinear error.
  const double l_true = L::reprojection_loss(s.dst, s.src, s.depth_dst, s.K, s.K, s.T).item();
  CHECK(l_true < 1e-3);  // 3.6e-4 measured: the bilinear resampling error of the ~12-px texture
  double best = 1e9, best_scale = 0;
  for (double scale : {0.6, 0.75, 0.85, 0.93, 1.0, 1.07, 1.18, 1.35, 1.6}) {
    const double l = L::reprojection_loss(s.dst, s.src, s.depth_dst * scale, s.K, s.K, s.T).item();
    CAPTURE(scale);
    if (scale != 1.0) CHECK(l > 2 * l_true);
    if (l < best) best = l, best_scale = scale;
  }
  CHECK(best_scale == 1.0);
  // A wrong depth of ±25 % costs clearly more than the resampling error of the right one.
  CHECK(L::reprojection_loss(s.dst, s.src, s.depth_dst * 0.8, s.K, s.K, s.T).item() > 5 * l_true);
  CHECK(L::reprojection_loss(s.dst, s.src, s.depth_dst * 1.25, s.K, s.K, s.T).item() > 5 * l_true);
  // The user's mask multiplies the validity mask: a mask of zeros gives 0.
  CHECK(L::reprojection_loss(s.dst, s.src, s.depth_dst * 0.8, s.K, s.K, s.T, TD::zeros({1, 1, s.H, s.W})).item() == 0.0);
  // Float agrees with double.
  const float lf = L::reprojection_loss(gradcheck::cast<float>(s.dst), gradcheck::cast<float>(s.src),
                                        gradcheck::cast<float>(s.depth_dst), gradcheck::cast<float>(s.K),
                                        gradcheck::cast<float>(s.K), gradcheck::cast<float>(s.T))
                       .item();
  CHECK_CLOSE_ABS(double(lf), l_true, 1e-3, 1e-5);
}

TEST_CASE("depth_consistency_loss: 0 for agreeing depths, larger for a wrong one") {
  // Fronto-parallel plane: both depth maps are constant, bilinear sampling is exact, so the term is 0.
  const PlanePair flat(0.0);
  CHECK(L::depth_consistency_loss(flat.depth_dst, flat.depth_src, flat.K, flat.K, flat.T).item() < 1e-14);
  // Slanted plane Z − 0.3·Y = 5: the depth varies along the rows only and the rectified warp moves along them, so
  // the sampling is exact again (below, the rotated camera sees a constant depth, exact as well).
  const PlanePair s;
  const double l_true = L::depth_consistency_loss(s.depth_dst, s.depth_src, s.K, s.K, s.T).item();
  CHECK(l_true < 1e-12);
  // 20 % too far: |1.2z − z|/(2.2z) ≈ 0.09 (the sampled source depth barely changes on this plane).
  const double l_far = L::depth_consistency_loss(s.depth_dst * 1.2, s.depth_src, s.K, s.K, s.T).item();
  CHECK(l_far > 0.07);
  CHECK(l_far < 0.11);
  // A rotated source camera (yaw 0.05 rad) and the plane Z_src = 6 facing it: the source depth is 6 everywhere, and
  // the destination depth of the same plane solves (−sin, 0, cos)·X_dst = 6 (t_z = 0), z = 6/(cos − sin·(u − cx)/f).
  const double yaw = 0.05;
  const TD T = pose_right(s.b, yaw);
  const TD zs = TD::full({1, 1, s.H, s.W}, 6.0);
  std::vector<double> zd(size_t(s.H * s.W));
  for (int64_t v = 0; v < s.H; ++v)
    for (int64_t u = 0; u < s.W; ++u) {
      const double rx = (double(u) - s.cx) / s.f;
      zd[size_t(v * s.W + u)] = 6.0 / (-std::sin(yaw) * rx + std::cos(yaw));
    }
  const TD zdt = TD::from_vector({1, 1, s.H, s.W}, zd);
  CHECK(L::depth_consistency_loss(zdt, zs, s.K, s.K, T).item() < 1e-12);
  CHECK(L::depth_consistency_loss(zdt * 0.9, zs, s.K, s.K, T).item() > 0.04);
}

TEST_CASE("reprojection: gradients in the images and the depths (double, central differences)") {
  const TD K = intrinsics(8, 3.2, 2.4), T = pose_right(0.5, 0.02);
  const TD src = gradcheck::uniform({1, 2, 6, 8}, 51, 0, 1), tgt = gradcheck::uniform({1, 2, 5, 7}, 52, 0, 1);
  const TD zd = gradcheck::uniform({1, 1, 5, 7}, 53, 3, 6), zs = gradcheck::uniform({1, 1, 6, 8}, 54, 3, 6);
  const TD m = gradcheck::uniform({1, 1, 5, 7}, 55, 0.2, 1);
  gradcheck::check_all({
      {"warp_by_depth", [K, T](const std::vector<TD>& x) { return L::warp_by_depth(x[0], x[1], K, K, T).image; },
       {src, zd}},
      {"reprojection_loss",
       [K, T, m](const std::vector<TD>& x) { return L::reprojection_loss(x[0], x[1], x[2], K, K, T, m); },
       {tgt, src, zd}},
      {"depth_consistency_loss",
       [K, T, m](const std::vector<TD>& x) { return L::depth_consistency_loss(x[0], x[1], K, K, T, m); }, {zd, zs}},
  });
}

// ---------------------------------------------------------------------------------------------- gated reconstruction

TEST_CASE("gated_reconstruction: the image formation of docs/IMAGING.md, pixel by pixel") {
  const gr::imaging::GatingConfig cfg = gr::imaging::GatingConfig::defaults();
  const TD alb = gradcheck::uniform({2, 1, 4, 5}, 61, 0, 1), amb = gradcheck::uniform({2, 1, 4, 5}, 62, 0, 0.2);
  const TD z = gradcheck::uniform({2, 1, 4, 5}, 63, 1, 200);
  const TD I = L::gated_reconstruction(alb, amb, z, cfg);
  REQUIRE(I.shape() == gr::Shape{2, 3, 4, 5});
  const std::vector<double> a = alb.to_vector(), l = amb.to_vector(), zz = z.to_vector(), iv = I.to_vector();
  for (int64_t n = 0; n < 2; ++n)
    for (int k = 0; k < 3; ++k)
      for (int64_t p = 0; p < 20; ++p) {
        const size_t i = size_t(n * 20 + p);
        const double e = std::min(1.0, std::max(0.0, a[i] * gr::imaging::gating_profile(cfg, k, zz[i]) + l[i] +
                                                         cfg.dark[size_t(k)]));
        CHECK_CLOSE_ABS(iv[size_t((n * 3 + k) * 20 + p)], e, 1e-14, 1e-15);
      }
}

TEST_CASE("snr_mask: hand cases (contrast > 0.04 and max < 0.98 over the slices)") {
  // Six pixels, slices as rows: (0.1 0.2 0.3) yes; (0.5 0.52 0.51) low contrast; (0.5 0.99 0.6) saturated;
  // (0.1 0.15 0.12) yes; (0 0.04 0.02) contrast exactly 0.04 (not >); (0.9 0.98 0.5) max exactly 0.98 (not <).
  const TD s = TD::from_vector({1, 3, 1, 6}, {0.1, 0.5, 0.5, 0.1, 0.0, 0.9,     // slice 0
                                               0.2, 0.52, 0.99, 0.15, 0.04, 0.98,  // slice 1
                                               0.3, 0.51, 0.6, 0.12, 0.02, 0.5});  // slice 2
  TD sr = s.clone();
  sr.requires_grad_(true);
  const TD m = L::snr_mask(sr);
  CHECK(m.shape() == gr::Shape{1, 1, 1, 6});
  CHECK(m.to_vector() == std::vector<double>{1, 0, 0, 1, 0, 0});
  CHECK_FALSE(m.requires_grad());
  CHECK(L::snr_mask(gradcheck::cast<float>(s)).to_vector() == std::vector<float>{1, 0, 0, 1, 0, 0});
}

TEST_CASE("reconstruction_loss: 0 for the true albedo, ambient and depth; noise and a wrong depth cost more") {
  const gr::imaging::GatingConfig cfg = gr::imaging::GatingConfig::defaults();
  const gr::Shape sh{1, 1, 12, 16};
  const TD alb = gradcheck::uniform(sh, 71, 0.1, 0.5), amb = gradcheck::uniform(sh, 72, 0.02, 0.1);
  const TD z = gradcheck::uniform(sh, 73, 10, 90);
  const TD I = L::gated_reconstruction(alb, amb, z, cfg);
  const L::ReconstructionTerms<double> t = L::reconstruction_loss_terms(alb, amb, z, I, amb, cfg);
  REQUIRE(gr::sum(t.mask).item() > 0.5 * 12 * 16);  // most pixels pass the SNR mask, so the 0 is not vacuous
  CHECK(t.total.item() == 0.0);
  CHECK(t.slices.item() == 0.0);
  CHECK(t.ambient.item() == 0.0);
  CHECK(gradcheck::max_abs_diff(t.image, I) == 0.0);
  // Measurement noise of σ = 0.005 (≈ 5 DN): a small loss, far below that of a wrong depth.
  gr::Generator gen(74);
  const TD In = gr::clamp(I + TD::randn(I.shape(), gen) * 0.005, 0.0, 1.0);
  const TD An = amb + TD::randn(sh, gen) * 0.005;
  const double l_noise = L::reconstruction_loss(alb, amb, z, In, An, cfg).item();
  const double l_wrong = L::reconstruction_loss(alb, amb, z * 1.3, In, An, cfg).item();
  CHECK(l_noise > 0);
  CHECK(l_noise < 0.015);  // 0.0068 measured
  CHECK(l_wrong > 3 * l_noise);
  // The valid mask restricts both terms; all zeros gives 0.
  CHECK(L::reconstruction_loss(alb, amb, z * 1.3, In, An, cfg, TD::zeros(sh)).item() == 0.0);
  // Float: 0 for the same image.
  const TF af = gradcheck::cast<float>(alb), lf = gradcheck::cast<float>(amb), zf = gradcheck::cast<float>(z);
  CHECK(L::reconstruction_loss(af, lf, zf, L::gated_reconstruction(af, lf, zf, cfg), lf, cfg).item() == 0.0f);
}

TEST_CASE("gated reconstruction: gradients in albedo, ambient and depth, and the profiles' dC/dz (double)") {
  using gr::imaging::GatingConfig;
  const GatingConfig cfg = GatingConfig::defaults();
  // Depths on every slice's ramps and plateaus (20–60 m), albedo and ambient small enough that no slice clips.
  const gr::Shape sh{1, 1, 3, 4};
  const TD alb = gradcheck::uniform(sh, 81, 0.1, 0.4), amb = gradcheck::uniform(sh, 82, 0.02, 0.1);
  const TD z = gradcheck::uniform(sh, 83, 20, 60);
  const TD slices = gradcheck::uniform({1, 3, 3, 4}, 84, 0.1, 0.6), passive = gradcheck::uniform(sh, 85, 0.02, 0.1);
  const TD valid = gradcheck::uniform(sh, 86, 0.3, 1);
  GatingConfig gauss = cfg;
  gauss.pulse = gr::imaging::PulseShape::gaussian;
  gauss.sigma = 0.01;
  std::array<std::array<double, 7>, 3> cheb{};
  cheb[0] = {1200, -900, 300, -40, 5, 0, 0};
  cheb[1] = {800, 100, -60, 10, 0, 0, 0};
  cheb[2] = {50, 40, 10, 0, 0, 0, 0};
  const GatingConfig measured = GatingConfig::from_chebyshev(cheb);
  // Chebyshev polynomials on the raw argument grow like z⁶: keep z small there so the differences stay accurate.
  const TD z_cheb = gradcheck::uniform(sh, 87, 0.2, 1.0);
  gradcheck::check_all({
      {"gated_reconstruction",
       [cfg](const std::vector<TD>& x) { return L::gated_reconstruction(x[0], x[1], x[2], cfg); }, {alb, amb, z}},
      {"gating_profiles dC/dz (rectangular, 3–160 m)",
       [cfg](const std::vector<TD>& x) { return gr::imaging::gating_profiles(x[0], cfg); },
       {gradcheck::uniform({1, 1, 4, 6}, 88, 3, 160)}},
      {"gating_profiles dC/dz (gaussian, fog)",
       [gauss](const std::vector<TD>& x) { return gr::imaging::gating_profiles(x[0], gauss); },
       {gradcheck::uniform({1, 1, 4, 6}, 89, 3, 160)}},
      {"gating_profiles dC/dz (chebyshev)",
       [measured](const std::vector<TD>& x) { return gr::imaging::gating_profiles(x[0], measured); }, {z_cheb}},
      {"reconstruction_loss",
       [cfg, valid](const std::vector<TD>& x) {
         return L::reconstruction_loss(x[0], x[1], x[2], x[3], x[4], cfg, valid);
       },
       {alb, amb, z, slices, passive}},
  });
}

// ----------------------------------------------------------------------------------------------------------- LiDAR

TEST_CASE("lidar_sequence_loss: the weights γ^(n−1−i) and the 2/3·L1 + 1/3·L2 mean over valid pixels") {
  // gt (10, 20, 0) valid (1, 1, 0): p0 errors (−2, 3) -> mean|e| 2.5, mean e² 6.5 -> 2/3·2.5 + 1/3·6.5 = 23/6;
  // p1 errors (−1, 0) -> 0.5 and 0.5 -> 0.5. The third pixel (no LiDAR) is ignored whatever is predicted there.
  const TD gt = TD::from_vector({1, 1, 1, 3}, {10, 20, 0}), valid = TD::from_vector({1, 1, 1, 3}, {1, 1, 0});
  const TD p0 = TD::from_vector({1, 1, 1, 3}, {12, 17, 5}), p1 = TD::from_vector({1, 1, 1, 3}, {11, 20, 100});
  CHECK_CLOSE(L::lidar_sequence_loss<double>({p0, p1}, gt, valid).item(), 0.9 * 23.0 / 6 + 0.5, 1e-14);
  CHECK_CLOSE(L::lidar_sequence_loss<double>({p0, p1}, gt, valid, 0.5).item(), 0.5 * 23.0 / 6 + 0.5, 1e-14);
  CHECK_CLOSE(L::lidar_sequence_loss<double>({p1, p0}, gt, valid, 0.5).item(), 0.5 * 0.5 + 23.0 / 6, 1e-14);
  // Three predictions: the first gets γ².
  CHECK_CLOSE(L::lidar_sequence_loss<double>({p0, p1, p1}, gt, valid).item(), 0.81 * 23.0 / 6 + 0.9 * 0.5 + 0.5, 1e-14);
  // The mean divides by the number of valid pixels, pooled over the batch: two images, 2 + 1 points.
  const TD gt2 = gr::cat({gt, gt}, 0), v2 = TD::from_vector({2, 1, 1, 3}, {1, 1, 0, 0, 1, 0});
  const TD q = gr::cat({p0, p0}, 0);  // errors (−2, 3 | 3): mean|e| = 8/3, mean e² = 22/3
  CHECK_CLOSE(L::lidar_sequence_loss<double>({q}, gt2, v2).item(), 2.0 / 3 * 8 / 3 + 1.0 / 3 * 22 / 3, 1e-14);
  // No valid pixel: 0 with a zero gradient.
  TD pr = p0.clone();
  pr.requires_grad_(true);
  TD zero = L::lidar_sequence_loss<double>({pr}, gt, TD::zeros({1, 1, 1, 3}));
  CHECK(zero.item() == 0.0);
  zero.backward();
  CHECK(max_abs(pr.grad()) == 0.0);
  // Without a mask every pixel counts.
  CHECK_CLOSE(L::lidar_sequence_loss<double>({p1}, gt).item(), 2.0 / 3 * 101 / 3 + 1.0 / 3 * 10001 / 3, 1e-14);
}

TEST_CASE("depth_to_disparity: f·b/z, with 0 (no return) and negative depths staying 0") {
  const TD z = TD::from_vector({1, 1, 1, 4}, {0, 10, -1, 20});
  CHECK(L::depth_to_disparity(z, 100.0, 0.5).to_vector() == std::vector<double>{0, 5, 0, 2.5});
}

TEST_CASE("lidar_sequence_loss: gradient with respect to every prediction (double, central differences)") {
  const TD gt = gradcheck::uniform({2, 1, 3, 4}, 91, 1, 20), valid = gradcheck::uniform({2, 1, 3, 4}, 92, 0, 1);
  gradcheck::check_all({{"lidar_sequence_loss",
                         [gt, valid](const std::vector<TD>& x) {
                           return L::lidar_sequence_loss<double>({x[0], x[1], x[2]}, gt, valid);
                         },
                         {gradcheck::uniform({2, 1, 3, 4}, 93, 1, 20), gradcheck::uniform({2, 1, 3, 4}, 94, 1, 20),
                          gradcheck::uniform({2, 1, 3, 4}, 95, 1, 20)}}});
}

// ---------------------------------------------------------------------------------------------------------- errors

TEST_CASE("every loss: non-finite inputs and bad shapes throw, naming the loss, the tensor and the shapes") {
  const TD img = gradcheck::uniform({1, 2, 4, 5}, 101, 0, 1), z = TD::full({1, 1, 4, 5}, 4.0);
  const TD K = intrinsics(8, 2, 1.5), T = pose_right(0.5);
  // ssim / photometric
  CHECK_GR_ERROR(L::ssim(img, TD::zeros({1, 2, 4, 6})), "ssim", "b [1,2,4,6]", "[1,2,4,5]");
  CHECK_GR_ERROR(L::ssim(with_value(img, 3, kNaN), img), "ssim", "a [1,2,4,5]", "non-finite");
  CHECK_GR_ERROR(L::ssim(TD::zeros({1, 1, 1, 5}), TD::zeros({1, 1, 1, 5})), "ssim", "[1,1,1,5]", "2×2");
  CHECK_GR_ERROR(L::photometric(img, with_value(img, 0, kInf)), "photometric", "b", "non-finite");
  CHECK_GR_ERROR(L::photometric_loss(img, img, TD::ones({1, 2, 4, 5})), "photometric_loss", "mask [1,2,4,5]",
                 "[1,1,4,5]");
  CHECK_GR_ERROR(L::photometric_loss(img, img, with_value(TD::ones({1, 1, 4, 5}), 2, -1.0)), "photometric_loss",
                 "mask", "negative");
  CHECK_GR_ERROR(L::masked_mean(img), "masked_mean", "[1,2,4,5]");
  // reprojection
  CHECK_GR_ERROR(L::reprojection_loss(img, img, with_value(z, 1, kNaN), K, K, T), "reprojection_loss", "depth_dst",
                 "non-finite");
  CHECK_GR_ERROR(L::reprojection_loss(img, with_value(img, 5, kInf), z, K, K, T), "reprojection_loss", "src_image",
                 "non-finite");
  CHECK_GR_ERROR(L::reprojection_loss(with_value(img, 5, kNaN), img, z, K, K, T), "reprojection_loss",
                 "target_image", "non-finite");
  CHECK_GR_ERROR(L::reprojection_loss(img, img, TD::full({1, 1, 4, 6}, 4.0), K, K, T), "reprojection_loss",
                 "target_image [1,2,4,5]", "[1,1,4,6]");
  CHECK_GR_ERROR(L::reprojection_loss(img, TD::zeros({1, 3, 4, 5}), z, K, K, T), "reprojection_loss", "[1,3,4,5]",
                 "channels");
  CHECK_GR_ERROR(L::reprojection_loss(img, img, z, K, TD::zeros({1, 3, 4}), T), "reprojection_loss", "K_src [1,3,4]");
  CHECK_GR_ERROR(L::reprojection_loss(img, img, z, K, K, with_value(T, 3, kNaN)), "reprojection_loss", "T_src_dst",
                 "non-finite");
  CHECK_GR_ERROR(L::reprojection_loss(img, img, z, K, K, T, TD::ones({1, 1, 5, 4})), "reprojection_loss",
                 "mask [1,1,5,4]");
  CHECK_GR_ERROR(L::warp_by_depth(TD::zeros({2, 2, 4, 5}), z, K, K, T), "warp_by_depth", "[2,2,4,5]", "batch");
  CHECK_GR_ERROR(L::warp_by_depth(img, TD::zeros({1, 2, 4, 5}), K, K, T), "warp_by_depth", "depth_dst [1,2,4,5]");
  CHECK_GR_ERROR(L::depth_consistency_loss(z, with_value(z, 0, kNaN), K, K, T), "depth_consistency_loss",
                 "depth_src", "non-finite");
  CHECK_GR_ERROR(L::depth_consistency_loss(z, TD::zeros({1, 2, 4, 5}), K, K, T), "depth_consistency_loss",
                 "depth_src [1,2,4,5]");
  CHECK_GR_ERROR(L::depth_consistency_loss(z, z, K, K, TD::zeros({2, 4, 4})), "depth_consistency_loss",
                 "T_src_dst [2,4,4]");
  // gated reconstruction
  const TD a1 = TD::full({1, 1, 4, 5}, 0.2), s3 = TD::full({1, 3, 4, 5}, 0.3);
  CHECK_GR_ERROR(L::gated_reconstruction(TD::zeros({1, 1, 4, 4}), a1, z), "gated_reconstruction", "albedo [1,1,4,4]",
                 "[1,1,4,5]");
  CHECK_GR_ERROR(L::gated_reconstruction(a1, with_value(a1, 2, kNaN), z), "gated_reconstruction", "ambient",
                 "non-finite");
  CHECK_GR_ERROR(L::gated_reconstruction(a1, a1, with_value(z, 2, kInf)), "gated_reconstruction", "depth",
                 "non-finite");
  CHECK_GR_ERROR(L::snr_mask(TD::zeros({1, 2, 4, 5})), "snr_mask", "[1,2,4,5]", "N×3×H×W");
  CHECK_GR_ERROR(L::snr_mask(with_value(s3, 7, kNaN)), "snr_mask", "slices", "non-finite");
  CHECK_GR_ERROR(L::reconstruction_loss(a1, a1, z, with_value(s3, 7, kNaN), a1), "reconstruction_loss", "slices",
                 "non-finite");
  CHECK_GR_ERROR(L::reconstruction_loss(a1, a1, z, s3, with_value(a1, 0, kInf)), "reconstruction_loss", "passive",
                 "non-finite");
  CHECK_GR_ERROR(L::reconstruction_loss(a1, a1, z, TD::zeros({1, 5, 4, 5}), a1), "reconstruction_loss",
                 "slices [1,5,4,5]", "[1,3,4,5]");
  CHECK_GR_ERROR(L::reconstruction_loss(a1, a1, z, s3, TD::zeros({1, 1, 4, 4})), "reconstruction_loss",
                 "passive [1,1,4,4]");
  CHECK_GR_ERROR(L::reconstruction_loss(a1, a1, z, s3, a1, gr::imaging::GatingConfig::defaults(),
                                        with_value(a1, 0, kNaN)),
                 "reconstruction_loss", "valid", "non-finite");
  // LiDAR
  const TD d = TD::full({1, 1, 4, 5}, 3.0);
  CHECK_GR_ERROR(L::lidar_sequence_loss<double>({}, d), "lidar_sequence_loss", "no predictions");
  CHECK_GR_ERROR(L::lidar_sequence_loss<double>({d, with_value(d, 1, kNaN)}, d), "lidar_sequence_loss",
                 "prediction 1 of 2", "non-finite");
  CHECK_GR_ERROR(L::lidar_sequence_loss<double>({d}, with_value(d, 1, kInf)), "lidar_sequence_loss", "gt_disparity",
                 "non-finite");
  CHECK_GR_ERROR(L::lidar_sequence_loss<double>({TD::zeros({1, 1, 4, 4})}, d), "lidar_sequence_loss", "prediction 0",
                 "[1,1,4,4]", "[1,1,4,5]");
  CHECK_GR_ERROR(L::lidar_sequence_loss<double>({d}, d, TD::ones({1, 1, 5, 4})), "lidar_sequence_loss",
                 "valid [1,1,5,4]");
  CHECK_GR_ERROR(L::lidar_sequence_loss<double>({d}, d, {}, 0.0), "lidar_sequence_loss", "gamma");
  // A finite input whose square overflows: the computed term is reported, named.
  CHECK_GR_ERROR(L::lidar_sequence_loss<double>({TD::full({1, 1, 4, 5}, 1e200)}, d), "lidar_sequence_loss",
                 "LiDAR term", "non-finite");
}
