#pragma once
// interpolate (torch.nn.functional.interpolate with `size`, no scale_factor: a deviation, docs/API.md) on N×C×H×W.
// Source coordinates exactly as PyTorch 1.13 on the CPU:
//  * Nearest: src = min(floor(dst · (in/out)), in - 1) with the scale in float (out == in: identity; out == 2·in:
//    dst / 2); align_corners must be false.
//  * Bilinear: align_corners true: src = dst · (in-1)/(out-1) (0 when out == 1); false: src = max((dst + 0.5) ·
//    in/out - 0.5, 0). i0 = floor(src), i1 = i0 + 1 clamped to in - 1, λ = src - i0; out == in is the identity.
// Backward scatters each output gradient to its source taps; one block per plane, so sums are in a fixed order.
#include <algorithm>
#include <cmath>
#include <vector>

#include "../core/instances.hpp"
#include "../core/tensor.hpp"

namespace gatedrccb {

enum class InterpMode { Nearest, Bilinear };

namespace detail {

// Taps along one axis: out index o reads in[i0[o]]·l0[o] + in[i1[o]]·l1[o].
template <class T>
struct Taps1d {
  std::vector<int64_t> i0, i1;
  std::vector<T> l0, l1;
};

template <class T>
Taps1d<T> interp_taps(int64_t in, int64_t out, InterpMode mode, bool align_corners) {
  Taps1d<T> t;
  t.i0.resize(size_t(out)), t.i1.resize(size_t(out)), t.l0.resize(size_t(out)), t.l1.resize(size_t(out));
  for (int64_t o = 0; o < out; ++o) {
    int64_t i0, i1;
    T l1;
    if (mode == InterpMode::Nearest) {
      if (out == in)
        i0 = o;
      else if (out == 2 * in)
        i0 = o >> 1;
      else {
        const float scale = float(in) / float(out);
        i0 = std::min<int64_t>(int64_t(std::floor(float(o) * scale)), in - 1);
      }
      i1 = i0;
      l1 = T(0);
    } else if (out == in) {
      i0 = i1 = o;
      l1 = T(0);
    } else {
      T src;
      if (align_corners) {
        const T scale = out > 1 ? T(in - 1) / T(out - 1) : T(0);
        src = scale * T(o);
      } else {
        const T scale = T(in) / T(out);
        src = std::max(scale * (T(o) + T(0.5)) - T(0.5), T(0));
      }
      i0 = int64_t(src);
      i1 = i0 + (i0 < in - 1 ? 1 : 0);
      l1 = std::min(std::max(src - T(i0), T(0)), T(1));
    }
    t.i0[size_t(o)] = i0, t.i1[size_t(o)] = i1, t.l1[size_t(o)] = l1, t.l0[size_t(o)] = T(1) - l1;
  }
  return t;
}

}  // namespace detail

template <class T>
Tensor<T> interpolate(const Tensor<T>& input, Int2 size, InterpMode mode, bool align_corners) {
  GATEDRCCB_PROFILE("interpolate");
  const char* op = "interpolate";
  check(input.defined(), op, "input is undefined");
  check(input.dim() == 4, op, "input must be 4-d N×C×H×W, got ", input.shape());
  check(size.h > 0 && size.w > 0, op, "size must be positive, got (", size.h, ",", size.w, ") for input ",
        input.shape());
  if (mode == InterpMode::Nearest && align_corners)
    fail(op, "align_corners=true is only valid with Bilinear mode, not Nearest (input ", input.shape(), ")");
  const int64_t N = input.size(0), C = input.size(1), H = input.size(2), W = input.size(3);
  check(H > 0 && W > 0, op, "input ", input.shape(), " has an empty plane");
  const int64_t Ho = size.h, Wo = size.w, planes = N * C, HW = H * W, L = Ho * Wo;
  auto th = std::make_shared<detail::Taps1d<T>>(detail::interp_taps<T>(H, Ho, mode, align_corners));
  auto tw = std::make_shared<detail::Taps1d<T>>(detail::interp_taps<T>(W, Wo, mode, align_corners));
  Tensor<T> x = input.detached_contiguous();
  Tensor<T> out = Tensor<T>::empty({N, C, Ho, Wo});
  const T* xp = x.data();
  T* opp = out.data();
  const bool nearest = mode == InterpMode::Nearest;
  const int64_t grain = std::max<int64_t>(1, 8192 / std::max<int64_t>(L, 1));
  parallel_for(0, planes, grain, [&](int64_t b, int64_t e) {
    const auto& ah = *th;
    const auto& aw = *tw;
    for (int64_t p = b; p < e; ++p) {
      const T* xpl = xp + p * HW;
      T* o = opp + p * L;
      for (int64_t oh = 0; oh < Ho; ++oh) {
        const T* r0 = xpl + ah.i0[size_t(oh)] * W;
        const T* r1 = xpl + ah.i1[size_t(oh)] * W;
        const T h0 = ah.l0[size_t(oh)], h1 = ah.l1[size_t(oh)];
        T* orow = o + oh * Wo;
        if (nearest) {
          for (int64_t ow = 0; ow < Wo; ++ow) orow[ow] = r0[aw.i0[size_t(ow)]];
        } else {
          for (int64_t ow = 0; ow < Wo; ++ow) {
            const int64_t c0 = aw.i0[size_t(ow)], c1 = aw.i1[size_t(ow)];
            const T w0 = aw.l0[size_t(ow)], w1 = aw.l1[size_t(ow)];
            orow[ow] = h0 * (w0 * r0[c0] + w1 * r0[c1]) + h1 * (w0 * r1[c0] + w1 * r1[c1]);
          }
        }
      }
    }
  });
  if (autograd::should_record<T>({&input})) {
    Shape in_shape = input.shape();
    autograd::record<T>(out, op, {input}, [in_shape, th, tw, nearest, planes, H, W, Ho, Wo](
                                              const Tensor<T>& gout, const std::vector<bool>&) {
      Tensor<T> gy = gout.detached_contiguous();
      Tensor<T> gx = Tensor<T>::zeros(in_shape);
      const T* gp = gy.data();
      T* xp = gx.data();
      const int64_t HW = H * W, L = Ho * Wo;
      const int64_t grain = std::max<int64_t>(1, 8192 / std::max<int64_t>(L, 1));
      parallel_for(0, planes, grain, [&](int64_t b, int64_t e) {
        const auto& ah = *th;
        const auto& aw = *tw;
        for (int64_t p = b; p < e; ++p) {
          T* xpl = xp + p * HW;
          const T* g = gp + p * L;
          for (int64_t oh = 0; oh < Ho; ++oh) {
            T* r0 = xpl + ah.i0[size_t(oh)] * W;
            T* r1 = xpl + ah.i1[size_t(oh)] * W;
            const T h0 = ah.l0[size_t(oh)], h1 = ah.l1[size_t(oh)];
            const T* grow = g + oh * Wo;
            if (nearest) {
              for (int64_t ow = 0; ow < Wo; ++ow) r0[aw.i0[size_t(ow)]] += grow[ow];
            } else {
              for (int64_t ow = 0; ow < Wo; ++ow) {
                const int64_t c0 = aw.i0[size_t(ow)], c1 = aw.i1[size_t(ow)];
                const T w0 = aw.l0[size_t(ow)], w1 = aw.l1[size_t(ow)], v = grow[ow];
                r0[c0] += h0 * w0 * v;
                r0[c1] += h0 * w1 * v;
                r1[c0] += h1 * w0 * v;
                r1[c1] += h1 * w1 * v;
              }
            }
          }
        }
      });
      return std::vector<Tensor<T>>{gx};
    });
  }
  return out;
}

}  // namespace gatedrccb

// The specialisations the compiled component instantiates once (core/instances.hpp).
#define GATEDRCCB_INTERPOLATE_INSTANCES(X, T) \
  X Tensor<T> interpolate<T>(const Tensor<T>&, Int2, InterpMode, bool);
namespace gatedrccb {
GATEDRCCB_EXTERN_INSTANCES(GATEDRCCB_INTERPOLATE_INSTANCES)
}  // namespace gatedrccb
