#pragma once
// The geometric augmentations of CREStereo's supervised training (the Augmentor of dataset.py in the public
// repository megvii-research/CREStereo), as functions on one data::Sample<float> (C×H×W fields, before collate).
// The trainer applies them in CREStereo's order (docs/TRAINING.md):
//   1. flip_swap(s, g)                   p = 0.5: new left = mirror(right), new right = mirror(left), ground truth
//                                        and calibration likewise; needs the right view of the ground truth;
//   2. photometric jitter                (train_data.hpp's jitter_sample);
//   3. right_rectification_jitter(r, g)  p = 0.5, right image only: rotation U(−0.1°, 0.1°) about a random centre,
//                                        then a vertical shift U(−2, 2) px; the ground truth is unchanged;
//   4. random_rescale(s, g)              s ~ U(0.6, 1.0): every image and map, the intrinsics, disparity values ×s;
//   5. random crop                       (train_data.hpp's crop_sample);
//   6. occlude_right(r, g)               p = 0.5, right image only: one axis-aligned rectangle, half-sizes in
//                                        [50, 100) px (occlusion_half_range scales them to small frames), filled
//                                        with the image's per-channel mean.
// Steps 3 and 6 change only what the network reads (TrainBatch::input); steps 1 and 4 change the sample (clean and
// input alike). crestereo_right_image(s) is the right image CREStereo reads (image_right for plain stereo data,
// gated_right otherwise, as crestereo_pair in crestereo_step.hpp).
//
// Randomness comes only from the Generator passed in, and each random function draws a fixed number of uniforms
// whatever it decides (flip_swap 1, right_rectification_jitter 5, random_rescale 1, occlude_right 5), so the draws
// that follow do not depend on the outcome. An event with probability p happens iff u < p (u ~ U[0, 1)): p = 0
// never, p = 1 always. No function writes into an existing tensor's storage (Sample copies share storage, e.g.
// TrainBatch::clean and ::input): every changed field is a new tensor. No autograd graph is recorded.
//
// Decisions (docs/TRAINING.md):
//  * flip_swap, gated layout: the principal points c_x -> W − 1 − c_x (and the skew negated), the left and right
//    intrinsics swapped; with M = diag(−1, 1, 1, 1) the poses become T_gl_gr' = M·T_gl_gr⁻¹·M (a rectified +b
//    baseline stays +b), T_gl_cl' = M·T_gl_gr⁻¹·T_gl_cr·M and T_gl_cr' = M·T_gl_gr⁻¹·T_gl_cl·M (the RCCB pair is
//    mirrored and swapped too). Fields that exist for the left view only (lidar_sparse, lidar_dense and their
//    _valid masks, semantic) are dropped (undefined) when a sample is flipped: collate refuses a field defined in
//    some samples of a batch only, so when the flip is on the trainer calls drop_left_only_fields on every sample
//    first (CREStereo reads none of them). disparity_valid becomes (new disparity_left > 0). A sample lacking the
//    right view of any field it has for the left (or vice versa), or without disparity/depth ground truth, is not
//    flipped (flip_swap returns false; can_flip_swap says so beforehand).
//  * random_rescale: new size max(1, round(n·s)) per axis (halves away from zero, as std::llround); the values and
//    intrinsics use the effective scales s_x = W'/W and s_y = H'/H (not s itself: they differ by < 0.5/W), with the
//    half-pixel convention of interpolate(align_corners = false): f_x' = s_x·f_x, c_x' = (c_x + 0.5)·s_x − 0.5.
//    Images: bilinear. Disparity: bilinear over valid pixels only, ×s_x; depth: bilinear in inverse depth over
//    valid pixels (so f'·b/z' is exactly the rescaled disparity of the plain-stereo path), depth values otherwise
//    unchanged. An output pixel keeps a value only where its bilinear taps of weight >= 1e-4 are all valid (> 0 and
//    finite), otherwise it is 0 = no value; disparity_valid is resampled bilinearly and thresholded the same way
//    (1 iff the resampled mask is >= 1 − 1e-4), so it stays binary. CREStereo blends the invalid zeros into the
//    disparity instead; that only differs at the edges of invalid regions. LiDAR maps, their masks and semantic
//    use interpolate's nearest neighbour (values kept). RCCB images that are r× the gated grid stay r× the new one.
//  * right_rectification_jitter: one bilinear resampling of the composed warp (CREStereo warps twice), taps outside
//    the image read 0 (cv2.warpAffine's default border; PaddingMode::Border replicates instead); the rotation
//    centre is uniform over the image, x in [0, W) and y in [0, H).
//  * occlude_right: half-sizes h_y, h_x = lo + floor(u·(hi − lo)) in [lo, hi); the rectangle [c − h, c + h) per
//    axis has its centre c uniform over the integers where it fits in the image (CREStereo's rule); where 2h
//    exceeds the image it covers that whole axis. The mean is taken over the whole image before the fill.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <vector>

