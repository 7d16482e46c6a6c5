#pragma once
// Depth maps from one camera into another by forward splatting with a z-buffer (docs/NETWORK.md, "Inference"):
//   reproject_depth_zbuffer(depth_src N×1×h×w, K_src, K_dst, T_dst_src, dst_size) -> ReprojectedDepth
// Each source pixel (u, v) (pixel centres at integer coordinates) with a finite depth z > 0 is back-projected,
// P = z·K_src⁻¹·(u, v, 1)ᵀ, moved into the destination frame, Q = R·P + t (T_dst_src maps source points to
// destination points, geometry's convention), and projected, q = K_dst·Q. It lands on the nearest destination pixel
// (x, y) = (floor(q0/q2 + 0.5), floor(q1/q2 + 0.5)) when that lies inside dst_size and Q_z > kMinZ (in front of the
// destination camera); where several points land on one pixel the smallest Q_z is kept (the nearer surface
// occludes the farther one). The value written is Q_z, the depth in the destination camera.
//
// Source pixels with z <= 0 or non-finite z carry no value and are skipped. Destination pixels where nothing lands
// are 0 in `depth` (0 = no value, the convention of the depth files) and 0 in `valid`; `uncovered[n]` counts them
// per image. Forward splatting at the same resolution leaves isolated holes where the surface is stretched; the
// result is not filled (callers count and report the holes instead of scoring them).
//
// K_src, K_dst: B×3×3 and T_dst_src: B×4×4 with B = N or 1 (shared), at the two images' resolutions. Not
// differentiable (the z-buffer is a selection; the output has no graph). Deterministic for any thread count: the
// images are processed in parallel, each serially in row-major source order, and the kept value is a minimum, so
// no two threads ever write one pixel and the result does not depend on the order anyway.
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include "../core/parallel.hpp"
#include "../core/tensor.hpp"
#include "projection.hpp"

namespace gatedrccb {
namespace geometry {

template <class T>
struct ReprojectedDepth {
  Tensor<T> depth;                 // N×1×H×W, the destination camera's z-depth, 0 where nothing landed
  Tensor<T> valid;                 // N×1×H×W, 1 where a source point landed, else 0
  std::vector<int64_t> uncovered;  // per image: destination pixels where nothing landed
  int64_t total_uncovered() const {
    int64_t s = 0;
    for (int64_t u : uncovered) s += u;
    return s;
  }
};

template <class T>
ReprojectedDepth<T> reproject_depth_zbuffer(const Tensor<T>& depth_src, const Tensor<T>& K_src,
                                            const Tensor<T>& K_dst, const Tensor<T>& T_dst_src, Int2 dst_size) {
  const char* op = "reproject_depth_zbuffer";
  check(depth_src.defined(), op, "depth_src is undefined");
  check(depth_src.dim() == 4 && depth_src.size(1) == 1 && depth_src.size(0) >= 1, op, "depth_src ",
        depth_src.shape(), " must be N×1×h×w");
  check(dst_size.h >= 1 && dst_size.w >= 1, op, "dst_size ", dst_size.h, "x", dst_size.w, " must be positive");
  const int64_t N = depth_src.size(0), h = depth_src.size(2), w = depth_src.size(3);
  const int64_t H = dst_size.h, W = dst_size.w;
  detail::check_mats(K_src, N, 3, op, "K_src");
  detail::check_mats(K_dst, N, 3, op, "K_dst");
  detail::check_mats(T_dst_src, N, 4, op, "T_dst_src");
  const std::vector<double> Ks = detail::read_mats(K_src, 3, 3), Kd = detail::read_mats(K_dst, 3, 3);
  const std::vector<double> Ksi = detail::inverses(Ks, op);
  const std::vector<double> Tm = detail::read_mats(T_dst_src, 3, 4);
  for (double v : Kd)
    check(std::isfinite(v), op, "K_dst has a non-finite entry");
  for (double v : Tm)
    check(std::isfinite(v), op, "T_dst_src has a non-finite entry");
  const Tensor<T> src = depth_src.detached_contiguous();

  ReprojectedDepth<T> out;
  out.depth = Tensor<T>::zeros({N, 1, H, W});
  out.valid = Tensor<T>::zeros({N, 1, H, W});
  out.uncovered.assign(size_t(N), 0);
  const bool bK_s = K_src.size(0) == N && N > 1, bK_d = K_dst.size(0) == N && N > 1;
  const bool bT = T_dst_src.size(0) == N && N > 1;
  parallel_for(0, N, 1, [&](int64_t n0, int64_t n1) {
    for (int64_t n = n0; n < n1; ++n) {
      const double* ki = Ksi.data() + (bK_s ? 9 * n : 0);
      const double* kd = Kd.data() + (bK_d ? 9 * n : 0);
      const double* tm = Tm.data() + (bT ? 12 * n : 0);
      // M = K_dst·R·K_src⁻¹ and c = K_dst·t: q = z·M·(u, v, 1)ᵀ + c; Q_z = z·(R·K_src⁻¹)_row2·(u, v, 1)ᵀ + t_z.
      double R[9], t[3], RK[9], M[9], c[3];
      for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) R[3 * i + j] = tm[4 * i + j];
        t[i] = tm[4 * i + 3];
      }
      detail::mat3_mul(R, ki, RK);
      detail::mat3_mul(kd, RK, M);
      for (int i = 0; i < 3; ++i) c[i] = kd[3 * i] * t[0] + kd[3 * i + 1] * t[1] + kd[3 * i + 2] * t[2];
      const T* z = src.data() + n * h * w;
      T* d = out.depth.data() + n * H * W;
      T* ok = out.valid.data() + n * H * W;
      // Best depth per destination pixel in double (+inf: nothing yet).
      std::vector<double> best(size_t(H * W), std::numeric_limits<double>::infinity());
      for (int64_t v = 0; v < h; ++v)
        for (int64_t u = 0; u < w; ++u) {
          const double zs = double(z[v * w + u]);
          if (!(zs > 0) || !std::isfinite(zs)) continue;
          const double p[3] = {double(u), double(v), 1.0};
          double q[3], qz = t[2];
          for (int i = 0; i < 3; ++i) q[i] = zs * (M[3 * i] * p[0] + M[3 * i + 1] * p[1] + M[3 * i + 2] * p[2]) + c[i];
          qz += zs * (RK[6] * p[0] + RK[7] * p[1] + RK[8] * p[2]);
          if (!(qz > kMinZ) || !(q[2] > kMinZ)) continue;
          const double x = std::floor(q[0] / q[2] + 0.5), y = std::floor(q[1] / q[2] + 0.5);
          if (!(x >= 0 && x < double(W) && y >= 0 && y < double(H))) continue;
          const int64_t k = int64_t(y) * W + int64_t(x);
          if (qz < best[size_t(k)]) best[size_t(k)] = qz;
        }
      int64_t holes = 0;
      for (int64_t k = 0; k < H * W; ++k) {
        if (std::isfinite(best[size_t(k)])) {
          d[k] = T(best[size_t(k)]);
          ok[k] = T(1);
        } else {
          ++holes;
        }
      }
      out.uncovered[size_t(n)] = holes;
    }
  });
  return out;
}

}  // namespace geometry
}  // namespace gatedrccb
