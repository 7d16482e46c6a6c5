#pragma once
// Cross-spectral matching (CSM) of the Gated-RCCB network (docs/NETWORK.md, "Cross-spectral matching (CSM)" and
// "Cross-spectral matching in the library"): register the other modality's features onto the target grid with the
// current depth, refine the rig pose with a small CNN, and fuse the two feature maps with MS-CAM gates. Composed from
// existing ops (geometry::warp_grid, grid_sample, conv2d, se3_exp, compose, inverse); differentiable throughout.
//
// Frames and poses. X = X_{c→g} (N×4×4 or 1×4×4) maps a point in RCCB-left camera coordinates to gated-left
// coordinates: p_g = X·p_c (geometry's T_a_b convention with a = g, b = c). To sample the source (RCCB) features for
// a target (gated) pixel, the target pixel is back-projected with its depth and moved into the source frame, so
// warp_grid gets T_src_dst = X⁻¹ (source = RCCB, destination = target). The same functions serve the other
// direction (RCCB target, gated source: pass the pose that maps source to target coordinates), hence dst/src names.
// Pose refinement: X̃ = X·exp(ξ) (the correction acts on the right, i.e. in the source frame before X), with
// ξ = (ω, υ) in se3_exp's order: ω the rotation vector (first 3 entries), υ the translation part (last 3).
//
// Pixel and grid conventions. Pixel centres at integer coordinates (u = column, v = row), as everywhere in
// geometry/. The warp uses align_corners = true in both warp_grid and grid_sample (kCSMAlignCorners). Either flag
// lands integer pixel coordinates on pixel centres as long as both calls use the same one (pixels_to_grid's affine
// map is the exact inverse of grid_sample's unnormalisation for each flag); true is chosen because the normalised
// grid then is 2u/(W−1) − 1, the convention of the PyTorch reprojection code. Its one degenerate case, a source
// dim of size 1 (everything maps to 0), is rejected. Padding is zeros, so features sampled (partly) outside the
// source fade to 0; `valid` marks samples whose bilinear taps all lie inside (0 ≤ x ≤ Ws−1, 0 ≤ y ≤ Hs−1, with
// 1e-3 px of slack for the rounding of the normalised grid). A point behind the source camera is thrown far outside
// by warp_grid's kMinZ clamp and is therefore invalid.
//
// Intrinsics of feature grids. A feature map at stride S of an image with intrinsics K has
// K_S = scale_intrinsics(K, 1/S, 1/S): fx' = fx/S, fy' = fy/S, c' = (c + 0.5)/S − 0.5, the pixel-centre rule of
// geometry::Intrinsics::scaled (feature pixel j covers image pixels [jS, (j+1)S), centre jS + (S−1)/2); scalings
// compose (scale by s1 then s2 = scale by s1·s2). The target grid of the paper (gated intrinsics at 3× resolution)
// is scale_intrinsics(K_g, 3, 3), its 1/4 features scale that by 1/4.
//
//   register_features(src_feat N×C×Hs×Ws, depth N×1×H×W, K_dst, K_src, T_src_dst) -> N×C×H×W
//   register_features_masked(...) -> Registration {features N×C×H×W, valid N×1×H×W (0/1, no gradient), grid}
//   PoseNet(in_channels = 2D, hidden = 64, downsamples = 3): forward(f_dst, f_reg, t) -> ξ N×6. `downsamples`
//     3×3 stride-2 conv + ReLU layers (`convs.{i}`); t (one scalar per batch item, seconds) is appended as one
//     constant channel to the input of every downsampling layer but the last; then global average pooling and a
//     1×1 conv hidden→6 (`head`) whose weight and bias start at 0, so ξ = 0 exactly at init (and the gradients of
//     the earlier layers are 0 until the head has moved: they all pass through head.weight).
//   CSMFusion(channels, attention_fusion = true, r = 4, norm = Group, eps = 1e-6): forward(f_dst, f_reg) -> F̂.
//     Attention: a_u (one MSCAM, shared by both inputs), a_m (a second MSCAM):
//       F_u^d = F^d ⊙ a_u(F^d), F_u^r = F^r ⊙ a_u(F^r), F̄ = (F_u^d + F_u^r)/(a_u(F^d) + a_u(F^r) + ε),
//       F̂ = F_u^d ⊙ a_m(F̄) + F_u^r ⊙ (1 − a_m(F̄))   (no factor 2); names `a_u`, `a_m`.
//     Off: F̂ = 1×1 conv 2C→C with bias of concat(F^d, F^r); name `proj`.
//   CrossSpectralMatching(channels, pose_refinement = true, attention_fusion = true, posenet_hidden = 64, r = 4,
//     norm = Group): forward(f_dst, f_src, depth, K_dst, K_src, X, t) -> CSMOutput: coarse registration with X⁻¹,
//     ξ = PoseNet(concat(f_dst, coarse), t), X̃ = X·exp(ξ), registration again with X̃⁻¹, fusion. Submodules
//     `posenet` (absent when pose_refinement is off; ξ is then 0 and X̃ = X) and `fusion`.
#include <memory>
#include <vector>