#include "../core/error.hpp"
#include "../core/generator.hpp"
#include "../core/tensor.hpp"
#include "../data/sample.hpp"
#include "../ops/flip.hpp"
#include "../ops/grid_sample.hpp"
#include "../ops/interpolate.hpp"
#include "../ops/shape_ops.hpp"

namespace gatedrccb::train {

namespace detail::aug {

using S = data::Sample<float>;
using Field = Tensor<float> S::*;

struct Pair {
  const char* left_name;
  const char* right_name;
  Field left, right;
};

// The left/right fields a flip swaps: images and maps (C×H×W) first, then intrinsics (3×3).
inline const std::vector<Pair>& map_pairs() {
  static const std::vector<Pair> p = {
      {"gated_left", "gated_right", &S::gated_left, &S::gated_right},
      {"passive_left", "passive_right", &S::passive_left, &S::passive_right},
      {"ambient_left", "ambient_right", &S::ambient_left, &S::ambient_right},
      {"rccb_left", "rccb_right", &S::rccb_left, &S::rccb_right},
      {"image_left", "image_right", &S::image_left, &S::image_right},
      {"depth_left", "depth_right", &S::depth_left, &S::depth_right},
      {"disparity_left", "disparity_right", &S::disparity_left, &S::disparity_right}};
  return p;
}
inline const std::vector<Pair>& intrinsics_pairs() {
  static const std::vector<Pair> p = {
      {"K_gated_left", "K_gated_right", &S::K_gated_left, &S::K_gated_right},
      {"K_rccb_left", "K_rccb_right", &S::K_rccb_left, &S::K_rccb_right}};
  return p;
}

inline void check_p(double p, const char* op) {
  check(p >= 0.0 && p <= 1.0, op, "probability p must be in [0, 1], got ", p);  // NaN fails too
}

inline void check_image(const Tensor<float>& t, const char* op, const char* what) {
  check(t.defined(), op, what, " is undefined");
  check(t.dim() == 3 && t.size(0) >= 1 && t.size(1) >= 1 && t.size(2) >= 1, op, what,
        " must be a non-empty C×H×W tensor (one sample, before collate), got ", t.shape());
}

inline void check_matrix(const Tensor<float>& t, int64_t n, const char* op, const char* what) {
  if (!t.defined()) return;
  check(t.dim() == 2 && t.size(0) == n && t.size(1) == n, op, what, " must be ", n, "x", n, " (one sample), got ",
        t.shape());
}

// Every defined image/map field of the sample is a non-empty C×H×W tensor; K's are 3×3, poses 4×4.
inline void check_sample(const S& s, const char* op) {
  data::for_each_field<float>([&](const char* name, Field m) {
    const Tensor<float>& t = s.*m;
    if (!t.defined()) return;
    const std::string n(name);
    if (n.rfind("K_", 0) == 0)
      check_matrix(t, 3, op, name);
    else if (n.rfind("T_", 0) == 0)
      check_matrix(t, 4, op, name);
    else if (n == "time_offset" || n == "ego_speed" || n == "night")
      check(t.numel() == 1, op, name, " must be a scalar, got ", t.shape());
    else
      check_image(t, op, name);
  });
}

inline Tensor<float> fresh(const Tensor<float>& t, const std::vector<float>& v) {
  return Tensor<float>::from_vector(t.shape(), v);
}

inline Tensor<float> mirror_w(const Tensor<float>& t) {
  if (!t.defined()) return t;
  NoGradGuard ng;
  return flip(t.detach(), {-1});
}

// The intrinsics of the mirrored image of a camera whose images are W wide: u' = W − 1 − u.
inline Tensor<float> mirror_K(const Tensor<float>& K, int64_t W) {
  if (!K.defined()) return K;
  std::vector<float> k = K.to_vector();
  k[1] = -k[1];
  k[2] = float(double(W - 1) - double(k[2]));
  return fresh(K, k);
}

using M4 = std::array<double, 16>;
inline M4 to_m4(const Tensor<float>& T) {
  const std::vector<float> v = T.to_vector();
  M4 m{};
  for (size_t i = 0; i < 16; ++i) m[i] = double(v[i]);
  return m;
}
inline Tensor<float> from_m4(const M4& m) {
  std::vector<float> v(16);
  for (size_t i = 0; i < 16; ++i) v[i] = float(m[i]);
  return Tensor<float>::from_vector({4, 4}, v);
}
inline M4 mul(const M4& a, const M4& b) {
  M4 c{};
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) {
      double acc = 0;
      for (int k = 0; k < 4; ++k) acc += a[size_t(i * 4 + k)] * b[size_t(k * 4 + j)];
      c[size_t(i * 4 + j)] = acc;
    }
  return c;
}
// The inverse of a rigid transform [R t; 0 1]: [Rᵀ −Rᵀt; 0 1].
inline M4 rigid_inverse(const M4& a) {
  M4 r{};
  for (int i = 0; i < 3; ++i) {
    double t = 0;
    for (int j = 0; j < 3; ++j) {
      r[size_t(i * 4 + j)] = a[size_t(j * 4 + i)];
      t -= a[size_t(j * 4 + i)] * a[size_t(j * 4 + 3)];
    }
    r[size_t(i * 4 + 3)] = t;
  }
  r[15] = 1;
  return r;
}
// M·a·M with M = diag(−1, 1, 1, 1): the transform between the mirrored frames (x -> −x).
inline M4 mirror_conj(M4 a) {
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j)
      if ((i == 0) != (j == 0)) a[size_t(i * 4 + j)] = -a[size_t(i * 4 + j)];
  return a;
}

