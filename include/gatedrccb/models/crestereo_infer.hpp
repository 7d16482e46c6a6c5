#pragma once
// Eval-mode CREStereo inference without a graph (docs/CRESTEREO.md "Inference"):
//   crestereo_infer(model, left, right, iters, passes): passes = 1 runs one forward at the input size; passes = 2 is
//   the official two-pass recipe: a half-size pair (bilinear, align_corners = true, (H/2, W/2)) runs the whole
//   cascade, then the full-size pair runs only the 1/4 level starting from that output (flow_init). `iters` counts
//   per pass. left/right N×3×H×W, 0..255 BGR, H and W multiples of 8 (so the half-size pass is a multiple of 4, the
//   network's own rule). Returns N×2×H×W; channel 0 is the disparity in pixels. The model's training flag is
//   restored afterwards, also when an error is thrown.
#include "../core/autograd.hpp"
#include "../ops/interpolate.hpp"
#include "crestereo.hpp"

namespace gatedrccb {
namespace models {

template <class T>
Tensor<T> crestereo_infer(CREStereo<T>& model, const Tensor<T>& left, const Tensor<T>& right, int64_t iters = 20,
                          int64_t passes = 2) {
  const char* op = "crestereo_infer";
  check(passes == 1 || passes == 2, op, "passes must be 1 or 2, got ", passes);
  check(left.defined() && left.dim() == 4, op, "left ", left.defined() ? left.shape() : Shape{}, " must be N×3×H×W");
  check(left.size(2) % 8 == 0 && left.size(3) % 8 == 0, op, "left ", left.shape(),
        ": H and W must be multiples of 8 (pad the images and crop the output back)");
  struct ModeRestore {
    CREStereo<T>& m;
    bool was;
    ~ModeRestore() { m.train(was); }
  } restore{model, model.is_training()};
  model.eval();
  NoGradGuard no_grad;
  if (passes == 1) return model.forward(left, right, iters)[0];
  const Int2 half{left.size(2) / 2, left.size(3) / 2};
  Tensor<T> coarse = model.forward(interpolate(left, half, InterpMode::Bilinear, true),
                                   interpolate(right, half, InterpMode::Bilinear, true), iters)[0];
  return model.forward(left, right, iters, coarse)[0];
}

}  // namespace models
}  // namespace gatedrccb
