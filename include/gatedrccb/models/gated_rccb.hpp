#pragma once
// models::GatedRCCBStereo<T>: the cross-spectral gated + RCCB stereo network (docs/NETWORK.md, "This library's
// network"), on CREStereo's cascade (cascade.hpp, the same update block, correlation schedule and convex upsampling)
// with one feature network per modality, the cross-spectral matching (csm.hpp) and pre-correlation warping.
//
// forward(inputs, unimodal = false) -> GatedRCCBOutput (gated_rccb_parts.hpp), in the module's training or eval mode;
// unimodal runs a stereo-rccb-gated model on its target pair alone (no CSM, no PCW: cross-spectral training's
// uni-modal steps). Outline, with t the target modality (the target camera's) and s the secondary (the other one,
// for the cross-spectral modalities):
//   0. Right targets: both pairs are mirrored and swapped (the mirrored right camera is a left camera), the
//      intrinsics mirrored, X replaced by the pose between the right cameras, mirrored; outputs are mirrored back.
//      Images are padded (edge replicate, bottom/right, which keeps the intrinsics) to the backbone's multiple
//      (32 for MPViT, 16 for CREStereo's encoder) and the outputs cropped back.
//   1. Features: F^t_l, F^t_r, F^s_l, F^s_r at 1/4 of their own images (one network per modality, shared by left
//      and right). The target grid is the target image ×s (gated target with full_resolution, s = 3) or ×1; the
//      target features are brought onto its 1/4 grid by bilinear upsampling.
//   2. Levels 1/16, 1/8, 1/4 of the target grid (avg-pooled from 1/4 as CREStereo), config.iterations each:
//      - context: F^t_l of the level, or, once a depth exists, the CSM's fused F̂ (registration of F^s_l with the
//        current depth and X_{s→t}, PoseNet's ξ, MS-CAM fusion); the CSM runs at the start of every level but the
//        first (where no depth exists yet) and every csm_period iterations; net = tanh(F̂[:D/2]), inp =
//        relu(F̂[D/2:]) (net only at the level's start, as CREStereo's hidden state).
//      - correlation: iteration i correlates the target pair (CREStereo's AGCL: offsets and attention at 1/16,
//        offsets at 1/8, warp-then-shift at 1/4) or, when (i / modality_period) is odd and a CSM has run, the
//        secondary pair through PCW: each target pixel p maps with the current depth ẑ and X̃ to x_l in the
//        secondary left image, F^s_l is sampled there, and the correlation samples F^s_r around x_r = x_l − f_s·b_s/ẑ
//        with the window of iteration i (horizontal in the secondary's rectified frame).
//        rccb-gated has no target pair: every iteration correlates F^t_l with F^s_l around x_l.
//        mono-gated has no second view: a 3×3 conv of the level's features (`mono_corr`) gives the G·K channels.
//      - hand-over: the next level starts from resize(u)·(h_next/h_u), u the last convex-upsampled flow. Unlike
//        CREStereo's released model (which negates the flow at every hand-over, docs/CRESTEREO.md) the sign is kept,
//        so that f_x ≈ −d at every iteration and the CSM and PCW can read the depth from the flow; no trained
//        weights depend on the other convention.
//   3. Predictions: −4·resize(up, 4×), −2·resize(up, 2×), −up per level (CREStereo's), channel 0: disparity d in
//      target-grid pixels; depth z = f_t·b_t / max(d, min_disparity) with f_t the target grid's focal length and b_t
//      the target modality's baseline (baseline_gated for rccb-gated and mono-gated, which have no target pair).
//   4. Albedo/ambient: AlbedoHead on the gated features of the target's side, at the gated resolution.
// Depth from a flow at a level: ẑ = f_level·b_t / max(−f_x, min_disparity), so a zero flow reads as "far".
//
// Eval mode builds no graph and computes only the last prediction. Submodule names: fnet_gated, fnet_rccb (those
// the modality reads), update_block, self_att_fn and cross_att_fn (target pair), conv_offset_16 and conv_offset_8
// (all but mono-gated), csm (cross-spectral modalities), mono_corr (mono-gated), albedo_head (with the head).
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "../core/autograd.hpp"
#include "../core/profiler.hpp"
#include "../geometry/se3.hpp"
#include "../ops/activation.hpp"
#include "../ops/arithmetic.hpp"
#include "../ops/correlation.hpp"
#include "../ops/flip.hpp"
#include "../ops/grid_sample.hpp"
#include "../ops/interpolate.hpp"
#include "../ops/pad.hpp"
#include "../ops/pool.hpp"
#include "../ops/shape_ops.hpp"
#include "cascade.hpp"
#include "crestereo_update.hpp"
#include "csm.hpp"
#include "gated_rccb_config.hpp"
#include "gated_rccb_geometry.hpp"
#include "gated_rccb_parts.hpp"
#include "loftr.hpp"