// The width of the gated camera's grid (the first gated-grid image or map defined), 0 if none.
inline int64_t gated_grid_width(const S& s) {
  for (Field m : {&S::gated_left, &S::gated_right, &S::passive_left, &S::passive_right, &S::ambient_left,
                  &S::ambient_right, &S::depth_left, &S::depth_right})
    if ((s.*m).defined()) return (s.*m).size(2);
  return 0;
}

// Why the sample cannot be mirrored and swapped, or nullptr when it can (shapes already checked).
inline const char* flip_blocker(const S& s) {
  for (const Pair& p : map_pairs())
    if ((s.*p.left).defined() != (s.*p.right).defined()) return "a field is defined for one view only";
  for (const Pair& p : intrinsics_pairs())
    if ((s.*p.left).defined() != (s.*p.right).defined()) return "an intrinsics matrix is defined for one view only";
  if (!s.image_left.defined() && !s.gated_left.defined()) return "it has neither an image pair nor a gated pair";
  if (!s.disparity_left.defined() && !s.depth_left.defined())
    return "it has no disparity or depth ground truth of both views";
  if (s.K_gated_left.defined() && gated_grid_width(s) == 0)
    return "K_gated_* is defined but no gated image or depth map gives the width to mirror it about";
  if (s.K_rccb_left.defined() && !s.rccb_left.defined())
    return "K_rccb_* is defined but no RCCB image gives the width to mirror it about";
  if ((s.T_gl_cl.defined() || s.T_gl_cr.defined()) && !(s.T_gl_gr.defined() && s.T_gl_cl.defined() && s.T_gl_cr.defined()))
    return "the RCCB poses need T_gl_gr, T_gl_cl and T_gl_cr all defined";
  return nullptr;
}

