#pragma once
// convex_upsample(flow N×C×H×W, mask N×(9·f·f)×H×W, f) -> N×C×(f·H)×(f·W): RAFT/CREStereo convex upsampling
// (reference/crestereo.md §4), fused. Mask channel k·f² + i·f + j holds the logit of 3×3 neighbour k (row-major,
// top-left first) for sub-pixel (i, j); a softmax over k gives convex weights, and
//   out(c, f·y + i, f·x + j) = Σ_k softmax_k(y, x, i, j) · f·flow(c, y + k/3 - 1, x + k%3 - 1),
// with neighbours outside the map counting as zero flow (unfold with zero padding), so a constant flow c comes out
// as f·c inside and is pulled towards 0 at the border.
//
// Work is done per coarse row with the 3 neighbour rows of f·flow zero-padded into a small buffer, so every inner
// loop runs branch-free over x and vectorises. The softmax is recomputed in the backward (into per-thread scratch)
// instead of being saved: a fresh 9·f²×H×W buffer per call cost more in page faults than the exponentials. For
// float the exponential is a vectorisable polynomial (relative error < 2e-7, i.e. about one ulp); double uses
// std::exp. Backward: the mask gradient is per (pixel, sub-pixel) (softmax Jacobian); the flow gradient is a gather
// over the three coarse rows whose neighbourhoods reach a row. Every block writes only its own rows:
// deterministic for any thread count.
#include <cmath>
#include <cstring>
#include <vector>

#include "kernels.hpp"

namespace gatedrccb {

namespace detail {

inline float softmax_exp(float x) {
  // e^x = 2^n · e^r, n = round(x / ln 2), |r| <= ln2 / 2; degree-6 Taylor polynomial (error ~1.3e-7).
  x = std::min(std::max(x, -87.0f), 88.0f);
  const float n = std::floor(x * 1.44269504088896341f + 0.5f);
  const float r = (x - n * 0.693145751953125f) - n * 1.42860682030941723212e-6f;
  float p = 1.0f / 720;
  p = p * r + 1.0f / 120;
  p = p * r + 1.0f / 24;
  p = p * r + 1.0f / 6;
  p = p * r + 0.5f;
  p = p * r + 1.0f;
  p = p * r + 1.0f;
  const int32_t bits = (int32_t(n) + 127) << 23;
#if defined(__GNUC__) || defined(__clang__)
  const float scale = __builtin_bit_cast(float, bits);  // vectorises (a memcpy here blocked the vectoriser)
#else
  float scale;
  std::memcpy(&scale, &bits, sizeof scale);
#endif
  return p * scale;
}
inline double softmax_exp(double x) { return std::exp(x); }

template <class V>
inline V* convex_scratch(int slot, size_t n) {
  thread_local std::vector<V> bufs[4];
  std::vector<V>& b = bufs[slot];
  if (b.size() < n) b.resize(n);
  return b.data();
}

// Softmax over the 9 neighbours of row y, sub-pixel s: e[k·W + x]. tmp holds 2·W values.
template <class T>
void convex_weights(const T* M, int64_t n, int64_t y, int64_t s, int64_t F2, int64_t H, int64_t W, T* e, T* tmp) {
  const int64_t P = H * W;
  const T* m = M + (n * 9 * F2 + s) * P + y * W;
  T* mx = tmp;
  T* sum = tmp + W;
  for (int64_t x = 0; x < W; ++x) mx[x] = m[x];
  for (int k = 1; k < 9; ++k) {
    const T* mk = m + k * F2 * P;
    for (int64_t x = 0; x < W; ++x) mx[x] = mk[x] > mx[x] ? mk[x] : mx[x];
  }
  for (int64_t x = 0; x < W; ++x) sum[x] = T(0);
  for (int k = 0; k < 9; ++k) {
    const T* mk = m + k * F2 * P;
    T* ek = e + k * W;
    for (int64_t x = 0; x < W; ++x) ek[x] = softmax_exp(mk[x] - mx[x]);
    for (int64_t x = 0; x < W; ++x) sum[x] += ek[x];
  }
  for (int k = 0; k < 9; ++k)
    for (int64_t x = 0; x < W; ++x) e[k * W + x] /= sum[x];
}

// The three rows y-1, y, y+1 of f·flow channel c, zero-padded by one column: pad[ky·(W+2) + x + 1].
template <class T>
void convex_pad_rows(const T* Fc, int64_t y, int64_t H, int64_t W, T scale, T* pad) {
  for (int ky = 0; ky < 3; ++ky) {
    T* pr = pad + ky * (W + 2);
    const int64_t yy = y + ky - 1;
    pr[0] = pr[W + 1] = T(0);
    if (yy < 0 || yy >= H) {
      for (int64_t x = 0; x < W; ++x) pr[x + 1] = T(0);
    } else {
      for (int64_t x = 0; x < W; ++x) pr[x + 1] = scale * Fc[yy * W + x];
    }
  }
}

}  // namespace detail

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
  const Tensor<T> fl = flow.detached_contiguous(), mk = mask.detached_contiguous();
  const T scale = T(f);
  {
    const T* M = mk.data();
    const T* Fp = fl.data();
    T* Y = out.data();
    parallel_for(0, N * H, 1, [&](int64_t r0, int64_t r1) {
      T* e = detail::convex_scratch<T>(0, size_t(11 * W));
      T* pad = detail::convex_scratch<T>(1, size_t(3 * (W + 2) * C));
      for (int64_t r = r0; r < r1; ++r) {
        const int64_t n = r / H, y = r % H;
        for (int64_t c = 0; c < C; ++c) detail::convex_pad_rows(Fp + (n * C + c) * P, y, H, W, scale, pad + c * 3 * (W + 2));
        for (int64_t s = 0; s < F2; ++s) {
          detail::convex_weights(M, n, y, s, F2, H, W, e, e + 9 * W);
          const int64_t oy = f * y + s / f, j = s % f;
          for (int64_t c = 0; c < C; ++c) {
            const T* pc = pad + c * 3 * (W + 2);
            T* o = Y + ((n * C + c) * Ho + oy) * Wo + j;
            for (int64_t x = 0; x < W; ++x) {
              T v = T(0);
              for (int k = 0; k < 9; ++k) v += e[k * W + x] * pc[(k / 3) * (W + 2) + x + k % 3];
              o[f * x] = v;
            }
          }
        }
      }
    });
  }