#include "../geometry/projection.hpp"
#include "../geometry/se3.hpp"
#include "../nn/channel_attention.hpp"
#include "../nn/container.hpp"
#include "../nn/conv.hpp"
#include "../nn/init.hpp"
#include "../ops/activation.hpp"
#include "../ops/arithmetic.hpp"
#include "../ops/compare.hpp"
#include "../ops/grid_sample.hpp"
#include "../ops/matmul.hpp"
#include "../ops/pool.hpp"
#include "../ops/shape_ops.hpp"

namespace gatedrccb {
namespace models {

// The align_corners flag of the CSM warp (warp_grid and grid_sample); see the header comment.
constexpr bool kCSMAlignCorners = true;

// Intrinsics B×3×3 of the image resized by (sx, sy), pixel centres at integer coordinates:
// fx' = sx·fx, fy' = sy·fy, cx' = (cx + 0.5)·sx − 0.5, cy' = (cy + 0.5)·sy − 0.5 (geometry::Intrinsics::scaled for
// tensors). Computed as A·K with A = [[sx, 0, (sx − 1)/2], [0, sy, (sy − 1)/2], [0, 0, 1]]; differentiable in K.
// For a feature map at stride S: scale_intrinsics(K, 1.0 / S, 1.0 / S).
template <class T>
Tensor<T> scale_intrinsics(const Tensor<T>& K, double sx, double sy) {
  if (!K.defined()) fail("scale_intrinsics", "K is undefined");
  if (K.dim() != 3 || K.size(1) != 3 || K.size(2) != 3) fail("scale_intrinsics", "K must be B×3×3, got ", K.shape());
  if (!(sx > 0) || !(sy > 0)) fail("scale_intrinsics", "scale factors must be positive, got ", sx, ", ", sy, " (K ", K.shape(), ")");
  Tensor<T> A = Tensor<T>::from_vector({1, 3, 3}, {T(sx), T(0), T(0.5 * (sx - 1.0)), T(0), T(sy), T(0.5 * (sy - 1.0)), T(0), T(0), T(1)});
  return matmul(A, K);
}

template <class T>
struct Registration {
  Tensor<T> features;  // N×C×H×W, the source features sampled for every destination pixel (zeros padding)
  Tensor<T> valid;     // N×1×H×W, 1 where all bilinear taps lie inside the source, else 0 (not differentiable)
  Tensor<T> grid;      // N×H×W×2, the normalised sampling grid (align_corners = kCSMAlignCorners)
};

namespace csm_detail {

template <class T>
void check_registration(const char* op, const Tensor<T>& src, const Tensor<T>& depth, const Tensor<T>& K_dst,
                        const Tensor<T>& K_src, const Tensor<T>& T_src_dst) {
  if (!src.defined() || !depth.defined() || !K_dst.defined() || !K_src.defined() || !T_src_dst.defined())
    fail(op, "an input is undefined (src_feat, depth, K_dst, K_src and T_src_dst are all required)");
  if (src.dim() != 4) fail(op, "src_feat must be N×C×Hs×Ws, got ", src.shape());
  if (depth.dim() != 4 || depth.size(1) != 1) fail(op, "depth must be N×1×H×W, got ", depth.shape());
  const int64_t N = depth.size(0);
  if (src.size(0) != N) fail(op, "src_feat ", src.shape(), " and depth ", depth.shape(), " differ in batch size");
  if (kCSMAlignCorners && (src.size(2) < 2 || src.size(3) < 2))
    fail(op, "src_feat ", src.shape(), " must be at least 2×2 (align_corners = true collapses a size-1 dim)");
  auto mats = [&](const Tensor<T>& m, int64_t r, const char* what) {
    if (m.dim() != 3 || m.size(1) != r || m.size(2) != r || (m.size(0) != N && m.size(0) != 1))
      fail(op, what, " must be ", N, "×", r, "×", r, " or 1×", r, "×", r, " (depth ", depth.shape(), "), got ", m.shape());
  };
  mats(K_dst, 3, "K_dst");
  mats(K_src, 3, "K_src");
  mats(T_src_dst, 4, "T_src_dst");
}

// grid_sample's pixel coordinate of a normalised one (grid_sample.hpp's unnormalisation for either flag).
template <class T>
Tensor<T> unnormalise(const Tensor<T>& g, int64_t size, bool align_corners) {
  if (align_corners) return (g + T(1)) * T(0.5 * double(size - 1));
  return (g + T(1)) * T(0.5 * double(size)) - T(0.5);
}

// 1 where the sample at grid (normalised, kCSMAlignCorners) lies in [0, size − 1] on both axes, ±1e-3 px.
template <class T>
Tensor<T> inside_mask(const Tensor<T>& grid, int64_t Hs, int64_t Ws) {
  NoGradGuard ng;
  const Tensor<T> g = grid.detach();
  const int64_t N = g.size(0), H = g.size(1), W = g.size(2);
  const T tol = T(1e-3);
  Tensor<T> x = unnormalise(narrow(g, 3, 0, 1), Ws, kCSMAlignCorners);
  Tensor<T> y = unnormalise(narrow(g, 3, 1, 1), Hs, kCSMAlignCorners);
  Tensor<T> m = ge(x, -tol) * le(x, T(Ws - 1) + tol) * ge(y, -tol) * le(y, T(Hs - 1) + tol);
  return reshape(m, {N, 1, H, W});  // N×H×W×1 holds the same elements in the same order as N×1×H×W
}

}  // namespace csm_detail

// Source features brought onto the destination grid, with the validity mask and the grid:
//   grid = warp_grid(depth, K_dst, K_src, T_src_dst, {Hs, Ws}, align_corners = true),
//   features = grid_sample(src_feat, grid, Bilinear, Zeros, align_corners = true).
// src_feat N×C×Hs×Ws (Hs, Ws ≥ 2) with intrinsics K_src (of that grid); depth N×1×H×W on the destination grid with
// intrinsics K_dst; T_src_dst N×4×4 maps destination to source coordinates. K and T may have batch 1.
// Differentiable in src_feat, depth, K_dst, K_src and T_src_dst.
template <class T>
Registration<T> register_features_masked(const Tensor<T>& src_feat, const Tensor<T>& depth, const Tensor<T>& K_dst,
                                         const Tensor<T>& K_src, const Tensor<T>& T_src_dst) {
  GATEDRCCB_PROFILE("CSM.register");
  csm_detail::check_registration("register_features", src_feat, depth, K_dst, K_src, T_src_dst);
  const int64_t Hs = src_feat.size(2), Ws = src_feat.size(3);
  Registration<T> r;
  r.grid = geometry::warp_grid(depth, K_dst, K_src, T_src_dst, Int2{Hs, Ws}, kCSMAlignCorners);
  r.features = grid_sample(src_feat, r.grid, SampleMode::Bilinear, PaddingMode::Zeros, kCSMAlignCorners);
  r.valid = csm_detail::inside_mask(r.grid, Hs, Ws);
  return r;
}

// The features of register_features_masked alone (no mask is computed).
template <class T>
Tensor<T> register_features(const Tensor<T>& src_feat, const Tensor<T>& depth, const Tensor<T>& K_dst,
                            const Tensor<T>& K_src, const Tensor<T>& T_src_dst) {
  GATEDRCCB_PROFILE("CSM.register");
  csm_detail::check_registration("register_features", src_feat, depth, K_dst, K_src, T_src_dst);
  const Tensor<T> grid = geometry::warp_grid(depth, K_dst, K_src, T_src_dst, Int2{src_feat.size(2), src_feat.size(3)},
                                             kCSMAlignCorners);
  return grid_sample(src_feat, grid, SampleMode::Bilinear, PaddingMode::Zeros, kCSMAlignCorners);
}

// The pose-refinement CNN: ξ = (ω, υ) N×6 from concat(f_dst, f_reg) and the time offset t.
template <class T>
class PoseNet : public nn::Module<T> {
 public:
  PoseNet(int64_t in_channels, int64_t hidden = 64, int64_t downsamples = 3, Generator& gen = default_generator())
      : nn::Module<T>("PoseNet"), in_channels(in_channels), hidden(hidden), downsamples(downsamples) {
    check(in_channels > 0 && hidden > 0, "PoseNet", "in_channels and hidden must be positive, got in_channels=",
          in_channels, ", hidden=", hidden);
    check(downsamples >= 1, "PoseNet", "downsamples must be >= 1, got ", downsamples);
    convs = this->register_module("convs", std::make_shared<nn::ModuleList<T>>());
    for (int64_t i = 0; i < downsamples; ++i) {
      const int64_t in = (i == 0 ? in_channels : hidden) + (takes_time(i) ? 1 : 0);
      layers.push_back(convs->push_back(std::make_shared<nn::Conv2d<T>>(in, hidden, 3, 2, 1, 1, 1, true, gen)));
    }
    head = this->register_module("head", std::make_shared<nn::Conv2d<T>>(hidden, 6, 1, 1, 0, 1, 1, true, gen));
    nn::init::zeros_(head->weight);
    nn::init::zeros_(head->bias);
  }