// The two views of a swapped field must have one shape (a malformed sample otherwise).
inline void check_pairs(const S& s, const char* op) {
  for (const Pair& p : map_pairs()) {
    const Tensor<float>&l = s.*p.left, &r = s.*p.right;
    if (l.defined() && r.defined() && l.shape() != r.shape())
      fail(op, p.left_name, " ", l.shape(), " and ", p.right_name, " ", r.shape(), " differ in shape");
  }
}

inline Tensor<float> as_batch(const Tensor<float>& t) {
  return reshape(t.detached_contiguous(), {1, t.size(0), t.size(1), t.size(2)});
}
inline Tensor<float> as_sample(const Tensor<float>& t) {
  return reshape(t.contiguous(), {t.size(1), t.size(2), t.size(3)});
}

inline int64_t scaled_size(int64_t n, double s) { return std::max<int64_t>(1, int64_t(std::llround(double(n) * s))); }

constexpr float kMaskKeep = 1.f - 1e-4f;

inline Tensor<float> resize_image(const Tensor<float>& t, int64_t h, int64_t w, InterpMode mode) {
  NoGradGuard ng;
  return as_sample(interpolate(as_batch(t), Int2(h, w), mode, false));
}

// A ground-truth map with 0 = no value, resampled bilinearly over its valid (> 0, finite) pixels: in inverse
// (depth) or as is (disparity, × value_scale), normalised by the valid taps' weight; 0 where invalid taps weigh
// more than 1e-4 in all.
inline Tensor<float> resize_masked(const Tensor<float>& t, int64_t h, int64_t w, bool inverse, double value_scale) {
  NoGradGuard ng;
  std::vector<float> v = t.to_vector(), m(v.size());
  for (size_t i = 0; i < v.size(); ++i) {
    const bool ok = v[i] > 0 && std::isfinite(v[i]);
    m[i] = ok ? 1.f : 0.f;
    v[i] = ok ? (inverse ? 1.f / v[i] : v[i]) : 0.f;
  }
  const Int2 size(h, w);
  const std::vector<float> V =
      interpolate(as_batch(fresh(t, v)), size, InterpMode::Bilinear, false).to_vector();
  const std::vector<float> Mk =
      interpolate(as_batch(fresh(t, m)), size, InterpMode::Bilinear, false).to_vector();
  std::vector<float> out(V.size());
  for (size_t i = 0; i < V.size(); ++i) {
    if (!(Mk[i] >= kMaskKeep) || !(V[i] > 0)) {
      out[i] = 0.f;
      continue;
    }
    const double val = double(V[i]) / double(Mk[i]);
    out[i] = float(inverse ? 1.0 / val : val * value_scale);
  }
  return Tensor<float>::from_vector({t.size(0), h, w}, out);
}

inline Tensor<float> resize_mask(const Tensor<float>& t, int64_t h, int64_t w) {
  std::vector<float> v = resize_image(t, h, w, InterpMode::Bilinear).to_vector();
  for (float& x : v) x = x >= kMaskKeep ? 1.f : 0.f;
  return Tensor<float>::from_vector({t.size(0), h, w}, v);
}

// K of a camera whose images went from W×H to W'×H' (effective scales sx, sy; half-pixel convention).
inline Tensor<float> scale_K(const Tensor<float>& K, double sx, double sy) {
  if (!K.defined()) return K;
  std::vector<float> k = K.to_vector();
  k[0] = float(double(k[0]) * sx);
  k[1] = float(double(k[1]) * sx);
  k[2] = float((double(k[2]) + 0.5) * sx - 0.5);
  k[3] = float(double(k[3]) * sy);
  k[4] = float(double(k[4]) * sy);
  k[5] = float((double(k[5]) + 0.5) * sy - 0.5);
  return fresh(K, k);
}

}  // namespace detail::aug

// ---- 1. random swap with horizontal mirror ----------------------------------------------------------------------

// Whether flip_swap could flip this sample (see the file comment); throws on malformed fields.
inline bool can_flip_swap(const data::Sample<float>& s) {
  detail::aug::check_sample(s, "can_flip_swap");
  detail::aug::check_pairs(s, "can_flip_swap");
  return detail::aug::flip_blocker(s) == nullptr;
}