namespace gatedrccb {
namespace models {

// Pre-correlation warping of a secondary rectified pair (docs/NETWORK.md, "Correlation"): each target pixel p is
// mapped with its depth z (N×1×h×w) to x_l in the secondary left image (K_dst, K_src: the two level grids'
// intrinsics; T_src_dst: target → secondary left), the left features are sampled there (register_features) and the
// correlation samples the secondary right features (`right`, prepared) around x_r = x_l − f_src·b_src/z with the
// window `win`: group_correlation in Sample mode with the flow x_r − p.
template <class T>
Tensor<T> pcw_correlation(const Tensor<T>& src_left, const CorrelationRight<T>& right, const Tensor<T>& depth,
                          const Tensor<T>& K_dst, const Tensor<T>& K_src, const Tensor<T>& T_src_dst,
                          const Tensor<T>& baseline_src, const Tensor<T>& offsets, CorrelationWindow win,
                          int64_t groups) {
  const Tensor<T> left = register_features(src_left, depth, K_dst, K_src, T_src_dst);
  const Tensor<T> b = reshape(baseline_src.contiguous(), {baseline_src.numel(), 1, 1, 1});
  const Tensor<T> flow_r = pcw_flow(depth, K_dst, K_src, T_src_dst, focal_x(K_src) * b / depth);
  return group_correlation(left, right, flow_r, offsets, win, groups, CorrelationMode::Sample);
}

template <class T>
class GatedRCCBStereo : public nn::Module<T> {
 public:
  explicit GatedRCCBStereo(GatedRCCBConfig cfg = GatedRCCBConfig::cpu(), Generator& gen = default_generator())
      : nn::Module<T>("GatedRCCBStereo"), config((cfg.validate(), std::move(cfg))) {
    const int64_t D = config.feature_channels, K = config.candidates();
    if (config.uses_gated())
      fnet_gated = this->register_module("fnet_gated", make_modality_encoder<T>(config, config.gated_channels, gen));
    if (config.uses_rccb())
      fnet_rccb = this->register_module("fnet_rccb", make_modality_encoder<T>(config, config.rccb_channels, gen));
    update_block = this->register_module(
        "update_block", std::make_shared<BasicUpdateBlock<T>>(config.correlation_channels(), config.hidden_channels(),
                                                              CREStereoConfig::upsample_factor, gen));
    if (config.target_pair()) {
      self_att_fn = this->register_module(
          "self_att_fn", std::make_shared<LocalFeatureTransformer<T>>(D, config.attention_heads, "self", gen));
      cross_att_fn = this->register_module(
          "cross_att_fn", std::make_shared<LocalFeatureTransformer<T>>(D, config.attention_heads, "cross", gen));
    }
    if (config.modality != Modality::MonoGated) {
      conv_offset_16 = this->register_module("conv_offset_16",
                                             std::make_shared<nn::Conv2d<T>>(D, 2 * K, 3, 1, 1, 1, 1, true, gen));
      conv_offset_8 = this->register_module("conv_offset_8",
                                            std::make_shared<nn::Conv2d<T>>(D, 2 * K, 3, 1, 1, 1, 1, true, gen));
    } else {
      mono_corr = this->register_module(
          "mono_corr", std::make_shared<nn::Conv2d<T>>(D, config.correlation_channels(), 3, 1, 1, 1, 1, true, gen));
    }
    if (config.cross_spectral())
      csm = this->register_module(
          "csm", std::make_shared<CrossSpectralMatching<T>>(D, config.pose_refinement, config.attention_fusion,
                                                            config.posenet_hidden, config.fusion_reduction,
                                                            config.csm_norm, gen));
    if (config.albedo_head) albedo_head = this->register_module("albedo_head", std::make_shared<AlbedoHead<T>>(D, gen));
  }