  // Whether layer i gets the time channel (every downsampling layer but the last).
  bool takes_time(int64_t i) const { return i + 1 < downsamples; }

  // f_dst, f_reg N×D×H×W (2D = in_channels), t N or N×1 (seconds) -> ξ N×6.
  Tensor<T> forward(const Tensor<T>& f_dst, const Tensor<T>& f_reg, const Tensor<T>& t) {
    GATEDRCCB_PROFILE("PoseNet");
    if (!f_dst.defined() || !f_reg.defined()) fail("PoseNet", "f_dst and f_reg must be defined");
    if (f_dst.dim() != 4 || f_dst.shape() != f_reg.shape())
      fail("PoseNet", "f_dst ", f_dst.shape(), " and f_reg ", f_reg.shape(), " must be N×C×H×W of the same shape");
    if (2 * f_dst.size(1) != in_channels)
      fail("PoseNet", "f_dst ", f_dst.shape(), " and f_reg ", f_reg.shape(), " give ", 2 * f_dst.size(1),
           " channels, expected in_channels=", in_channels);
    const int64_t N = f_dst.size(0);
    if (!t.defined() || !((t.dim() == 1 && t.size(0) == N) || (t.dim() == 2 && t.size(0) == N && t.size(1) == 1)))
      fail("PoseNet", "t must be ", N, " or ", N, "×1 (one time offset per batch item of f_dst ", f_dst.shape(), "), got ",
           t.defined() ? shape_str(t.shape()) : std::string("undefined"));
    const Tensor<T> t4 = reshape(t, {N, 1, 1, 1});
    Tensor<T> x = cat({f_dst, f_reg}, 1);
    for (int64_t i = 0; i < downsamples; ++i) {
      if (takes_time(i)) x = cat({x, expand(t4, {N, 1, x.size(2), x.size(3)})}, 1);
      x = relu(layers[size_t(i)]->forward(x));
    }
    return reshape(head->forward(adaptive_avg_pool2d(x, 1)), {N, 6});
  }
  Tensor<T> forward(const Tensor<T>& x) override {
    fail("PoseNet", "forward takes (f_dst, f_reg, t), got one input of shape ", x.shape());
  }
  Tensor<T> operator()(const Tensor<T>& f_dst, const Tensor<T>& f_reg, const Tensor<T>& t) {
    return forward(f_dst, f_reg, t);
  }

