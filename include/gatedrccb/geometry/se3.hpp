#pragma once
// SE(3) for batches of poses (docs/API.md, "Geometry"): poses are N×4×4 tensors, T_a_b maps points in frame b to frame a
// (p_a = R p_b + t). Twists are xi = (omega, upsilon), N×6, omega the rotation vector (axis × angle θ).
//   pose_from_axis_angle(omega N×3, t N×3): R = exp([omega]x) (Rodrigues), translation t as given (PoseNet's
//     (omega, t) output, the CSM's relative pose between the RCCB and gated views).
//   se3_exp(xi N×6): R = exp([omega]x), t = V upsilon, V = I + B K + C K², K = [omega]x.
//   se3_log(T N×4×4) -> N×6: the inverse of se3_exp for rotation angles in [0, π].
//   compose(A, B) = A·B (T_a_c = compose(T_a_b, T_b_c)), inverse(T) (rigid: [Rᵀ, -Rᵀt]).
// The coefficients A = sinθ/θ, B = (1-cosθ)/θ², C = (θ-sinθ)/θ³ and log's θ/sinθ and D are evaluated by Taylor
// series in θ² near zero (no sqrt, so the derivatives stay finite at θ = 0), by the closed forms elsewhere; log
// near θ = π reads the axis from the symmetric part of R. Work is in double for both T. Backward uses dual
// numbers over the same per-pose code (dual.hpp): the exact derivative of what forward computed.
#include <cmath>
#include <vector>

#include "../ops/kernels.hpp"
#include "dual.hpp"

namespace gatedrccb {
namespace geometry {

namespace detail {
using gatedrccb::detail::for_each_offset;

// A(θ²), B(θ²) and (optionally) C(θ²) of Rodrigues' formula.
template <class S>
void so3_coeffs(const S& th2, S& A, S& B, S* C) {
  using std::cos;
  using std::sin;
  using std::sqrt;
  if (value(th2) < 1e-2) {
    // Truncation error < θ^10/11! ≈ 3e-18 at θ² = 0.01.
    const S x = th2;
    A = 1.0 - x / 6.0 * (1.0 - x / 20.0 * (1.0 - x / 42.0 * (1.0 - x / 72.0)));
    B = 0.5 * (1.0 - x / 12.0 * (1.0 - x / 30.0 * (1.0 - x / 56.0 * (1.0 - x / 90.0))));
    if (C) *C = (1.0 / 6.0) * (1.0 - x / 20.0 * (1.0 - x / 42.0 * (1.0 - x / 72.0 * (1.0 - x / 110.0))));
  } else {
    const S th = sqrt(th2), s = sin(th), c = cos(th);
    A = s / th;
    B = (1.0 - c) / th2;
    if (C) *C = (th - s) / (th2 * th);
  }
}

// R (row-major 3×3) = I + A K + B K², K = [w]x, K² = w wᵀ - θ² I.
template <class S>
void rotation_from(const S w[3], const S& A, const S& B, const S& th2, S R[9]) {
  const S K[9] = {S(0.0), -w[2], w[1], w[2], S(0.0), -w[0], -w[1], w[0], S(0.0)};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      const S K2 = w[i] * w[j] - (i == j ? th2 : S(0.0));
      R[i * 3 + j] = (i == j ? S(1.0) : S(0.0)) + A * K[i * 3 + j] + B * K2;
    }
}

// in: omega(3), t(3) -> out: 4×4 row-major.
template <class S>
void axis_angle_pose(const S* in, S* out) {
  const S th2 = in[0] * in[0] + in[1] * in[1] + in[2] * in[2];
  S A, B;
  so3_coeffs<S>(th2, A, B, nullptr);
  S R[9];
  rotation_from(in, A, B, th2, R);
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) out[i * 4 + j] = R[i * 3 + j];
    out[i * 4 + 3] = in[3 + i];
  }
  out[12] = out[13] = out[14] = S(0.0);
  out[15] = S(1.0);
}

