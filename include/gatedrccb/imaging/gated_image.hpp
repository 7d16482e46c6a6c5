#pragma once
// The gated image formation of docs/IMAGING.md as differentiable Tensor ops (the reconstruction loss uses them):
//   gating_profiles(z)              : N×1×H×W depth [m] -> N×3×H×W C_k(z)            (d/dz)
//   gated_image(z, α, Λ)            : I_k = clip(α·C_k(z) + Λ + D_k, 0, 1), N×3×H×W   (d/dz, d/dα, d/dΛ)
// z, α and Λ are N×1×H×W (Λ may also be N×3×H×W, one ambient per slice). The clip's gradient is 1 strictly inside
// (0, 1) and 0 outside, as clamp's in PyTorch. Plain double versions for the simulator are in gating.hpp.
#include <vector>

#include "../core/autograd.hpp"
#include "../core/parallel.hpp"
#include "../core/tensor.hpp"
#include "gating.hpp"

namespace gatedrccb::imaging {

namespace detail {
template <class T>
void check_depth_map(const Tensor<T>& z, const char* op, const char* what) {
  check(z.defined(), op, what, " is undefined");
  check(z.dim() == 4 && z.size(1) == 1, op, what, " must be N×1×H×W, got ", z.shape());
}
}  // namespace detail

// C_k(z) for k = 0, 1, 2: N×1×H×W -> N×3×H×W, differentiable in z.
template <class T>
Tensor<T> gating_profiles(const Tensor<T>& depth, const GatingConfig& cfg = GatingConfig::defaults()) {
  const char* op = "gating_profiles";
  detail::check_depth_map(depth, op, "depth");
  cfg.validate("gating_profiles");
  const int64_t n = depth.size(0), hw = depth.size(2) * depth.size(3);
  const Tensor<T> zc = depth.detached_contiguous();
  Tensor<T> out = Tensor<T>::empty({n, 3, depth.size(2), depth.size(3)});
  const bool rec = autograd::should_record<T>({&depth});
  Tensor<T> dcz = rec ? Tensor<T>::empty(out.shape()) : Tensor<T>();
  const T* zp = zc.data();
  T* op_ = out.data();
  T* dp = rec ? dcz.data() : nullptr;
  parallel_for(0, n * hw, grain_for(40), [&](int64_t b, int64_t e) {
    for (int64_t i = b; i < e; ++i) {
      const int64_t img = i / hw, p = i % hw;
      for (int k = 0; k < 3; ++k) {
        double d;
        const int64_t o = (img * 3 + k) * hw + p;
        op_[o] = T(gating_profile(cfg, k, double(zp[i]), &d));
        if (dp) dp[o] = T(d);
      }
    }
  });
  if (rec) {
    autograd::record<T>(out, "gating_profiles", {depth}, [dcz, n, hw, shape = depth.shape()](const Tensor<T>& g, const std::vector<bool>&) {
      const Tensor<T> gc = g.detached_contiguous();
      Tensor<T> gz = Tensor<T>::empty(shape);
      const T* gp = gc.data();
      const T* dp = dcz.data();
      T* o = gz.data();
      parallel_for(0, n * hw, grain_for(8), [&](int64_t b, int64_t e) {
        for (int64_t i = b; i < e; ++i) {
          const int64_t img = i / hw, p = i % hw;
          T s = 0;
          for (int k = 0; k < 3; ++k) s += gp[(img * 3 + k) * hw + p] * dp[(img * 3 + k) * hw + p];
          o[i] = s;
        }
      });
      return std::vector<Tensor<T>>{gz};
    });
  }
  return out;
}

// I_k = clip(α·C_k(z) + Λ + D_k, 0, 1) (docs/IMAGING.md's one convention), N×3×H×W; differentiable in z, α, Λ.
template <class T>
Tensor<T> gated_image(const Tensor<T>& depth, const Tensor<T>& albedo, const Tensor<T>& ambient,
                      const GatingConfig& cfg = GatingConfig::defaults()) {
  const char* op = "gated_image";
  detail::check_depth_map(depth, op, "depth");
  check(albedo.defined() && albedo.shape() == depth.shape(), op, "albedo ",
        albedo.defined() ? albedo.shape() : Shape{}, " must have the depth's shape ", depth.shape());
  check(ambient.defined() && ambient.dim() == 4 && ambient.size(0) == depth.size(0) &&
            (ambient.size(1) == 1 || ambient.size(1) == 3) && ambient.size(2) == depth.size(2) &&
            ambient.size(3) == depth.size(3),
        op, "ambient ", ambient.defined() ? ambient.shape() : Shape{}, " must be N×1×H×W or N×3×H×W for depth ",
        depth.shape());
  cfg.validate("gated_image");
  const int64_t n = depth.size(0), hw = depth.size(2) * depth.size(3), ca = ambient.size(1);
  const Tensor<T> zc = depth.detached_contiguous(), ac = albedo.detached_contiguous(),
                  lc = ambient.detached_contiguous();
  Tensor<T> out = Tensor<T>::empty({n, 3, depth.size(2), depth.size(3)});
  const bool rec = autograd::should_record<T>({&depth, &albedo, &ambient});
  // Saved for backward: C_k, dC_k/dz and the pass-through mask of the clip (as 0/1).
  Tensor<T> cs = rec ? Tensor<T>::empty(out.shape()) : Tensor<T>();
  Tensor<T> ds = rec ? Tensor<T>::empty(out.shape()) : Tensor<T>();
  Tensor<T> ms = rec ? Tensor<T>::empty(out.shape()) : Tensor<T>();
  const T *zp = zc.data(), *ap = ac.data(), *lp = lc.data();
  T* o = out.data();
  parallel_for(0, n * hw, grain_for(40), [&](int64_t b, int64_t e) {
    for (int64_t i = b; i < e; ++i) {
      const int64_t img = i / hw, p = i % hw;
      for (int k = 0; k < 3; ++k) {
        double d;
        const double c = gating_profile(cfg, k, double(zp[i]), &d);
        const int64_t oi = (img * 3 + k) * hw + p;
        const double lam = double(lp[(img * ca + (ca == 3 ? k : 0)) * hw + p]);
        const double v = double(ap[i]) * c + lam + cfg.dark[size_t(k)];
        o[oi] = v != v ? T(v) : T(std::min(1.0, std::max(0.0, v)));
        if (rec) {
          cs.data()[oi] = T(c);
          ds.data()[oi] = T(d);
          ms.data()[oi] = (v > 0.0 && v < 1.0) ? T(1) : T(0);
        }
      }
    }
  });
  if (rec) {
    autograd::record<T>(
        out, "gated_image", {depth, albedo, ambient},
        [cs, ds, ms, a = albedo.detach(), n, hw, ca, zshape = depth.shape(), lshape = ambient.shape()](
            const Tensor<T>& g, const std::vector<bool>& need) {
          const Tensor<T> gc = g.detached_contiguous(), acc = a.detached_contiguous();
          Tensor<T> gz = need[0] ? Tensor<T>::empty(zshape) : Tensor<T>();
          Tensor<T> ga = need[1] ? Tensor<T>::empty(zshape) : Tensor<T>();
          Tensor<T> gl = need[2] ? Tensor<T>::empty(lshape) : Tensor<T>();
          const T *gp = gc.data(), *cp = cs.data(), *dp = ds.data(), *mp = ms.data(), *alb = acc.data();
          parallel_for(0, n * hw, grain_for(12), [&](int64_t b, int64_t e) {
            for (int64_t i = b; i < e; ++i) {
              const int64_t img = i / hw, p = i % hw;
              T sz = 0, sa = 0, sl = 0;
              for (int k = 0; k < 3; ++k) {
                const int64_t oi = (img * 3 + k) * hw + p;
                const T gm = gp[oi] * mp[oi];
                sz += gm * alb[i] * dp[oi];
                sa += gm * cp[oi];
                if (ca == 3 && need[2]) gl.data()[oi] = gm;
                sl += gm;
              }
              if (need[0]) gz.data()[i] = sz;
              if (need[1]) ga.data()[i] = sa;
              if (need[2] && ca == 1) gl.data()[i] = sl;
            }
          });
          return std::vector<Tensor<T>>{gz, ga, gl};
        });
  }
  return out;
}

}  // namespace gatedrccb::imaging
