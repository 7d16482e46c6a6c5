#pragma once
// SSIM and the photometric distance L_p of the paper's §4.3 (docs/NETWORK.md, "Losses"), composed from existing ops
// (pad, avg_pool2d, elementwise, reductions), so every gradient is the ops' own:
//   ssim(a, b)              N×C×H×W -> N×C×H×W, the SSIM map of Monodepth2's `SSIM` module before its
//                           (1 − ·)/2: μ, σ², σ_ab from 3×3 box windows (avg_pool2d, stride 1) on inputs
//                           reflection-padded by 1 pixel, C1 = 0.01², C2 = 0.03² (intensities in [0, 1]),
//                           SSIM = (2 μ_a μ_b + C1)(2 σ_ab + C2) / ((μ_a² + μ_b² + C1)(σ_a² + σ_b² + C2)),
//                           σ_a² = E[a²] − μ_a², σ_ab = E[ab] − μ_a μ_b (the biased window moments, as there).
//   photometric(a, b)       N×C×H×W -> N×1×H×W, L_p = 0.85·clamp((1 − SSIM)/2, 0, 1) + 0.15·|a − b| computed per
//                           channel and then averaged over the channels (Monodepth2's compute_reprojection_loss:
//                           ssim(...).mean(1) and abs(...).mean(1)). The clamp is Monodepth2's / Gated2Gated's: the
//                           window variances are differences of means and may round below 0.
//   photometric_loss(a, b, mask = {})  the scalar masked mean of photometric(a, b) (masked_mean below).
//   masked_mean(x N×1×H×W, mask N×1×H×W or undefined)  Σ mask·x / Σ mask over all N·H·W pixels (pooled over the
//                           batch, so every valid pixel weighs the same whichever image it is in); mask undefined:
//                           the plain mean. The mask is a constant (detached, no gradient), soft weights >= 0 are
//                           allowed. An all-zero mask gives exactly 0 — Σ 0·x, divided by 1 — whose gradient is
//                           defined and 0 (not 0/0 = NaN).
// SSIM(x, x) = 1 exactly (numerator and denominator are then the same floating-point expression), so
// L_p(x, x) = 0 exactly. Inputs must be at least 2×2 (reflection padding by 1). A non-finite input throws, naming
// the loss and the tensor: a NaN here would otherwise reach the optimizer.
#include <cmath>
#include <string>

#include "../core/autograd.hpp"
#include "../ops/arithmetic.hpp"
#include "../ops/pad.hpp"
#include "../ops/pool.hpp"
#include "../ops/reduce.hpp"
#include "../ops/unary.hpp"