// in: xi = (omega, upsilon) -> out: 4×4 row-major.
template <class S>
void exp_pose(const S* in, S* out) {
  const S* w = in;
  const S* u = in + 3;
  const S th2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2];
  S A, B, C;
  so3_coeffs<S>(th2, A, B, &C);
  S R[9];
  rotation_from(w, A, B, th2, R);
  const S K[9] = {S(0.0), -w[2], w[1], w[2], S(0.0), -w[0], -w[1], w[0], S(0.0)};
  for (int i = 0; i < 3; ++i) {
    S ti = S(0.0);
    for (int j = 0; j < 3; ++j) {
      const S K2 = w[i] * w[j] - (i == j ? th2 : S(0.0));
      const S V = (i == j ? S(1.0) : S(0.0)) + B * K[i * 3 + j] + C * K2;
      ti = ti + V * u[j];
    }
    for (int j = 0; j < 3; ++j) out[i * 4 + j] = R[i * 3 + j];
    out[i * 4 + 3] = ti;
  }
  out[12] = out[13] = out[14] = S(0.0);
  out[15] = S(1.0);
}

// in: 4×4 row-major (the last row is ignored) -> out: xi = (omega, upsilon).
template <class S>
void log_pose(const S* in, S* out) {
  using std::atan2;
  using std::sqrt;
  auto R = [&](int i, int j) -> const S& { return in[i * 4 + j]; };
  // v = sinθ · axis, c = cosθ.
  const S v[3] = {0.5 * (R(2, 1) - R(1, 2)), 0.5 * (R(0, 2) - R(2, 0)), 0.5 * (R(1, 0) - R(0, 1))};
  const S s2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
  const S c = 0.5 * (R(0, 0) + R(1, 1) + R(2, 2) - 1.0);
  S w[3], th2;
  if (value(s2) < 1e-3 && value(c) > 0) {
    // θ/sinθ = asin(s)/s and θ² = asin²(s) as series in s² (truncation < 1e-16 at s² = 1e-3).
    const S x = s2;
    const S f = 1.0 + x * (1.0 / 6.0 + x * (3.0 / 40.0 + x * (5.0 / 112.0 + x * (35.0 / 1152.0))));
    th2 = x * (1.0 + x * (1.0 / 3.0 + x * (8.0 / 45.0 + x * (4.0 / 35.0))));
    for (int i = 0; i < 3; ++i) w[i] = f * v[i];
  } else if (value(s2) < 1e-6 && value(c) < 0) {
    // Near θ = π, v is too small to give the axis: (R + Rᵀ)/2 - c I = (1 - c) a aᵀ.
    const S th = atan2(sqrt(s2), c);
    int k = 0;
    for (int i = 1; i < 3; ++i)
      if (value(R(i, i)) > value(R(k, k))) k = i;
    S a[3];
    a[k] = sqrt((R(k, k) - c) / (1.0 - c));
    for (int i = 0; i < 3; ++i)
      if (i != k) a[i] = 0.5 * (R(k, i) + R(i, k)) / ((1.0 - c) * a[k]);
    // The sign of the axis follows v (the axis is ambiguous only at exactly π).
    if (value(a[0] * v[0] + a[1] * v[1] + a[2] * v[2]) < 0)
      for (auto& ai : a) ai = -ai;
    for (int i = 0; i < 3; ++i) w[i] = th * a[i];
    th2 = th * th;
  } else {
    const S s = sqrt(s2);
    const S th = atan2(s, c);
    const S f = th / s;
    for (int i = 0; i < 3; ++i) w[i] = f * v[i];
    th2 = th * th;
  }
  // upsilon = V⁻¹ t, V⁻¹ = I - K/2 + D K², D = (1 - (θ/2) cot(θ/2)) / θ².
  S D;
  if (value(th2) < 1e-3) {
    D = 1.0 / 12.0 + th2 * (1.0 / 720.0 + th2 * (1.0 / 30240.0 + th2 * (1.0 / 1209600.0)));
  } else {
    using std::cos;
    using std::sin;
    const S th = sqrt(th2);
    D = (1.0 - th * sin(th) / (2.0 * (1.0 - cos(th)))) / th2;
  }
  const S K[9] = {S(0.0), -w[2], w[1], w[2], S(0.0), -w[0], -w[1], w[0], S(0.0)};
  for (int i = 0; i < 3; ++i) {
    out[i] = w[i];
    S ui = S(0.0);
    for (int j = 0; j < 3; ++j) {
      const S K2 = w[i] * w[j] - (i == j ? th2 : S(0.0));
      const S Vi = (i == j ? S(1.0) : S(0.0)) - 0.5 * K[i * 3 + j] + D * K2;
      ui = ui + Vi * R(j, 3);
    }
    out[3 + i] = ui;
  }
}

