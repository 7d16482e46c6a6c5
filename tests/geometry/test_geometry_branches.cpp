// Branches of the geometry maps that the main suites reach only in the forward or not at all:
//  * the behind-camera clamp (q2 < kMinZ, including the band 0 <= q2 < kMinZ) in the backward of project and of the
//    fused warp_grid: hand-derived gradients at the clamped pixels (zero through q2, 1/kMinZ through q0 and q1) and
//    double gradchecks over maps that mix clamped and ordinary pixels;
//  * the parameter gradients (pose, intrinsics) as sums of per-block partials over more than one 4096-pixel block,
//    against central differences;
//  * a size-1 source dimension in the grid normalisation (align_corners both ways);
//  * se3_log's near-π branch (the axis sign read from the antisymmetric part);
//  * float against double for the fused warp_grid (values and gradients);
//  * the disparity map's NaN branch in the backward.
#include <doctest/doctest.h>

#include <cmath>

#include <gatedrccb/core.hpp>
#include <gatedrccb/geometry/disparity.hpp>
#include <gatedrccb/geometry/projection.hpp>
#include <gatedrccb/geometry/se3.hpp>

#include "gradcheck.hpp"

using gatedrccb::Shape;
using gatedrccb::Tensor;
namespace geo = gatedrccb::geometry;
using TD = Tensor<double>;
using TF = Tensor<float>;

namespace {

// |got - want| <= rtol·|want| (+ atol): a relative check that stays strict for small and for huge values (doctest's
// Approx defaults to scale(1), i.e. absolute for values below 1).
bool rel_close(double got, double want, double rtol, double atol = 0) {
  return std::abs(got - want) <= rtol * std::abs(want) + atol;
}
#define CHECK_NEAR_REL(got, want, rtol, atol)                                                            \
  do {                                                                                                \
    const double g_ = (got), w_ = (want);                                                             \
    CHECK_MESSAGE(rel_close(g_, w_, (rtol), (atol)),                                                  \
                  #got " = " << g_ << ", want " << w_ << " (rtol " << (rtol) << ", atol " << (atol) << ")"); \
  } while (0)
#define CHECK_REL(got, want, rtol) CHECK_NEAR_REL(got, want, rtol, 0.0)

TD make_K(double fx, double fy, double cx, double cy, int64_t n = 1) {
  std::vector<double> v;
  for (int64_t i = 0; i < n; ++i) v.insert(v.end(), {fx, 0, cx, 0, fy, cy, 0, 0, 1});
  return TD::from_vector({n, 3, 3}, v);
}
TD translation(double tx, double ty, double tz) {
  return TD::from_vector({1, 4, 4}, {1, 0, 0, tx, 0, 1, 0, ty, 0, 0, 1, tz, 0, 0, 0, 1});
}

using gradcheck::cast;
using gradcheck::rel_err;  // max |a - b| / max |b|, no floor

}  // namespace

TEST_CASE("project at clamped points (q2 < 0 and 0 <= q2 < kMinZ): forward and backward by hand") {
  const double fx = 100, fy = 50, cx = 2, cy = 1, m = geo::kMinZ;
  // Points: behind the camera, in the band [0, kMinZ), and an ordinary one.
  const double X[3] = {1.0, 0.3, 0.5}, Y[3] = {1.0, -0.2, 0.25}, Z[3] = {-1.0, 5e-7, 2.0};
  TD P = TD::from_vector({1, 3, 1, 3}, {X[0], X[1], X[2], Y[0], Y[1], Y[2], Z[0], Z[1], Z[2]});
  TD K = make_K(fx, fy, cx, cy);
  P.requires_grad_(true);
  K.requires_grad_(true);
  TD uv = geo::project(P, K);
  const double gx[3] = {0.7, -1.3, 0.4}, gy[3] = {-0.6, 0.9, 1.1};
  uv.backward(TD::from_vector({1, 2, 1, 3}, {gx[0], gx[1], gx[2], gy[0], gy[1], gy[2]}));
  auto o = uv.to_vector(), gp = P.grad().to_vector(), gk = K.grad().to_vector();
  double dK[9] = {0};
  for (int p = 0; p < 3; ++p) {
    CAPTURE(p);
    const double q0 = fx * X[p] + cx * Z[p], q1 = fy * Y[p] + cy * Z[p], q2 = Z[p];
    const bool clamped = p < 2;
    const double qz = clamped ? m : q2;
    CHECK_REL(o[size_t(p)], q0 / qz, 1e-14);
    CHECK_REL(o[size_t(3 + p)], q1 / qz, 1e-14);
    // d(q0/qz)/dq = (1/qz, 0, -q0/qz²), the last 0 where clamped; dP = Kᵀ dq.
    const double dq0 = gx[p] / qz, dq1 = gy[p] / qz, dq2 = clamped ? 0.0 : -(gx[p] * q0 + gy[p] * q1) / (qz * qz);
    CHECK_REL(gp[size_t(p)], fx * dq0, 1e-13);
    CHECK_REL(gp[size_t(3 + p)], fy * dq1, 1e-13);
    CHECK_REL(gp[size_t(6 + p)], cx * dq0 + cy * dq1 + dq2, 1e-13);
    const double x[3] = {X[p], Y[p], Z[p]}, dq[3] = {dq0, dq1, dq2};
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) dK[i * 3 + j] += dq[i] * x[j];
  }
  for (int i = 0; i < 9; ++i) {
    CAPTURE(i);
    CHECK_REL(gk[size_t(i)], dK[i], 1e-12);
  }
  // The last row of K only reaches the output through q2, which is clamped at points 0 and 1: their share is 0.
  CHECK_REL(gk[8], -(gx[2] * (fx * X[2] + cx * Z[2]) + gy[2] * (fy * Y[2] + cy * Z[2])) / (Z[2] * Z[2]) * Z[2], 1e-12);
}

