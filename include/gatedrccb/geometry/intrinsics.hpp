#pragma once
// Pinhole intrinsics and the plumb-bob (Brown–Conrady) distortion of ROS CameraInfo calibrations
// (docs/GATED.md, "Calibration files": K (9), D = (k1, k2, p1, p2, k3), R (9), P (12)).
// Pixel convention everywhere in geometry/: pixel centres at integer coordinates, u = column, v = row, so a pixel
// covers [u - 0.5, u + 0.5]. Resizing an image by s (interpolate with align_corners = false, or area resizing) maps
// u to (u + 0.5) s - 0.5, hence fx' = s fx, cx' = (cx + 0.5) s - 0.5; cropping shifts (cx, cy) by the crop offset.
// (Some training code just multiplies cx by s; the difference is (s - 1)/2 px.)
// Distortion acts on normalised coordinates (x, y) = (X/Z, Y/Z):
//   r² = x² + y², radial = 1 + k1 r² + k2 r⁴ + k3 r⁶,
//   x_d = x radial + 2 p1 x y + p2 (r² + 2x²),  y_d = y radial + p1 (r² + 2y²) + 2 p2 x y.
// Undistortion inverts it by Newton's method (converges to 1e-14 in a few steps for real lenses).
// These are for reading calibrations and building rectification grids: plain doubles, not differentiable.
#include <array>
#include <cmath>
#include <vector>

#include "../core/tensor.hpp"

namespace gatedrccb {
namespace geometry {

struct Intrinsics {
  double fx = 1, fy = 1, cx = 0, cy = 0;
  int64_t width = 0, height = 0;  // the image size these belong to (0 when unknown)

  Intrinsics() = default;
  Intrinsics(double fx_, double fy_, double cx_, double cy_, int64_t width_ = 0, int64_t height_ = 0)
      : fx(fx_), fy(fy_), cx(cx_), cy(cy_), width(width_), height(height_) {}

  // From a row-major 3×3 K (ROS CameraInfo "K", or the left 3×3 of "P"); skew must be 0.
  static Intrinsics from_K(const std::vector<double>& K, int64_t width = 0, int64_t height = 0) {
    if (K.size() != 9 && K.size() != 12)
      fail("Intrinsics::from_K", "expected 9 (K) or 12 (P) values, got ", K.size());
    const size_t c = K.size() == 12 ? 4 : 3;  // row length
    if (K[1] != 0 || K[c] != 0 || K[2 * c] != 0 || K[2 * c + 1] != 0 || K[2 * c + 2] != 1)
      fail("Intrinsics::from_K", "not a zero-skew pinhole matrix: [", K[0], ",", K[1], ",", K[2], "; ", K[c], ",",
           K[c + 1], ",", K[c + 2], "; ", K[2 * c], ",", K[2 * c + 1], ",", K[2 * c + 2], "]");
    if (!(K[0] > 0) || !(K[c + 1] > 0)) fail("Intrinsics::from_K", "focal lengths must be positive, got ", K[0], ", ", K[c + 1]);
    return Intrinsics(K[0], K[c + 1], K[2], K[c + 2], width, height);
  }

  std::array<double, 9> K() const { return {fx, 0, cx, 0, fy, cy, 0, 0, 1}; }
  std::array<double, 9> K_inv() const { return {1 / fx, 0, -cx / fx, 0, 1 / fy, -cy / fy, 0, 0, 1}; }

  // n copies of K as an n×3×3 tensor (warp_grid's K_dst / K_src).
  template <class T>
  Tensor<T> matrix(int64_t n = 1) const {
    check(n >= 1, "Intrinsics::matrix", "n must be >= 1, got ", n);
    Tensor<T> out = Tensor<T>::empty({n, 3, 3});
    const auto k = K();
    for (int64_t i = 0; i < n; ++i)
      for (int j = 0; j < 9; ++j) out.data()[i * 9 + j] = T(k[size_t(j)]);
    return out;
  }

