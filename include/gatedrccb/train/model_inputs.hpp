#pragma once
// The Gated-RCCB network's inputs from a data::Sample (docs/NETWORK.md, "Inference"):
//   gated_rccb_inputs(batch, cfg) -> models::GatedRCCBInputs<T>
// `batch` is a collated Sample (N×C×H×W images, N×3×3, N×4×4, N values) or a single one (C×H×W, 3×3, 4×4,
// scalars; treated as N = 1).
//
// Gated channels (cfg.gated_channels), in this order:
//   5  the 3 active slices, then both passive captures (passive_* channel 0 = short, 1 = long): the simulator's
//      and this project's layout;
//   4  the 3 slices, then the long passive capture: Gated Stereo's layout (its loader feeds one passive image);
//   3  the 3 slices only.
// Any other count is an error. The RCCB images are rccb_left/right as they are (cfg.rccb_channels must be 3).
// Calibration: K_gated = K_gated_left, K_rccb = K_rccb_left (a rectified pair shares its intrinsics);
// X_rccb_to_gated = T_gl_cl (p_gated_left = X·p_rccb_left); baseline_gated = the x translation of T_gl_gr,
// baseline_rccb = the x translation of T_cl_cr = T_gl_cl⁻¹·T_gl_cr (the right camera of a rectified pair sits at
// +b along x, so T_left_right translates by +b); time_offset as it is (undefined: the network takes 0).
//
// What the modality reads must be there: a missing field is a gatedrccb::Error "gated_rccb_inputs: modality <m>
// needs <field> ..." naming the Sample field. Fields the modality does not read are filled when the sample has
// them (the calibration is also what brings an RCCB target's depth into gated-left, gated_rccb_infer.hpp), and
// otherwise left undefined. Baselines must be positive (an error names the pose otherwise).
#include <string>

#include "../core/error.hpp"
#include "../core/tensor.hpp"
#include "../data/sample.hpp"
#include "../geometry/se3.hpp"
#include "../models/gated_rccb_config.hpp"
#include "../models/gated_rccb_parts.hpp"
#include "../ops/shape_ops.hpp"