// Undefines the fields that exist for the left view only (lidar_sparse, lidar_dense, lidar_sparse_valid,
// lidar_dense_valid, semantic): what a flip drops; call it on every sample of a run with the flip on.
inline void drop_left_only_fields(data::Sample<float>& s) {
  s.lidar_sparse = s.lidar_dense = s.lidar_sparse_valid = s.lidar_dense_valid = s.semantic = Tensor<float>();
}

// The deterministic part of flip_swap: mirrors both views horizontally and swaps them, with the ground truth and
// the calibration. Throws (naming mirror_swap) when the sample cannot be flipped.
inline void mirror_swap(data::Sample<float>& s) {
  namespace a = detail::aug;
  const char* op = "mirror_swap";
  a::check_sample(s, op);
  a::check_pairs(s, op);
  const char* why = a::flip_blocker(s);
  check(why == nullptr, op, "cannot mirror and swap this sample: ", why ? why : "");
  const int64_t Wg = a::gated_grid_width(s);
  const int64_t Wc = s.rccb_left.defined() ? s.rccb_left.size(2) : 0;
  for (const a::Pair& p : a::map_pairs()) {
    Tensor<float> l = a::mirror_w(s.*p.right), r = a::mirror_w(s.*p.left);
    s.*p.left = l;
    s.*p.right = r;
  }
  {
    Tensor<float> l = a::mirror_K(s.K_gated_right, Wg), r = a::mirror_K(s.K_gated_left, Wg);
    s.K_gated_left = l, s.K_gated_right = r;
    l = a::mirror_K(s.K_rccb_right, Wc), r = a::mirror_K(s.K_rccb_left, Wc);
    s.K_rccb_left = l, s.K_rccb_right = r;
  }
  if (s.T_gl_gr.defined()) {
    const a::M4 inv = a::rigid_inverse(a::to_m4(s.T_gl_gr));
    if (s.T_gl_cl.defined()) {
      const Tensor<float> cl = a::from_m4(a::mirror_conj(a::mul(inv, a::to_m4(s.T_gl_cr))));
      const Tensor<float> cr = a::from_m4(a::mirror_conj(a::mul(inv, a::to_m4(s.T_gl_cl))));
      s.T_gl_cl = cl, s.T_gl_cr = cr;
    }
    s.T_gl_gr = a::from_m4(a::mirror_conj(inv));
  }
  if (s.disparity_valid.defined())
    s.disparity_valid = s.disparity_left.defined() ? data::detail::positive_mask(s.disparity_left) : Tensor<float>();
  drop_left_only_fields(s);
}

// With probability p (one uniform u drawn from g, flip iff u < p), mirror_swap(s) if the sample can be flipped
// (can_flip_swap); returns whether it flipped. Throws (naming flip_swap) on p outside [0, 1] or malformed fields.
inline bool flip_swap(data::Sample<float>& s, Generator& g, double p = 0.5) {
  const char* op = "flip_swap";
  detail::aug::check_p(p, op);
  detail::aug::check_sample(s, op);
  detail::aug::check_pairs(s, op);
  const double u = g.uniform();
  if (!(u < p) || detail::aug::flip_blocker(s) != nullptr) return false;
  mirror_swap(s);
  return true;
}

// ---- 3. imperfect rectification of the right image ----------------------------------------------------------------