  // For the image resized by (sx, sy) (pixel-centre convention above); the size is rounded.
  Intrinsics scaled(double sx, double sy) const {
    if (!(sx > 0) || !(sy > 0)) fail("Intrinsics::scaled", "scale factors must be positive, got ", sx, ", ", sy);
    return Intrinsics(fx * sx, fy * sy, (cx + 0.5) * sx - 0.5, (cy + 0.5) * sy - 0.5, int64_t(std::lround(double(width) * sx)),
                      int64_t(std::lround(double(height) * sy)));
  }
  // For the image resized to new_width × new_height (needs width and height).
  Intrinsics resized(int64_t new_width, int64_t new_height) const {
    if (width <= 0 || height <= 0)
      fail("Intrinsics::resized", "the original image size is unknown (width ", width, ", height ", height, ")");
    if (new_width <= 0 || new_height <= 0)
      fail("Intrinsics::resized", "new size must be positive, got ", new_width, "×", new_height);
    Intrinsics r = scaled(double(new_width) / double(width), double(new_height) / double(height));
    r.width = new_width;
    r.height = new_height;
    return r;
  }
  // For the crop whose top-left pixel is (left, top) of this image, of size w × h.
  Intrinsics cropped(int64_t left, int64_t top, int64_t w, int64_t h) const {
    if (w <= 0 || h <= 0) fail("Intrinsics::cropped", "crop size must be positive, got ", w, "×", h);
    if (width > 0 && height > 0 && (left < 0 || top < 0 || left + w > width || top + h > height))
      fail("Intrinsics::cropped", "crop ", w, "×", h, " at (", left, ", ", top, ") exceeds the image ", width, "×", height);
    return Intrinsics(fx, fy, cx - double(left), cy - double(top), w, h);
  }

  // Pixel of a camera-frame point, and the camera-frame point of a pixel at depth z.
  std::array<double, 2> project(double X, double Y, double Z) const { return {fx * X / Z + cx, fy * Y / Z + cy}; }
  std::array<double, 3> backproject(double u, double v, double z) const {
    return {(u - cx) / fx * z, (v - cy) / fy * z, z};
  }
};

// Plumb-bob distortion (ROS "plumb_bob", OpenCV's 5-parameter model).
struct Distortion {
  double k1 = 0, k2 = 0, p1 = 0, p2 = 0, k3 = 0;

  // ROS CameraInfo "D": up to 5 values (k1, k2, p1, p2, k3), missing ones 0; longer lists must end in zeros.
  static Distortion from_vector(const std::vector<double>& D) {
    for (size_t i = 5; i < D.size(); ++i)
      if (D[i] != 0) fail("Distortion::from_vector", "only the 5 plumb_bob coefficients are supported, got ", D.size(), " with D[", i, "] = ", D[i]);
    Distortion d;
    double* f[5] = {&d.k1, &d.k2, &d.p1, &d.p2, &d.k3};
    for (size_t i = 0; i < std::min<size_t>(5, D.size()); ++i) *f[i] = D[i];
    return d;
  }
  bool is_zero() const { return k1 == 0 && k2 == 0 && p1 == 0 && p2 == 0 && k3 == 0; }

  // Distorted normalised coordinates of undistorted ones.
  std::array<double, 2> distort(double x, double y) const {
    const double r2 = x * x + y * y;
    const double radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3));
    return {x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x), y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y};
  }

  // Undistorted normalised coordinates of distorted ones (Newton; throws when it does not converge, e.g. far
  // outside the lens's valid field).
  std::array<double, 2> undistort(double xd, double yd) const {
    double x = xd, y = yd;
    for (int it = 0; it < 50; ++it) {
      const double r2 = x * x + y * y;
      const double radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3));
      const double dr = k1 + r2 * (2 * k2 + 3 * k3 * r2);  // d radial / d r²
      const auto f = distort(x, y);
      const double ex = f[0] - xd, ey = f[1] - yd;
      if (std::abs(ex) + std::abs(ey) < 1e-15 * (1 + std::abs(xd) + std::abs(yd))) return {x, y};
      const double a = radial + 2 * x * x * dr + 2 * p1 * y + 6 * p2 * x;
      const double b = 2 * x * y * dr + 2 * p1 * x + 2 * p2 * y;
      const double d = radial + 2 * y * y * dr + 6 * p1 * y + 2 * p2 * x;
      const double det = a * d - b * b;
      if (!(std::abs(det) > 1e-12)) break;
      x -= (d * ex - b * ey) / det;
      y -= (a * ey - b * ex) / det;
    }
    const auto f = distort(x, y);
    if (std::abs(f[0] - xd) + std::abs(f[1] - yd) < 1e-10 * (1 + std::abs(xd) + std::abs(yd))) return {x, y};
    fail("Distortion::undistort", "no convergence at normalised (", xd, ", ", yd, ") with k1=", k1, " k2=", k2, " p1=", p1,
         " p2=", p2, " k3=", k3);
  }
};

namespace detail {
template <class T>
void check_pixel_list(const Tensor<T>& p, const char* op) {
  if (!p.defined() || p.dim() != 2 || p.size(1) != 2) fail(op, "pixels must be M×2 (u, v), got ", p.defined() ? p.shape() : Shape{});
}
}  // namespace detail

