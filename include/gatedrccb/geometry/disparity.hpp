#pragma once
// Depth <-> disparity of a rectified stereo pair: z = f·b / d and d = f·b / z (f in pixels, b in metres), the same
// map both ways. Non-positive inputs are invalid in both (0 marks missing LiDAR depth or disparity in the datasets,
// docs/GATED.md) and map to 0 with gradient 0 instead of to ±Inf; NaN passes through. Differentiable.
#include "../ops/kernels.hpp"

namespace gatedrccb {
namespace geometry {

namespace detail {
template <class T>
Tensor<T> reciprocal_scaled(const Tensor<T>& x, T fb, const char* op) {
  if (!(fb > T(0)) || !std::isfinite(double(fb))) fail(op, "focal length × baseline must be positive and finite, got ", fb);
  Tensor<T> out = gatedrccb::detail::map(x, [fb](T v) { return v > T(0) ? fb / v : (v == v ? T(0) : v); });
  if (autograd::should_record<T>({&x})) {
    Tensor<T> xs = x.detach();
    autograd::record<T>(out, op, {x}, [xs, fb](const Tensor<T>& g, const std::vector<bool>&) {
      return std::vector<Tensor<T>>{gatedrccb::detail::map2(g, xs, "disparity", [fb](T gv, T v) {
        return v > T(0) ? -gv * fb / (v * v) : T(0);
      })};
    });
  }
  return out;
}
}  // namespace detail

// Depth (metres) of a disparity map (pixels): z = focal · baseline / d; d <= 0 gives 0.
template <class T>
Tensor<T> depth_from_disparity(const Tensor<T>& disparity, type_identity_t<T> focal, type_identity_t<T> baseline) {
  return detail::reciprocal_scaled(disparity, T(focal * baseline), "depth_from_disparity");
}

// Disparity (pixels) of a depth map (metres): d = focal · baseline / z; z <= 0 gives 0.
template <class T>
Tensor<T> disparity_from_depth(const Tensor<T>& depth, type_identity_t<T> focal, type_identity_t<T> baseline) {
  return detail::reciprocal_scaled(depth, T(focal * baseline), "disparity_from_depth");
}

}  // namespace geometry
}  // namespace gatedrccb
