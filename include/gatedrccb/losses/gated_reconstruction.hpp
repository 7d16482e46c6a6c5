#pragma once
// The gated reconstruction term of the paper's §4.3 (docs/NETWORK.md, "Losses"; image formation in
// docs/IMAGING.md, the SNR mask in docs/GATED.md, "Gated2Gated's training signals"):
//   gated_reconstruction(albedo α̃ N×1×H×W, ambient Λ̃ N×1×H×W, depth z N×1×H×W, GatingConfig)
//       -> Ĩ N×3×H×W, Ĩ_k = clip(α̃·C_k(z) + Λ̃ + D_k, 0, 1), C_k = imaging::gating_profile (analytic or Chebyshev).
//     It is imaging::gated_image, the existing elementwise op with its own backward (d/dα̃ = C_k, d/dΛ̃ = 1,
//     d/dz = α̃·dC_k/dz from gating_profile's analytic derivative; the clip passes gradient strictly inside
//     (0, 1)), so the simulator and the loss share one formula. Depth is in metres (clamped to [0, 250] m inside
//     C_k, with derivative 0 outside); the paper folds D_k into Λ̃, the project keeps it explicit.
//   snr_mask(slices N×3×H×W) -> N×1×H×W, 1 where max_k I_k − min_k I_k > 0.04 and max_k I_k < 0.98 (normalised
//     intensities), else 0; no gradient (the slices are data).
//   reconstruction_loss(albedo, ambient, depth, slices N×3×H×W, passive N×1×H×W, cfg, valid = {})
//       = L_slices + L_ambient with, M = snr_mask(slices) ⊙ valid,
//         L_slices  = masked_mean(L_p(M ⊙ Ĩ, M ⊙ I), M)      (M broadcast over the 3 slices; L_p channel-averaged),
//         L_ambient = masked_mean(L_p(Λ̃, Λ^{k0}), valid)     (the passive capture, valid everywhere the crop is).
//     The masked means divide by Σ M (Σ valid) over the whole batch (ssim.hpp's masked_mean): Gated2Gated
//     averages over all pixels with the masked ones counted as zeros, which makes the term shrink with the share
//     of masked pixels (night scenes, sky); the paper writes L_p of the masked images, so the masked pixels are
//     zeroed inside L_p too (their 3×3 SSIM windows at the mask's edge see zeros, as the paper's). `valid` is the
//     trainer's crop/padding mask (undefined: all pixels). Equal weights, as the paper's L_recon; the terms are
//     reported apart (ReconstructionTerms) for logging.
// All maps are on the gated camera's grid: the trainer brings the predicted depth of a full-resolution target
// (s = 3) down to the gated resolution before calling. Non-finite inputs throw, naming the loss and the tensor.
#include <algorithm>

#include "../imaging/gated_image.hpp"
#include "../imaging/gating.hpp"
#include "../ops/arithmetic.hpp"
#include "../ops/reduce.hpp"
#include "ssim.hpp"