TEST_CASE("warp_grid at clamped pixels: the depth and translation gradients by hand, both align_corners") {
  // Identity rotation and K_src = K_dst = K: q = z (u, v, 1) + K t, so with t_z = -2, q2 = z - 2: depth 1 and 0.5
  // are behind the source camera, 2 + 5e-7 is in the band [0, kMinZ), the rest are ordinary.
  const double fx = 6, fy = 5, cx = 1.2, cy = 0.7, tx = 0.3, ty = -0.2, tz = -2, m = geo::kMinZ;
  const int64_t H = 2, W = 3;
  const std::vector<double> z = {1.0, 2.0 + 5e-7, 3.5, 4.0, 0.5, 6.0};
  TD K = make_K(fx, fy, cx, cy);
  const double c0 = fx * tx + cx * tz, c1 = fy * ty + cy * tz;
  const std::vector<double> G = {0.5, -0.8, 1.1, 0.3, -0.4, 0.9, 0.6, -1.2, 0.7, 0.2, -0.5, 1.4};
  for (bool ac : {false, true}) {
    CAPTURE(ac);
    const Shape src{4, 5};
    const double ax = ac ? 2.0 / (src[1] - 1) : 2.0 / src[1], bx = ac ? -1.0 : 1.0 / src[1] - 1;
    const double ay = ac ? 2.0 / (src[0] - 1) : 2.0 / src[0], by = ac ? -1.0 : 1.0 / src[0] - 1;
    TD depth = TD::from_vector({1, 1, H, W}, z);
    TD T = translation(tx, ty, tz);
    depth.requires_grad_(true);
    T.requires_grad_(true);
    TD g = geo::warp_grid(depth, K, K, T, {src[0], src[1]}, ac);
    g.backward(TD::from_vector({1, H, W, 2}, G));
    auto o = g.to_vector(), gd = depth.grad().to_vector(), gt = T.grad().to_vector();
    double dt[3] = {0, 0, 0};
    for (int64_t p = 0; p < H * W; ++p) {
      CAPTURE(p);
      const double u = double(p % W), v = double(p / W), zz = z[size_t(p)];
      const double q0 = zz * u + c0, q1 = zz * v + c1, q2 = zz + tz;
      const bool clamped = q2 < m;
      CHECK(clamped == (p == 0 || p == 1 || p == 4));
      const double qz = clamped ? m : q2;
      CHECK_REL(o[size_t(2 * p)], ax * q0 / qz + bx, 1e-13);
      CHECK_REL(o[size_t(2 * p + 1)], ay * q1 / qz + by, 1e-13);
      // d grid / d z = a (dq0/dz · qz - q0 · dq2/dz) / qz², with dq/dz = (u, v, 1) and the q2 term 0 where clamped.
      const double gx = ax * G[size_t(2 * p)], gy = ay * G[size_t(2 * p + 1)];
      const double dq2 = clamped ? 0.0 : -(gx * q0 + gy * q1) / (qz * qz);
      // (At pixel (0, 0) of a clamped pixel this is exactly 0; M = K R K⁻¹ is I only to rounding, ~1e-16 of the
      // 1/kMinZ scale of the other gradients here.)
      CHECK_NEAR_REL(gd[size_t(p)], (gx * u + gy * v) / qz + dq2, 1e-12, 1e-16 / m);
      // dq/dt = K, so dt = Kᵀ dq.
      dt[0] += fx * gx / qz;
      dt[1] += fy * gy / qz;
      dt[2] += cx * gx / qz + cy * gy / qz + dq2;
    }
    CHECK_REL(gt[3], dt[0], 1e-12);
    CHECK_REL(gt[7], dt[1], 1e-12);
    CHECK_REL(gt[11], dt[2], 1e-12);
    for (int i : {12, 13, 14, 15}) CHECK(gt[size_t(i)] == 0.0);  // the last row of the pose is not read
  }
}

