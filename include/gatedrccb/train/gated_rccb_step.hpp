#pragma once
// The loss of one Gated-RCCB training micro-batch (docs/TRAINING.md, "What one step predicts"):
//   gated_rccb_loss(model, batch, run, gating, views, unimodal) -> StepLoss {total, terms}
//   gated_rccb_loss(model, batch, run, gating, multimodal): a multi-modal step's views (step_views: losses.views,
//     or the model's target), or a uni-modal step of the target
// L = c1·L_reproj + c2·L_recon + c3·L_lidar (docs/NETWORK.md, "Losses in the library"). Each view t of `views` is one
// forward, GatedRCCBStereo::forward(inputs, unimodal, t), and gets the terms below; each term is the mean over the
// views it applies to, and every ordered pair of predicted views that are partners (a rectified pair, or the two
// modalities on one side) adds losses::depth_consistency_loss to L_reproj (L_reproj = within + across +
// consistency). Notation: t's image grid is its own images (the gated crop for gated cameras, resolution_ratio =
// r × it for RCCB ones), its target grid the network's output, st × the image grid (st = s = 3 for a gated camera
// with full_resolution, else 1); z_t is the predicted depth brought to the image grid by an st×st area mean (as
// inference does); T_gl_x is camera x's pose in gated-left (identity, T_gl_gr, T_gl_cl, T_gl_cr) and
// T_t_x = T_gl_t⁻¹·T_gl_x; K_x the sample's intrinsics of x (the right camera's, or the left one's when a layout
// gives one K per pair). Every term reads TrainBatch::clean (un-jittered) images; the network reads TrainBatch::input.
//   L_lidar   lidar_sequence_loss over every intermediate disparity on the target grid, against f_t·b_t / z of
//             the accumulated (lidar_dense) or sparse LiDAR by losses.lidar (f_t: the target grid's focal length,
//             b_t the baseline the network's depth uses). The LiDAR maps are on the gated-left grid; for another
//             target they are forward-splatted with a z-buffer (geometry::reproject_depth_zbuffer, no gradient)
//             into t at the gated resolution (K_t scaled by 1/r), so every LiDAR pixel lands on one pixel as in
//             gated-left; then every LiDAR pixel is nearest-upsampled to the r·st × r·st target pixels it covers,
//             masked by its validity (where it landed) and the crop's padding;
//   L_recon   reconstruction_loss(albedo, ambient, z_t, t's measured slices, t's short passive capture, the
//             dataset's GatingConfig, crop mask) on the gated grid, for gated views with the albedo head and
//             c2 > 0 (an RCCB view's depth is not on a gated grid; check_trainable refuses c2 > 0 without a gated
//             view);
//   L_reproj  within t's pair (where the modality reads it): the other camera's images warped into t with z_t and
//             T_o_t (the 3 slices for a gated pair, the R, C, B channels for the RCCB pair); across (cross-spectral
//             modalities): the other modality's camera on t's side, one channel each (the RCCB clear channel and
//             the short passive gated capture: the two sensors see different spectra, these are the closest pair),
//             with the network's refined pose for left targets, X̃ = X·exp(ξ) of the last CSM (X = T_t_o, the CSM's
//             convention, so the photometric term trains the PoseNet; ξ = 0 in a uni-modal step or without pose
//             refinement), the nominal T_t_o for right targets (the network's ξ acts in the mirrored frame there).
//
// cs_training: the uni-modal step of the paper's cross-spectral training runs the network with the CSM and PCW off,
// GatedRCCBStereo::forward(inputs, /*unimodal=*/true, camera): one pair alone, no features of the other modality;
// unimodal_view alternates the modality. The CSM's parameters get no gradient in such a step (the optimizer skips
// them: gradients are reset to none before each step). Only stereo-rccb-gated has a uni-modal form (rccb-gated has
// no target pair; the other modalities are uni-modal): unimodal_supported() says so.
#include <cmath>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "../core/error.hpp"
#include "../core/tensor.hpp"
#include "../geometry/reproject_depth.hpp"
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
  return {"loss",  "reproj",       "reproj_pair",   "reproj_cross", "consistency",
          "recon", "recon_slices", "recon_ambient", "lidar"};
}

inline bool unimodal_supported(const models::GatedRCCBConfig& c) {
  return c.modality == models::Modality::StereoRccbGated;
}

