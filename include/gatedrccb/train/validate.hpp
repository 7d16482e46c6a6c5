#pragma once
// Validation during training (docs/TRAINING.md, "Validation"): every frame of the validation split, whole (no
// crop, no jitter), one eval-mode forward, the depth in gated-left at the ground truth's resolution, scored with the
// evaluation protocol (eval/metrics.hpp) against the LiDAR map of losses.lidar: accumulated on 0–220 m, sparse on
// 0–160 m (the paper's ranges); the mean over frames (eval's MetricsMean).
//   validate_gated_rccb(model, frames, run) / validate_crestereo(model, frames, run) -> ValidationResult
// Gated-RCCB: gated_rccb_infer_gated_left (area downsampling of the s× target). CREStereo: the pair of
// crestereo_pair padded to a multiple of 32 by edge replication, the disparity cropped back, z = f·b / max(d, 0.01);
// on plain stereo data (TrainFrames::plain_stereo) the disparity itself is scored against disparity_left (EPE,
// bad-1/2/3, D1-all; ValidationResult::disparity).
// The model is put back into training mode afterwards.
#include <string>

#include "../core/autograd.hpp"
#include "../eval/disparity_metrics.hpp"
#include "../eval/metrics.hpp"
#include "../models/crestereo.hpp"
#include "../models/gated_rccb_infer.hpp"
#include "../ops/pad.hpp"
#include "crestereo_step.hpp"
#include "model_inputs.hpp"
#include "run_config.hpp"
#include "train_data.hpp"

namespace gatedrccb::train {

struct ValidationResult {
  eval::Metrics metrics;  // means over the frames with ground truth
  std::string range;      // the range's name, e.g. "0-220m"
  int64_t frames = 0;     // frames scored
  // Plain stereo data (crestereo): the disparity metrics instead (EPE, bad-1/2/3, D1-all, eval/disparity_metrics.hpp).
  bool disparity = false;
  eval::DisparityMetrics disp;
};

namespace detail {
inline eval::EvalRange validation_range(const RunConfig& run) {
  return run.losses.lidar == LidarKind::Accumulated ? eval::range_accumulated_0_220() : eval::range_sparse_0_160();
}
inline const Tensor<float>& validation_gt(const data::Sample<float>& s, const RunConfig& run) {
  const Tensor<float>& g = run.losses.lidar == LidarKind::Accumulated ? s.lidar_dense : s.lidar_sparse;
  check(g.defined(), "validate", "frame ", s.ids.empty() ? std::string("?") : s.ids[0], " has no ",
        run.losses.lidar == LidarKind::Accumulated ? "lidar_dense" : "lidar_sparse", " ground truth");
  return g;
}
struct TrainModeRestore {
  nn::Module<float>& m;
  bool was;
  ~TrainModeRestore() { m.train(was); }
};
}  // namespace detail

inline ValidationResult validate_gated_rccb(models::GatedRCCBStereo<float>& model, const TrainFrames& frames,
                                            const RunConfig& run) {
  detail::TrainModeRestore restore{model, model.is_training()};
  model.eval();
  const eval::EvalRange range = detail::validation_range(run);
  eval::MetricsMean mean;
  ValidationResult r;
  r.range = range.name;
  for (int64_t i = 0; i < frames.size(); ++i) {
    const data::Sample<float> s = frames.get(i);
    const models::GatedRCCBInputs<float> in = gated_rccb_inputs(s, model.config);
    const Tensor<float>& gt = detail::validation_gt(s, run);
    const auto d = models::gated_rccb_infer_gated_left(model, in, Int2{gt.size(1), gt.size(2)});
    mean.add(eval::depth_metrics(reshape(narrow(d.depth, 0, 0, 1).contiguous(), {1, gt.size(1), gt.size(2)}), gt, range));
    ++r.frames;
  }
  r.metrics = mean.mean();
  return r;
}

inline ValidationResult validate_crestereo(models::CREStereo<float>& model, const TrainFrames& frames,
                                           const RunConfig& run) {
  detail::TrainModeRestore restore{model, model.is_training()};
  model.eval();
  NoGradGuard ng;
  const eval::EvalRange range = detail::validation_range(run);
  eval::MetricsMean mean;
  ValidationResult r;
  r.range = range.name;
  eval::DisparityMetricsMean dmean;
  r.disparity = frames.plain_stereo();
  if (r.disparity) r.range = "disparity";
  for (int64_t i = 0; i < frames.size(); ++i) {
    const data::Sample<float> s = data::collate(std::vector<data::Sample<float>>{frames.get(i)});
    auto [l, rt] = crestereo_pair(s);
    const int64_t H = l.size(2), W = l.size(3), m = run_crop_multiple;
    const int64_t ph = (m - H % m) % m, pw = (m - W % m) % m;
    if (ph || pw) {
      l = pad(l, {0, pw, 0, ph}, PadMode::Replicate);
      rt = pad(rt, {0, pw, 0, ph}, PadMode::Replicate);
    }
    const std::vector<Tensor<float>> p = model.forward(l, rt, run.model.iters);
    const Tensor<float> d = narrow(narrow(narrow(p.back(), 1, 0, 1), 2, 0, H), 3, 0, W).contiguous();
    if (r.disparity) {
      check(s.disparity_left.defined(), "validate", "frame ", s.ids.empty() ? std::string("?") : s.ids[0],
            " of the validation split has no disparity ground truth");
      dmean.add(eval::disparity_metrics(reshape(d, {1, H, W}), reshape(s.disparity_left, {1, H, W}),
                                        reshape(s.disparity_valid, {1, H, W})));
      ++r.frames;
      continue;
    }
    check(s.K_gated_left.defined() && s.T_gl_gr.defined(), "validate", "crestereo validation needs calib.json");
    const double f = s.K_gated_left.contiguous().data()[0], b = s.T_gl_gr.contiguous().data()[3];
    std::vector<float> z = d.to_vector();
    for (float& v : z) v = float(f * b / std::max(double(v), 0.01));
    const Tensor<float> pred = Tensor<float>::from_vector({1, H, W}, z);
    mean.add(eval::depth_metrics(pred, detail::validation_gt(frames.get(i), run), range));
    ++r.frames;
  }
  r.metrics = mean.mean();
  if (r.disparity) r.disp = dmean.mean();
  return r;
}

}  // namespace gatedrccb::train