TEST_CASE("gradchecks through the clamp: project and warp_grid on maps with clamped and ordinary pixels") {
  using V = std::vector<TD>;
  const int64_t N = 2, H = 3, W = 4;
  // Points: alternate rows of z in [-1.5, -0.5] (behind, well away from the clamp edge) and [1, 3].
  TD P = gradcheck::uniform({N, 3, H, W}, 71, -1, 1);
  {
    double* d = P.data();
    for (int64_t n = 0; n < N; ++n)
      for (int64_t p = 0; p < H * W; ++p) {
        double& zz = d[(n * 3 + 2) * H * W + p];
        zz = (p / W) % 2 == 0 ? -1.0 + 0.5 * zz : 2.0 + zz;
      }
  }
  TD Ks = TD::from_vector({1, 3, 3}, {3.8, 0.2, 1.4, 0.05, 3.6, 0.9, 0.01, -0.02, 1});
  // warp_grid: depth in [1, 3], t_z = -2 and an identity-like rotation: the pixels with z < 2 are clamped unless
  // within 0.4 of it, where the perturbations of the check could cross the clamp; those are moved to 3.
  TD depth = gradcheck::uniform({N, 1, H, W}, 72, 0.8, 3.2);
  {
    double* d = depth.data();
    for (int64_t i = 0; i < depth.numel(); ++i)
      if (std::abs(d[i] - 2.0) < 0.4) d[i] = 3.0;
  }
  TD Kd = make_K(4, 3.5, 1.6, 1.1, N);
  TD T = geo::se3_exp(TD::from_vector({1, 6}, {0.01, -0.02, 0.015, 0.1, -0.05, -2.0})).detach();
  int clamped = 0;
  {
    // The fixture does reach the clamp at some pixels and not at others.
    auto dz = depth.to_vector();
    for (double v : dz) clamped += v < 1.9;
    CHECK(clamped > 2);
    CHECK(clamped < int(dz.size()) - 2);
  }
  // The clamped outputs are ~1e6 (a coordinate over kMinZ), so f = <out, c> ~ 1e7 and its rounding (~2e-9) over a
  // step of 1e-6 would be ~1e-3: a step of 1e-4 keeps that below 2e-5 (the clamped outputs are linear, the others'
  // truncation error stays ~1e-6), and no perturbation crosses the clamp (margins >= 0.4).
  gradcheck::Tol tol;
  tol.eps = 1e-4;
  tol.rtol = 1e-5;
  tol.atol = 1e-4;
  gradcheck::check_all({
      {"project through the clamp", [](const V& v) { return geo::project(v[0], v[1]); }, {P, Ks}, {}, tol},
      {"warp_grid through the clamp",
       [](const V& v) { return geo::warp_grid(v[0], v[1], v[2], v[3], {4, 5}, false); }, {depth, Kd, Ks, T}, {}, tol},
      {"warp_grid through the clamp, align_corners",
       [](const V& v) { return geo::warp_grid(v[0], v[1], v[2], v[3], {5, 4}, true); }, {depth, Kd, Ks, T}, {}, tol},
  });
}