// The cameras a multi-modal step predicts: losses.views, or the model's target alone.
inline std::vector<models::Camera> step_views(const RunConfig& run) {
  return run.losses.views.empty() ? std::vector<models::Camera>{run.model.gated_rccb.target} : run.losses.views;
}

// What the trainer cannot train, as a gatedrccb::Error naming the key (called once before a run starts).
inline void check_trainable(const RunConfig& run) {
  if (run.model.name != ModelKind::GatedRCCB) return;
  const models::GatedRCCBConfig& mc = run.model.gated_rccb;
  bool gated_view = false;
  for (models::Camera v : step_views(run)) gated_view = gated_view || models::is_gated(v);
  check(gated_view || run.losses.c2 == 0, "train", "losses.c2 = ", run.losses.c2,
        " (the gated reconstruction) needs a gated view: the reconstruction compares the slices on the gated grid, ",
        "and the ", models::to_string(mc.target), " prediction is not on it; set losses.c2 = 0, target gated-left, ",
        "or add a gated camera to losses.views");
  check(run.losses.c2 == 0 || mc.albedo_head, "train", "losses.c2 = ", run.losses.c2,
        " needs the albedo head (model.gated_rccb.albedo_head = true) or losses.c2 = 0");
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

// One camera of a collated clean batch, as the losses see it (the images undefined where the sample has none; K
// and the pose are required).
struct CameraView {
  models::Camera cam = models::Camera::GatedLeft;
  Tensor<float> image;    // what the within-pair term compares: 3 slices (gated) or R, C, B (RCCB), N×3×H×W
  Tensor<float> mono;     // what the cross term compares: the short passive capture (gated) or C (RCCB), N×1×H×W
  Tensor<float> passive;  // gated only: the short passive capture for L_recon (= mono)
  Tensor<float> K;        // N×3×3 at the camera's image resolution
  Tensor<float> T_gl;     // N×4×4 or 1×4×4, the camera's pose in gated-left
  int64_t ratio = 1;      // its image resolution over the gated grid
};

inline CameraView camera_view(const data::Sample<float>& c, models::Camera cam, int64_t ratio) {
  const char* op = "gated_rccb_loss";
  using models::Camera;
  const std::string name = models::to_string(cam);
  auto need = [&](const Tensor<float>& t, const char* field) -> const Tensor<float>& {
    check(t.defined(), op, "the losses of camera ", name, " need the sample's ", field);
    return t;
  };
  CameraView v;
  v.cam = cam;
  switch (cam) {
    case Camera::GatedLeft:
    case Camera::GatedRight: {
      const bool l = cam == Camera::GatedLeft;
      const Tensor<float>& g = l ? c.gated_left : c.gated_right;
      if (g.defined()) v.image = narrow(g, 1, 0, 3).contiguous();
      const Tensor<float>& p = l ? c.passive_left : c.passive_right;
      if (p.defined()) v.passive = v.mono = channel4(p, 0);
      v.K = l || !c.K_gated_right.defined() ? need(c.K_gated_left, "K_gated_left") : c.K_gated_right;
      v.T_gl = l ? geometry::identity_pose<float>(1) : need(c.T_gl_gr, "T_gl_gr");
      v.ratio = 1;
      break;
    }
    case Camera::RccbLeft:
    case Camera::RccbRight: {
      const bool l = cam == Camera::RccbLeft;
      const Tensor<float>& im = l ? c.rccb_left : c.rccb_right;
      if (im.defined()) v.image = im.contiguous(), v.mono = channel4(v.image, 1);
      v.K = l || !c.K_rccb_right.defined() ? need(c.K_rccb_left, "K_rccb_left") : c.K_rccb_right;
      v.T_gl = need(l ? c.T_gl_cl : c.T_gl_cr, l ? "T_gl_cl" : "T_gl_cr");
      v.ratio = ratio;
      break;
    }
  }
  if (v.T_gl.dim() == 2) v.T_gl = unsqueeze(v.T_gl, 0);
  if (v.K.dim() == 2) v.K = unsqueeze(v.K, 0);
  return v;
}

// The other camera of x's rectified pair, and the other modality's camera on x's side.
inline models::Camera pair_partner(models::Camera x) {
  using models::Camera;
  switch (x) {
    case Camera::GatedLeft: return Camera::GatedRight;
    case Camera::GatedRight: return Camera::GatedLeft;
    case Camera::RccbLeft: return Camera::RccbRight;
    case Camera::RccbRight: return Camera::RccbLeft;
  }
  return x;
}
inline models::Camera cross_partner(models::Camera x) {
  using models::Camera;
  switch (x) {
    case Camera::GatedLeft: return Camera::RccbLeft;
    case Camera::GatedRight: return Camera::RccbRight;
    case Camera::RccbLeft: return Camera::GatedLeft;
    case Camera::RccbRight: return Camera::GatedRight;
  }
  return x;
}
inline bool partners(models::Camera a, models::Camera b) { return b == pair_partner(a) || b == cross_partner(a); }

// The baseline the network's depth z = f·b / d uses for the target (GatedRCCBStereo's make_view).
inline const Tensor<float>& target_baseline(const models::GatedRCCBConfig& mc, const models::GatedRCCBInputs<float>& in) {
  const bool rccb_pair = mc.modality == models::Modality::StereoRccbGated || mc.modality == models::Modality::StereoRccb;
  return !models::is_gated(mc.target) && rccb_pair ? in.baseline_rccb : in.baseline_gated;
}

// x N×1×h×w nearest-upsampled by k (each pixel covers its k×k block).
inline Tensor<float> upsample_nearest(const Tensor<float>& x, int64_t k) {
  return k == 1 ? x : interpolate(x, Int2{x.size(2) * k, x.size(3) * k}, InterpMode::Nearest, false);
}

// A LiDAR map z (N×1×h×w on the gated-left grid, validity zv) in camera t at the gated resolution (t's intrinsics
// scaled by 1/ratio; h×w): as it is for gated-left, else forward-splatted with a z-buffer (each LiDAR pixel lands
// on one pixel, the nearest surface wins). mask = where a value landed ⊙ the crop mask valid_g (N×1×h×w).
struct TargetLidar {
  Tensor<float> depth, mask;
};
inline TargetLidar lidar_in_target(const data::Sample<float>& c, const Tensor<float>& z, const Tensor<float>& zv,
                                   const Tensor<float>& valid_g, const CameraView& t) {
  if (t.cam == models::Camera::GatedLeft) return {z, zv * valid_g};
  const CameraView gl = camera_view(c, models::Camera::GatedLeft, 1);
  const Tensor<float> K_dst =
      t.ratio == 1 ? t.K : models::scale_intrinsics(t.K, 1.0 / double(t.ratio), 1.0 / double(t.ratio));
  const Tensor<float> T_t_gl = geometry::compose(geometry::inverse(t.T_gl), gl.T_gl);
  const auto r = geometry::reproject_depth_zbuffer(z * zv, gl.K, K_dst, T_t_gl, Int2{z.size(2), z.size(3)});
  return {r.depth, r.valid * valid_g};
}

}  // namespace detail

