#pragma once
// Parameter initialisers as torch.nn.init, writing in place into a tensor's data (no graph). Every draw comes from
// a Generator (the default one when none is passed), so initialisation is reproducible from a seed.
//   kaiming_uniform_(w, a): U(-b, b), b = gain·sqrt(3 / fan_in), gain = sqrt(2 / (1 + a²)); with a = sqrt(5)
//   (PyTorch's default for Conv2d and Linear weights) b = 1 / sqrt(fan_in).
//   xavier_uniform_(w, gain = 1): U(-b, b), b = gain·sqrt(6 / (fan_in + fan_out)).
//   kaiming_normal_(w, a, fan_out): N(0, std²), std = gain / sqrt(fan), fan = fan_out or fan_in (CREStereo's encoder
//   uses fan_out with ReLU's gain sqrt(2)).
//   trunc_normal_(w, mean = 0, std = 1, a = -2, b = 2): N(mean, std²) truncated to [a, b] (absolute bounds, as
//   torch.nn.init.trunc_normal_ and timm: with std = 0.02 the default bounds ±2 truncate nothing). Drawn as PyTorch
//   does, by the inverse CDF: u uniform in [Φ(α), Φ(β)), α = (a − mean)/std, β = (b − mean)/std, value
//   mean + std·Φ⁻¹(u), clamped to [a, b]. Φ⁻¹ in double (Acklam's rational approximation refined by one Halley
//   step on erfc, ~1e-15 relative), so the value stream differs from torch's bits but not in distribution.
// fan_in = size(1)·receptive field, fan_out = size(0)·receptive field, receptive field = product of dims from 2 on.
// Each write bumps the tensor's version, so a graph that saved the old values refuses to backward through them.
#include <algorithm>
#include <cmath>
#include <utility>
#include <vector>

#include "../core/tensor.hpp"