// img (C×H×W) rotated by angle_deg about (cx, cy) (pixel coordinates, positive = cv2.getRotationMatrix2D's sense)
// and then shifted down by dy px: out(x, y) = img(A⁻¹((x, y) − (0, dy) − c) + c), one bilinear resampling.
inline Tensor<float> rotate_shift(const Tensor<float>& img, double angle_deg, double cx, double cy, double dy,
                                  PaddingMode pad = PaddingMode::Zeros) {
  const char* op = "rotate_shift";
  detail::aug::check_image(img, op, "the image");
  check(std::isfinite(angle_deg) && std::isfinite(cx) && std::isfinite(cy) && std::isfinite(dy), op,
        "angle, centre and shift must be finite, got ", angle_deg, ", (", cx, ", ", cy, "), ", dy, " for image ",
        img.shape());
  const int64_t H = img.size(1), W = img.size(2);
  const double th = angle_deg * 3.14159265358979323846 / 180.0, ca = std::cos(th), sa = std::sin(th);
  std::vector<float> grid(size_t(H * W * 2));
  for (int64_t y = 0; y < H; ++y)
    for (int64_t x = 0; x < W; ++x) {
      const double qx = double(x) - cx, qy = double(y) - dy - cy;
      const double sx = ca * qx - sa * qy + cx, sy = sa * qx + ca * qy + cy;
      grid[size_t((y * W + x) * 2)] = float((2.0 * sx + 1.0) / double(W) - 1.0);
      grid[size_t((y * W + x) * 2 + 1)] = float((2.0 * sy + 1.0) / double(H) - 1.0);
    }
  NoGradGuard ng;
  const Tensor<float> gr = Tensor<float>::from_vector({1, H, W, 2}, grid);
  return detail::aug::as_sample(grid_sample(detail::aug::as_batch(img), gr, SampleMode::Bilinear, pad, false));
}

// With probability p: right = rotate_shift(right, U(−max_deg, max_deg), centre U([0, W) × [0, H)),
// U(−max_shift, max_shift)). Draws 5 uniforms; returns whether it changed the image.
inline bool right_rectification_jitter(Tensor<float>& right, Generator& g, double p = 0.5, double max_deg = 0.1,
                                       double max_shift = 2.0, PaddingMode pad = PaddingMode::Zeros) {
  const char* op = "right_rectification_jitter";
  detail::aug::check_p(p, op);
  detail::aug::check_image(right, op, "the right image");
  check(std::isfinite(max_deg) && max_deg >= 0 && std::isfinite(max_shift) && max_shift >= 0, op,
        "max_deg and max_shift must be finite and >= 0, got ", max_deg, " and ", max_shift, " (image ",
        right.shape(), ")");
  double u[5];
  for (double& x : u) x = g.uniform();
  if (!(u[0] < p)) return false;
  const int64_t H = right.size(1), W = right.size(2);
  right = rotate_shift(right, max_deg * (2 * u[1] - 1), u[2] * double(W), u[3] * double(H), max_shift * (2 * u[4] - 1),
                       pad);
  return true;
}

// ---- 4. random rescale ------------------------------------------------------------------------------------------

