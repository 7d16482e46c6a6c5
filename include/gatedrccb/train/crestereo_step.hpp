#pragma once
// The loss of one CREStereo training micro-batch (docs/TRAINING.md):
//   crestereo_pair(sample) -> {left, right} N×3×H×W, 0..255 as the network reads them: image_left/right (RGB in
//     [0, 1], reordered to BGR) when the samples have them (plain stereo data), otherwise the gated pair's three
//     active slices as the three channels (this project's layout, whose ground truth lives in gated-left);
//   crestereo_disparity(sample) -> {disparity, valid} N×1×H×W: disparity_left / disparity_valid when present,
//     otherwise f·b / z of depth_left with f = K_gated_left's f_x and b = T_gl_gr's x translation (0 where z = 0);
//   crestereo_loss(model, batch, run) = c3 · sequence_loss(every prediction of a training forward with model.iters
//     iterations, the disparity, valid ⊙ crop mask ⊙ [0 < d < max_disparity], sequence_gamma).
// Network inputs come from TrainBatch::input (jittered), the ground truth from TrainBatch::clean.
#include <string>
#include <utility>
#include <vector>

#include "../core/error.hpp"
#include "../losses/sequence_loss.hpp"
#include "../models/crestereo.hpp"
#include "../ops/arithmetic.hpp"
#include "../ops/shape_ops.hpp"
#include "gated_rccb_step.hpp"
#include "train_data.hpp"

namespace gatedrccb::train {

inline std::vector<std::string> crestereo_term_names() { return {"loss", "sequence"}; }

inline std::pair<Tensor<float>, Tensor<float>> crestereo_pair(const data::Sample<float>& s) {
  const char* op = "crestereo_pair";
  if (s.image_left.defined()) {
    check(s.image_right.defined(), op, "the samples have image_left but no image_right");
    auto bgr = [](const Tensor<float>& x) {
      return cat({narrow(x, 1, 2, 1), narrow(x, 1, 1, 1), narrow(x, 1, 0, 1)}, 1) * 255.f;
    };
    return {bgr(s.image_left).detach(), bgr(s.image_right).detach()};
  }
  check(s.gated_left.defined() && s.gated_right.defined(), op, "the samples have neither an image pair nor a gated pair");
  return {(narrow(s.gated_left, 1, 0, 3) * 255.f).contiguous().detach(),
          (narrow(s.gated_right, 1, 0, 3) * 255.f).contiguous().detach()};
}

inline std::pair<Tensor<float>, Tensor<float>> crestereo_disparity(const data::Sample<float>& s) {
  const char* op = "crestereo_disparity";
  if (s.disparity_left.defined())
    return {s.disparity_left, s.disparity_valid.defined() ? s.disparity_valid : Tensor<float>::ones(s.disparity_left.shape())};
  check(s.depth_left.defined() && s.K_gated_left.defined() && s.T_gl_gr.defined(), op,
        "the samples need disparity_left, or depth_left with K_gated_left and T_gl_gr (calib.json)");
  const Tensor<float> T = s.T_gl_gr.contiguous();
  const int64_t N = T.size(0);
  Tensor<float> b = Tensor<float>::empty({N});
  for (int64_t n = 0; n < N; ++n) {
    b.data()[n] = T.data()[n * 16 + 3];
    check(b.data()[n] > 0, op, "T_gl_gr of sample ", n, " translates by x = ", b.data()[n], ": expected a positive baseline");
  }
  Tensor<float> d = detail::gt_disparity(s.depth_left, s.K_gated_left, b);
  std::vector<float> v = d.to_vector();
  for (float& x : v) x = x > 0 ? 1.f : 0.f;
  return {d, Tensor<float>::from_vector(d.shape(), v)};
}

inline StepLoss crestereo_loss(models::CREStereo<float>& model, const TrainBatch& b, const RunConfig& run) {
  const auto [left, right] = crestereo_pair(b.input);
  auto [d, valid] = crestereo_disparity(b.clean);
  std::vector<float> v = (valid * b.valid).contiguous().to_vector();
  const std::vector<float> dv = d.contiguous().to_vector();
  for (size_t i = 0; i < v.size(); ++i)
    if (!(dv[i] > 0 && dv[i] < run.losses.max_disparity)) v[i] = 0.f;
  const Tensor<float> mask = Tensor<float>::from_vector(d.shape(), v);
  const std::vector<Tensor<float>> preds = model.forward(left, right, run.model.iters);
  const Tensor<float> seq = losses::sequence_loss(preds, d, mask, run.losses.sequence_gamma);
  StepLoss L;
  L.total = seq * float(run.losses.c3);
  L.terms = {{"loss", double(L.total.detach().item())}, {"sequence", double(seq.detach().item())}};
  return L;
}

}  // namespace gatedrccb::train