  int64_t in_channels, hidden, downsamples;
  std::shared_ptr<nn::ModuleList<T>> convs;             // `convs.{i}`
  std::vector<std::shared_ptr<nn::Conv2d<T>>> layers;  // the same modules, typed
  std::shared_ptr<nn::Conv2d<T>> head;
};

// The fusion of the target features with the registered ones (attention or 1×1 conv).
template <class T>
class CSMFusion : public nn::Module<T> {
 public:
  // The intermediate values of the attention path (for inspection and tests).
  struct Parts {
    Tensor<T> gate_dst, gate_reg;  // a_u(F^d), a_u(F^r)
    Tensor<T> mean;                // F̄
    Tensor<T> gate_m;              // a_m(F̄)
    Tensor<T> fused;               // F̂
  };

  explicit CSMFusion(int64_t channels, bool attention_fusion = true, int64_t r = 4,
                     nn::AttentionNorm norm = nn::AttentionNorm::Group, double eps = 1e-6,
                     Generator& gen = default_generator())
      : nn::Module<T>("CSMFusion"), channels(channels), attention_fusion(attention_fusion), eps(eps) {
    check(channels > 0, "CSMFusion", "channels must be positive, got ", channels);
    check(eps >= 0, "CSMFusion", "eps must be >= 0, got ", eps);
    if (attention_fusion) {
      a_u = this->register_module("a_u", std::make_shared<nn::MSCAM<T>>(channels, r, norm, gen));
      a_m = this->register_module("a_m", std::make_shared<nn::MSCAM<T>>(channels, r, norm, gen));
    } else {
      proj = this->register_module("proj", std::make_shared<nn::Conv2d<T>>(2 * channels, channels, 1, 1, 0, 1, 1, true, gen));
    }
  }

