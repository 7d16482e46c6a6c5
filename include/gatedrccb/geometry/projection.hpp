#pragma once
// Pinhole projection for dense maps, differentiable (depth, points, poses and intrinsics all get gradients):
//   backproject(depth N×1×H×W, K N×3×3) -> N×3×H×W     X = z K⁻¹ (u, v, 1)ᵀ, u = column, v = row (pixel centres
//                                                      at integer coordinates)
//   transform_points(T N×4×4, P N×3×H×W) -> N×3×H×W   R P + t
//   project(P N×3×H×W, K N×3×3) -> N×2×H×W              (q0/q2, q1/q2), q = K P, in pixels
//   pixels_to_grid(pix N×2×H×W, src_size, align_corners) -> N×H×W×2, grid_sample's normalised (x, y)
//   warp_grid(depth_dst, K_dst, K_src, T_src_dst, src_size, align_corners) -> N×H×W×2: the fused chain
//     pixels_to_grid(project(transform_points(T_src_dst, backproject(depth_dst, K_dst)), K_src)), the grid with
//     which grid_sample(src, grid) brings the source image into the destination view (CSM registration and the
//     reprojection losses). One pass per pixel: q = z M p̃ + c with M = K_src R K_dst⁻¹, c = K_src t.
// K and T may have batch 1 (shared by all N). A point with q2 < kMinZ (behind or at the source camera) is divided
// by kMinZ instead, which throws it far outside the image; its gradient through q2 is 0 there (a clamp).
// Parameter gradients (pose, intrinsics) are sums over pixels: per-block partials in fixed block order, so the
// results are identical for any thread count.
#include <cmath>
#include <vector>

#include "../ops/kernels.hpp"

