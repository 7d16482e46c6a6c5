#pragma once
// convex_upsample(flow N×C×H×W, mask N×(9·f·f)×H×W, f) -> N×C×(f·H)×(f·W): RAFT/CREStereo convex upsampling
// (reference/crestereo.md §4), fused. Mask channel k·f² + i·f + j holds the logit of 3×3 neighbour k (row-major,
// top-left first) for sub-pixel (i, j); a softmax over k gives convex weights, and
//   out(c, f·y + i, f·x + j) = Σ_k softmax_k(y, x, i, j) · f·flow(c, y + k/3 - 1, x + k%3 - 1),
// with neighbours outside the map counting as zero flow (unfold with zero padding), so a constant flow c comes out
// as f·c inside and is pulled towards 0 at the border.
// Backward: the mask gradient is per (pixel, sub-pixel) (softmax Jacobian); the flow gradient is a gather over
// the 3×3 coarse pixels whose neighbourhoods contain a pixel. Both are written by the block owning the pixel:
// deterministic for any thread count. The forward keeps the softmax weights for the backward (no second exp).
#include <cmath>
#include <vector>

#include "kernels.hpp"

namespace gatedrccb {

template <class T>
Tensor<T> convex_upsample(const Tensor<T>& flow, const Tensor<T>& mask, int64_t factor) {
  const char* op = "convex_upsample";
  check(flow.dim() == 4, op, "flow must be N×C×H×W, got ", flow.shape());
  check(factor >= 1, op, "factor must be >= 1, got ", factor);
  const Shape& fs = flow.shape();
  const int64_t N = fs[0], C = fs[1], H = fs[2], W = fs[3], f = factor, F2 = f * f, P = H * W;
  const Shape want{N, 9 * F2, H, W};
  check(mask.dim() == 4 && mask.shape() == want, op, "mask must be N×(9·f·f)×H×W = ", want, " for flow ", fs,
        " and factor ", f, ", got ", mask.shape());
  const int64_t Ho = f * H, Wo = f * W;
  Tensor<T> out = Tensor<T>::empty({N, C, Ho, Wo});
  Tensor<T> sm = Tensor<T>::empty(want);  // softmax over k, same layout as the mask
  const Tensor<T> fl = flow.detached_contiguous(), mk = mask.detached_contiguous();
  const T scale = T(f);
  {
    const T* M = mk.data();
    const T* Fp = fl.data();
    T* S = sm.data();
    T* Y = out.data();
    parallel_for(0, N * H, 1, [&](int64_t r0, int64_t r1) {
      for (int64_t r = r0; r < r1; ++r) {
        const int64_t n = r / H, y = r % H;
        for (int64_t x = 0; x < W; ++x) {
          const int64_t p = y * W + x;
          // The 9 neighbours' f·flow for every channel are read per sub-pixel from the source (C is small: 2).
          for (int64_t s = 0; s < F2; ++s) {
            const T* m = M + (n * 9 * F2 + s) * P + p;
            T* sp = S + (n * 9 * F2 + s) * P + p;
            T mx = m[0];
            for (int k = 1; k < 9; ++k) mx = std::max(mx, m[k * F2 * P]);
            T e[9], sum = T(0);
            for (int k = 0; k < 9; ++k) {
              e[k] = std::exp(m[k * F2 * P] - mx);
              sum += e[k];
            }
            for (int k = 0; k < 9; ++k) sp[k * F2 * P] = e[k] = e[k] / sum;
            const int64_t oy = f * y + s / f, ox = f * x + s % f;
            for (int64_t c = 0; c < C; ++c) {
              const T* src = Fp + (n * C + c) * P;
              T v = T(0);
              for (int k = 0; k < 9; ++k) {
                const int64_t yy = y + k / 3 - 1, xx = x + k % 3 - 1;
                const T nb = (yy >= 0 && yy < H && xx >= 0 && xx < W) ? scale * src[yy * W + xx] : T(0);
                v += e[k] * nb;
              }
              Y[((n * C + c) * Ho + oy) * Wo + ox] = v;
            }
          }
        }
      }
    });
  }

  if (autograd::should_record<T>({&flow, &mask})) {
    Tensor<T> fsave = mask.requires_grad() ? fl.detach() : Tensor<T>();
    autograd::record<T>(out, op, {flow, mask}, [sm, fsave, N, C, H, W, f, F2, P, Ho, Wo, scale](
                                                   const Tensor<T>& g, const std::vector<bool>& need) {
      const Tensor<T> gc = g.detached_contiguous();
      const T* G = gc.data();
      const T* S = sm.data();
      Tensor<T> gflow, gmask;
      if (need[0]) {
        gflow = Tensor<T>::empty({N, C, H, W});
        T* D = gflow.data();
        // d out(c, f·y+i, f·x+j) / d flow(c, y', x') = f · softmax_k(y, x, i, j) for y = y' - (k/3 - 1), ...
        parallel_for(0, N * H, 1, [&](int64_t r0, int64_t r1) {
          for (int64_t r = r0; r < r1; ++r) {
            const int64_t n = r / H, yq = r % H;
            for (int64_t xq = 0; xq < W; ++xq)
              for (int64_t c = 0; c < C; ++c) {
                const T* gp = G + (n * C + c) * Ho * Wo;
                T acc = T(0);
                for (int k = 0; k < 9; ++k) {
                  const int64_t y = yq - (k / 3 - 1), x = xq - (k % 3 - 1);
                  if (y < 0 || y >= H || x < 0 || x >= W) continue;
                  const T* sk = S + (n * 9 * F2 + k * F2) * P + y * W + x;
                  for (int64_t s = 0; s < F2; ++s)
                    acc += sk[s * P] * gp[(f * y + s / f) * Wo + f * x + s % f];
                }
                D[((n * C + c) * H + yq) * W + xq] = scale * acc;
              }
          }
        });
      }
      if (need[1]) {
        gmask = Tensor<T>::empty({N, 9 * F2, H, W});
        T* D = gmask.data();
        const T* Fp = fsave.data();
        parallel_for(0, N * H, 1, [&](int64_t r0, int64_t r1) {
          for (int64_t r = r0; r < r1; ++r) {
            const int64_t n = r / H, y = r % H;
            for (int64_t x = 0; x < W; ++x) {
              const int64_t p = y * W + x;
              for (int64_t s = 0; s < F2; ++s) {
                const int64_t oy = f * y + s / f, ox = f * x + s % f;
                T gs[9] = {};
                for (int64_t c = 0; c < C; ++c) {
                  const T gv = G[((n * C + c) * Ho + oy) * Wo + ox];
                  const T* src = Fp + (n * C + c) * P;
                  for (int k = 0; k < 9; ++k) {
                    const int64_t yy = y + k / 3 - 1, xx = x + k % 3 - 1;
                    if (yy >= 0 && yy < H && xx >= 0 && xx < W) gs[k] += gv * (scale * src[yy * W + xx]);
                  }
                }
                const T* sp = S + (n * 9 * F2 + s) * P + p;
                T dotp = T(0);
                for (int k = 0; k < 9; ++k) dotp += sp[k * F2 * P] * gs[k];
                T* dp = D + (n * 9 * F2 + s) * P + p;
                for (int k = 0; k < 9; ++k) dp[k * F2 * P] = sp[k * F2 * P] * (gs[k] - dotp);
              }
            }
          }
        });
      }
      return std::vector<Tensor<T>>{gflow, gmask};
    });
  }
  return out;
}

}  // namespace gatedrccb
