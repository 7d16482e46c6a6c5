#pragma once
// The loss of one Gated-RCCB training micro-batch (docs/TRAINING.md, "What one step predicts"):
//   gated_rccb_loss(model, batch, run, gating, multimodal) -> GatedRCCBLoss {total, terms}
// L = c1·L_reproj + c2·L_recon + c3·L_lidar (docs/NETWORK.md, "Losses in the library"), for the target gated-left
// only (the one view a forward predicts; other targets are refused by the trainer). With s the target grid's
// scale over the gated image (3 with full_resolution) and z_g the predicted depth brought to the gated grid by an
// s×s area mean (as inference does):
//   L_lidar   lidar_sequence_loss over every intermediate disparity on the target grid, against f_t·b_g / z_lidar
//             of the accumulated (lidar_dense) or sparse LiDAR by losses.lidar, nearest-upsampled s× (each LiDAR
//             pixel covers its s×s target pixels), masked by its validity and the crop's;
//   L_recon   reconstruction_loss(albedo, ambient, z_g, the measured slices, the short passive capture, the
//             dataset's GatingConfig, crop mask) on the gated grid (with the albedo head and c2 > 0);
//   L_reproj  within the gated pair: gated-right's slices warped into gated-left with z_g and T = T_gl_gr⁻¹ (for
//             modalities with the gated pair); across: RCCB-left's clear channel warped into gated-left with
//             T = T_gl_cl⁻¹ = X⁻¹ (the nominal calibration, not the PoseNet's refinement), compared with the short
//             passive gated capture (one channel each: the two sensors see different spectra, the clear channel
//             and the passive NIR capture are the closest pair), for the cross-spectral modalities. The depth
//             consistency term needs a second predicted view and is not computed.
// Every term compares TrainBatch::clean (un-jittered) images; the network reads TrainBatch::input.
//
// cs_training: the uni-modal step of the paper's cross-spectral training runs the network with the CSM and PCW off,
// GatedRCCBStereo::forward(inputs, /*unimodal=*/true): the target pair alone, no RCCB features. The CSM's parameters
// get no gradient in such a step (the optimizer skips them: gradients are reset to none before each step). Only
// stereo-rccb-gated has a uni-modal form (rccb-gated has no target pair; the other modalities are uni-modal), and
// the trainer predicts the gated-left target: unimodal_supported() says so.
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "../core/error.hpp"
#include "../core/tensor.hpp"
#include "../geometry/se3.hpp"
#include "../imaging/gating.hpp"
#include "../losses/gated_reconstruction.hpp"
#include "../losses/lidar_loss.hpp"
#include "../losses/reprojection.hpp"
#include "../models/gated_rccb.hpp"
#include "../ops/arithmetic.hpp"
#include "../ops/interpolate.hpp"
#include "../ops/pool.hpp"
#include "../ops/shape_ops.hpp"
#include "model_inputs.hpp"
#include "run_config.hpp"
#include "train_data.hpp"