namespace gatedrccb {
namespace geometry {

constexpr double kMinZ = 1e-6;

namespace detail {

constexpr int64_t kPixBlock = 4096;

// 3×3 (row-major) helpers in double.
inline void mat3_mul(const double* a, const double* b, double* c, bool ta = false, bool tb = false) {
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      double s = 0;
      for (int k = 0; k < 3; ++k) s += (ta ? a[k * 3 + i] : a[i * 3 + k]) * (tb ? b[j * 3 + k] : b[k * 3 + j]);
      c[i * 3 + j] = s;
    }
}
inline bool mat3_inv(const double* a, double* r) {
  const double c00 = a[4] * a[8] - a[5] * a[7], c01 = a[5] * a[6] - a[3] * a[8], c02 = a[3] * a[7] - a[4] * a[6];
  const double det = a[0] * c00 + a[1] * c01 + a[2] * c02;
  if (!(std::abs(det) > 0) || !std::isfinite(det)) return false;
  const double id = 1.0 / det;
  r[0] = c00 * id;
  r[1] = (a[2] * a[7] - a[1] * a[8]) * id;
  r[2] = (a[1] * a[5] - a[2] * a[4]) * id;
  r[3] = c01 * id;
  r[4] = (a[0] * a[8] - a[2] * a[6]) * id;
  r[5] = (a[2] * a[3] - a[0] * a[5]) * id;
  r[6] = c02 * id;
  r[7] = (a[1] * a[6] - a[0] * a[7]) * id;
  r[8] = (a[0] * a[4] - a[1] * a[3]) * id;
  return true;
}

// Batch-1-or-N matrices as doubles; `rows`×`cols` read from a (B)×rows'×cols' tensor's top-left block.
template <class T>
std::vector<double> read_mats(const Tensor<T>& m, int rows, int cols) {
  Tensor<T> c = m.detached_contiguous();
  const int64_t B = m.size(0), r0 = m.size(1), c0 = m.size(2);
  std::vector<double> out(size_t(B * rows * cols));
  for (int64_t b = 0; b < B; ++b)
    for (int i = 0; i < rows; ++i)
      for (int j = 0; j < cols; ++j) out[size_t((b * rows + i) * cols + j)] = double(c.data()[(b * r0 + i) * c0 + j]);
  return out;
}

template <class T>
void check_mats(const Tensor<T>& m, int64_t N, int64_t r, const char* op, const char* what) {
  if (!m.defined()) fail(op, what, " is undefined");
  if (m.dim() != 3 || m.size(1) != r || m.size(2) != r || (m.size(0) != N && m.size(0) != 1))
    fail(op, what, " must be ", N, "×", r, "×", r, " or 1×", r, "×", r, ", got ", m.shape());
}

inline std::vector<double> inverses(const std::vector<double>& K, const char* op) {
  std::vector<double> r(K.size());
  for (size_t b = 0; b < K.size() / 9; ++b)
    if (!mat3_inv(K.data() + 9 * b, r.data() + 9 * b)) fail(op, "intrinsic matrix ", b, " is singular");
  return r;
}

// Calls body(n, p0, p1, acc) over pixel blocks of each batch item; acc (nacc doubles, zeroed) is that block's
// partial. Returns the per-batch sums, combined in block order.
template <class F>
std::vector<double> pixel_partials(int64_t N, int64_t HW, int nacc, F body) {
  const int64_t nb = std::max<int64_t>(num_blocks(0, HW, kPixBlock), 1);
  std::vector<double> part(size_t(N * nb * nacc), 0.0);
  parallel_for(0, N * nb, 1, [&](int64_t a, int64_t b) {
    for (int64_t k = a; k < b; ++k) {
      const int64_t n = k / nb, blk = k % nb;
      body(n, blk * kPixBlock, std::min(HW, (blk + 1) * kPixBlock), part.data() + k * nacc);
    }
  });
  std::vector<double> out(size_t(N * nacc), 0.0);
  for (int64_t n = 0; n < N; ++n)
    for (int64_t blk = 0; blk < nb; ++blk)
      for (int i = 0; i < nacc; ++i) out[size_t(n * nacc + i)] += part[size_t((n * nb + blk) * nacc + i)];
  return out;
}

// Per-batch parameter gradients (N×rows×cols doubles) summed into a tensor shaped like `like` (batch B = 1 or N),
// written into the top-left rows×cols block (the rest 0).
template <class T>
Tensor<T> param_grad(const std::vector<double>& g, int64_t N, int rows, int cols, const Shape& like) {
  Tensor<T> out = Tensor<T>::zeros(like);
  const int64_t B = like[0], r0 = like[1], c0 = like[2];
  std::vector<double> acc(size_t(B * rows * cols), 0.0);
  for (int64_t n = 0; n < N; ++n)
    for (int i = 0; i < rows * cols; ++i) acc[size_t((B == 1 ? 0 : n) * rows * cols + i)] += g[size_t(n * rows * cols + i)];
  for (int64_t b = 0; b < B; ++b)
    for (int i = 0; i < rows; ++i)
      for (int j = 0; j < cols; ++j) out.data()[(b * r0 + i) * c0 + j] = T(acc[size_t((b * rows + i) * cols + j)]);
  return out;
}

// d loss / d K from d loss / d K⁻¹: -K⁻ᵀ G K⁻ᵀ, per batch item.
inline std::vector<double> grad_through_inverse(const std::vector<double>& gKinv, const std::vector<double>& Kinv,
                                                int64_t N) {
  std::vector<double> out(size_t(N * 9));
  for (int64_t n = 0; n < N; ++n) {
    const double* Ki = Kinv.data() + (Kinv.size() == 9 ? 0 : n * 9);
    double t1[9];
    mat3_mul(Ki, gKinv.data() + n * 9, t1, true, false);  // K⁻ᵀ G
    mat3_mul(t1, Ki, out.data() + n * 9, false, true);    // (K⁻ᵀ G) K⁻ᵀ
    for (int i = 0; i < 9; ++i) out[size_t(n * 9 + i)] = -out[size_t(n * 9 + i)];
  }
  return out;
}

// Normalised grid coordinate g = a·x + b of pixel coordinate x in a source of `size` pixels (grid_sample's
// convention; a size-1 dim with align_corners maps everything to 0).
inline void grid_affine(int64_t size, bool align_corners, double& a, double& b) {
  if (align_corners) {
    a = size > 1 ? 2.0 / double(size - 1) : 0.0;
    b = size > 1 ? -1.0 : 0.0;
  } else {
    a = 2.0 / double(size);
    b = 1.0 / double(size) - 1.0;
  }
}

template <class T>
void check_map(const Tensor<T>& x, int64_t c, const char* op, const char* what) {
  if (!x.defined()) fail(op, what, " is undefined");
  if (x.dim() != 4 || x.size(1) != c) fail(op, what, " must be N×", c, "×H×W, got ", x.shape());
}

}  // namespace detail

// Camera-frame points of a depth map: X = z K⁻¹ (u, v, 1)ᵀ. depth N×1×H×W, K N×3×3 (or 1×3×3) -> N×3×H×W.
template <class T>
Tensor<T> backproject(const Tensor<T>& depth, const Tensor<T>& K) {
  detail::check_map(depth, 1, "backproject", "depth");
  const int64_t N = depth.size(0), H = depth.size(2), W = depth.size(3), HW = H * W;
  detail::check_mats(K, N, 3, "backproject", "K");
  const std::vector<double> Ki = detail::inverses(detail::read_mats(K, 3, 3), "backproject");
  const bool kb = K.size(0) == 1;
  Tensor<T> dc = depth.detached_contiguous();
  Tensor<T> out = Tensor<T>::empty({N, 3, H, W});
  T* o = out.data();
  const T* z = dc.data();
  parallel_for(0, N * H, grain_for(W * 8), [&](int64_t a, int64_t b) {
    for (int64_t r = a; r < b; ++r) {
      const int64_t n = r / H, v = r % H;
      const double* M = Ki.data() + (kb ? 0 : n * 9);
      for (int64_t u = 0; u < W; ++u) {
        const double zz = double(z[n * HW + v * W + u]);
        for (int i = 0; i < 3; ++i)
          o[(n * 3 + i) * HW + v * W + u] = T(zz * (M[i * 3] * double(u) + M[i * 3 + 1] * double(v) + M[i * 3 + 2]));
      }
    }
  });
  if (autograd::should_record<T>({&depth, &K})) {
    Shape ks = K.shape();
    autograd::record<T>(out, "backproject", {depth, K}, [dc, Ki, kb, ks, N, H, W](const Tensor<T>& g,
                                                                                    const std::vector<bool>& need) {
      const int64_t HW = H * W;
      Tensor<T> gc = g.detached_contiguous();
      const T* G = gc.data();
      const T* z = dc.data();
      Tensor<T> gd, gk;
      if (need[0]) gd = Tensor<T>::empty({N, 1, H, W});
      // Per pixel: dz = G·(K⁻¹ p̃); dK⁻¹ += z G p̃ᵀ.
      std::vector<double> gKi = detail::pixel_partials(N, HW, 9, [&](int64_t n, int64_t p0, int64_t p1, double* acc) {
        const double* M = Ki.data() + (kb ? 0 : n * 9);
        for (int64_t p = p0; p < p1; ++p) {
          const double u = double(p % W), v = double(p / W), zz = double(z[n * HW + p]);
          const double gg[3] = {double(G[(n * 3) * HW + p]), double(G[(n * 3 + 1) * HW + p]), double(G[(n * 3 + 2) * HW + p])};
          if (need[0]) {
            double s = 0;
            for (int i = 0; i < 3; ++i) s += gg[i] * (M[i * 3] * u + M[i * 3 + 1] * v + M[i * 3 + 2]);
            gd.data()[n * HW + p] = T(s);
          }
          if (need[1])
            for (int i = 0; i < 3; ++i) {
              acc[i * 3] += zz * gg[i] * u;
              acc[i * 3 + 1] += zz * gg[i] * v;
              acc[i * 3 + 2] += zz * gg[i];
            }
        }
      });
      if (need[1]) gk = detail::param_grad<T>(detail::grad_through_inverse(gKi, Ki, N), N, 3, 3, ks);
      return std::vector<Tensor<T>>{gd, gk};
    });
  }
  return out;
}

// R P + t for each pixel's point. T N×4×4 (or 1×4×4), P N×3×H×W -> N×3×H×W.
template <class T>
Tensor<T> transform_points(const Tensor<T>& pose, const Tensor<T>& points) {
  detail::check_map(points, 3, "transform_points", "points");
  const int64_t N = points.size(0), H = points.size(2), W = points.size(3), HW = H * W;
  detail::check_mats(pose, N, 4, "transform_points", "pose");
  const std::vector<double> Rt = detail::read_mats(pose, 3, 4);
  const bool pb = pose.size(0) == 1;
  Tensor<T> pc = points.detached_contiguous();
  Tensor<T> out = Tensor<T>::empty({N, 3, H, W});
  T* o = out.data();
  const T* P = pc.data();
  parallel_for(0, N, 1, [&](int64_t a, int64_t b) {
    for (int64_t n = a; n < b; ++n) {
      const double* M = Rt.data() + (pb ? 0 : n * 12);
      for (int64_t p = 0; p < HW; ++p) {
        const double x[3] = {double(P[n * 3 * HW + p]), double(P[(n * 3 + 1) * HW + p]), double(P[(n * 3 + 2) * HW + p])};
        for (int i = 0; i < 3; ++i)
          o[(n * 3 + i) * HW + p] = T(M[i * 4] * x[0] + M[i * 4 + 1] * x[1] + M[i * 4 + 2] * x[2] + M[i * 4 + 3]);
      }
    }
  });
  if (autograd::should_record<T>({&pose, &points})) {
    Shape ps = pose.shape();
    autograd::record<T>(out, "transform_points", {pose, points}, [pc, Rt, pb, ps, N, H, W](const Tensor<T>& g,
                                                                                         const std::vector<bool>& need) {
      const int64_t HW = H * W;
      Tensor<T> gc = g.detached_contiguous();
      const T* G = gc.data();
      const T* P = pc.data();
      Tensor<T> gpose, gp;
      if (need[1]) gp = Tensor<T>::empty({N, 3, H, W});
      // dP = Rᵀ G; d[R|t] += G (P, 1)ᵀ.
      std::vector<double> gRt = detail::pixel_partials(N, HW, 12, [&](int64_t n, int64_t p0, int64_t p1, double* acc) {
        const double* M = Rt.data() + (pb ? 0 : n * 12);
        for (int64_t p = p0; p < p1; ++p) {
          const double gg[3] = {double(G[n * 3 * HW + p]), double(G[(n * 3 + 1) * HW + p]), double(G[(n * 3 + 2) * HW + p])};
          if (need[1])
            for (int j = 0; j < 3; ++j)
              gp.data()[(n * 3 + j) * HW + p] = T(M[j] * gg[0] + M[4 + j] * gg[1] + M[8 + j] * gg[2]);
          if (need[0]) {
            const double x[4] = {double(P[n * 3 * HW + p]), double(P[(n * 3 + 1) * HW + p]), double(P[(n * 3 + 2) * HW + p]), 1.0};
            for (int i = 0; i < 3; ++i)
              for (int j = 0; j < 4; ++j) acc[i * 4 + j] += gg[i] * x[j];
          }
        }
      });
      if (need[0]) gpose = detail::param_grad<T>(gRt, N, 3, 4, ps);
      return std::vector<Tensor<T>>{gpose, gp};
    });
  }
  return out;
}

// Pixel coordinates (q0/q2, q1/q2), q = K P. P N×3×H×W, K N×3×3 (or 1×3×3) -> N×2×H×W.
template <class T>
Tensor<T> project(const Tensor<T>& points, const Tensor<T>& K) {
  detail::check_map(points, 3, "project", "points");
  const int64_t N = points.size(0), H = points.size(2), W = points.size(3), HW = H * W;
  detail::check_mats(K, N, 3, "project", "K");
  const std::vector<double> Km = detail::read_mats(K, 3, 3);
  const bool kb = K.size(0) == 1;
  Tensor<T> pc = points.detached_contiguous();
  Tensor<T> out = Tensor<T>::empty({N, 2, H, W});
  T* o = out.data();
  const T* P = pc.data();
  parallel_for(0, N, 1, [&](int64_t a, int64_t b) {
    for (int64_t n = a; n < b; ++n) {
      const double* M = Km.data() + (kb ? 0 : n * 9);
      for (int64_t p = 0; p < HW; ++p) {
        const double x[3] = {double(P[n * 3 * HW + p]), double(P[(n * 3 + 1) * HW + p]), double(P[(n * 3 + 2) * HW + p])};
        double q[3];
        for (int i = 0; i < 3; ++i) q[i] = M[i * 3] * x[0] + M[i * 3 + 1] * x[1] + M[i * 3 + 2] * x[2];
        const double qz = std::max(q[2], kMinZ);
        o[(n * 2) * HW + p] = T(q[0] / qz);
        o[(n * 2 + 1) * HW + p] = T(q[1] / qz);
      }
    }
  });
  if (autograd::should_record<T>({&points, &K})) {
    Shape ks = K.shape();
    autograd::record<T>(out, "project", {points, K}, [pc, Km, kb, ks, N, H, W](const Tensor<T>& g,
                                                                            const std::vector<bool>& need) {
      const int64_t HW = H * W;
      Tensor<T> gc = g.detached_contiguous();
      const T* G = gc.data();
      const T* P = pc.data();
      Tensor<T> gp, gk;
      if (need[0]) gp = Tensor<T>::empty({N, 3, H, W});
      std::vector<double> gK = detail::pixel_partials(N, HW, 9, [&](int64_t n, int64_t p0, int64_t p1, double* acc) {
        const double* M = Km.data() + (kb ? 0 : n * 9);
        for (int64_t p = p0; p < p1; ++p) {
          const double x[3] = {double(P[n * 3 * HW + p]), double(P[(n * 3 + 1) * HW + p]), double(P[(n * 3 + 2) * HW + p])};
          double q[3];
          for (int i = 0; i < 3; ++i) q[i] = M[i * 3] * x[0] + M[i * 3 + 1] * x[1] + M[i * 3 + 2] * x[2];
          const bool clamped = !(q[2] >= kMinZ);
          const double qz = clamped ? kMinZ : q[2];
          const double gx = double(G[(n * 2) * HW + p]), gy = double(G[(n * 2 + 1) * HW + p]);
          const double dq[3] = {gx / qz, gy / qz, clamped ? 0.0 : -(gx * q[0] + gy * q[1]) / (qz * qz)};
          if (need[0])
            for (int j = 0; j < 3; ++j) gp.data()[(n * 3 + j) * HW + p] = T(M[j] * dq[0] + M[3 + j] * dq[1] + M[6 + j] * dq[2]);
          if (need[1])
            for (int i = 0; i < 3; ++i)
              for (int j = 0; j < 3; ++j) acc[i * 3 + j] += dq[i] * x[j];
        }
      });
      if (need[1]) gk = detail::param_grad<T>(gK, N, 3, 3, ks);
      return std::vector<Tensor<T>>{gp, gk};
    });
  }
  return out;
}

// Pixel coordinates N×2×H×W (x, y) -> grid_sample's normalised grid N×H×W×2 for a source of src_size = {h, w}.
template <class T>
Tensor<T> pixels_to_grid(const Tensor<T>& pix, Int2 src_size, bool align_corners) {
  detail::check_map(pix, 2, "pixels_to_grid", "pix");
  if (src_size.h < 1 || src_size.w < 1)
    fail("pixels_to_grid", "src_size must be positive, got ", src_size.h, "×", src_size.w);
  const int64_t N = pix.size(0), H = pix.size(2), W = pix.size(3), HW = H * W;
  double a[2], b[2];
  detail::grid_affine(src_size.w, align_corners, a[0], b[0]);
  detail::grid_affine(src_size.h, align_corners, a[1], b[1]);
  Tensor<T> pc = pix.detached_contiguous();
  Tensor<T> out = Tensor<T>::empty({N, H, W, 2});
  for (int64_t n = 0; n < N; ++n)
    for (int64_t p = 0; p < HW; ++p)
      for (int c = 0; c < 2; ++c) out.data()[(n * HW + p) * 2 + c] = T(a[c] * double(pc.data()[(n * 2 + c) * HW + p]) + b[c]);
  if (autograd::should_record<T>({&pix})) {
    autograd::record<T>(out, "pixels_to_grid", {pix}, [a0 = a[0], a1 = a[1], N, H, W](const Tensor<T>& g,
                                                                                      const std::vector<bool>&) {
      const int64_t HW = H * W;
      Tensor<T> gc = g.detached_contiguous();
      Tensor<T> gp = Tensor<T>::empty({N, 2, H, W});
      for (int64_t n = 0; n < N; ++n)
        for (int64_t p = 0; p < HW; ++p) {
          gp.data()[(n * 2) * HW + p] = T(a0 * double(gc.data()[(n * HW + p) * 2]));
          gp.data()[(n * 2 + 1) * HW + p] = T(a1 * double(gc.data()[(n * HW + p) * 2 + 1]));
        }
      return std::vector<Tensor<T>>{gp};
    });
  }
  return out;
}

// The sampling grid that brings a source view into the destination view, N×H×W×2 (x first, normalised for a
// source of src_size = {h, w} pixels). Differentiable in depth_dst, T_src_dst, K_dst and K_src.
template <class T>
Tensor<T> warp_grid(const Tensor<T>& depth_dst, const Tensor<T>& K_dst, const Tensor<T>& K_src,
                    const Tensor<T>& T_src_dst, Int2 src_size, bool align_corners) {
  detail::check_map(depth_dst, 1, "warp_grid", "depth_dst");
  const int64_t N = depth_dst.size(0), H = depth_dst.size(2), W = depth_dst.size(3), HW = H * W;
  detail::check_mats(K_dst, N, 3, "warp_grid", "K_dst");
  detail::check_mats(K_src, N, 3, "warp_grid", "K_src");
  detail::check_mats(T_src_dst, N, 4, "warp_grid", "T_src_dst");
  if (src_size.h < 1 || src_size.w < 1)
    fail("warp_grid", "src_size must be positive, got ", src_size.h, "×", src_size.w, " (depth_dst ", depth_dst.shape(), ")");
  const std::vector<double> Kdi = detail::inverses(detail::read_mats(K_dst, 3, 3), "warp_grid");
  const std::vector<double> Ks = detail::read_mats(K_src, 3, 3);
  const std::vector<double> Rt = detail::read_mats(T_src_dst, 3, 4);
  const bool bd = K_dst.size(0) == 1, bs = K_src.size(0) == 1, bt = T_src_dst.size(0) == 1;
  // Per batch item: M = K_src R K_dst⁻¹ and c = K_src t (q = z M p̃ + c); also R K_dst⁻¹ and K_src R for backward.
  std::vector<double> M(size_t(N * 9)), c(size_t(N * 3)), RKi(size_t(N * 9)), KsR(size_t(N * 9));
  for (int64_t n = 0; n < N; ++n) {
    const double* kd = Kdi.data() + (bd ? 0 : n * 9);
    const double* ks = Ks.data() + (bs ? 0 : n * 9);
    const double* rt = Rt.data() + (bt ? 0 : n * 12);
    double R[9];
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) R[i * 3 + j] = rt[i * 4 + j];
    detail::mat3_mul(R, kd, RKi.data() + n * 9);
    detail::mat3_mul(ks, R, KsR.data() + n * 9);
    detail::mat3_mul(ks, RKi.data() + n * 9, M.data() + n * 9);
    for (int i = 0; i < 3; ++i) c[size_t(n * 3 + i)] = ks[i * 3] * rt[3] + ks[i * 3 + 1] * rt[7] + ks[i * 3 + 2] * rt[11];
  }
  double ax, bx, ay, by;
  detail::grid_affine(src_size.w, align_corners, ax, bx);
  detail::grid_affine(src_size.h, align_corners, ay, by);
  Tensor<T> dc = depth_dst.detached_contiguous();
  Tensor<T> out = Tensor<T>::empty({N, H, W, 2});
  {
    T* o = out.data();
    const T* z = dc.data();
    parallel_for(0, N * H, grain_for(W * 16), [&](int64_t r0, int64_t r1) {
      for (int64_t r = r0; r < r1; ++r) {
        const int64_t n = r / H, v = r % H;
        const double* m = M.data() + n * 9;
        const double* cc = c.data() + n * 3;
        for (int64_t u = 0; u < W; ++u) {
          const double zz = double(z[n * HW + v * W + u]);
          double q[3];
          for (int i = 0; i < 3; ++i) q[i] = zz * (m[i * 3] * double(u) + m[i * 3 + 1] * double(v) + m[i * 3 + 2]) + cc[i];
          const double qz = std::max(q[2], kMinZ);
          T* op = o + (n * HW + v * W + u) * 2;
          op[0] = T(ax * (q[0] / qz) + bx);
          op[1] = T(ay * (q[1] / qz) + by);
        }
      }
    });
  }
  if (autograd::should_record<T>({&depth_dst, &K_dst, &K_src, &T_src_dst})) {
    Shape sd = K_dst.shape(), ss = K_src.shape(), st = T_src_dst.shape();
    autograd::record<T>(
        out, "warp_grid", {depth_dst, K_dst, K_src, T_src_dst},
        [dc, M, c, Kdi, Ks, Rt, RKi, KsR, bd, bs, bt, sd, ss, st, ax, ay, N, H, W](const Tensor<T>& g,
                                                                               const std::vector<bool>& need) {
          const int64_t HW = H * W;
          Tensor<T> gc = g.detached_contiguous();
          const T* G = gc.data();
          const T* z = dc.data();
          Tensor<T> gd;
          if (need[0]) gd = Tensor<T>::empty({N, 1, H, W});
          const bool params = need[1] || need[2] || need[3];
          // Per pixel: dq from the grid gradient; dz = dq·(M p̃); S1 += dq (z p̃)ᵀ (= dM), s2 += dq (= dc).
          std::vector<double> acc = detail::pixel_partials(N, HW, 12, [&](int64_t n, int64_t p0, int64_t p1, double* a) {
            const double* m = M.data() + n * 9;
            const double* cc = c.data() + n * 3;
            for (int64_t p = p0; p < p1; ++p) {
              const double u = double(p % W), v = double(p / W), zz = double(z[n * HW + p]);
              double mp[3], q[3];
              for (int i = 0; i < 3; ++i) {
                mp[i] = m[i * 3] * u + m[i * 3 + 1] * v + m[i * 3 + 2];
                q[i] = zz * mp[i] + cc[i];
              }
              const bool clamped = !(q[2] >= kMinZ);
              const double qz = clamped ? kMinZ : q[2];
              const double dx = ax * double(G[(n * HW + p) * 2]), dy = ay * double(G[(n * HW + p) * 2 + 1]);
              const double dq[3] = {dx / qz, dy / qz, clamped ? 0.0 : -(dx * q[0] + dy * q[1]) / (qz * qz)};
              if (need[0]) gd.data()[n * HW + p] = T(dq[0] * mp[0] + dq[1] * mp[1] + dq[2] * mp[2]);
              if (params) {
                const double zp[3] = {zz * u, zz * v, zz};
                for (int i = 0; i < 3; ++i) {
                  for (int j = 0; j < 3; ++j) a[i * 3 + j] += dq[i] * zp[j];
                  a[9 + i] += dq[i];
                }
              }
            }
          });
          Tensor<T> gkd, gks, gt;
          if (params) {
            // M = K_src R K_dst⁻¹, c = K_src t:
            //   dK_src = dM (R K_dst⁻¹)ᵀ + dc tᵀ, dR = K_srcᵀ dM K_dst⁻ᵀ, dt = K_srcᵀ dc, dK_dst⁻¹ = (K_src R)ᵀ dM.
            std::vector<double> gKs(size_t(N * 9)), gRt(size_t(N * 12)), gKdi(size_t(N * 9));
            for (int64_t n = 0; n < N; ++n) {
              const double* dM = acc.data() + n * 12;
              const double* dcv = dM + 9;
              const double* kd = Kdi.data() + (bd ? 0 : n * 9);
              const double* ks = Ks.data() + (bs ? 0 : n * 9);
              const double* rt = Rt.data() + (bt ? 0 : n * 12);
              double t1[9];
              detail::mat3_mul(dM, RKi.data() + n * 9, gKs.data() + n * 9, false, true);
              for (int i = 0; i < 3; ++i)
                for (int j = 0; j < 3; ++j) gKs[size_t(n * 9 + i * 3 + j)] += dcv[i] * rt[j * 4 + 3];
              detail::mat3_mul(ks, dM, t1, true, false);
              double dR[9];
              detail::mat3_mul(t1, kd, dR, false, true);
              for (int i = 0; i < 3; ++i) {
                for (int j = 0; j < 3; ++j) gRt[size_t(n * 12 + i * 4 + j)] = dR[i * 3 + j];
                gRt[size_t(n * 12 + i * 4 + 3)] = ks[i] * dcv[0] + ks[3 + i] * dcv[1] + ks[6 + i] * dcv[2];
              }
              detail::mat3_mul(KsR.data() + n * 9, dM, gKdi.data() + n * 9, true, false);
            }
            if (need[1]) gkd = detail::param_grad<T>(detail::grad_through_inverse(gKdi, Kdi, N), N, 3, 3, sd);
            if (need[2]) gks = detail::param_grad<T>(gKs, N, 3, 3, ss);
            if (need[3]) gt = detail::param_grad<T>(gRt, N, 3, 4, st);
          }
          return std::vector<Tensor<T>>{gd, gkd, gks, gt};
        });
  }
  return out;
}

}  // namespace geometry
}  // namespace gatedrccb