namespace gatedrccb {
namespace losses {

inline constexpr double kSSIM_C1 = 0.01 * 0.01;
inline constexpr double kSSIM_C2 = 0.03 * 0.03;
inline constexpr double kPhotometricAlpha = 0.85;  // weight of the SSIM term; 1 − α weighs |a − b|

namespace detail {

inline Shape shape_or_empty(bool defined, const Shape& s) { return defined ? s : Shape{}; }

template <class T>
void check_finite(const Tensor<T>& x, const char* op, const char* what) {
  check(autograd::all_finite(x), op, what, " ", x.shape(), " holds non-finite values");
}

// depth N×1×H×W, finite.
template <class T>
void check_depth(const Tensor<T>& z, const char* op, const char* what) {
  check(z.defined() && z.dim() == 4 && z.size(1) == 1, op, what, " ", shape_or_empty(z.defined(), z.shape()),
        " must be N×1×H×W");
  check_finite(z, op, what);
}

template <class T>
void check_term(const Tensor<T>& term, const char* op, const char* what) {
  check(std::isfinite(double(term.detach().item())), op, "the ", what, " term is non-finite (", double(term.detach().item()),
        ") although every input is finite");
}

// a and b: defined, N×C×H×W, equal shapes, H, W >= 2, finite.
template <class T>
void check_image_pair(const Tensor<T>& a, const Tensor<T>& b, const char* op, const char* na, const char* nb) {
  check(a.defined() && a.dim() == 4, op, na, " ", shape_or_empty(a.defined(), a.shape()), " must be N×C×H×W");
  check(b.defined() && b.shape() == a.shape(), op, nb, " ", shape_or_empty(b.defined(), b.shape()),
        " must have the shape of ", na, " ", a.shape());
  check(a.size(2) >= 2 && a.size(3) >= 2, op, na, " ", a.shape(), " must be at least 2×2 (3×3 windows, reflection padding)");
  check_finite(a, op, na);
  check_finite(b, op, nb);
}

// mask: undefined, or N×1×H×W with finite values >= 0.
template <class T>
void check_mask(const Tensor<T>& mask, int64_t N, int64_t H, int64_t W, const char* op, const char* what) {
  if (!mask.defined()) return;
  check(mask.shape() == Shape{N, 1, H, W}, op, what, " ", mask.shape(), " must be N×1×H×W = ", Shape{N, 1, H, W});
  const Tensor<T> c = mask.detached_contiguous();
  for (int64_t i = 0; i < c.numel(); ++i)
    check(std::isfinite(double(c.data()[i])) && c.data()[i] >= T(0), op, what, " ", mask.shape(),
          " holds a non-finite or negative value at element ", i);
}

// The product of two optional masks (undefined = all ones); the result is detached.
template <class T>
Tensor<T> mask_product(const Tensor<T>& a, const Tensor<T>& b) {
  if (!a.defined()) return b.defined() ? b.detach() : Tensor<T>();
  if (!b.defined()) return a.detach();
  NoGradGuard ng;
  return a.detach() * b.detach();
}

template <class T>
Tensor<T> box3(const Tensor<T>& x) {
  return avg_pool2d(x, Int2{3, 3}, Int2{1, 1});
}

// The SSIM map without checks (callers check).
template <class T>
Tensor<T> ssim_map(const Tensor<T>& a, const Tensor<T>& b) {
  const Tensor<T> x = pad(a, {1, 1, 1, 1}, PadMode::Reflect), y = pad(b, {1, 1, 1, 1}, PadMode::Reflect);
  const Tensor<T> mx = box3(x), my = box3(y);
  const Tensor<T> mxx = mx * mx, myy = my * my, mxy = mx * my;
  const Tensor<T> sx = box3(x * x) - mxx, sy = box3(y * y) - myy, sxy = box3(x * y) - mxy;
  const Tensor<T> num = (T(2) * mxy + T(kSSIM_C1)) * (T(2) * sxy + T(kSSIM_C2));
  const Tensor<T> den = (mxx + myy + T(kSSIM_C1)) * (sx + sy + T(kSSIM_C2));
  return num / den;
}

template <class T>
Tensor<T> photometric_map(const Tensor<T>& a, const Tensor<T>& b) {
  const Tensor<T> dssim = clamp((T(1) - ssim_map(a, b)) * T(0.5), T(0), T(1));
  const Tensor<T> per_channel = T(kPhotometricAlpha) * dssim + T(1 - kPhotometricAlpha) * abs(a - b);
  return mean(per_channel, 1, /*keepdim=*/true);
}

// Σ mask·x / Σ mask (mask detached; 0 when the mask sums to 0), or mean(x) without a mask. No checks.
template <class T>
Tensor<T> masked_mean_unchecked(const Tensor<T>& x, const Tensor<T>& mask) {
  if (!mask.defined()) return mean(x);
  const Tensor<T> m = mask.detach();
  const Tensor<T> mc = m.detached_contiguous();
  double total = 0;
  for (int64_t i = 0; i < mc.numel(); ++i) total += double(mc.data()[i]);
  const Tensor<T> s = sum(x * m);
  return total > 0 ? s * T(1.0 / total) : s;
}

}  // namespace detail

// The SSIM map of a and b (N×C×H×W each, H, W >= 2), N×C×H×W.
template <class T>
Tensor<T> ssim(const Tensor<T>& a, const Tensor<T>& b) {
  detail::check_image_pair(a, b, "ssim", "a", "b");
  return detail::ssim_map(a, b);
}

// L_p per pixel, averaged over the channels: N×C×H×W -> N×1×H×W.
template <class T>
Tensor<T> photometric(const Tensor<T>& a, const Tensor<T>& b) {
  detail::check_image_pair(a, b, "photometric", "a", "b");
  return detail::photometric_map(a, b);
}

// Σ mask·x / Σ mask over all pixels of x N×1×H×W (mask N×1×H×W, >= 0, detached; an all-zero mask gives 0 with a
// zero gradient); mask undefined: mean(x).
template <class T>
Tensor<T> masked_mean(const Tensor<T>& x, const Tensor<T>& mask = {}) {
  const char* op = "masked_mean";
  check(x.defined() && x.dim() == 4 && x.size(1) == 1, op, "x ", detail::shape_or_empty(x.defined(), x.shape()),
        " must be N×1×H×W");
  detail::check_mask(mask, x.size(0), x.size(2), x.size(3), op, "mask");
  return detail::masked_mean_unchecked(x, mask);
}

// The scalar photometric loss: masked_mean(photometric(a, b), mask).
template <class T>
Tensor<T> photometric_loss(const Tensor<T>& a, const Tensor<T>& b, const Tensor<T>& mask = {}) {
  const char* op = "photometric_loss";
  detail::check_image_pair(a, b, op, "a", "b");
  detail::check_mask(mask, a.size(0), a.size(2), a.size(3), op, "mask");
  return detail::masked_mean_unchecked(detail::photometric_map(a, b), mask);
}

}  // namespace losses
}  // namespace gatedrccb
