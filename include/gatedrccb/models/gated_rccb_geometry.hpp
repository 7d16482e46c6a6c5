#pragma once
// Calibration arithmetic of the Gated-RCCB network (docs/NETWORK.md, "Frames"): small per-batch matrices, computed
// in double on the CPU (no gradient flows into the calibration), and the pre-correlation warp (PCW) of the cascade.
//
// (The intrinsics of a resampled grid are csm.hpp's scale_intrinsics.)
//   mirror_intrinsics(K, W): the camera of the horizontally mirrored image of width W: c_x' = W − 1 − c_x.
//   mirror_pose(X): M·X·M with M = diag(−1, 1, 1, 1), the same rigid motion between mirrored frames.
//   right_pair_pose(X, b_dst, b_src): from X (p_dst_left = X·p_src_left, B×4×4) to the pose between the right
//     cameras of two rectified pairs with baselines b_dst, b_src (right camera at +b along x: p_right = p_left − b·e_x):
//     T(−b_dst)·X·T(+b_src), i.e. t' = t + b_src·R·e_x − b_dst·e_x. Batch max(B, baselines' count).
//   pixel_grid(h, w): 1×2×h×w, channel 0 the column x, channel 1 the row y.
//   focal_x(K): K[:, 0, 0] as N×1×1×1 (broadcasts over a map).
//   pcw_flow(depth, K_dst, K_src, T_src_dst, shift_x): for each destination pixel p, where it lands in the source
//     image, x_s = project(T_src_dst · backproject(depth, K_dst), K_src), minus shift_x (N×1×h×w, e.g. the
//     source pair's disparity f_s·b_s/z), as a flow x_s − p (N×2×h×w) for group_correlation's Sample mode.
#include <algorithm>
#include <vector>

#include "../core/tensor.hpp"
#include "../geometry/projection.hpp"
#include "../geometry/se3.hpp"
#include "../ops/arithmetic.hpp"
#include "../ops/shape_ops.hpp"

namespace gatedrccb {
namespace models {

namespace gr_detail {
template <class T>
std::vector<double> read_all(const Tensor<T>& x) {
  Tensor<T> c = x.detach().contiguous();
  std::vector<double> v(size_t(c.numel()));
  const T* p = c.data();
  for (size_t i = 0; i < v.size(); ++i) v[i] = double(p[i]);
  return v;
}
template <class T>
Tensor<T> from_doubles(const std::vector<double>& v, Shape shape) {
  Tensor<T> t = Tensor<T>::empty(shape);
  T* p = t.data();
  for (size_t i = 0; i < v.size(); ++i) p[i] = T(v[i]);
  return t;
}
template <class T>
void check_mats(const Tensor<T>& x, int64_t n, const char* op, const char* what) {
  if (!x.defined() || x.dim() != 3 || x.size(1) != n || x.size(2) != n)
    fail(op, what, " must be B×", n, "×", n, ", got ", x.defined() ? x.shape() : Shape{});
}
}  // namespace gr_detail

template <class T>
Tensor<T> mirror_intrinsics(const Tensor<T>& K, int64_t width) {
  gr_detail::check_mats(K, 3, "mirror_intrinsics", "K");
  std::vector<double> v = gr_detail::read_all(K);
  for (size_t b = 0; b < v.size(); b += 9) {
    check(v[b + 1] == 0, "mirror_intrinsics", "K has a skew ", v[b + 1], "; mirroring needs a zero skew");
    v[b + 2] = double(width - 1) - v[b + 2];
  }
  return gr_detail::from_doubles<T>(v, K.shape());
}

template <class T>
Tensor<T> mirror_pose(const Tensor<T>& X) {
  gr_detail::check_mats(X, 4, "mirror_pose", "X");
  std::vector<double> v = gr_detail::read_all(X);
  for (size_t b = 0; b < v.size(); b += 16)
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c)
        if ((r == 0) != (c == 0)) v[b + size_t(4 * r + c)] = -v[b + size_t(4 * r + c)];
  return gr_detail::from_doubles<T>(v, X.shape());
}

template <class T>
Tensor<T> right_pair_pose(const Tensor<T>& X, const Tensor<T>& b_dst, const Tensor<T>& b_src) {
  gr_detail::check_mats(X, 4, "right_pair_pose", "X");
  const std::vector<double> x = gr_detail::read_all(X), bd = gr_detail::read_all(b_dst), bs = gr_detail::read_all(b_src);
  const int64_t B = X.size(0), nd = int64_t(bd.size()), ns = int64_t(bs.size());
  int64_t n = B;
  for (int64_t k : {nd, ns}) {
    check(k == 1 || k == n || n == 1, "right_pair_pose", "X ", X.shape(), " and baselines of ", nd, " and ", ns,
          " values do not broadcast");
    n = std::max(n, k);
  }
  std::vector<double> v(size_t(n) * 16);
  for (int64_t i = 0; i < n; ++i) {
    const double* xi = &x[size_t((B == 1 ? 0 : i) * 16)];
    const double d = bd[size_t(nd == 1 ? 0 : i)], sb = bs[size_t(ns == 1 ? 0 : i)];
    double* o = &v[size_t(i * 16)];
    for (int k = 0; k < 16; ++k) o[k] = xi[k];
    for (int r = 0; r < 3; ++r) o[4 * r + 3] += sb * xi[4 * r] - (r == 0 ? d : 0.0);
  }
  return gr_detail::from_doubles<T>(v, {n, 4, 4});
}

template <class T>
Tensor<T> pixel_grid(int64_t h, int64_t w) {
  Tensor<T> g = Tensor<T>::empty({1, 2, h, w});
  T* p = g.data();
  for (int64_t y = 0; y < h; ++y)
    for (int64_t x = 0; x < w; ++x) {
      p[y * w + x] = T(x);
      p[h * w + y * w + x] = T(y);
    }
  return g;
}

template <class T>
Tensor<T> focal_x(const Tensor<T>& K) {
  gr_detail::check_mats(K, 3, "focal_x", "K");
  return reshape(narrow(narrow(K, 1, 0, 1), 2, 0, 1), {K.size(0), 1, 1, 1});
}

template <class T>
Tensor<T> pcw_flow(const Tensor<T>& depth, const Tensor<T>& K_dst, const Tensor<T>& K_src, const Tensor<T>& T_src_dst,
                   const Tensor<T>& shift_x = {}) {
  Tensor<T> pix = geometry::project(geometry::transform_points(T_src_dst, geometry::backproject(depth, K_dst)), K_src);
  Tensor<T> flow = pix - pixel_grid<T>(depth.size(2), depth.size(3));
  if (!shift_x.defined()) return flow;
  return cat({narrow(flow, 1, 0, 1) - shift_x, narrow(flow, 1, 1, 1)}, 1);
}

}  // namespace models
}  // namespace gatedrccb