  // f_dst, f_reg N×C×H×W -> F̂ N×C×H×W.
  Tensor<T> forward(const Tensor<T>& f_dst, const Tensor<T>& f_reg) {
    GATEDRCCB_PROFILE("CSMFusion");
    check_inputs(f_dst, f_reg);
    if (!attention_fusion) return proj->forward(cat({f_dst, f_reg}, 1));
    return attend(f_dst, f_reg).fused;
  }
  // The attention path's intermediates (throws when attention_fusion is off).
  Parts forward_parts(const Tensor<T>& f_dst, const Tensor<T>& f_reg) {
    check_inputs(f_dst, f_reg);
    if (!attention_fusion) fail("CSMFusion", "forward_parts needs attention_fusion = true");
    return attend(f_dst, f_reg);
  }
  Tensor<T> forward(const Tensor<T>& x) override {
    fail("CSMFusion", "forward takes two inputs (f_dst, f_reg), got one of shape ", x.shape());
  }
  Tensor<T> operator()(const Tensor<T>& f_dst, const Tensor<T>& f_reg) { return forward(f_dst, f_reg); }

  int64_t channels;
  bool attention_fusion;
  double eps;
  std::shared_ptr<nn::MSCAM<T>> a_u, a_m;  // attention_fusion
  std::shared_ptr<nn::Conv2d<T>> proj;     // !attention_fusion

 private:
  void check_inputs(const Tensor<T>& f_dst, const Tensor<T>& f_reg) const {
    if (!f_dst.defined() || !f_reg.defined()) fail("CSMFusion", "f_dst and f_reg must be defined");
    if (f_dst.shape() != f_reg.shape())
      fail("CSMFusion", "inputs ", f_dst.shape(), " and ", f_reg.shape(), " must have the same shape");
    if (f_dst.dim() != 4 || f_dst.size(1) != channels)
      fail("CSMFusion", "input ", f_dst.shape(), " must be N×", channels, "×H×W");
  }
  Parts attend(const Tensor<T>& f_dst, const Tensor<T>& f_reg) {
    Parts p;
    p.gate_dst = a_u->forward(f_dst);
    p.gate_reg = a_u->forward(f_reg);
    const Tensor<T> ud = f_dst * p.gate_dst, ur = f_reg * p.gate_reg;
    p.mean = (ud + ur) / (p.gate_dst + p.gate_reg + T(eps));
    p.gate_m = a_m->forward(p.mean);
    p.fused = ud * p.gate_m + ur * (1 - p.gate_m);
    return p;
  }
};

template <class T>
struct CSMOutput {
  Tensor<T> fused;       // F̂, N×C×H×W
  Tensor<T> registered;  // F^{src|dst}: the source features registered with X̃, N×C×H×W
  Tensor<T> xi;          // ξ N×6 = (ω, υ); zeros when pose refinement is off
  Tensor<T> X_refined;   // X̃ = X·exp(ξ), N×4×4 (X broadcast to N when refinement is off)
  Tensor<T> coarse;      // the registration with X (PoseNet's input); the same tensor as `registered` when off
  Tensor<T> valid;       // N×1×H×W, the validity mask of `registered` (not differentiable)
};

template <class T>
class CrossSpectralMatching : public nn::Module<T> {
 public:
  explicit CrossSpectralMatching(int64_t channels, bool pose_refinement = true, bool attention_fusion = true,
                                 int64_t posenet_hidden = 64, int64_t r = 4,
                                 nn::AttentionNorm norm = nn::AttentionNorm::Group, Generator& gen = default_generator())
      : nn::Module<T>("CrossSpectralMatching"),
        channels(channels),
        pose_refinement(pose_refinement),
        attention_fusion(attention_fusion) {
    check(channels > 0, "CrossSpectralMatching", "channels must be positive, got ", channels);
    if (pose_refinement) posenet = this->register_module("posenet", std::make_shared<PoseNet<T>>(2 * channels, posenet_hidden, 3, gen));
    fusion = this->register_module("fusion", std::make_shared<CSMFusion<T>>(channels, attention_fusion, r, norm, 1e-6, gen));
  }