// The camera the k-th uni-modal step predicts (k = 0, 1, ... over the odd steps of cs_training): the target's
// modality alone for even k, the other modality alone (the camera on the target's side) for odd k, so that each
// modality is trained alone in turn (the paper's cross-spectral training).
inline models::Camera unimodal_view(const models::GatedRCCBConfig& mc, int64_t k) {
  return k % 2 == 0 ? mc.target : detail::cross_partner(mc.target);
}

namespace detail {

// One predicted view's terms (scalars; zero where a term does not apply) and what the consistency term needs.
struct ViewTerms {
  Tensor<float> lidar, recon, recon_sl, recon_amb, rep_p, rep_c;
  bool has_lidar = false, has_recon = false, has_pair = false, has_cross = false;
  Tensor<float> z;        // the predicted depth on the camera's image grid
  Tensor<float> valid;    // the crop mask on that grid
  CameraView view;
};

inline ViewTerms view_terms(models::GatedRCCBStereo<float>& model, const TrainBatch& b, const RunConfig& run,
                            const imaging::GatingConfig& gating, const models::GatedRCCBInputs<float>& in,
                            models::Camera cam, bool unimodal) {
  const char* op = "gated_rccb_loss";
  const models::GatedRCCBConfig& mc = run.model.gated_rccb;
  const LossConfig& lc = run.losses;
  const data::Sample<float>& c = b.clean;
  const models::GatedRCCBOutput<float> out = model.forward(in, unimodal, cam);
  ViewTerms r;
  r.view = camera_view(c, cam, mc.resolution_ratio);
  const CameraView& tv = r.view;
  const int64_t st = models::is_gated(cam) ? mc.scale() : 1;  // target grid over the camera's image grid
  const Tensor<float>& valid_g = b.valid;                      // N×1×h×w, gated grid
  const int64_t h = valid_g.size(2), w = valid_g.size(3);
  r.valid = upsample_nearest(valid_g, tv.ratio);
  r.z = st > 1 ? avg_pool2d(out.depth, Int2{st, st}) : out.depth;
  check(r.z.size(2) == h * tv.ratio && r.z.size(3) == w * tv.ratio, op, "the predicted depth on the ",
        models::to_string(cam), " image grid ", r.z.shape(), " does not match the crop ", r.valid.shape());
  auto T_t = [&](const CameraView& x) { return geometry::compose(geometry::inverse(tv.T_gl), x.T_gl); };  // T_t_x
  const Tensor<float> zero = Tensor<float>::scalar(0.f);
  r.lidar = r.recon = r.recon_sl = r.recon_amb = r.rep_p = r.rep_c = zero;
  if (lc.c3 > 0) {
    const bool dense = lc.lidar == LidarKind::Accumulated;
    const Tensor<float>& z = dense ? c.lidar_dense : c.lidar_sparse;
    const Tensor<float>& zv = dense ? c.lidar_dense_valid : c.lidar_sparse_valid;
    check(z.defined() && zv.defined(), op, "losses.lidar = ", to_string(lc.lidar), " needs the sample's ",
          dense ? "lidar_dense" : "lidar_sparse", ", which the dataset does not have");
    const TargetLidar tl = lidar_in_target(c, z, zv, valid_g, tv);
    const Tensor<float> K_grid = models::scale_intrinsics(tv.K, double(st), double(st));
    const int64_t k = tv.ratio * st;
    models::GatedRCCBConfig vc = mc;
    vc.target = cam;
    const Tensor<float> gt = upsample_nearest(gt_disparity(tl.depth, K_grid, target_baseline(vc, in)), k);
    r.lidar = losses::lidar_sequence_loss(out.disparities, gt, upsample_nearest(tl.mask, k), lc.lidar_gamma);
    r.has_lidar = true;
  }
  if (lc.c2 > 0 && models::is_gated(cam)) {
    check(out.albedo.defined(), op, "losses.c2 > 0 needs the albedo head");
    check(tv.image.defined() && tv.passive.defined(), op, "losses.c2 > 0 needs the sample's slices and passive ",
          "capture of ", models::to_string(cam));
    const auto rt = losses::reconstruction_loss_terms(out.albedo, out.ambient, r.z, tv.image, tv.passive, gating,
                                                      r.valid);
    r.recon = rt.total, r.recon_sl = rt.slices, r.recon_amb = rt.ambient;
    r.has_recon = true;
  }
  if (lc.c1 > 0) {
    using models::Modality;
    const bool gated_pair = mc.modality == Modality::StereoRccbGated || mc.modality == Modality::StereoGated;
    const bool rccb_pair = mc.modality == Modality::StereoRccbGated || mc.modality == Modality::StereoRccb;
    if (models::is_gated(cam) ? gated_pair : rccb_pair) {
      const CameraView o = camera_view(c, pair_partner(cam), mc.resolution_ratio);
      check(tv.image.defined() && o.image.defined(), op, "the within-pair term needs the images of ",
            models::to_string(cam), " and ", models::to_string(o.cam));
      r.rep_p = losses::reprojection_loss(tv.image, o.image, r.z, tv.K, o.K, geometry::inverse(T_t(o)), r.valid);
      r.has_pair = true;
    }
    if (mc.cross_spectral()) {
      const CameraView o = camera_view(c, cross_partner(cam), mc.resolution_ratio);
      check(tv.mono.defined() && o.mono.defined(), op, "the cross-modal term needs the passive gated capture (",
            "passive_left / passive_right), which the sample does not have");
      Tensor<float> X = T_t(o);  // T_t_o: the other camera's points into the target's frame (the CSM's X)
      if (!models::is_right(cam) && out.xi.defined()) X = geometry::compose(X, geometry::se3_exp(out.xi));
      r.rep_c = losses::reprojection_loss(tv.mono, o.mono, r.z, tv.K, o.K, geometry::inverse(X), r.valid);
      r.has_cross = true;
    }
  }
  return r;
}

// The mean of the terms that apply (0 when none does).
inline Tensor<float> mean_of(const std::vector<Tensor<float>>& xs) {
  if (xs.empty()) return Tensor<float>::scalar(0.f);
  Tensor<float> s = xs[0];
  for (size_t i = 1; i < xs.size(); ++i) s = s + xs[i];
  return xs.size() == 1 ? s : s * (1.f / float(xs.size()));
}

}  // namespace detail

