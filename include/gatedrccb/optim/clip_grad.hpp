#pragma once
// clip_grad_norm_(params, max_norm, norm_type = 2): torch.nn.utils.clip_grad_norm_ (PyTorch 1.13). The total norm
// is the norm of the vector of per-parameter gradient norms (= the norm of all gradients concatenated); every
// gradient is multiplied by min(1, max_norm / (total + 1e-6)) (PyTorch multiplies even when the factor is 1).
// Parameters without a gradient are skipped. Returns the total norm (before clipping). norm_type may be
// +infinity (max |g|). Sums are accumulated in double, serially in parameter and element order, so the result does
// not depend on the thread count.
#include <cmath>
#include <limits>
#include <vector>

#include "../core/autograd.hpp"
#include "../core/error.hpp"
#include "../core/tensor.hpp"

namespace gatedrccb::optim {

template <class T>
double clip_grad_norm_(const std::vector<Tensor<T>>& parameters, double max_norm, double norm_type = 2.0,
                       bool error_if_nonfinite = false) {
  check(norm_type > 0, "clip_grad_norm_", "norm_type must be positive, got ", norm_type);
  NoGradGuard ng;
  std::vector<Tensor<T>> grads;
  for (auto& p : parameters)
    if (p.defined() && p.grad().defined()) grads.push_back(p.grad());
  if (grads.empty()) return 0.0;
  const bool inf_norm = std::isinf(norm_type);
  double total = 0;
  for (auto& g : grads) {
    const T* d = g.data();
    double acc = 0;
    for (int64_t i = 0; i < g.numel(); ++i) {
      const double a = std::abs(double(d[i]));
      if (inf_norm)
        acc = (a > acc || std::isnan(a)) ? a : acc;
      else if (norm_type == 2.0)
        acc += a * a;
      else
        acc += std::pow(a, norm_type);
    }
    if (inf_norm)
      total = (acc > total || std::isnan(acc)) ? acc : total;
    else
      total += acc;  // the norm of the per-parameter norms equals the norm of everything: sum the powers
  }
  if (!inf_norm) total = norm_type == 2.0 ? std::sqrt(total) : std::pow(total, 1.0 / norm_type);
  if (error_if_nonfinite && !std::isfinite(total))
    fail("clip_grad_norm_", "the total norm of order ", norm_type, " of the gradients is non-finite (", total,
         "), so it cannot be clipped");
  const double raw = max_norm / (total + 1e-6);
  const double coef = raw > 1.0 ? 1.0 : raw;  // NaN stays NaN, as torch.clamp(max=1) keeps it
  const T c = T(coef);
  for (auto& g : grads) {
    T* d = g.data();
    parallel_for(0, g.numel(), 65536, [&](int64_t a, int64_t b) {
      for (int64_t i = a; i < b; ++i) d[i] *= c;
    });
    g.bump_version();
  }
  return total;
}

}  // namespace gatedrccb::optim