  if (autograd::should_record<T>({&flow, &mask})) {
    autograd::record<T>(out, op, {flow, mask}, [fl, mk, N, C, H, W, f, F2, P, Ho, Wo, scale](
                                                   const Tensor<T>& g, const std::vector<bool>& need) {
      const Tensor<T> gc = g.detached_contiguous();
      const T* G = gc.data();
      const T* M = mk.data();
      const T* Fp = fl.data();
      // Softmax weights of every (n, row, sub-pixel), rows of 9×W: E[((n·H + y)·F2 + s)·9·W + k·W + x].
      T* E = detail::convex_scratch<T>(2, size_t(N * H * F2 * 9 * W));
      parallel_for(0, N * H, 1, [&](int64_t r0, int64_t r1) {
        T* tmp = detail::convex_scratch<T>(0, size_t(11 * W));
        for (int64_t r = r0; r < r1; ++r)
          for (int64_t s = 0; s < F2; ++s)
            detail::convex_weights(M, r / H, r % H, s, F2, H, W, E + (r * F2 + s) * 9 * W, tmp);
      });
      Tensor<T> gflow, gmask;
      if (need[1]) {
        gmask = Tensor<T>::empty({N, 9 * F2, H, W});
        T* D = gmask.data();
        parallel_for(0, N * H, 1, [&](int64_t r0, int64_t r1) {
          T* pad = detail::convex_scratch<T>(1, size_t(3 * (W + 2) * C));
          T* gs = detail::convex_scratch<T>(3, size_t(10 * W));
          for (int64_t r = r0; r < r1; ++r) {
            const int64_t n = r / H, y = r % H;
            for (int64_t c = 0; c < C; ++c)
              detail::convex_pad_rows(Fp + (n * C + c) * P, y, H, W, scale, pad + c * 3 * (W + 2));
            for (int64_t s = 0; s < F2; ++s) {
              const int64_t oy = f * y + s / f, j = s % f;
              const T* e = E + (r * F2 + s) * 9 * W;
              // gs_k = Σ_c g · f·flow(neighbour k); then d mask_k = e_k (gs_k - Σ_k' e_k' gs_k')
              for (int64_t i = 0; i < 9 * W; ++i) gs[i] = T(0);
              for (int64_t c = 0; c < C; ++c) {
                const T* pc = pad + c * 3 * (W + 2);
                const T* gp = G + ((n * C + c) * Ho + oy) * Wo + j;
                for (int k = 0; k < 9; ++k) {
                  const T* pk = pc + (k / 3) * (W + 2) + k % 3;
                  T* gk = gs + k * W;
                  for (int64_t x = 0; x < W; ++x) gk[x] += gp[f * x] * pk[x];
                }
              }
              T* dot = gs + 9 * W;
              for (int64_t x = 0; x < W; ++x) dot[x] = T(0);
              for (int k = 0; k < 9; ++k)
                for (int64_t x = 0; x < W; ++x) dot[x] += e[k * W + x] * gs[k * W + x];
              for (int k = 0; k < 9; ++k) {
                T* dk = D + ((n * 9 + k) * F2 + s) * P + y * W;
                for (int64_t x = 0; x < W; ++x) dk[x] = e[k * W + x] * (gs[k * W + x] - dot[x]);
              }
            }
          }
        });
      }
      if (need[0]) {
        gflow = Tensor<T>::empty({N, C, H, W});
        T* D = gflow.data();
        // Target row yq gathers from source rows y = yq - ky + 1; within a row the neighbour column shifts by kx.
        parallel_for(0, N * H, 1, [&](int64_t r0, int64_t r1) {
          T* acc = detail::convex_scratch<T>(1, size_t(C * (W + 2)));
          for (int64_t r = r0; r < r1; ++r) {
            const int64_t n = r / H, yq = r % H;
            for (int64_t i = 0; i < C * (W + 2); ++i) acc[i] = T(0);
            for (int ky = 0; ky < 3; ++ky) {
              const int64_t y = yq - ky + 1;
              if (y < 0 || y >= H) continue;
              for (int64_t s = 0; s < F2; ++s) {
                const int64_t oy = f * y + s / f, j = s % f;
                const T* e = E + ((n * H + y) * F2 + s) * 9 * W;
                for (int64_t c = 0; c < C; ++c) {
                  const T* gp = G + ((n * C + c) * Ho + oy) * Wo + j;
                  T* ac = acc + c * (W + 2);  // ac[x' + 1] for flow column x' = x + kx - 1
                  for (int kx = 0; kx < 3; ++kx) {
                    const T* ek = e + (ky * 3 + kx) * W;
                    for (int64_t x = 0; x < W; ++x) ac[x + kx] += ek[x] * gp[f * x];
                  }
                }
              }
            }
            for (int64_t c = 0; c < C; ++c)
              for (int64_t x = 0; x < W; ++x) D[((n * C + c) * H + yq) * W + x] = scale * acc[c * (W + 2) + x + 1];
          }
        });
      }
      return std::vector<Tensor<T>>{gflow, gmask};
    });
  }
  return out;
}

}  // namespace gatedrccb