namespace gatedrccb {
namespace train {

namespace detail {

// A Sample field with its batch dimension: dims = the per-sample rank (3 for images, 2 for matrices, 0 for
// scalars); a field of rank dims gets a leading 1.
template <class T>
Tensor<T> with_batch(const Tensor<T>& x, int64_t dims, const char* field) {
  if (!x.defined()) return x;
  if (x.dim() == dims) return unsqueeze(x, 0);
  check(x.dim() == dims + 1, "gated_rccb_inputs", "field ", field, " ", x.shape(), " must have ", dims, " dims (one ",
        "sample) or ", dims + 1, " (a collated batch)");
  return x;
}

}  // namespace detail

template <class T>
models::GatedRCCBInputs<T> gated_rccb_inputs(const data::Sample<T>& s, const models::GatedRCCBConfig& cfg) {
  const char* op = "gated_rccb_inputs";
  using models::Modality;
  const std::string mod = models::to_string(cfg.modality);
  const bool gated_pair = cfg.modality == Modality::StereoRccbGated || cfg.modality == Modality::StereoGated;
  const bool rccb_pair = cfg.modality == Modality::StereoRccbGated || cfg.modality == Modality::StereoRccb;
  auto need = [&](bool needed, const Tensor<T>& x, const char* field, const char* what) {
    if (needed && !x.defined())
      fail(op, "modality ", mod, " needs ", field, " (", what, "), which the sample does not have");
  };

  models::GatedRCCBInputs<T> in;
  // Gated images: slices, then the passive captures of the layout.
  const int64_t gc = cfg.gated_channels;
  check(gc == 3 || gc == 4 || gc == 5, op, "gated_channels = ", gc, " has no sample layout (5: 3 slices + short and ",
        "long passive; 4: 3 slices + long passive, Gated Stereo's; 3: slices only)");
  auto gated = [&](const Tensor<T>& slices, const Tensor<T>& passive, bool needed, const char* sf, const char* pf) {
    need(needed, slices, sf, "the 3 active slices");
    if (!slices.defined()) return Tensor<T>();
    const Tensor<T> g = detail::with_batch(slices, 3, sf);
    check(g.size(1) == 3, op, "field ", sf, " ", slices.shape(), " must hold 3 slices");
    if (gc == 3) return g;
    if (!passive.defined()) {
      if (!needed) return Tensor<T>();
      fail(op, "modality ", mod, " with gated_channels = ", gc, " needs ", pf,
           " (the passive captures), which the sample does not have; use gated_channels = 3 for slices only");
    }
    const Tensor<T> p = detail::with_batch(passive, 3, pf);
    check(p.size(1) == 2 && p.size(0) == g.size(0) && p.size(2) == g.size(2) && p.size(3) == g.size(3), op, "field ",
          pf, " ", passive.shape(), " must be 2 captures of the slices' size ", slices.shape());
    return cat({g, gc == 5 ? p : narrow(p, 1, 1, 1)}, 1).contiguous();
  };
  const bool uses_g = cfg.uses_gated(), uses_c = cfg.uses_rccb();
  in.gated_left = gated(s.gated_left, s.passive_left, uses_g, "gated_left", "passive_left");
  in.gated_right = gated(s.gated_right, s.passive_right, gated_pair, "gated_right", "passive_right");
  need(uses_c, s.rccb_left, "rccb_left", "the left RCCB image");
  need(rccb_pair, s.rccb_right, "rccb_right", "the right RCCB image");
  in.rccb_left = detail::with_batch(s.rccb_left, 3, "rccb_left");
  in.rccb_right = detail::with_batch(s.rccb_right, 3, "rccb_right");

  // Calibration.
  need(uses_g, s.K_gated_left, "K_gated_left", "the gated intrinsics");
  need(uses_c, s.K_rccb_left, "K_rccb_left", "the RCCB intrinsics");
  in.K_gated = detail::with_batch(s.K_gated_left, 2, "K_gated_left");
  in.K_rccb = detail::with_batch(s.K_rccb_left, 2, "K_rccb_left");
  need(cfg.cross_spectral(), s.T_gl_cl, "T_gl_cl", "the RCCB-left pose in gated-left, X_rccb_to_gated");
  const Tensor<T> T_gl_cl = detail::with_batch(s.T_gl_cl, 2, "T_gl_cl");
  const Tensor<T> T_gl_gr = detail::with_batch(s.T_gl_gr, 2, "T_gl_gr");
  const Tensor<T> T_gl_cr = detail::with_batch(s.T_gl_cr, 2, "T_gl_cr");
  in.X_rccb_to_gated = T_gl_cl.defined() ? T_gl_cl.contiguous() : T_gl_cl;
  auto baseline = [&](const Tensor<T>& T_l_r, const char* what) {
    const Tensor<T> b = reshape(narrow(narrow(T_l_r.contiguous(), 1, 0, 1), 2, 3, 1), {T_l_r.size(0)}).contiguous();
    for (int64_t i = 0; i < b.numel(); ++i)
      check(b.data()[i] > 0, op, what, " of sample ", i, " translates by x = ", b.data()[i],
            ": expected the right camera at +b along x (a positive baseline)");
    return b;
  };
  need(uses_g, s.T_gl_gr, "T_gl_gr", "the gated-right pose, for the gated baseline");
  if (T_gl_gr.defined()) in.baseline_gated = baseline(T_gl_gr, "T_gl_gr");
  need(rccb_pair, s.T_gl_cl, "T_gl_cl", "for the RCCB baseline T_gl_cl⁻¹·T_gl_cr");
  need(rccb_pair, s.T_gl_cr, "T_gl_cr", "for the RCCB baseline T_gl_cl⁻¹·T_gl_cr");
  if (T_gl_cl.defined() && T_gl_cr.defined())
    in.baseline_rccb = baseline(geometry::compose(geometry::inverse(T_gl_cl), T_gl_cr), "T_cl_cr = T_gl_cl⁻¹·T_gl_cr");
  in.time_offset = detail::with_batch(s.time_offset, 0, "time_offset");
  return in;
}

}  // namespace train
}  // namespace gatedrccb