namespace gatedrccb {
namespace nn {
namespace init {

template <class T>
std::pair<int64_t, int64_t> calculate_fan_in_and_fan_out(const Tensor<T>& w) {
  if (w.dim() < 2)
    fail("calculate_fan_in_and_fan_out", "fan in and fan out can not be computed for a tensor of shape ", w.shape(),
         " (fewer than 2 dims)");
  int64_t rf = 1;
  for (int64_t d = 2; d < w.dim(); ++d) rf *= w.size(d);
  return {w.size(1) * rf, w.size(0) * rf};
}

template <class T>
Tensor<T>& uniform_(Tensor<T>& t, double lo, double hi, Generator& gen = default_generator()) {
  gen.fill_uniform<T>(t.data(), t.numel(), T(lo), T(hi));
  t.bump_version();
  return t;
}
template <class T>
Tensor<T>& normal_(Tensor<T>& t, double mean = 0, double std = 1, Generator& gen = default_generator()) {
  gen.fill_normal<T>(t.data(), t.numel(), T(mean), T(std));
  t.bump_version();
  return t;
}
template <class T>
Tensor<T>& constant_(Tensor<T>& t, double v) {
  std::fill_n(t.data(), t.numel(), T(v));
  t.bump_version();
  return t;
}
template <class T>
Tensor<T>& zeros_(Tensor<T>& t) {
  return constant_(t, 0.0);
}
template <class T>
Tensor<T>& ones_(Tensor<T>& t) {
  return constant_(t, 1.0);
}

template <class T>
Tensor<T>& kaiming_uniform_(Tensor<T>& w, double a = 0, Generator& gen = default_generator()) {
  const int64_t fan_in = calculate_fan_in_and_fan_out(w).first;
  if (fan_in == 0) return w;  // PyTorch warns and leaves a zero-element tensor alone
  const double gain = std::sqrt(2.0 / (1.0 + a * a));
  const double bound = gain * std::sqrt(3.0 / double(fan_in));
  return uniform_(w, -bound, bound, gen);
}

template <class T>
Tensor<T>& xavier_uniform_(Tensor<T>& w, double gain = 1, Generator& gen = default_generator()) {
  const auto f = calculate_fan_in_and_fan_out(w);
  const double bound = gain * std::sqrt(6.0 / double(f.first + f.second));
  return uniform_(w, -bound, bound, gen);
}

template <class T>
Tensor<T>& kaiming_normal_(Tensor<T>& w, double a = 0, bool fan_out = false, Generator& gen = default_generator()) {
  const auto f = calculate_fan_in_and_fan_out(w);
  const int64_t fan = fan_out ? f.second : f.first;
  if (fan == 0) return w;
  const double gain = std::sqrt(2.0 / (1.0 + a * a));
  return normal_(w, 0.0, gain / std::sqrt(double(fan)), gen);
}

namespace detail {
// Φ⁻¹(p) for p in (0, 1); −inf / +inf at 0 / 1.
inline double norm_ppf(double p) {
  if (!(p > 0)) return -HUGE_VAL;
  if (!(p < 1)) return HUGE_VAL;
  static const double a[] = {-3.969683028665376e+01, 2.209460984245205e+02, -2.759285104469687e+02,
                             1.383577518672690e+02,  -3.066479806614716e+01, 2.506628277459239e+00};
  static const double b[] = {-5.447609879822406e+01, 1.615858368580409e+02, -1.556989798598866e+02,
                             6.680131188771972e+01,  -1.328068155288572e+01};
  static const double c[] = {-7.784894002430293e-03, -3.223964580411365e-01, -2.400758277161838e+00,
                             -2.549732539343734e+00, 4.374664141464968e+00,  2.938163982698783e+00};
  static const double d[] = {7.784695709041462e-03, 3.224671290700398e-01, 2.445134137142996e+00,
                             3.754408661907416e+00};
  const double lo = 0.02425, hi = 1 - lo;
  double x;
  if (p < lo) {
    const double q = std::sqrt(-2 * std::log(p));
    x = (((((c[0] * q + c[1]) * q + c[2]) * q + c[3]) * q + c[4]) * q + c[5]) /
        ((((d[0] * q + d[1]) * q + d[2]) * q + d[3]) * q + 1);
  } else if (p <= hi) {
    const double q = p - 0.5, r = q * q;
    x = (((((a[0] * r + a[1]) * r + a[2]) * r + a[3]) * r + a[4]) * r + a[5]) * q /
        (((((b[0] * r + b[1]) * r + b[2]) * r + b[3]) * r + b[4]) * r + 1);
  } else {
    const double q = std::sqrt(-2 * std::log1p(-p));
    x = -(((((c[0] * q + c[1]) * q + c[2]) * q + c[3]) * q + c[4]) * q + c[5]) /
        ((((d[0] * q + d[1]) * q + d[2]) * q + d[3]) * q + 1);
  }
  // One Halley step: e = Φ(x) − p, u = e·sqrt(2π)·exp(x²/2).
  const double e = 0.5 * std::erfc(-x / std::sqrt(2.0)) - p;
  const double u = e * 2.5066282746310002 * std::exp(x * x / 2);  // sqrt(2π)
  return x - u / (1 + x * u / 2);
}
inline double norm_cdf(double x) { return 0.5 * std::erfc(-x / std::sqrt(2.0)); }
}  // namespace detail

template <class T>
Tensor<T>& trunc_normal_(Tensor<T>& t, double mean = 0, double std = 1, double a = -2, double b = 2,
                         Generator& gen = default_generator()) {
  if (!(std > 0) || !(a < b) || !std::isfinite(mean))
    fail("trunc_normal_", "needs std > 0, a < b and a finite mean, got mean=", mean, ", std=", std, ", a=", a,
         ", b=", b, " (tensor ", t.shape(), ")");
  const double lo = detail::norm_cdf((a - mean) / std), hi = detail::norm_cdf((b - mean) / std);
  std::vector<double> u(size_t(t.numel()));
  gen.fill_uniform<double>(u.data(), t.numel(), lo, hi);
  T* p = t.data();
  for (int64_t i = 0; i < t.numel(); ++i) {
    const double v = mean + std * detail::norm_ppf(u[size_t(i)]);
    p[i] = T(std::min(std::max(v, a), b));
  }
  t.bump_version();
  return t;
}

// PyTorch's default for Conv2d / Linear: kaiming_uniform_(w, a = sqrt(5)) then, if there is a bias,
// U(-1/sqrt(fan_in), 1/sqrt(fan_in)) for it (weight drawn first).
template <class T>
void reset_conv_linear(Tensor<T>& w, Tensor<T>& b, Generator& gen) {
  kaiming_uniform_(w, std::sqrt(5.0), gen);
  if (b.defined()) {
    const int64_t fan_in = calculate_fan_in_and_fan_out(w).first;
    const double bound = fan_in > 0 ? 1.0 / std::sqrt(double(fan_in)) : 0.0;
    uniform_(b, -bound, bound, gen);
  }
}

}  // namespace init
}  // namespace nn
}  // namespace gatedrccb