TEST_CASE("pose and intrinsics gradients over several 4096-pixel blocks agree with central differences") {
  using V = std::vector<TD>;
  // 65×64 = 4160 pixels per image: a full block and a partial one; N = 2 with shared K_src and pose (batch 1).
  const int64_t N = 2, H = 65, W = 64;
  TD depth = gradcheck::uniform({N, 1, H, W}, 81, 2, 6);
  TD Kd = TD::from_vector({2, 3, 3}, {40, 0.5, 31, 0, 42, 33, 0, 0, 1, 38, 0, 30, 0.2, 39, 32, 0, 0, 1});
  TD Ks = make_K(41, 40, 32, 31);
  TD T = geo::se3_exp(TD::from_vector({1, 6}, {0.02, -0.03, 0.01, 0.2, 0.1, 0.05})).detach();
  TD P = geo::backproject(depth, Kd).detach();
  gradcheck::Tol tol;
  tol.rtol = 1e-6;
  tol.atol = 1e-5;
  gradcheck::check_all({
      {"warp_grid K_dst, K_src, pose", [](const V& v) { return geo::warp_grid(v[0], v[1], v[2], v[3], {64, 66}, false); },
       {depth, Kd, Ks, T}, {false, true, true, true}, tol},
      {"backproject K", [](const V& v) { return geo::backproject(v[0], v[1]); }, {depth, Kd}, {false, true}, tol},
      {"transform_points pose", [](const V& v) { return geo::transform_points(v[0], v[1]); }, {T, P}, {true, false}, tol},
      {"project K", [](const V& v) { return geo::project(v[0], v[1]); }, {P, Ks}, {false, true}, tol},
  });
}

TEST_CASE("a size-1 source dimension: align_corners maps it to 0 (and cuts its gradient), otherwise to 2·x") {
  TD pix = TD::from_vector({1, 2, 1, 3}, {0.0, 0.25, -0.5, 0.0, 0.5, 2.0});  // (x, y) per pixel
  for (bool ac : {false, true}) {
    CAPTURE(ac);
    TD p = pix.clone().requires_grad_(true);
    TD g = geo::pixels_to_grid(p, {1, 1}, ac);
    auto v = g.to_vector();
    for (int i = 0; i < 3; ++i) {
      CHECK(v[size_t(2 * i)] == (ac ? 0.0 : 2.0 * pix.to_vector()[size_t(i)]));
      CHECK(v[size_t(2 * i + 1)] == (ac ? 0.0 : 2.0 * pix.to_vector()[size_t(3 + i)]));
    }
    g.backward(TD::ones(g.shape()));
    for (double e : p.grad().to_vector()) CHECK(e == (ac ? 0.0 : 2.0));
  }
  // The fused warp_grid into a 1×5 source (one row): its y is 0 with align_corners, 2·y_pix - 0 without.
  TD depth = TD::full({1, 1, 2, 2}, 2.0);
  TD K = make_K(2, 2, 0.5, 0.5);
  TD I = geo::identity_pose<double>(1);
  for (bool ac : {false, true}) {
    auto v = geo::warp_grid(depth, K, K, I, {1, 5}, ac).to_vector();
    for (int p = 0; p < 4; ++p) CHECK(v[size_t(2 * p + 1)] == (ac ? 0.0 : 2.0 * double(p / 2)));
  }
}

