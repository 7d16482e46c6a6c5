#pragma once
// The one conversion between the calibration file's records (io/calibration.hpp: ROS CameraInfo, tf entries) and
// geometry's vocabulary (geometry::Intrinsics for K, 4×4 poses T_a_b that map points in frame b to frame a). io/
// holds only the file format and geometry/ knows no files, so the conversion lives here, in the layer that uses both.
#include <string>
#include <vector>

#include "../core/error.hpp"
#include "../core/tensor.hpp"
#include "../geometry/intrinsics.hpp"
#include "../geometry/se3.hpp"
#include "../io/calibration.hpp"

namespace gatedrccb::data {

// A rectified pinhole camera as a CameraInfo record: K from the intrinsics, P = [K | (−fx·baseline_x, 0, 0)ᵀ] (ROS's
// convention for the right camera of a rectified pair), the image size from the intrinsics.
inline io::CameraInfo camera_info_from_intrinsics(const std::string& frame_id, const geometry::Intrinsics& K,
                                                  double baseline_x = 0) {
  return io::CameraInfo::pinhole(frame_id, K.width, K.height, K.fx, K.fy, K.cx, K.cy, baseline_x);
}

// The intrinsics of a CameraInfo record: of the rectified image (the left 3×3 of P) when `rectified` and P is set,
// else of the raw image (K). The size is the record's.
inline geometry::Intrinsics intrinsics_from_camera_info(const io::CameraInfo& c, bool rectified = true) {
  const bool has_p = c.P[0] != 0 || c.P[5] != 0;
  if (rectified && has_p) return geometry::Intrinsics::from_K(std::vector<double>(c.P.begin(), c.P.end()), c.width, c.height);
  return geometry::Intrinsics::from_K(std::vector<double>(c.K.begin(), c.K.end()), c.width, c.height);
}

// K of one camera as a 3×3 tensor (a Sample's K_* fields; collate stacks them into warp_grid's N×3×3).
template <class T>
Tensor<T> K_matrix(const geometry::Intrinsics& k) {
  const Tensor<T> m = k.matrix<T>(1);
  return Tensor<T>::make_view(m, {3, 3}, {3, 1}, m.offset());
}

// A tf entry (the child's pose in the parent frame) as the 4×4 pose T_parent_child.
template <class T>
Tensor<T> pose_from_transform(const io::Transform& t) {
  const Tensor<T> p = geometry::pose_from_quaternion<T>(t.q[0], t.q[1], t.q[2], t.q[3], t.t[0], t.t[1], t.t[2]);
  return Tensor<T>::make_view(p, {4, 4}, {4, 1}, p.offset());
}

// T_parent_child of the entry from `parent` to `child` in a calibration; the inverse entry is inverted; a frame to
// itself is the identity. Throws naming both frames when the calibration has neither direction.
template <class T>
Tensor<T> calibration_pose(const io::Calibration& c, const std::string& parent, const std::string& child) {
  if (parent == child) return Tensor<T>::make_view(geometry::identity_pose<T>(1), {4, 4}, {4, 1}, 0);
  for (const io::Transform& t : c.extrinsics) {
    if (t.parent == parent && t.child == child) return pose_from_transform<T>(t);
    if (t.parent == child && t.child == parent) {
      const Tensor<T> p =
          geometry::inverse(geometry::pose_from_quaternion<T>(t.q[0], t.q[1], t.q[2], t.q[3], t.t[0], t.t[1], t.t[2])).contiguous();
      return Tensor<T>::make_view(p, {4, 4}, {4, 1}, p.offset());
    }
  }
  fail("calibration_pose", "the calibration has no transform between '", parent, "' and '", child, "' (",
       c.extrinsics.size(), " extrinsics)");
}

}  // namespace gatedrccb::data