// Applies the per-pose map f (NI inputs -> NO outputs, generic in its scalar) to each of N rows. The inputs are
// tensors of N·w_i elements whose rows are concatenated into the NI inputs. Backward: gᵀ J per row with Dual<NI>.
template <int NI, int NO, class T, class F>
Tensor<T> batched_map(const char* name, const std::vector<Tensor<T>>& ins, const std::vector<int>& widths,
                      const Shape& out_shape, F f) {
  const int64_t N = out_shape[0];
  std::vector<Tensor<T>> cs;
  for (auto& x : ins) cs.push_back(x.detached_contiguous());
  Tensor<T> out = Tensor<T>::empty(out_shape);
  T* o = out.data();
  auto gather = [&cs, &widths](int64_t n, double* in) {
    int at = 0;
    for (size_t i = 0; i < cs.size(); ++i)
      for (int k = 0; k < widths[i]; ++k) in[at++] = double(cs[i].data()[n * widths[i] + k]);
  };
  parallel_for(0, N, 64, [&](int64_t a, int64_t b) {
    for (int64_t n = a; n < b; ++n) {
      double in[NI], r[NO];
      gather(n, in);
      f(in, r);
      for (int k = 0; k < NO; ++k) o[n * NO + k] = T(r[k]);
    }
  });
  if (autograd::should_record<T>(ins)) {
    std::vector<Shape> shapes;
    for (auto& x : ins) shapes.push_back(x.shape());
    autograd::record<T>(out, name, ins, [cs, widths, shapes, N, f](const Tensor<T>& g, const std::vector<bool>& need) {
      Tensor<T> gc = g.detached_contiguous();
      const T* gp = gc.data();
      std::vector<Tensor<T>> gs(cs.size());
      for (size_t i = 0; i < cs.size(); ++i)
        if (need[i]) gs[i] = Tensor<T>::empty(shapes[i]);
      parallel_for(0, N, 64, [&](int64_t a, int64_t b) {
        for (int64_t n = a; n < b; ++n) {
          Dual<NI> in[NI], r[NO];
          int at = 0;
          for (size_t i = 0; i < cs.size(); ++i)
            for (int k = 0; k < widths[i]; ++k, ++at) in[at] = Dual<NI>::var(double(cs[i].data()[n * widths[i] + k]), at);
          f(in, r);
          at = 0;
          for (size_t i = 0; i < cs.size(); ++i)
            for (int k = 0; k < widths[i]; ++k, ++at) {
              if (!need[i]) continue;
              double s = 0;
              for (int q = 0; q < NO; ++q) s += double(gp[n * NO + q]) * r[q].d[size_t(at)];
              gs[i].data()[n * widths[i] + k] = T(s);
            }
        }
      });
      return gs;
    });
  }
  return out;
}

template <class T>
void check_rows(const Tensor<T>& x, int64_t w, const char* op, const char* what) {
  if (!x.defined()) fail(op, what, " is undefined");
  if (x.dim() != 2 || x.size(1) != w) fail(op, what, " must be N×", w, ", got ", x.shape());
}
template <class T>
void check_poses(const Tensor<T>& x, const char* op, const char* what) {
  if (!x.defined()) fail(op, what, " is undefined");
  if (x.dim() != 3 || x.size(1) != 4 || x.size(2) != 4) fail(op, what, " must be N×4×4, got ", x.shape());
}

}  // namespace detail

