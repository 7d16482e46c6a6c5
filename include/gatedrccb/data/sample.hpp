#pragma once
// One training or evaluation sample, whatever layout it comes from: every reader in data/ returns a Sample, so a
// trainer, the evaluator and the tests see one set of names and one convention per field. A field the dataset does
// not have is an undefined tensor (Tensor<T>(), defined() == false); the [brackets] at each field say which layout fills it.
//
// Shapes are of one sample; collate (collate.hpp) stacks N samples along a new first dimension (C×H×W -> N×C×H×W,
// 3×3 -> N×3×3, a scalar -> N). H×W is the gated resolution, H'×W' the RCCB one.
//
// The layouts: own = this project's layout (own_layout.hpp; [c] only when the dataset has calib.json),
// G2D = Gated2Depth (gated2depth.hpp), GS = Gated Stereo (gated_stereo.hpp); plain stereo data fills only the image_
// and disparity_ fields (no reader yet).
#include <string>
#include <type_traits>
#include <vector>

#include "../core/tensor.hpp"

namespace gatedrccb::data {

template <class T>
struct Sample {
  std::vector<std::string> ids;  // each sample's frame id, its prediction's file name (1 before collate, N after)
  // Gated stereo (NIR) [own, GS; G2D: left only]: active slices 0, 1, 2 as clip(DN, 0, 1023) / 1023, 3×H×W.
  Tensor<T> gated_left, gated_right;
  // Passive captures [own, GS], 2×H×W: channel 0 the short exposure, 1 the long one, normalised as the slices
  // (clip(DN, 0, 1023) / 1023, dark level kept). GS's type7 is taken as the short and type6 as the long one: its
  // loader uses type7 by day and type6 at night, the exposure times are not published.
  Tensor<T> passive_left, passive_right;
  // The passive-loss target as the dataset's own loader defines it [GS: type6 at night / type7 by day,
  // clip((DN − 87) / 1023 · factor, 0, 1)], 1×H×W; where a layout defines none, the passive captures are the target.
  Tensor<T> ambient_left, ambient_right;
  Tensor<T> rccb_left, rccb_right;  // [own] tone-mapped R, C, B in [0, 1], 3×H'×W' (the RCCB resolution)
  // Calibration [own, c]: the rectified pinhole K of each camera (3×3), and the poses of gated right, RCCB left and
  // RCCB right in the gated-left frame (4×4; T_a_b maps points in frame b to frame a, geometry's convention).
  // T_gl_cl is the nominal X_{c→g}: at capture the RCCB rig has moved on by ego_speed · time_offset.
  Tensor<T> K_gated_left, K_gated_right, K_rccb_left, K_rccb_right;
  Tensor<T> T_gl_gr, T_gl_cl, T_gl_cr;
  Tensor<T> time_offset;  // [own] scalar: RCCB exposure minus gated exposure [s]
  Tensor<T> ego_speed;    // [own] scalar: vehicle speed [m/s]
  Tensor<T> night;        // [own, G2D, GS] scalar: 1 at night, 0 by day
  // Ground truth, 1×H×W in the gated views, metres, 0 = no value.
  Tensor<T> depth_left, depth_right;  // exact z-depth [own; G2D's synthetic part: depth_left]
  Tensor<T> lidar_sparse;             // one LiDAR scan in the left gated view [own, G2D's real part, GS]
  Tensor<T> lidar_dense;              // accumulated LiDAR in the left gated view [own]
  Tensor<T> lidar_sparse_valid, lidar_dense_valid;  // 1 where the map above has a value (> 0), else 0
  Tensor<T> semantic;                 // [own] class ids of the left gated view (imaging::SemanticClass), 1×H×W
  // Plain stereo data: an RGB pair in [0, 1] (3×H×W; the right image optional), no calibration, and disparity
  // ground truth [px] (1×H×W; the right one optional) with 1 where the left disparity is valid.
  Tensor<T> image_left, image_right;
  Tensor<T> disparity_left, disparity_right, disparity_valid;
};

// Calls f(name, &Sample<T>::field) for every tensor field, in declaration order (collate, casts and tests walk
// the fields through this one list, so a new field cannot be forgotten by one of them).
template <class T, class F>
void for_each_field(F&& f) {
  using S = Sample<T>;
  f("gated_left", &S::gated_left), f("gated_right", &S::gated_right);
  f("passive_left", &S::passive_left), f("passive_right", &S::passive_right);
  f("ambient_left", &S::ambient_left), f("ambient_right", &S::ambient_right);
  f("rccb_left", &S::rccb_left), f("rccb_right", &S::rccb_right);
  f("K_gated_left", &S::K_gated_left), f("K_gated_right", &S::K_gated_right);
  f("K_rccb_left", &S::K_rccb_left), f("K_rccb_right", &S::K_rccb_right);
  f("T_gl_gr", &S::T_gl_gr), f("T_gl_cl", &S::T_gl_cl), f("T_gl_cr", &S::T_gl_cr);
  f("time_offset", &S::time_offset), f("ego_speed", &S::ego_speed), f("night", &S::night);
  f("depth_left", &S::depth_left), f("depth_right", &S::depth_right);
  f("lidar_sparse", &S::lidar_sparse), f("lidar_dense", &S::lidar_dense);
  f("lidar_sparse_valid", &S::lidar_sparse_valid), f("lidar_dense_valid", &S::lidar_dense_valid);
  f("semantic", &S::semantic);
  f("image_left", &S::image_left), f("image_right", &S::image_right);
  f("disparity_left", &S::disparity_left), f("disparity_right", &S::disparity_right);
  f("disparity_valid", &S::disparity_valid);
}

namespace detail {
template <class U, class T>
Tensor<U> cast_tensor(const Tensor<T>& t) {
  if (!t.defined()) return Tensor<U>();
  const Tensor<T> c = t.contiguous();
  Tensor<U> out = Tensor<U>::empty(c.shape());
  const T* p = c.data();
  U* q = out.data();
  for (int64_t i = 0; i < c.numel(); ++i) q[i] = U(p[i]);
  return out;
}

// 1 where t > 0, else 0 (the validity mask of a depth or LiDAR map whose 0 means "no value").
template <class T>
Tensor<T> positive_mask(const Tensor<T>& t) {
  const Tensor<T> c = t.contiguous();
  Tensor<T> out = Tensor<T>::empty(c.shape());
  for (int64_t i = 0; i < c.numel(); ++i) out.data()[i] = c.data()[i] > 0 ? T(1) : T(0);
  return out;
}
}  // namespace detail

// The sample with every tensor converted to U (readers decode into float; a double pipeline converts once).
template <class U, class T>
Sample<U> sample_cast(const Sample<T>& s) {
  if constexpr (std::is_same_v<U, T>) {
    return s;
  } else {
    Sample<U> out;
    out.ids = s.ids;
    // The two field lists are the same list, walked in the same order.
    std::vector<const Tensor<T>*> from;
    for_each_field<T>([&](const char*, Tensor<T> Sample<T>::*m) { from.push_back(&(s.*m)); });
    size_t k = 0;
    for_each_field<U>([&](const char*, Tensor<U> Sample<U>::*m) { out.*m = detail::cast_tensor<U>(*from[k++]); });
    return out;
  }
}

}  // namespace gatedrccb::data