namespace gatedrccb {
namespace losses {

inline constexpr double kSNRMinContrast = 0.04;  // max_k I_k − min_k I_k must exceed this
inline constexpr double kSNRMaxIntensity = 0.98;  // and max_k I_k stay below this (saturation)

template <class T>
struct ReconstructionTerms {
  Tensor<T> total;    // slices + ambient, a scalar
  Tensor<T> slices;   // masked_mean(L_p(M ⊙ Ĩ, M ⊙ I), M)
  Tensor<T> ambient;  // masked_mean(L_p(Λ̃, Λ^{k0}), valid)
  Tensor<T> mask;     // M = snr_mask(slices) ⊙ valid, N×1×H×W (no gradient)
  Tensor<T> image;    // Ĩ, N×3×H×W
};

namespace detail {

// albedo, ambient, depth: N×1×H×W of one shape, finite.
template <class T>
void check_reconstruction_maps(const Tensor<T>& albedo, const Tensor<T>& ambient, const Tensor<T>& depth,
                               const char* op) {
  check_depth(depth, op, "depth");
  check(albedo.defined() && albedo.shape() == depth.shape(), op, "albedo ",
        shape_or_empty(albedo.defined(), albedo.shape()), " must have the depth's shape ", depth.shape());
  check(ambient.defined() && ambient.shape() == depth.shape(), op, "ambient ",
        shape_or_empty(ambient.defined(), ambient.shape()), " must have the depth's shape ", depth.shape());
  check_finite(albedo, op, "albedo");
  check_finite(ambient, op, "ambient");
}

template <class T>
Tensor<T> snr_mask_unchecked(const Tensor<T>& slices) {
  const Tensor<T> s = slices.detached_contiguous();
  const int64_t N = s.size(0), K = s.size(1), HW = s.size(2) * s.size(3);
  Tensor<T> m = Tensor<T>::empty({N, 1, s.size(2), s.size(3)});
  for (int64_t n = 0; n < N; ++n)
    for (int64_t p = 0; p < HW; ++p) {
      T lo = s.data()[n * K * HW + p], hi = lo;
      for (int64_t k = 1; k < K; ++k) {
        const T v = s.data()[(n * K + k) * HW + p];
        lo = std::min(lo, v);
        hi = std::max(hi, v);
      }
      m.data()[n * HW + p] = (double(hi) - double(lo) > kSNRMinContrast && double(hi) < kSNRMaxIntensity) ? T(1) : T(0);
    }
  return m;
}

}  // namespace detail

// Ĩ = clip(α̃·C_k(z) + Λ̃ + D_k, 0, 1), N×3×H×W, differentiable in albedo, ambient and depth.
template <class T>
Tensor<T> gated_reconstruction(const Tensor<T>& albedo, const Tensor<T>& ambient, const Tensor<T>& depth,
                               const imaging::GatingConfig& cfg = imaging::GatingConfig::defaults()) {
  const char* op = "gated_reconstruction";
  detail::check_reconstruction_maps(albedo, ambient, depth, op);
  cfg.validate(op);
  return imaging::gated_image(depth, albedo, ambient, cfg);
}

// The SNR mask of the measured slices N×3×H×W: N×1×H×W of 0/1, no gradient.
template <class T>
Tensor<T> snr_mask(const Tensor<T>& slices) {
  const char* op = "snr_mask";
  check(slices.defined() && slices.dim() == 4 && slices.size(1) == imaging::kNumSlices, op, "slices ",
        detail::shape_or_empty(slices.defined(), slices.shape()), " must be N×3×H×W");
  detail::check_finite(slices, op, "slices");
  return detail::snr_mask_unchecked(slices);
}

// L_recon with its two terms (see the file comment).
template <class T>
ReconstructionTerms<T> reconstruction_loss_terms(const Tensor<T>& albedo, const Tensor<T>& ambient,
                                                 const Tensor<T>& depth, const Tensor<T>& slices,
                                                 const Tensor<T>& passive,
                                                 const imaging::GatingConfig& cfg = imaging::GatingConfig::defaults(),
                                                 const Tensor<T>& valid = {}) {
  const char* op = "reconstruction_loss";
  detail::check_reconstruction_maps(albedo, ambient, depth, op);
  const int64_t N = depth.size(0), H = depth.size(2), W = depth.size(3);
  check(H >= 2 && W >= 2, op, "depth ", depth.shape(), " must be at least 2×2 (3×3 windows, reflection padding)");
  check(slices.defined() && slices.shape() == Shape{N, imaging::kNumSlices, H, W}, op, "slices ",
        detail::shape_or_empty(slices.defined(), slices.shape()), " must be N×3×H×W = ", Shape{N, imaging::kNumSlices, H, W});
  check(passive.defined() && passive.shape() == depth.shape(), op, "passive ",
        detail::shape_or_empty(passive.defined(), passive.shape()), " must have the depth's shape ", depth.shape());
  detail::check_finite(slices, op, "slices");
  detail::check_finite(passive, op, "passive");
  detail::check_mask(valid, N, H, W, op, "valid");
  cfg.validate(op);
  ReconstructionTerms<T> r;
  r.image = imaging::gated_image(depth, albedo, ambient, cfg);
  r.mask = detail::mask_product(detail::snr_mask_unchecked(slices), valid);
  const Tensor<T> measured = slices * r.mask;
  r.slices = detail::masked_mean_unchecked(detail::photometric_map(r.image * r.mask, measured), r.mask);
  detail::check_term(r.slices, op, "slice-reconstruction");
  r.ambient = detail::masked_mean_unchecked(detail::photometric_map(ambient, passive), valid);
  detail::check_term(r.ambient, op, "ambient");
  r.total = r.slices + r.ambient;
  return r;
}

// L_recon = L_slices + L_ambient, a scalar.
template <class T>
Tensor<T> reconstruction_loss(const Tensor<T>& albedo, const Tensor<T>& ambient, const Tensor<T>& depth,
                              const Tensor<T>& slices, const Tensor<T>& passive,
                              const imaging::GatingConfig& cfg = imaging::GatingConfig::defaults(),
                              const Tensor<T>& valid = {}) {
  return reconstruction_loss_terms(albedo, ambient, depth, slices, passive, cfg, valid).total;
}

}  // namespace losses
}  // namespace gatedrccb
