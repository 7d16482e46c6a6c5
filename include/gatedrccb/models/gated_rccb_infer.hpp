#pragma once
// Eval-mode inference of the Gated-RCCB network (docs/NETWORK.md, "Inference"):
//   gated_rccb_infer(model, inputs) -> GatedRCCBOutput: one forward in eval mode (the last prediction only) under
//     NoGradGuard, so no graph is recorded; a model in training mode is switched to eval for the call and back
//     afterwards, also when an error is thrown; a model already in eval mode is not written to at all.
//   depth_in_gated_left(output, inputs, config, dst_size = gated size) -> GatedLeftDepth: the output's depth brought
//     to the gated-left camera at dst_size (the ground truth's grid: the gated resolution):
//       - target gated-left on a grid k× dst_size (k = s = 3 with full_resolution): area downsampling, the mean of
//         each k×k block (avg_pool2d). The block of output pixels k·j .. k·j + k − 1 is exactly the footprint of
//         gated pixel j under scale_intrinsics' pixel-centre rule, so no sub-pixel shift is introduced; the output
//         depth is never 0 (z = f·b / max(d, min_disparity)), so every pixel gets a value;
//       - target gated-left at dst_size already: the depth as it is;
//       - target gated-left at a size that is not an integer multiple: bilinear (align_corners = false);
//       - any other target (gated-right, rccb-left, rccb-right): geometry::reproject_depth_zbuffer from the target
//         grid (K_target) into gated-left (K_gated scaled to dst_size) with T_gl_gr = translate(+b_gated),
//         T_gl_cl = X_rccb_to_gated, or T_gl_cr = X·translate(+b_rccb); pixels where nothing lands stay 0 (no value)
//         and are counted per image in `uncovered`.
//   gated_rccb_infer_gated_left(model, inputs, dst_size) = both.
// Errors are gatedrccb::Error naming the function and what is missing (an RCCB target needs X_rccb_to_gated and
// K_gated to reach gated-left, a gated-right target baseline_gated, ...).
//
// Thread safety. Training-mode forwards record graphs and update batch-norm statistics: one model must not be used
// from several threads then. In eval mode under NoGradGuard a forward only reads the model: the grad-mode flag and
// the profiler's state are thread-local, the kernels' scratch buffers (core/scratch.hpp) are per thread, the
// storage block cache (core/storage.hpp) is locked by a mutex, tensor handles are shared_ptr (atomic counts), and
// no module caches anything across calls (dropout and drop-path are identities in eval mode). So concurrent
// gated_rccb_infer calls on ONE model are safe only when the model was put in eval mode beforehand (model.eval())
// and nothing loads weights or switches modes meanwhile: gated_rccb_infer on a training-mode model writes the mode
// flags of every module, which races. Each call also starts its own parallel_for teams, so N threads × the library's
// thread count oversubscribe the cores. Recommended: one model per thread (weights loaded into each), or one thread
// calling the model with the library's own threads.
#include <string>
#include <vector>

#include "../core/autograd.hpp"
#include "../geometry/reproject_depth.hpp"
#include "../ops/interpolate.hpp"
#include "../ops/pool.hpp"
#include "csm.hpp"
#include "gated_rccb.hpp"