// R = exp([omega]x), translation t: N×4×4. Differentiable in omega and t.
template <class T>
Tensor<T> pose_from_axis_angle(const Tensor<T>& omega, const Tensor<T>& t) {
  detail::check_rows(omega, 3, "pose_from_axis_angle", "omega");
  detail::check_rows(t, 3, "pose_from_axis_angle", "t");
  if (omega.size(0) != t.size(0))
    fail("pose_from_axis_angle", "omega ", omega.shape(), " and t ", t.shape(), " have different batch sizes");
  return detail::batched_map<6, 16, T>("pose_from_axis_angle", {omega, t}, {3, 3}, {omega.size(0), 4, 4},
                                    [](const auto* in, auto* out) { detail::axis_angle_pose(in, out); });
}

// The SE(3) exponential of xi = (omega, upsilon), N×6 -> N×4×4. Differentiable.
template <class T>
Tensor<T> se3_exp(const Tensor<T>& xi) {
  detail::check_rows(xi, 6, "se3_exp", "xi");
  return detail::batched_map<6, 16, T>("se3_exp", {xi}, {6}, {xi.size(0), 4, 4},
                                    [](const auto* in, auto* out) { detail::exp_pose(in, out); });
}

// The SE(3) logarithm, N×4×4 -> xi = (omega, upsilon) N×6, |omega| in [0, π]. Differentiable (the gradient of the
// last row, which log ignores, is 0).
template <class T>
Tensor<T> se3_log(const Tensor<T>& pose) {
  detail::check_poses(pose, "se3_log", "pose");
  return detail::batched_map<16, 6, T>("se3_log", {pose}, {16}, {pose.size(0), 6},
                                    [](const auto* in, auto* out) { detail::log_pose(in, out); });
}

// Batched 4×4 product A·B: T_a_c = compose(T_a_b, T_b_c). Either batch may be 1 (broadcast).
template <class T>
Tensor<T> compose(const Tensor<T>& a, const Tensor<T>& b) {
  detail::check_poses(a, "compose", "a");
  detail::check_poses(b, "compose", "b");
  const int64_t na = a.size(0), nb = b.size(0);
  if (na != nb && na != 1 && nb != 1) fail("compose", "batch sizes of ", a.shape(), " and ", b.shape(), " differ");
  const int64_t N = std::max(na, nb);
  Tensor<T> ac = a.detached_contiguous(), bc = b.detached_contiguous();
  Tensor<T> out = Tensor<T>::empty({N, 4, 4});
  auto mm = [](const T* x, const T* y, T* z, bool tx, bool ty, bool acc) {
    // z (+)= op(x) op(y), op = transpose where asked.
    for (int i = 0; i < 4; ++i)
      for (int j = 0; j < 4; ++j) {
        double s = 0;
        for (int k = 0; k < 4; ++k) s += double(tx ? x[k * 4 + i] : x[i * 4 + k]) * double(ty ? y[j * 4 + k] : y[k * 4 + j]);
        z[i * 4 + j] = acc ? T(z[i * 4 + j] + s) : T(s);
      }
  };
  for (int64_t n = 0; n < N; ++n)
    mm(ac.data() + (na == 1 ? 0 : n) * 16, bc.data() + (nb == 1 ? 0 : n) * 16, out.data() + n * 16, false, false, false);
  if (autograd::should_record<T>({&a, &b})) {
    autograd::record<T>(out, "compose", {a, b}, [ac, bc, na, nb, N, mm](const Tensor<T>& g, const std::vector<bool>& need) {
      Tensor<T> gc = g.detached_contiguous();
      Tensor<T> ga, gb;
      if (need[0]) ga = Tensor<T>::zeros({na, 4, 4});
      if (need[1]) gb = Tensor<T>::zeros({nb, 4, 4});
      // Serial over n in order: a broadcast operand's gradient is a deterministic sum.
      for (int64_t n = 0; n < N; ++n) {
        const T* gn = gc.data() + n * 16;
        if (need[0]) mm(gn, bc.data() + (nb == 1 ? 0 : n) * 16, ga.data() + (na == 1 ? 0 : n) * 16, false, true, true);
        if (need[1]) mm(ac.data() + (na == 1 ? 0 : n) * 16, gn, gb.data() + (nb == 1 ? 0 : n) * 16, true, false, true);
      }
      return std::vector<Tensor<T>>{ga, gb};
    });
  }
  return out;
}

