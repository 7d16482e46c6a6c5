#pragma once
// The left-right reprojection terms of the paper's §4.3 (docs/NETWORK.md, "Losses"), composed from
// geometry::warp_grid, grid_sample and the photometric distance of ssim.hpp:
//   warp_by_depth(src_image N×C×Hs×Ws, depth_dst N×1×H×W, K_dst, K_src, T_src_dst) -> WarpedView
//       grid = warp_grid(depth_dst, K_dst, K_src, T_src_dst, {Hs, Ws}, align_corners = true),
//       image = grid_sample(src_image, grid, Bilinear, Zeros, align_corners = true) N×C×H×W,
//       valid N×1×H×W = 1 where all four bilinear taps lie inside the source (0 ≤ x ≤ Ws − 1, 0 ≤ y ≤ Hs − 1,
//       1e-3 px of slack for the rounding of the normalised grid), else 0; no gradient.
//     The conventions are the CSM's (docs/NETWORK.md, "Cross-spectral matching in the library"): pixel centres at
//     integer coordinates, T_src_dst maps destination-camera points to source-camera points, K and T of batch N
//     or 1, and a point behind the source camera lands far outside (warp_grid's kMinZ clamp), so it is invalid.
//   reprojection_loss(target N×C×H×W, src N×C×Hs×Ws, depth_dst, K_dst, K_src, T_src_dst, mask = {})
//       = masked_mean(photometric(target, warped.image), erode3(warped.valid) ⊙ mask): L_p only where the source
//     was actually seen, by the whole 3×3 SSIM window (zeros padding would otherwise charge the edge of the view
//     for a black image, and the pixels next to it for the zeros inside their SSIM windows; erode3 keeps a pixel
//     whose in-image 3×3 neighbours are all valid, so the image border itself, reflection-padded alike in both
//     images, is not eroded). Differentiable in the
//     target, the source image and the depth (and K, T through warp_grid). The valid set itself depends on the
//     depth piecewise (no gradient); a depth that throws every pixel out of view would score 0, which the LiDAR
//     term rules out in training.
//   depth_consistency_loss(depth_dst N×1×H×W, depth_src N×1×Hs×Ws, K_dst, K_src, T_src_dst, mask = {})
//       The source view's predicted depth brought into the destination view: each destination pixel's point
//       P = T_src_dst·backproject(z_dst) lands at a source pixel p_s (warp_grid); the source depth sampled there,
//       z_s = grid_sample(depth_src, grid), gives the source's own 3-D point X_s = z_s·K_src⁻¹ p̃_s = z_s·P/P_z;
//       moved into the destination frame, X_d = T_src_dst⁻¹·X_s, its z is z' and
//         D = |z_dst − z'| / (z_dst + z')  per pixel,  loss = masked_mean(D, valid ⊙ [z_s > 0] ⊙ [z' > 0] ⊙ mask).
//     Why this form (SC-SfMLearner's geometry-consistency term, Bian et al., NeurIPS 2019, arXiv:1908.10553)
//     and not L_p on depth maps or an L1 of inverse depths: it equals |d − d'| / (d + d') for the inverse depths
//     (disparities) too, so it needs no normalisation of either map; it is scale-free and lies in [0, 1), the
//     range of L_p, so the one weight c1 of L_reproj can hold both photometric terms and this one (an L1 of
//     inverse depths in 1/m would be ~1e-3 and vanish next to them, SSIM on depths would need the depth range
//     mapped into SSIM's C1/C2 scale); and it is smooth wherever z_dst ≠ z', in both depths (through the sampled
//     values, the sampling location and the comparison). Occlusions are not modelled (as in the paper's text).
//     P_z and the denominator are clamped to geometry::kMinZ so that masked-out pixels stay finite (0·∞ would be
//     NaN in the masked sum and its gradient).
// Non-finite inputs throw, naming the loss and the tensor; so does a non-finite computed term.
#include <cmath>

#include "../core/autograd.hpp"
#include "../geometry/projection.hpp"
#include "../geometry/se3.hpp"
#include "../ops/arithmetic.hpp"
#include "../ops/compare.hpp"
#include "../ops/grid_sample.hpp"
#include "../ops/shape_ops.hpp"
#include "../ops/unary.hpp"
#include "ssim.hpp"