  // f_dst N×C×H×W: the target features (F^g_l) on the target grid, intrinsics K_dst;
  // f_src N×C×Hs×Ws: the other modality's features (F^c_l) on their own grid, intrinsics K_src;
  // depth N×1×H×W: the current depth on the target grid;
  // X N×4×4 (or 1×4×4): source camera → target camera (X_{c→g}: p_dst = X·p_src);
  // t N or N×1: the time offset between the exposures, seconds (ignored, and may be undefined, without pose
  // refinement).
  CSMOutput<T> forward(const Tensor<T>& f_dst, const Tensor<T>& f_src, const Tensor<T>& depth, const Tensor<T>& K_dst,
                       const Tensor<T>& K_src, const Tensor<T>& X, const Tensor<T>& t) {
    GATEDRCCB_PROFILE("CrossSpectralMatching");
    const char* op = "CrossSpectralMatching";
    if (!f_dst.defined() || !f_src.defined() || !depth.defined() || !X.defined())
      fail(op, "f_dst, f_src, depth and X must be defined");
    if (f_dst.dim() != 4 || f_dst.size(1) != channels) fail(op, "f_dst must be N×", channels, "×H×W, got ", f_dst.shape());
    if (f_src.dim() != 4 || f_src.size(1) != channels || f_src.size(0) != f_dst.size(0))
      fail(op, "f_src must be ", f_dst.size(0), "×", channels, "×Hs×Ws (f_dst ", f_dst.shape(), "), got ", f_src.shape());
    if (depth.dim() != 4 || depth.size(0) != f_dst.size(0) || depth.size(1) != 1 || depth.size(2) != f_dst.size(2) ||
        depth.size(3) != f_dst.size(3))
      fail(op, "depth must be ", f_dst.size(0), "×1×", f_dst.size(2), "×", f_dst.size(3), " (f_dst ", f_dst.shape(),
           "), got ", depth.shape());
    const int64_t N = f_dst.size(0);
    if (X.dim() != 3 || X.size(1) != 4 || X.size(2) != 4 || (X.size(0) != N && X.size(0) != 1))
      fail(op, "X must be ", N, "×4×4 or 1×4×4 (f_dst ", f_dst.shape(), "), got ", X.shape());

    CSMOutput<T> o;
    Registration<T> coarse = register_features_masked(f_src, depth, K_dst, K_src, geometry::inverse(X));
    o.coarse = coarse.features;
    if (pose_refinement) {
      o.xi = posenet->forward(f_dst, coarse.features, t);
      o.X_refined = geometry::compose(X, geometry::se3_exp(o.xi));
      Registration<T> fine = register_features_masked(f_src, depth, K_dst, K_src, geometry::inverse(o.X_refined));
      o.registered = fine.features;
      o.valid = fine.valid;
    } else {
      o.xi = Tensor<T>::zeros({N, 6});
      o.X_refined = X.size(0) == N ? X : expand(X, {N, 4, 4});
      o.registered = coarse.features;
      o.valid = coarse.valid;
    }
    o.fused = fusion->forward(f_dst, o.registered);
    return o;
  }
  Tensor<T> forward(const Tensor<T>& x) override {
    fail("CrossSpectralMatching", "forward takes (f_dst, f_src, depth, K_dst, K_src, X, t), got one input of shape ",
         x.shape());
  }

  int64_t channels;
  bool pose_refinement, attention_fusion;
  std::shared_ptr<PoseNet<T>> posenet;  // null without pose refinement
  std::shared_ptr<CSMFusion<T>> fusion;
};

}  // namespace models
}  // namespace gatedrccb
