#pragma once
// CREStereo's L1 sequence loss (docs/CRESTEREO.md "Loss"): with n predictions p_0..p_{n−1} (all levels of a
// training-mode forward, in order) and the ground truth g = [disparity, 0],
//   L = Σ_i γ^(n−1−i) · mean(valid ⊙ |p_i − g|),
// the mean over all N·2·H·W elements (not over the valid pixels), valid a soft N×1×H×W weight broadcast over both
// channels (undefined: all ones), γ = 0.8 as the released training code (the paper states 0.9). Every prediction
// must have the ground truth's size. Non-finite ground truth or weights are an error naming the tensor; a
// non-finite prediction is an error naming its index (the loss would otherwise carry NaN into the optimizer).
#include <cmath>
#include <string>
#include <vector>

#include "../core/autograd.hpp"
#include "../ops/arithmetic.hpp"
#include "../ops/reduce.hpp"
#include "../ops/shape_ops.hpp"
#include "../ops/unary.hpp"

namespace gatedrccb {
namespace losses {

// disparity: N×1×H×W (or N×2×H×W, whose second channel is the vertical target); valid: N×1×H×W or undefined.
template <class T>
Tensor<T> sequence_loss(const std::vector<Tensor<T>>& predictions, const Tensor<T>& disparity,
                        const Tensor<T>& valid = {}, double gamma = 0.8) {
  const char* op = "sequence_loss";
  check(!predictions.empty(), op, "no predictions");
  check(disparity.defined() && disparity.dim() == 4 && (disparity.size(1) == 1 || disparity.size(1) == 2), op,
        "disparity ", disparity.defined() ? disparity.shape() : Shape{}, " must be N×1×H×W or N×2×H×W");
  const int64_t N = disparity.size(0), H = disparity.size(2), W = disparity.size(3);
  check(gamma > 0 && std::isfinite(gamma), op, "gamma must be positive and finite, got ", gamma);
  check(autograd::all_finite(disparity), op, "disparity ", disparity.shape(), " holds non-finite values");
  if (valid.defined()) {
    check(valid.shape() == Shape{N, 1, H, W}, op, "valid ", valid.shape(), " must be N×1×H×W = ", Shape{N, 1, H, W});
    check(autograd::all_finite(valid), op, "valid ", valid.shape(), " holds non-finite values");
  }
  const Tensor<T> gt = disparity.size(1) == 2 ? disparity : cat({disparity, Tensor<T>::zeros({N, 1, H, W})}, 1);
  const int64_t n = int64_t(predictions.size());
  Tensor<T> loss;
  for (int64_t i = 0; i < n; ++i) {
    const Tensor<T>& p = predictions[size_t(i)];
    check(p.defined() && p.shape() == gt.shape(), op, "prediction ", i, " ", p.defined() ? p.shape() : Shape{},
          " must have the ground truth's shape ", gt.shape());
    check(autograd::all_finite(p), op, "prediction ", i, " of ", n, " holds non-finite values");
    Tensor<T> err = abs(p - gt);
    if (valid.defined()) err = valid * err;
    Tensor<T> term = mean(err) * T(std::pow(gamma, double(n - 1 - i)));
    loss = loss.defined() ? loss + term : term;
  }
  return loss;
}

}  // namespace losses
}  // namespace gatedrccb