  // Training only: recompute each cascade iteration's update block in backward instead of keeping its activations
  // (run_cascade_level's recompute; the trainer's model.recompute_update). Same results, less memory, more time.
  bool recompute_update = false;

  // The multiple every input image is padded to internally.
  int64_t pad_multiple() const { return config.backbone == BackboneKind::MPViT ? 32 : 16; }
  // The number of disparities a training-mode forward returns.
  int64_t num_predictions() const { return config.total_iterations(); }

  // unimodal: the target modality alone (no CSM, no PCW: the uni-modal steps of cross-spectral training,
  // docs/NETWORK.md); only for stereo-rccb-gated (rccb-gated has no target pair to match, the other modalities are
  // uni-modal already). target: predict this camera instead of config.target (the modules do not depend on the
  // target, so one model predicts any camera its modality reads: the trainer's other views and the uni-modal steps
  // of the other modality); a camera the modality cannot predict is the error GatedRCCBConfig::validate gives.
  GatedRCCBOutput<T> forward(const GatedRCCBInputs<T>& in, bool unimodal = false,
                             std::optional<Camera> target = std::nullopt) {
    check(!unimodal || config.modality == Modality::StereoRccbGated, "GatedRCCBStereo::forward",
          "a uni-modal forward needs modality stereo-rccb-gated (a target pair plus the other modality), not ",
          to_string(config.modality));
    const Camera tgt = target.value_or(config.target);
    if (tgt != config.target) {
      GatedRCCBConfig c = config;
      c.target = tgt;
      c.validate();
    }
    const bool training = this->is_training();
    std::unique_ptr<NoGradGuard> no_grad;
    if (!training) no_grad = std::make_unique<NoGradGuard>();
    View v = make_view(in, tgt);
    const int64_t N = v.tl.size(0), hd = config.hidden_channels();
    const bool right = is_right(tgt);
    const bool tgt_gated = is_gated(tgt);
    const int64_t st = tgt_gated ? config.scale() : 1;  // target grid over the target image
    const int64_t m = pad_multiple();
    const bool cross = config.cross_spectral() && !unimodal;  // the CSM and PCW run

    // 1. Features (padded images, one call per modality for both views).
    const Int2 t_size{v.tl.size(2), v.tl.size(3)};
    const Int2 out_size{t_size.h * st, t_size.w * st};
    auto& fnet_t = tgt_gated ? fnet_gated : fnet_rccb;
    auto& fnet_s = tgt_gated ? fnet_rccb : fnet_gated;
    Tensor<T> ft_l, ft_r, ft_l_native, fs_l, fs_r;
    {
      GATEDRCCB_PROFILE("GatedRCCB.features");
      auto encode = [&](nn::Module<T>& net, const Tensor<T>& l, const Tensor<T>& r) -> std::pair<Tensor<T>, Tensor<T>> {
        Tensor<T> x = r.defined() ? cat({pad_to(l, m), pad_to(r, m)}, 0) : pad_to(l, m);
        Tensor<T> f = net.forward(x * T(2) - T(1));
        if (!r.defined()) return {f, Tensor<T>()};
        return {narrow(f, 0, 0, N), narrow(f, 0, N, N)};
      };
      std::tie(ft_l_native, ft_r) = encode(*fnet_t, v.tl, config.target_pair() ? v.tr : Tensor<T>());
      if (st > 1) {
        const Int2 g{ft_l_native.size(2) * st, ft_l_native.size(3) * st};
        ft_l = interpolate(ft_l_native, g, InterpMode::Bilinear, false);
        if (ft_r.defined()) ft_r = interpolate(ft_r, g, InterpMode::Bilinear, false);
      } else {
        ft_l = ft_l_native;
      }
      if (cross)
        std::tie(fs_l, fs_r) = encode(*fnet_s, v.sl, config.target_pair() ? v.sr : Tensor<T>());
      else if (albedo_head && !tgt_gated)  // the head of an RCCB target reads the gated-left features
        fs_l = encode(*fnet_s, v.sl, Tensor<T>()).first;
    }
    // Intrinsics of the target grid (full size) and the level grids of both modalities.
    const Tensor<T> K_grid = scale_intrinsics(v.Kt, double(st), double(st));
    const Tensor<T> X_st = v.X_st;
    Tensor<T> X_ref = X_st, xi = Tensor<T>::zeros({N, 6});

    GatedRCCBOutput<T> out;
    out.K_target = K_grid;
    out.size = out_size;
    const int64_t h4 = ft_l.size(2), w4 = ft_l.size(3);
    auto emit_pred = [&](const Tensor<T>& up, int64_t factor) {
      Tensor<T> d = narrow(up, 1, 0, 1);
      if (factor > 1) d = interpolate(d, Int2{factor * d.size(2), factor * d.size(3)}, InterpMode::Bilinear, true);
      d = d * T(-double(factor));
      out.disparities.push_back(finish(d, out_size, right));
    };

    Tensor<T> flow = Tensor<T>::zeros({N, 2, h4 / 4, w4 / 4});
    const int64_t pools[3] = {4, 2, 1};
    for (int L = 0; L < 3; ++L) {
      const int64_t pf = pools[L], n = config.iterations[size_t(L)];
      auto pool = [&](const Tensor<T>& x) { return pf == 1 ? x : avg_pool2d(x, pf); };
      Tensor<T> tl = pool(ft_l), tr = ft_r.defined() ? pool(ft_r) : Tensor<T>();
      Tensor<T> ctx0 = tl;  // the level's target features (context without CSM)
      Tensor<T> offsets;
      if (L < 2 && conv_offset_16)
        offsets = (sigmoid((L == 0 ? conv_offset_16 : conv_offset_8)->forward(tl)) - T(0.5)) *
                  T(config.offset_range * 2.0);
      if (L == 0 && tr.defined()) {
        GATEDRCCB_PROFILE("GatedRCCB.attention");
        std::tie(tl, tr) = attend_pair(*self_att_fn, *cross_att_fn, tl, tr);
      }
      const double lvl = double(st) / double(4 * pf);  // level grid over the target image
      const Tensor<T> Kt = scale_intrinsics(v.Kt, lvl, lvl);
      Tensor<T> sl, Ks;
      CorrelationRight<T> prep_t, prep_s;
      if (tr.defined()) prep_t = prepare_correlation_right(tr);
      if (cross) {
        sl = pool(fs_l);
        Ks = scale_intrinsics(v.Ks, 1.0 / double(4 * pf), 1.0 / double(4 * pf));
        prep_s = prepare_correlation_right(config.target_pair() ? pool(fs_r) : sl);
      }
      const Tensor<T> fx_t = focal_x(Kt);
      Tensor<T> mono = mono_corr ? mono_corr->forward(tl) : Tensor<T>();
      auto depth_of = [&](const Tensor<T>& f) {
        return fx_t * v.bt / clamp_min(-narrow(f, 1, 0, 1), T(config.min_disparity));
      };
      bool have_csm = false;
      auto run_csm = [&](const Tensor<T>& f) {
        GATEDRCCB_PROFILE("GatedRCCB.csm");
        CSMOutput<T> o = csm->forward(ctx0, sl, depth_of(f), Kt, Ks, X_st, v.t);
        X_ref = o.X_refined;
        xi = o.xi;
        have_csm = true;
        return o.fused;
      };
      Tensor<T> ctx = ctx0;
      if (cross && L > 0) ctx = run_csm(flow);
      Tensor<T> net = tanh(narrow(ctx, 1, 0, hd)), inp = relu(narrow(ctx, 1, hd, hd));

      auto correlate = [&](int64_t it, const Tensor<T>& f, Tensor<T>& inp_ref) -> Tensor<T> {
        GATEDRCCB_PROFILE("GatedRCCB.correlation");
        if (mono.defined()) return mono;
        if (cross && it > 0 && it % config.csm_period == 0) inp_ref = relu(narrow(run_csm(f), 1, hd, hd));
        const CorrelationWindow win = cascade_window(config.search_schedule, it);
        const bool secondary =
            !config.target_pair() || (have_csm && (it / config.modality_period) % 2 == 1);
        if (!secondary)
          return group_correlation(tl, prep_t, f, offsets, win, config.groups,
                                   L == 2 ? CorrelationMode::WarpThenShift : CorrelationMode::Sample);
        // PCW with the current depth and X̃.
        const Tensor<T> z = depth_of(f);
        const Tensor<T> T_src_dst = geometry::inverse(X_ref);
        if (!config.target_pair())
          return group_correlation(tl, prep_s, pcw_flow(z, Kt, Ks, T_src_dst), offsets, win, config.groups,
                                   CorrelationMode::Sample);
        return pcw_correlation(sl, prep_s, z, Kt, Ks, T_src_dst, v.bs, offsets, win, config.groups);
      };
      GATEDRCCB_PROFILE("GatedRCCB.level");
      const int64_t factor = L == 0 ? 4 : L == 1 ? 2 : 1;
      Tensor<T> u = run_cascade_level(
          *update_block, training, net, inp, flow, n, correlate,
          [&](const Tensor<T>& up) {
            if (training) emit_pred(up, factor);
          },
          recompute_update);
      if (L == 2) {
        if (!training) emit_pred(u, 1);
        break;
      }
      // Hand-over to the next level (twice the size), sign kept.
      const int64_t hn = 2 * flow.size(2), wn = 2 * flow.size(3);
      const Tensor<T>& src = u.defined() ? u : flow;
      flow = interpolate(src, Int2{hn, wn}, InterpMode::Bilinear, true) * T(double(hn) / double(src.size(2)));
    }
    const Tensor<T>& d_last = out.disparities.back();
    out.depth = focal_x(K_grid) * v.bt / clamp_min(d_last, T(config.min_disparity));
    out.xi = xi;
    if (albedo_head) {
      // The gated camera on the target's side: the target itself, or the secondary of an RCCB target.
      const Tensor<T>& fg = tgt_gated ? ft_l_native : fs_l;
      const Tensor<T>& img = tgt_gated ? v.tl : v.sl;
      Tensor<T> a = finish(albedo_head->forward(fg), Int2{img.size(2), img.size(3)}, right);
      out.albedo = narrow(a, 1, 0, 1);
      out.ambient = narrow(a, 1, 1, 1);
    }
    return out;
  }