namespace gatedrccb {
namespace models {

template <class T>
GatedRCCBOutput<T> gated_rccb_infer(GatedRCCBStereo<T>& model, const GatedRCCBInputs<T>& in) {
  struct ModeRestore {
    GatedRCCBStereo<T>& m;
    bool was;
    ~ModeRestore() {
      if (was) m.train(true);
    }
  } restore{model, model.is_training()};
  if (restore.was) model.eval();
  NoGradGuard no_grad;
  return model.forward(in);
}

template <class T>
struct GatedLeftDepth {
  Tensor<T> depth;                 // N×1×H×W in gated-left at dst_size, metres, 0 = no value
  Tensor<T> valid;                 // N×1×H×W, 1 where depth has a value
  std::vector<int64_t> uncovered;  // per image: pixels without a value (0 unless reprojected)
  std::string method;              // how the depth got there, e.g. "area 3x3", "z-buffer from rccb-left"
  int64_t total_uncovered() const {
    int64_t s = 0;
    for (int64_t u : uncovered) s += u;
    return s;
  }
};

namespace infer_detail {

// B×4×4 translations by (+b, 0, 0), one per baseline value.
template <class T>
Tensor<T> x_translations(const Tensor<T>& b) {
  const Tensor<T> c = b.detached_contiguous();
  const int64_t n = c.numel();
  std::vector<T> v(size_t(16 * n), T(0));
  for (int64_t i = 0; i < n; ++i) {
    T* m = v.data() + 16 * i;
    m[0] = m[5] = m[10] = m[15] = T(1);
    m[3] = c.data()[i];
  }
  return Tensor<T>::from_vector({n, 4, 4}, v);
}

}  // namespace infer_detail

template <class T>
GatedLeftDepth<T> depth_in_gated_left(const GatedRCCBOutput<T>& out, const GatedRCCBInputs<T>& in,
                                      const GatedRCCBConfig& cfg, Int2 dst_size = Int2{0, 0}) {
  const char* op = "depth_in_gated_left";
  check(out.depth.defined() && out.depth.dim() == 4 && out.depth.size(1) == 1, op, "the output's depth ",
        out.depth.defined() ? out.depth.shape() : Shape{}, " must be N×1×H×W");
  if (dst_size.h <= 0 || dst_size.w <= 0) {
    check(in.gated_left.defined() && in.gated_left.dim() == 4, op, "no dst_size given and no gated_left image to ",
          "take the gated resolution from");
    dst_size = Int2{in.gated_left.size(2), in.gated_left.size(3)};
  }
  const int64_t N = out.depth.size(0), h = out.depth.size(2), w = out.depth.size(3);
  GatedLeftDepth<T> r;
  NoGradGuard no_grad;
  const std::string target = to_string(cfg.target);
  if (cfg.target == Camera::GatedLeft) {
    const Tensor<T> z = out.depth.detach();
    if (h == dst_size.h && w == dst_size.w) {
      r.depth = z.contiguous();
      r.method = "as predicted";
    } else if (h % dst_size.h == 0 && w % dst_size.w == 0 && h / dst_size.h == w / dst_size.w) {
      const int64_t k = h / dst_size.h;
      r.depth = avg_pool2d(z, Int2{k, k}).contiguous();
      r.method = "area " + std::to_string(k) + "x" + std::to_string(k);
    } else {
      r.depth = interpolate(z, dst_size, InterpMode::Bilinear, false).contiguous();
      r.method = "bilinear";
    }
    r.valid = Tensor<T>::ones(r.depth.shape());
    r.uncovered.assign(size_t(N), 0);
    return r;
  }
  // Another camera: forward-splat into gated-left.
  check(in.K_gated.defined(), op, "target ", target, ": K_gated is needed to reach gated-left");
  check(in.gated_left.defined() || dst_size.h > 0, op, "target ", target, ": the gated size is unknown");
  const int64_t Hg = in.gated_left.defined() ? in.gated_left.size(2) : dst_size.h;
  const int64_t Wg = in.gated_left.defined() ? in.gated_left.size(3) : dst_size.w;
  const Tensor<T> K_dst =
      scale_intrinsics(in.K_gated.detach(), double(dst_size.w) / double(Wg), double(dst_size.h) / double(Hg));
  Tensor<T> T_dst_src;
  if (cfg.target == Camera::GatedRight) {
    check(in.baseline_gated.defined(), op, "target gated-right: baseline_gated is needed to reach gated-left");
    T_dst_src = infer_detail::x_translations(in.baseline_gated);
  } else {
    check(in.X_rccb_to_gated.defined(), op, "target ", target, ": X_rccb_to_gated is needed to reach gated-left");
    T_dst_src = in.X_rccb_to_gated.detach();
    if (cfg.target == Camera::RccbRight) {
      check(in.baseline_rccb.defined(), op, "target rccb-right: baseline_rccb is needed to reach gated-left");
      T_dst_src = geometry::compose(T_dst_src, infer_detail::x_translations(in.baseline_rccb));
    }
  }
  geometry::ReprojectedDepth<T> rp =
      geometry::reproject_depth_zbuffer(out.depth.detach(), out.K_target.detach(), K_dst, T_dst_src, dst_size);
  r.depth = rp.depth;
  r.valid = rp.valid;
  r.uncovered = rp.uncovered;
  r.method = "z-buffer from " + target;
  return r;
}

template <class T>
GatedLeftDepth<T> gated_rccb_infer_gated_left(GatedRCCBStereo<T>& model, const GatedRCCBInputs<T>& in,
                                              Int2 dst_size = Int2{0, 0}) {
  const GatedRCCBOutput<T> out = gated_rccb_infer(model, in);
  return depth_in_gated_left(out, in, model.config, dst_size);
}

}  // namespace models
}  // namespace gatedrccb
