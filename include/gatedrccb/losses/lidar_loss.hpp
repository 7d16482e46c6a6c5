#pragma once
// The LiDAR supervision of the paper's §4.3 (docs/NETWORK.md, "Losses"): with n disparity predictions d_0..d_{n−1}
// (every intermediate one of a training forward, in order, each N×1×H×W on the ground truth's grid) and the ground
// truth disparity d_gt where `valid` is non-zero,
//   L_lidar = Σ_i γ^(n−1−i) · ( 2/3 · mean_valid |d_gt − d_i| + 1/3 · mean_valid (d_gt − d_i)² ),  γ = 0.9,
// the paper's γ^(n−i) with i counted from 1 (the last prediction weighs 1). mean_valid x = Σ valid·x / Σ valid,
// summed over all N·H·W pixels of the batch (pooled, ssim.hpp's masked_mean): the paper's ‖·‖ over the pixels
// with ground truth, divided by their number. Dividing by the count of LiDAR points rather than by all pixels
// keeps the term's scale independent of the ground truth's density (a sparse scan covers a few % of the pixels,
// the accumulated map many more; the paper trains on both), so c3 means the same for either; pooling over the batch
// weighs every point the same whichever frame it is in (a frame with few points does not get a larger per-point
// weight). No valid pixel at all gives 0 with a zero gradient. `valid` may be soft (>= 0); undefined: every pixel.
//   depth_to_disparity(depth, focal, baseline) = f·b / z (geometry::disparity_from_depth): 0 (no LiDAR return)
//   and negative depths stay 0, with gradient 0.
// Non-finite ground truth, weights or predictions throw, naming the loss and the tensor (a prediction by its index);
// a prediction of the wrong shape names its index and both shapes.
#include <cmath>
#include <vector>

#include "../geometry/disparity.hpp"
#include "../ops/arithmetic.hpp"
#include "../ops/unary.hpp"
#include "ssim.hpp"

namespace gatedrccb {
namespace losses {

inline constexpr double kLidarL1Weight = 2.0 / 3.0;
inline constexpr double kLidarL2Weight = 1.0 / 3.0;

// Disparity (pixels) of a depth map (metres): f·b / z, 0 where z <= 0 (missing LiDAR); differentiable.
template <class T>
Tensor<T> depth_to_disparity(const Tensor<T>& depth, type_identity_t<T> focal, type_identity_t<T> baseline) {
  return geometry::disparity_from_depth(depth, focal, baseline);
}

template <class T>
Tensor<T> lidar_sequence_loss(const std::vector<Tensor<T>>& disparities, const Tensor<T>& gt_disparity,
                              const Tensor<T>& valid = {}, double gamma = 0.9) {
  const char* op = "lidar_sequence_loss";
  check(!disparities.empty(), op, "no predictions");
  check(gt_disparity.defined() && gt_disparity.dim() == 4 && gt_disparity.size(1) == 1, op, "gt_disparity ",
        detail::shape_or_empty(gt_disparity.defined(), gt_disparity.shape()), " must be N×1×H×W");
  check(gamma > 0 && std::isfinite(gamma), op, "gamma must be positive and finite, got ", gamma);
  detail::check_finite(gt_disparity, op, "gt_disparity");
  const int64_t N = gt_disparity.size(0), H = gt_disparity.size(2), W = gt_disparity.size(3);
  detail::check_mask(valid, N, H, W, op, "valid");
  const Tensor<T> gt = gt_disparity.detach();
  const int64_t n = int64_t(disparities.size());
  Tensor<T> loss;
  for (int64_t i = 0; i < n; ++i) {
    const Tensor<T>& d = disparities[size_t(i)];
    check(d.defined() && d.shape() == gt.shape(), op, "prediction ", i, " ",
          detail::shape_or_empty(d.defined(), d.shape()), " must have the ground truth's shape ", gt.shape());
    check(autograd::all_finite(d), op, "prediction ", i, " of ", n, " ", d.shape(), " holds non-finite values");
    const Tensor<T> e = gt - d;
    const Tensor<T> term = T(kLidarL1Weight) * detail::masked_mean_unchecked(abs(e), valid) +
                           T(kLidarL2Weight) * detail::masked_mean_unchecked(e * e, valid);
    const Tensor<T> weighted = term * T(std::pow(gamma, double(n - 1 - i)));
    loss = loss.defined() ? loss + weighted : weighted;
  }
  detail::check_term(loss, op, "LiDAR");
  return loss;
}

}  // namespace losses
}  // namespace gatedrccb