// The loss of one micro-batch predicting `views` (one forward each; unimodal: the CSM and PCW off). Each term is
// the mean over the views it applies to; pairs of predicted views that are partners (a rectified pair, or one side
// of the rig) add the depth consistency in both directions, and L_reproj = pair + cross + consistency.
inline StepLoss gated_rccb_loss(models::GatedRCCBStereo<float>& model, const TrainBatch& b, const RunConfig& run,
                                const imaging::GatingConfig& gating, const std::vector<models::Camera>& views,
                                bool unimodal) {
  const char* op = "gated_rccb_loss";
  check(!views.empty(), op, "no view to predict");
  const LossConfig& lc = run.losses;
  const models::GatedRCCBInputs<float> in = gated_rccb_inputs(b.input, model.config);
  std::vector<detail::ViewTerms> vt;
  for (models::Camera cam : views) vt.push_back(detail::view_terms(model, b, run, gating, in, cam, unimodal));
  std::vector<Tensor<float>> lidar, recon, recon_sl, recon_amb, rep_p, rep_c, cons;
  for (const auto& v : vt) {
    if (v.has_lidar) lidar.push_back(v.lidar);
    if (v.has_recon) recon.push_back(v.recon), recon_sl.push_back(v.recon_sl), recon_amb.push_back(v.recon_amb);
    if (v.has_pair) rep_p.push_back(v.rep_p);
    if (v.has_cross) rep_c.push_back(v.rep_c);
  }
  if (lc.c1 > 0)
    for (const auto& a : vt)
      for (const auto& o : vt)
        if (a.view.cam != o.view.cam && detail::partners(a.view.cam, o.view.cam)) {
          const Tensor<float> T_o_a = geometry::compose(geometry::inverse(o.view.T_gl), a.view.T_gl);
          cons.push_back(losses::depth_consistency_loss(a.z, o.z, a.view.K, o.view.K, T_o_a, a.valid));
        }
  const Tensor<float> t_lidar = detail::mean_of(lidar), t_recon = detail::mean_of(recon);
  const Tensor<float> t_pair = detail::mean_of(rep_p), t_cross = detail::mean_of(rep_c), t_cons = detail::mean_of(cons);
  const Tensor<float> reproj = t_pair + t_cross + t_cons;
  StepLoss L;
  L.total = reproj * float(lc.c1) + t_recon * float(lc.c2) + t_lidar * float(lc.c3);
  auto v = [](const Tensor<float>& t) { return double(t.detach().item()); };
  L.terms = {{"loss", v(L.total)},
             {"reproj", v(reproj)},
             {"reproj_pair", v(t_pair)},
             {"reproj_cross", v(t_cross)},
             {"consistency", v(t_cons)},
             {"recon", v(t_recon)},
             {"recon_slices", v(detail::mean_of(recon_sl))},
             {"recon_ambient", v(detail::mean_of(recon_amb))},
             {"lidar", v(t_lidar)}};
  for (const auto& t : L.terms)
    check(std::isfinite(t.second), op, "term ", t.first, " is not finite (", t.second, ")");
  return L;
}

// A multi-modal step predicts step_views(run); a uni-modal one (multimodal = false) the model's target alone.
inline StepLoss gated_rccb_loss(models::GatedRCCBStereo<float>& model, const TrainBatch& b, const RunConfig& run,
                                const imaging::GatingConfig& gating, bool multimodal) {
  check_trainable(run);
  const bool unimodal = !multimodal && unimodal_supported(model.config);
  return gated_rccb_loss(model, b, run, gating,
                         unimodal ? std::vector<models::Camera>{run.model.gated_rccb.target} : step_views(run),
                         unimodal);
}

}  // namespace gatedrccb::train