// Rigid inverse [Rᵀ, -Rᵀ t; 0 0 0 1] (the input's last row is assumed to be 0 0 0 1 and gets gradient 0).
template <class T>
Tensor<T> inverse(const Tensor<T>& pose) {
  detail::check_poses(pose, "inverse", "pose");
  const int64_t N = pose.size(0);
  Tensor<T> pc = pose.detached_contiguous();
  Tensor<T> out = Tensor<T>::empty({N, 4, 4});
  for (int64_t n = 0; n < N; ++n) {
    const T* p = pc.data() + n * 16;
    T* o = out.data() + n * 16;
    for (int i = 0; i < 3; ++i) {
      double ti = 0;
      for (int j = 0; j < 3; ++j) {
        o[i * 4 + j] = p[j * 4 + i];
        ti -= double(p[j * 4 + i]) * double(p[j * 4 + 3]);
      }
      o[i * 4 + 3] = T(ti);
    }
    o[12] = o[13] = o[14] = T(0);
    o[15] = T(1);
  }
  if (autograd::should_record<T>({&pose})) {
    autograd::record<T>(out, "inverse", {pose}, [pc, N](const Tensor<T>& g, const std::vector<bool>&) {
      Tensor<T> gc = g.detached_contiguous();
      Tensor<T> gp = Tensor<T>::zeros({N, 4, 4});
      for (int64_t n = 0; n < N; ++n) {
        const T* p = pc.data() + n * 16;
        const T* G = gc.data() + n * 16;
        T* d = gp.data() + n * 16;
        // out_R = Rᵀ: dR += G_Rᵀ; out_t = -Rᵀ t: dR -= t g_tᵀ, dt = -R g_t.
        for (int i = 0; i < 3; ++i)
          for (int j = 0; j < 3; ++j) d[i * 4 + j] = G[j * 4 + i] - p[i * 4 + 3] * G[j * 4 + 3];
        for (int i = 0; i < 3; ++i) {
          double s = 0;
          for (int j = 0; j < 3; ++j) s -= double(p[i * 4 + j]) * double(G[j * 4 + 3]);
          d[i * 4 + 3] = T(s);
        }
      }
      return std::vector<Tensor<T>>{gp};
    });
  }
  return out;
}

// The pose of a unit quaternion (x, y, z, w: ROS tf order, normalised here) and a translation, 1×4×4 (for reading
// extrinsics such as calib_tf_tree_full.json entries: the child's pose in the parent frame, T_parent_child).
template <class T>
Tensor<T> pose_from_quaternion(double qx, double qy, double qz, double qw, double tx, double ty, double tz) {
  const double n = std::sqrt(qx * qx + qy * qy + qz * qz + qw * qw);
  if (!(n > 0) || !std::isfinite(n)) fail("pose_from_quaternion", "quaternion (", qx, ", ", qy, ", ", qz, ", ", qw, ") has no direction");
  const double x = qx / n, y = qy / n, z = qz / n, w = qw / n;
  const double m[16] = {1 - 2 * (y * y + z * z), 2 * (x * y - z * w),     2 * (x * z + y * w),     tx,
                        2 * (x * y + z * w),     1 - 2 * (x * x + z * z), 2 * (y * z - x * w),     ty,
                        2 * (x * z - y * w),     2 * (y * z + x * w),     1 - 2 * (x * x + y * y), tz,
                        0,                       0,                       0,                       1};
  Tensor<T> out = Tensor<T>::empty({1, 4, 4});
  for (int i = 0; i < 16; ++i) out.data()[i] = T(m[i]);
  return out;
}

// N identity poses.
template <class T>
Tensor<T> identity_pose(int64_t n) {
  check(n >= 0, "identity_pose", "n must be >= 0, got ", n);
  Tensor<T> out = Tensor<T>::zeros({n, 4, 4});
  for (int64_t i = 0; i < n; ++i)
    for (int k = 0; k < 4; ++k) out.data()[i * 16 + k * 5] = T(1);
  return out;
}

}  // namespace geometry
}  // namespace gatedrccb