  GatedRCCBConfig config;
  std::shared_ptr<nn::Module<T>> fnet_gated, fnet_rccb;
  std::shared_ptr<BasicUpdateBlock<T>> update_block;
  std::shared_ptr<LocalFeatureTransformer<T>> self_att_fn, cross_att_fn;
  std::shared_ptr<nn::Conv2d<T>> conv_offset_16, conv_offset_8, mono_corr;
  std::shared_ptr<CrossSpectralMatching<T>> csm;
  std::shared_ptr<AlbedoHead<T>> albedo_head;

 private:
  // The inputs seen from the target camera: t = the target's modality, s = the other; left = the target's side.
  struct View {
    Tensor<T> tl, tr, sl, sr;  // images
    Tensor<T> Kt, Ks;          // intrinsics of the t and s images
    Tensor<T> X_st;            // p_t_left = X_st · p_s_left
    Tensor<T> bt, bs;          // baselines, N×1×1×1 (or 1×1×1×1)
    Tensor<T> t;               // time offset, N (or 1)
  };

  View make_view(const GatedRCCBInputs<T>& in, Camera target) const {
    const char* op = "GatedRCCBStereo::forward";
    const Modality mod = config.modality;
    const std::string ms = to_string(mod);
    const bool gated_pair = mod == Modality::StereoRccbGated || mod == Modality::StereoGated;
    const bool rccb_pair = mod == Modality::StereoRccbGated || mod == Modality::StereoRccb;
    int64_t N = -1;
    auto image = [&](const Tensor<T>& x, const char* name, int64_t ch) {
      check(x.defined(), op, "modality ", ms, " needs ", name);
      check(x.dim() == 4 && x.size(1) == ch && x.size(0) >= 1 && x.size(2) >= 1 && x.size(3) >= 1, op, name, " ",
            x.shape(), " must be N×", ch, "×H×W");
      if (N < 0) N = x.size(0);
      check(x.size(0) == N, op, name, " ", x.shape(), " has batch ", x.size(0), ", another input has ", N);
    };
    auto pair = [&](const Tensor<T>& l, const Tensor<T>& r, const char* ln, const char* rn) {
      check(l.shape() == r.shape(), op, ln, " ", l.shape(), " and ", rn, " ", r.shape(), " must have one shape");
    };
    auto mats = [&](const Tensor<T>& x, const char* name, int64_t n) {
      check(x.defined(), op, "modality ", ms, " needs ", name);
      check(x.dim() == 3 && x.size(1) == n && x.size(2) == n && (x.size(0) == 1 || x.size(0) == N), op, name, " ",
            x.shape(), " must be ", N, "×", n, "×", n, " or 1×", n, "×", n);
    };
    auto values = [&](const Tensor<T>& x, const char* name) {
      check(x.defined(), op, "modality ", ms, " needs ", name);
      check(x.numel() == 1 || x.numel() == N, op, name, " ", x.shape(), " must hold 1 or N=", N, " values");
      return reshape(x.contiguous(), {x.numel(), 1, 1, 1});
    };
    if (config.uses_gated()) image(in.gated_left, "gated_left", config.gated_channels);
    if (gated_pair) {
      image(in.gated_right, "gated_right", config.gated_channels);
      pair(in.gated_left, in.gated_right, "gated_left", "gated_right");
    }
    if (config.uses_rccb()) image(in.rccb_left, "rccb_left", config.rccb_channels);
    if (rccb_pair) {
      image(in.rccb_right, "rccb_right", config.rccb_channels);
      pair(in.rccb_left, in.rccb_right, "rccb_left", "rccb_right");
    }
    if (config.uses_gated()) mats(in.K_gated, "K_gated", 3);
    if (config.uses_rccb()) mats(in.K_rccb, "K_rccb", 3);
    if (config.cross_spectral()) mats(in.X_rccb_to_gated, "X_rccb_to_gated", 4);
    Tensor<T> bg = config.uses_gated() ? values(in.baseline_gated, "baseline_gated") : Tensor<T>();
    Tensor<T> bc = rccb_pair ? values(in.baseline_rccb, "baseline_rccb") : Tensor<T>();
    View v;
    if (in.time_offset.defined()) {
      check(in.time_offset.numel() == 1 || in.time_offset.numel() == N, op, "time_offset ", in.time_offset.shape(),
            " must hold 1 or N=", N, " values");
      v.t = reshape(in.time_offset.contiguous(), {in.time_offset.numel()});
      if (v.t.numel() != N) v.t = expand(v.t, {N}).contiguous();
    } else {
      v.t = Tensor<T>::zeros({N});
    }
    const bool tgt_gated = is_gated(target);
    // The target's own pair first, then the secondary's.
    Tensor<T> gl = in.gated_left, gr = in.gated_right, cl = in.rccb_left, cr = in.rccb_right;
    Tensor<T> Kg = in.K_gated, Kc = in.K_rccb, X = in.X_rccb_to_gated;  // X: rccb → gated
    if (is_right(target)) {
      // Mirror and swap: the mirrored right camera is the left camera of a rectified pair.
      auto mirror = [](const Tensor<T>& x) { return x.defined() ? flip(x, {3}) : x; };
      if (gated_pair) {
        std::tie(gl, gr) = std::make_pair(mirror(in.gated_right), mirror(in.gated_left));
        Kg = mirror_intrinsics(Kg, in.gated_left.size(3));
      }
      if (rccb_pair) {
        std::tie(cl, cr) = std::make_pair(mirror(in.rccb_right), mirror(in.rccb_left));
        Kc = mirror_intrinsics(Kc, in.rccb_left.size(3));
      }
      if (config.cross_spectral()) X = mirror_pose(right_pair_pose(X, bg, bc));
    }
    if (tgt_gated) {
      v.tl = gl, v.tr = gr, v.sl = cl, v.sr = cr, v.Kt = Kg, v.Ks = Kc, v.bt = bg, v.bs = bc;
      if (config.cross_spectral()) v.X_st = X;
    } else {
      v.tl = cl, v.tr = cr, v.sl = gl, v.sr = gr, v.Kt = Kc, v.Ks = Kg, v.bs = bg;
      // stereo-rccb-gated and stereo-rccb: the RCCB pair's baseline; rccb-gated: the gated one (no RCCB pair).
      v.bt = rccb_pair ? bc : bg;
      if (config.cross_spectral()) v.X_st = geometry::inverse(X);
    }
    return v;
  }

  static Tensor<T> pad_to(const Tensor<T>& x, int64_t m) {
    const int64_t ph = (m - x.size(2) % m) % m, pw = (m - x.size(3) % m) % m;
    return ph == 0 && pw == 0 ? x : pad(x, {0, pw, 0, ph}, PadMode::Replicate);
  }
  // Crop a padded output to `size` (top-left) and mirror it back for right targets.
  static Tensor<T> finish(const Tensor<T>& x, Int2 size, bool mirrored) {
    Tensor<T> y = narrow(narrow(x, 2, 0, size.h), 3, 0, size.w);
    return mirrored ? flip(y, {3}) : y;
  }
};

}  // namespace models
}  // namespace gatedrccb