// Pixels (M×2, u then v) of undistorted points -> where they appear in the distorted (raw) image.
template <class T>
Tensor<T> distort_points(const Tensor<T>& pixels, const Intrinsics& K, const Distortion& D) {
  detail::check_pixel_list(pixels, "distort_points");
  Tensor<T> c = pixels.detached_contiguous();
  Tensor<T> out = Tensor<T>::empty(c.shape());
  for (int64_t i = 0; i < c.size(0); ++i) {
    const auto d = D.distort((double(c.data()[2 * i]) - K.cx) / K.fx, (double(c.data()[2 * i + 1]) - K.cy) / K.fy);
    out.data()[2 * i] = T(d[0] * K.fx + K.cx);
    out.data()[2 * i + 1] = T(d[1] * K.fy + K.cy);
  }
  return out;
}

// Pixels (M×2) of the distorted (raw) image -> undistorted pixels, expressed with K_new (K itself by default).
template <class T>
Tensor<T> undistort_points(const Tensor<T>& pixels, const Intrinsics& K, const Distortion& D, const Intrinsics& K_new) {
  detail::check_pixel_list(pixels, "undistort_points");
  Tensor<T> c = pixels.detached_contiguous();
  Tensor<T> out = Tensor<T>::empty(c.shape());
  for (int64_t i = 0; i < c.size(0); ++i) {
    const auto u = D.undistort((double(c.data()[2 * i]) - K.cx) / K.fx, (double(c.data()[2 * i + 1]) - K.cy) / K.fy);
    out.data()[2 * i] = T(u[0] * K_new.fx + K_new.cx);
    out.data()[2 * i + 1] = T(u[1] * K_new.fy + K_new.cy);
  }
  return out;
}
template <class T>
Tensor<T> undistort_points(const Tensor<T>& pixels, const Intrinsics& K, const Distortion& D) {
  return undistort_points(pixels, K, D, K);
}

// The grid_sample grid (1×H×W×2, H×W = out_size {h, w}) that rectifies and undistorts a raw image of raw_size:
// output pixel p -> ray K_new⁻¹ p̃ in the rectified frame -> Rᵀ ray in the raw camera frame (R is CameraInfo's
// rectification rotation, row-major; identity when empty) -> distorted -> K. As OpenCV's initUndistortRectifyMap.
template <class T>
Tensor<T> rectification_grid(const Intrinsics& K, const Distortion& D, const std::vector<double>& R, const Intrinsics& K_new,
                             Int2 out_size, Int2 raw_size, bool align_corners) {
  if (!R.empty() && R.size() != 9) fail("rectification_grid", "R must have 9 values (or none), got ", R.size());
  if (out_size.h < 1 || out_size.w < 1 || raw_size.h < 1 || raw_size.w < 1)
    fail("rectification_grid", "sizes must be positive, got out ", out_size.h, "×", out_size.w, " raw ", raw_size.h, "×", raw_size.w);
  const std::array<double, 9> I = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  const double* r = R.empty() ? I.data() : R.data();
  auto affine = [align_corners](int64_t n, double& a, double& b) {
    a = align_corners ? (n > 1 ? 2.0 / double(n - 1) : 0.0) : 2.0 / double(n);
    b = align_corners ? (n > 1 ? -1.0 : 0.0) : 1.0 / double(n) - 1.0;
  };
  double ax, bx, ay, by;
  affine(raw_size.w, ax, bx);
  affine(raw_size.h, ay, by);
  Tensor<T> out = Tensor<T>::empty({1, out_size.h, out_size.w, 2});
  T* o = out.data();
  parallel_for(0, out_size.h, 8, [&](int64_t v0, int64_t v1) {
    for (int64_t v = v0; v < v1; ++v)
      for (int64_t u = 0; u < out_size.w; ++u) {
        const double x = (double(u) - K_new.cx) / K_new.fx, y = (double(v) - K_new.cy) / K_new.fy;
        // Rᵀ (x, y, 1)
        const double X = r[0] * x + r[3] * y + r[6], Y = r[1] * x + r[4] * y + r[7], Z = r[2] * x + r[5] * y + r[8];
        const auto d = D.distort(X / Z, Y / Z);
        const double pu = d[0] * K.fx + K.cx, pv = d[1] * K.fy + K.cy;
        o[(v * out_size.w + u) * 2] = T(ax * pu + bx);
        o[(v * out_size.w + u) * 2 + 1] = T(ay * pv + by);
      }
  });
  return out;
}

}  // namespace geometry
}  // namespace gatedrccb