namespace gatedrccb {
namespace losses {

inline constexpr bool kReprojectionAlignCorners = true;  // warp_grid and grid_sample (the CSM's convention)
inline constexpr double kValidSlackPx = 1e-3;            // slack of the inside test, pixels

template <class T>
struct WarpedView {
  Tensor<T> image;  // N×C×H×W, the source image seen from the destination view (zeros outside the source)
  Tensor<T> valid;  // N×1×H×W, 1 where all bilinear taps lie inside the source, else 0 (no gradient)
  Tensor<T> grid;   // N×H×W×2, the normalised sampling grid (align_corners = kReprojectionAlignCorners)
};

namespace detail {

// K_dst, K_src: B×3×3 and T_src_dst: B×4×4 with B = N or 1, finite.
template <class T>
void check_calibration(const char* op, int64_t N, const Tensor<T>& K_dst, const Tensor<T>& K_src,
                       const Tensor<T>& T_src_dst) {
  auto mats = [&](const Tensor<T>& m, int64_t r, const char* what) {
    check(m.defined() && m.dim() == 3 && m.size(1) == r && m.size(2) == r && (m.size(0) == N || m.size(0) == 1), op,
          what, " ", shape_or_empty(m.defined(), m.shape()), " must be ", N, "×", r, "×", r, " or 1×", r, "×", r);
    check_finite(m, op, what);
  };
  mats(K_dst, 3, "K_dst");
  mats(K_src, 3, "K_src");
  mats(T_src_dst, 4, "T_src_dst");
}

// src N×C×Hs×Ws with Hs, Ws >= 2 (align_corners = true collapses a size-1 dim) and the batch of `batch_of`.
template <class T>
void check_source(const Tensor<T>& src, const Tensor<T>& batch_of, const char* op, const char* what,
                  const char* batch_name) {
  check(src.defined() && src.dim() == 4, op, what, " ", shape_or_empty(src.defined(), src.shape()),
        " must be N×C×Hs×Ws");
  check(src.size(0) == batch_of.size(0), op, what, " ", src.shape(), " and ", batch_name, " ", batch_of.shape(),
        " differ in batch size");
  check(src.size(2) >= 2 && src.size(3) >= 2, op, what, " ", src.shape(),
        " must be at least 2×2 (align_corners = true collapses a size-1 dim)");
  check_finite(src, op, what);
}

// 1 where the normalised grid position (align_corners = true) lies in [0, size − 1] on both axes, ± the slack.
template <class T>
Tensor<T> inside_mask(const Tensor<T>& grid, int64_t Hs, int64_t Ws) {
  const Tensor<T> g = grid.detached_contiguous();
  const int64_t N = g.size(0), H = g.size(1), W = g.size(2), HW = H * W;
  Tensor<T> m = Tensor<T>::empty({N, 1, H, W});
  const double sx = 0.5 * double(Ws - 1), sy = 0.5 * double(Hs - 1);
  for (int64_t i = 0; i < N * HW; ++i) {
    const double x = (double(g.data()[2 * i]) + 1) * sx, y = (double(g.data()[2 * i + 1]) + 1) * sy;
    const bool in = x >= -kValidSlackPx && x <= double(Ws - 1) + kValidSlackPx && y >= -kValidSlackPx &&
                    y <= double(Hs - 1) + kValidSlackPx;
    m.data()[i] = in ? T(1) : T(0);
  }
  return m;
}

// valid eroded by the 3×3 SSIM window: 1 where the pixel and its 8 neighbours inside the image are all valid (a
// neighbour outside the image does not erode: the reflection padding repeats pixels that are in it).
template <class T>
Tensor<T> erode3(const Tensor<T>& valid) {
  const Tensor<T> v = valid.detached_contiguous();
  const int64_t N = v.size(0), H = v.size(2), W = v.size(3);
  Tensor<T> out = Tensor<T>::empty(v.shape());
  for (int64_t n = 0; n < N; ++n)
    for (int64_t y = 0; y < H; ++y)
      for (int64_t x = 0; x < W; ++x) {
        bool all = true;
        for (int64_t dy = -1; dy <= 1 && all; ++dy)
          for (int64_t dx = -1; dx <= 1 && all; ++dx) {
            const int64_t yy = y + dy, xx = x + dx;
            if (yy >= 0 && yy < H && xx >= 0 && xx < W) all = v.data()[(n * H + yy) * W + xx] != T(0);
          }
        out.data()[(n * H + y) * W + x] = all ? T(1) : T(0);
      }
  return out;
}

template <class T>
WarpedView<T> warp_unchecked(const Tensor<T>& src, const Tensor<T>& depth_dst, const Tensor<T>& K_dst,
                             const Tensor<T>& K_src, const Tensor<T>& T_src_dst) {
  const int64_t Hs = src.size(2), Ws = src.size(3);
  WarpedView<T> w;
  w.grid = geometry::warp_grid(depth_dst, K_dst, K_src, T_src_dst, Int2{Hs, Ws}, kReprojectionAlignCorners);
  w.image = grid_sample(src, w.grid, SampleMode::Bilinear, PaddingMode::Zeros, kReprojectionAlignCorners);
  w.valid = inside_mask(w.grid, Hs, Ws);
  return w;
}

}  // namespace detail

// The source image brought into the destination view with the destination's depth, and where that is valid.
template <class T>
WarpedView<T> warp_by_depth(const Tensor<T>& src_image, const Tensor<T>& depth_dst, const Tensor<T>& K_dst,
                            const Tensor<T>& K_src, const Tensor<T>& T_src_dst) {
  const char* op = "warp_by_depth";
  detail::check_depth(depth_dst, op, "depth_dst");
  detail::check_source(src_image, depth_dst, op, "src_image", "depth_dst");
  detail::check_calibration(op, depth_dst.size(0), K_dst, K_src, T_src_dst);
  return detail::warp_unchecked(src_image, depth_dst, K_dst, K_src, T_src_dst);
}

// masked_mean(L_p(target, src warped into the target view), valid ⊙ mask), a scalar.
template <class T>
Tensor<T> reprojection_loss(const Tensor<T>& target_image, const Tensor<T>& src_image, const Tensor<T>& depth_dst,
                            const Tensor<T>& K_dst, const Tensor<T>& K_src, const Tensor<T>& T_src_dst,
                            const Tensor<T>& mask = {}) {
  const char* op = "reprojection_loss";
  detail::check_depth(depth_dst, op, "depth_dst");
  check(target_image.defined() && target_image.dim() == 4 && target_image.size(0) == depth_dst.size(0) &&
            target_image.size(2) == depth_dst.size(2) && target_image.size(3) == depth_dst.size(3),
        op, "target_image ", detail::shape_or_empty(target_image.defined(), target_image.shape()),
        " must be N×C×H×W on depth_dst's grid ", depth_dst.shape());
  check(target_image.size(2) >= 2 && target_image.size(3) >= 2, op, "target_image ", target_image.shape(),
        " must be at least 2×2 (3×3 windows, reflection padding)");
  detail::check_finite(target_image, op, "target_image");
  detail::check_source(src_image, depth_dst, op, "src_image", "depth_dst");
  check(src_image.size(1) == target_image.size(1), op, "src_image ", src_image.shape(), " and target_image ",
        target_image.shape(), " differ in channels");
  detail::check_calibration(op, depth_dst.size(0), K_dst, K_src, T_src_dst);
  detail::check_mask(mask, depth_dst.size(0), depth_dst.size(2), depth_dst.size(3), op, "mask");
  const WarpedView<T> w = detail::warp_unchecked(src_image, depth_dst, K_dst, K_src, T_src_dst);
  const Tensor<T> loss =
      detail::masked_mean_unchecked(detail::photometric_map(target_image, w.image),
                                    detail::mask_product(detail::erode3(w.valid), mask));
  detail::check_term(loss, op, "photometric");
  return loss;
}

// The source view's depth transformed into the destination view, compared with the destination's depth by
// |z − z'| / (z + z') (see the file comment); a scalar, differentiable in both depths.
template <class T>
Tensor<T> depth_consistency_loss(const Tensor<T>& depth_dst, const Tensor<T>& depth_src, const Tensor<T>& K_dst,
                                 const Tensor<T>& K_src, const Tensor<T>& T_src_dst, const Tensor<T>& mask = {}) {
  const char* op = "depth_consistency_loss";
  detail::check_depth(depth_dst, op, "depth_dst");
  check(depth_src.defined() && depth_src.dim() == 4 && depth_src.size(1) == 1, op, "depth_src ",
        detail::shape_or_empty(depth_src.defined(), depth_src.shape()), " must be N×1×Hs×Ws");
  detail::check_source(depth_src, depth_dst, op, "depth_src", "depth_dst");
  detail::check_calibration(op, depth_dst.size(0), K_dst, K_src, T_src_dst);
  detail::check_mask(mask, depth_dst.size(0), depth_dst.size(2), depth_dst.size(3), op, "mask");
  const T eps = T(geometry::kMinZ);
  const WarpedView<T> w = detail::warp_unchecked(depth_src, depth_dst, K_dst, K_src, T_src_dst);
  const Tensor<T>& z_s = w.image;  // the source depth at the warped location, N×1×H×W
  const Tensor<T> P = geometry::transform_points(T_src_dst, geometry::backproject(depth_dst, K_dst));
  const Tensor<T> Pz = clamp_min(narrow(P, 1, 2, 1), eps);
  const Tensor<T> X_src = P * (z_s / Pz);  // z_s·K_src⁻¹·p̃_s
  const Tensor<T> X_dst = geometry::transform_points(geometry::inverse(T_src_dst), X_src);
  const Tensor<T> z_back = narrow(X_dst, 1, 2, 1);
  const Tensor<T> D = abs(depth_dst - z_back) / clamp_min(depth_dst + z_back, eps);
  Tensor<T> valid;
  {
    NoGradGuard ng;
    valid = w.valid * gt(z_s.detach(), T(0)) * gt(z_back.detach(), T(0)) * gt(depth_dst.detach(), T(0));
  }
  const Tensor<T> loss = detail::masked_mean_unchecked(D, detail::mask_product(valid, mask));
  detail::check_term(loss, op, "depth-consistency");
  return loss;
}

}  // namespace losses
}  // namespace gatedrccb