TEST_CASE("se3_log near π (the axis from the symmetric part): exp(log T) = T and log(exp xi) = xi") {
  gatedrccb::Generator gen(11);
  std::vector<double> xi;
  for (double a : {M_PI - 1e-4, M_PI - 4e-4, M_PI - 1e-6}) {
    for (int rep = 0; rep < 3; ++rep) {
      double d[3], u[3];
      gen.fill_normal<double>(d, 3);
      gen.fill_normal<double>(u, 3);
      const double n = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
      for (int k = 0; k < 3; ++k) xi.push_back(a * d[k] / n);
      for (int k = 0; k < 3; ++k) xi.push_back(u[k]);
    }
  }
  TD x = TD::from_vector({int64_t(xi.size() / 6), 6}, xi);
  TD P = geo::se3_exp(x);
  // These angles do take the near-π branch: |sin θ|² < 1e-6.
  for (int64_t n = 0; n < x.size(0); ++n) {
    const double* R = P.data() + n * 16;
    const double v0 = 0.5 * (R[9] - R[6]), v1 = 0.5 * (R[2] - R[8]), v2 = 0.5 * (R[4] - R[1]);
    CHECK(v0 * v0 + v1 * v1 + v2 * v2 < 1e-6);
  }
  TD l = geo::se3_log(P);
  CHECK(gradcheck::max_abs_diff(geo::se3_exp(l), P) < 1e-9);
  auto a = x.to_vector(), b = l.to_vector();
  for (size_t i = 0; i < a.size(); ++i) {
    CAPTURE(i);
    CHECK(std::abs(a[i] - b[i]) < 1e-6 * (1 + std::abs(a[i])));
  }
  // And its gradient (dual numbers over the same branch) against central differences.
  gradcheck::Tol tol;
  tol.eps = 1e-7;
  tol.rtol = 1e-4;
  tol.atol = 1e-6;
  gradcheck::check_case({"se3_log near pi", [](const std::vector<TD>& v) { return geo::se3_log(v[0]); },
                         {geo::se3_exp(TD::from_vector({1, 6}, {0.6 * (M_PI - 5e-4), 0.8 * (M_PI - 5e-4), 0, 1, -2, 0.5}))
                              .detach()},
                         {}, tol});
}

TEST_CASE("warp_grid in float agrees with double: values and every gradient") {
  // Inputs rounded to float, so that both runs solve the same problem: what differs is the arithmetic alone.
  auto fl = [](const TD& t) { return cast<double>(cast<float>(t)); };
  const int64_t N = 2, H = 5, W = 19;
  TD depth = fl(gradcheck::uniform({N, 1, H, W}, 91, 2, 6));
  TD Kd = fl(make_K(12, 11, 9.5, 2.1, N)), Ks = fl(make_K(11.5, 11.2, 9.0, 2.3, 1));
  TD T = fl(geo::se3_exp(gradcheck::uniform({N, 6}, 92, -0.1, 0.1)).detach());
  TD cot = fl(gradcheck::uniform({N, H, W, 2}, 93));
  for (bool ac : {false, true}) {
    CAPTURE(ac);
    auto run = [&](auto proto) {
      using T_ = typename decltype(proto)::value_type;
      std::vector<Tensor<T_>> xs;
      for (const TD& t : {depth, Kd, Ks, T}) xs.push_back(cast<T_>(t).requires_grad_(true));
      Tensor<T_> g = geo::warp_grid(xs[0], xs[1], xs[2], xs[3], {6, 20}, ac);
      g.backward(cast<T_>(cot));
      std::vector<Tensor<T_>> r{g.detach()};
      for (auto& x : xs) r.push_back(x.grad());
      return r;
    };
    const auto d = run(TD());
    const auto f = run(TF());
    for (size_t i = 0; i < d.size(); ++i) {
      CAPTURE(i);
      CHECK(rel_err(f[i], d[i]) < 1e-6);
    }
  }
}

TEST_CASE("disparity: a NaN passes through the forward and gets gradient 0") {
  TD x = TD::from_vector({3}, {NAN, 2.0, -0.0});
  x.requires_grad_(true);
  TD d = geo::disparity_from_depth(x, 4.0, 0.5);
  auto v = d.to_vector();
  CHECK(std::isnan(v[0]));
  CHECK(v[1] == 1.0);
  CHECK(v[2] == 0.0);
  d.backward(TD::ones({3}));
  CHECK(x.grad().to_vector() == std::vector<double>{0, -0.5, 0});
}