// Every C×H×W field resized to max(1, round(H·scale)) × max(1, round(W·scale)) (RCCB images that are r× the gated
// grid to r× the new one), the intrinsics and disparity values with the effective scales (file comment).
inline void rescale_sample(data::Sample<float>& s, double scale) {
  namespace a = detail::aug;
  using S = data::Sample<float>;
  const char* op = "rescale_sample";
  check(std::isfinite(scale) && scale > 0, op, "scale must be finite and > 0, got ", scale);
  a::check_sample(s, op);
  // The gated grid (K_gated's) and the RCCB grid (K_rccb's).
  const Tensor<float>* gref = nullptr;
  for (a::Field m : {&S::gated_left, &S::gated_right, &S::passive_left, &S::passive_right, &S::ambient_left,
                     &S::ambient_right, &S::depth_left, &S::depth_right, &S::lidar_sparse, &S::lidar_dense,
                     &S::lidar_sparse_valid, &S::lidar_dense_valid, &S::semantic})
    if (!gref && (s.*m).defined()) gref = &(s.*m);
  const Tensor<float>* cref = s.rccb_left.defined() ? &s.rccb_left : s.rccb_right.defined() ? &s.rccb_right : nullptr;
  check(gref || !(s.K_gated_left.defined() || s.K_gated_right.defined()), op,
        "K_gated_* is defined but no gated image or map gives the grid to scale it with");
  check(gref || cref || !(s.K_rccb_left.defined() || s.K_rccb_right.defined()), op,
        "K_rccb_* is defined but no image gives the grid to scale it with");
  int64_t gH = 0, gW = 0, gH2 = 0, gW2 = 0;
  if (gref) gH = gref->size(1), gW = gref->size(2), gH2 = a::scaled_size(gH, scale), gW2 = a::scaled_size(gW, scale);
  auto target = [&](const Tensor<float>& t, bool rccb, int64_t& h, int64_t& w) {
    const int64_t H = t.size(1), W = t.size(2);
    if (rccb && gref && H % gH == 0 && W % gW == 0 && H / gH == W / gW) {
      h = H / gH * gH2, w = W / gW * gW2;
    } else {
      h = a::scaled_size(H, scale), w = a::scaled_size(W, scale);
    }
  };
  double csx = 0, csy = 0;  // the RCCB grid's effective scales
  auto image = [&](a::Field m, bool rccb) {
    Tensor<float>& t = s.*m;
    if (!t.defined()) return;
    int64_t h, w;
    target(t, rccb, h, w);
    if (rccb) csx = double(w) / double(t.size(2)), csy = double(h) / double(t.size(1));
    t = a::resize_image(t, h, w, InterpMode::Bilinear);
  };
  for (a::Field m : {&S::gated_left, &S::gated_right, &S::passive_left, &S::passive_right, &S::ambient_left,
                     &S::ambient_right, &S::image_left, &S::image_right})
    image(m, false);
  image(&S::rccb_left, true);
  image(&S::rccb_right, true);
  auto masked = [&](a::Field m, bool inverse) {
    Tensor<float>& t = s.*m;
    if (!t.defined()) return;
    int64_t h, w;
    target(t, false, h, w);
    t = a::resize_masked(t, h, w, inverse, inverse ? 1.0 : double(w) / double(t.size(2)));
  };
  masked(&S::depth_left, true);
  masked(&S::depth_right, true);
  masked(&S::disparity_left, false);
  masked(&S::disparity_right, false);
  if (s.disparity_valid.defined()) {
    int64_t h, w;
    target(s.disparity_valid, false, h, w);
    s.disparity_valid = a::resize_mask(s.disparity_valid, h, w);
  }
  for (a::Field m : {&S::lidar_sparse, &S::lidar_dense, &S::lidar_sparse_valid, &S::lidar_dense_valid, &S::semantic}) {
    Tensor<float>& t = s.*m;
    if (!t.defined()) continue;
    int64_t h, w;
    target(t, false, h, w);
    t = a::resize_image(t, h, w, InterpMode::Nearest);
  }
  const double gsx = gref ? double(gW2) / double(gW) : 0, gsy = gref ? double(gH2) / double(gH) : 0;
  s.K_gated_left = a::scale_K(s.K_gated_left, gsx, gsy);
  s.K_gated_right = a::scale_K(s.K_gated_right, gsx, gsy);
  if (!cref) csx = gsx, csy = gsy;
  s.K_rccb_left = a::scale_K(s.K_rccb_left, csx, csy);
  s.K_rccb_right = a::scale_K(s.K_rccb_right, csx, csy);
}

// rescale_sample(s, lo + (hi − lo)·u) with one uniform u from g; returns the scale drawn. Throws (naming
// random_rescale) unless 0 < lo <= hi, both finite.
inline double random_rescale(data::Sample<float>& s, Generator& g, double lo = 0.6, double hi = 1.0) {
  const char* op = "random_rescale";
  check(std::isfinite(lo) && std::isfinite(hi) && lo > 0 && lo <= hi, op,
        "needs finite 0 < lo <= hi, got lo = ", lo, ", hi = ", hi);
  detail::aug::check_sample(s, op);
  const double scale = lo + (hi - lo) * g.uniform();
  rescale_sample(s, scale);
  return scale;
}

// ---- 6. occlusion of the right image ----------------------------------------------------------------------------