namespace gatedrccb::train {

// A loss and its named terms (scalars, for logging), in a fixed order per model.
struct StepLoss {
  Tensor<float> total;
  std::vector<std::pair<std::string, double>> terms;
};

// The names of gated_rccb_loss's terms, in order.
inline std::vector<std::string> gated_rccb_term_names() {
  return {"loss", "reproj", "reproj_gated", "reproj_cross", "recon", "recon_slices", "recon_ambient", "lidar"};
}

inline bool unimodal_supported(const models::GatedRCCBConfig& c) {
  return c.modality == models::Modality::StereoRccbGated && c.target == models::Camera::GatedLeft;
}

namespace detail {

// Ground-truth disparity f_n·b_n / z (0 where z <= 0) of depth N×1×H×W with per-sample focal f (N×3×3 K) and
// baseline (N values); no gradient.
inline Tensor<float> gt_disparity(const Tensor<float>& depth, const Tensor<float>& K, const Tensor<float>& baseline) {
  const Tensor<float> z = depth.contiguous(), k = K.contiguous(), b = baseline.contiguous();
  const int64_t N = z.size(0), per = z.numel() / N;
  Tensor<float> out = Tensor<float>::empty(z.shape());
  for (int64_t n = 0; n < N; ++n) {
    const double f = k.data()[(k.size(0) == 1 ? 0 : n) * 9], bb = b.data()[b.numel() == 1 ? 0 : n];
    for (int64_t i = 0; i < per; ++i) {
      const double v = z.data()[n * per + i];
      out.data()[n * per + i] = v > 0 ? float(f * bb / v) : 0.f;
    }
  }
  return out;
}

inline Tensor<float> channel4(const Tensor<float>& x, int64_t c) { return narrow(x, 1, c, 1).contiguous(); }

}  // namespace detail

inline StepLoss gated_rccb_loss(models::GatedRCCBStereo<float>& model, const TrainBatch& b, const RunConfig& run,
                                const imaging::GatingConfig& gating, bool multimodal) {
  const char* op = "gated_rccb_loss";
  const models::GatedRCCBConfig& mc = run.model.gated_rccb;
  check(mc.target == models::Camera::GatedLeft, op, "the trainer predicts the target gated-left only; target ",
        models::to_string(mc.target), " is not supported yet");
  const LossConfig& lc = run.losses;
  const int64_t s = mc.scale();
  const data::Sample<float>& c = b.clean;
  const models::GatedRCCBInputs<float> in = gated_rccb_inputs(b.input, model.config);
  const models::GatedRCCBOutput<float> out = model.forward(in, !multimodal && unimodal_supported(model.config));
  const Tensor<float>& valid = b.valid;  // N×1×h×w, gated grid
  const int64_t h = valid.size(2), w = valid.size(3);
  const Tensor<float> z_g = s > 1 ? avg_pool2d(out.depth, Int2{s, s}) : out.depth;
  check(z_g.size(2) == h && z_g.size(3) == w, op, "the predicted depth on the gated grid ", z_g.shape(),
        " does not match the crop ", valid.shape());
  const Tensor<float> slices_l = narrow(c.gated_left, 1, 0, 3).contiguous();

  Tensor<float> zero = Tensor<float>::scalar(0.f);
  Tensor<float> lidar = zero, recon = zero, recon_sl = zero, recon_amb = zero, rep_g = zero, rep_c = zero;
  if (lc.c3 > 0) {
    const bool dense = lc.lidar == LidarKind::Accumulated;
    const Tensor<float>& z = dense ? c.lidar_dense : c.lidar_sparse;
    const Tensor<float>& zv = dense ? c.lidar_dense_valid : c.lidar_sparse_valid;
    check(z.defined() && zv.defined(), op, "losses.lidar = ", to_string(lc.lidar), " needs the sample's ",
          dense ? "lidar_dense" : "lidar_sparse", ", which the dataset does not have");
    Tensor<float> gt = detail::gt_disparity(z, out.K_target, in.baseline_gated);
    Tensor<float> mask = zv * valid;
    if (s > 1) {
      gt = interpolate(gt, Int2{h * s, w * s}, InterpMode::Nearest, false);
      mask = interpolate(mask, Int2{h * s, w * s}, InterpMode::Nearest, false);
    }
    lidar = losses::lidar_sequence_loss(out.disparities, gt, mask, lc.lidar_gamma);
  }
  if (lc.c2 > 0) {
    check(out.albedo.defined(), op, "losses.c2 > 0 needs the albedo head");
    const auto r = losses::reconstruction_loss_terms(out.albedo, out.ambient, z_g, slices_l,
                                                     detail::channel4(c.passive_left, 0), gating, valid);
    recon = r.total, recon_sl = r.slices, recon_amb = r.ambient;
  }
  if (lc.c1 > 0) {
    const bool gated_pair = mc.modality == models::Modality::StereoRccbGated ||
                            mc.modality == models::Modality::StereoGated;
    if (gated_pair)
      rep_g = losses::reprojection_loss(slices_l, narrow(c.gated_right, 1, 0, 3).contiguous(), z_g, in.K_gated,
                                        c.K_gated_right.defined() ? c.K_gated_right : in.K_gated,
                                        geometry::inverse(c.T_gl_gr.contiguous()), valid);
    if (mc.cross_spectral())
      rep_c = losses::reprojection_loss(detail::channel4(c.passive_left, 0), detail::channel4(c.rccb_left, 1), z_g,
                                        in.K_gated, c.K_rccb_left, geometry::inverse(c.T_gl_cl.contiguous()), valid);
  }
  const Tensor<float> reproj = rep_g + rep_c;
  StepLoss L;
  L.total = reproj * float(lc.c1) + recon * float(lc.c2) + lidar * float(lc.c3);
  auto v = [](const Tensor<float>& t) { return double(t.detach().item()); };
  L.terms = {{"loss", v(L.total)},    {"reproj", v(reproj)},         {"reproj_gated", v(rep_g)},
             {"reproj_cross", v(rep_c)}, {"recon", v(recon)},        {"recon_slices", v(recon_sl)},
             {"recon_ambient", v(recon_amb)}, {"lidar", v(lidar)}};
  return L;
}

}  // namespace gatedrccb::train