// img (C×H×W) with the rows [y0, y1) × columns [x0, x1) set to img's per-channel mean (over the whole image, taken
// before the fill); a new tensor, everything outside the rectangle copied bitwise.
inline Tensor<float> fill_rect_mean(const Tensor<float>& img, int64_t y0, int64_t x0, int64_t y1, int64_t x1) {
  const char* op = "fill_rect_mean";
  detail::aug::check_image(img, op, "the image");
  const int64_t C = img.size(0), H = img.size(1), W = img.size(2);
  check(0 <= y0 && y0 <= y1 && y1 <= H && 0 <= x0 && x0 <= x1 && x1 <= W, op, "rectangle rows [", y0, ", ", y1,
        ") × columns [", x0, ", ", x1, ") is not inside the image ", img.shape());
  std::vector<float> v = img.to_vector();
  for (int64_t c = 0; c < C; ++c) {
    float* p = v.data() + c * H * W;
    double sum = 0;
    for (int64_t i = 0; i < H * W; ++i) sum += double(p[i]);
    const float mean = float(sum / double(H * W));
    for (int64_t y = y0; y < y1; ++y)
      for (int64_t x = x0; x < x1; ++x) p[y * W + x] = mean;
  }
  return Tensor<float>::from_vector(img.shape(), v);
}

struct HalfSizeRange {
  int64_t lo = 50, hi = 100;  // half-sizes drawn from [lo, hi)
};

// CREStereo's half-size range [50, 100) for its 384×512 crops, scaled to an H×W image by r = min(H/384, W/512):
// lo = max(1, round(50·r)), hi = max(lo + 1, round(100·r)) (r = 1 gives [50, 100); a 64×128 crop [8, 17)).
inline HalfSizeRange occlusion_half_range(int64_t H, int64_t W) {
  check(H >= 1 && W >= 1, "occlusion_half_range", "the image must be non-empty, got ", H, "x", W);
  const double r = std::min(double(H) / 384.0, double(W) / 512.0);
  HalfSizeRange h;
  h.lo = std::max<int64_t>(1, int64_t(std::llround(50.0 * r)));
  h.hi = std::max<int64_t>(h.lo + 1, int64_t(std::llround(100.0 * r)));
  return h;
}

// With probability p: right = fill_rect_mean over one rectangle with half-sizes h_y, h_x in [half_lo, half_hi)
// and a centre where it fits (file comment). Draws 5 uniforms; returns whether it changed the image. Throws (naming
// occlude_right) on p outside [0, 1], half_lo < 1 or half_hi <= half_lo, or a malformed image.
inline bool occlude_right(Tensor<float>& right, Generator& g, double p = 0.5, int64_t half_lo = 50,
                          int64_t half_hi = 100) {
  const char* op = "occlude_right";
  detail::aug::check_p(p, op);
  detail::aug::check_image(right, op, "the right image");
  check(half_lo >= 1 && half_hi > half_lo, op, "needs 1 <= half_lo < half_hi, got [", half_lo, ", ", half_hi,
        ") for image ", right.shape());
  double u[5];
  for (double& x : u) x = g.uniform();
  if (!(u[0] < p)) return false;
  auto pick = [](double v, int64_t n) { return std::min<int64_t>(n - 1, int64_t(std::floor(v * double(n)))); };
  const int64_t hy = half_lo + pick(u[1], half_hi - half_lo), hx = half_lo + pick(u[2], half_hi - half_lo);
  // The centre: uniform over the integers in [min(h, S − h), max(h, S − h)], the rectangle clipped to the image.
  auto rect = [&](double v, int64_t h, int64_t S, int64_t& a, int64_t& b) {
    const int64_t lo = std::min(h, S - h), hi = std::max(h, S - h);
    const int64_t c = lo + pick(v, hi - lo + 1);
    a = std::max<int64_t>(0, c - h), b = std::min<int64_t>(S, c + h);
  };
  int64_t y0, y1, x0, x1;
  rect(u[3], hy, right.size(1), y0, y1);
  rect(u[4], hx, right.size(2), x0, x1);
  right = fill_rect_mean(right, y0, x0, y1, x1);
  return true;
}

// The right image CREStereo reads (crestereo_pair): image_right when the sample has image_left, else gated_right.
inline Tensor<float>& crestereo_right_image(data::Sample<float>& s) {
  return s.image_left.defined() ? s.image_right : s.gated_right;
}

}  // namespace gatedrccb::train
