#pragma once
// convex_upsample(flow N×C×H×W, mask N×(9·f·f)×H×W, f) -> N×C×(f·H)×(f·W): RAFT/CREStereo convex upsampling
// (docs/CRESTEREO.md, "Convex upsampling"), fused. Mask channel k·f² + i·f + j holds the logit of 3×3 neighbour k (row-major,
// top-left first) for sub-pixel (i, j); a softmax over k gives convex weights, and
//   out(c, f·y + i, f·x + j) = Σ_k softmax_k(y, x, i, j) · f·flow(c, y + k/3 - 1, x + k%3 - 1),
// with neighbours outside the map counting as zero flow (unfold with zero padding), so a constant flow c comes out
// as f·c inside and is pulled towards 0 at the border.
//
// Work is done per coarse row with the 3 neighbour rows of f·flow zero-padded into a small buffer, so every inner
// loop runs branch-free over x and vectorises; each output sub-row is computed as f contiguous sub-pixel planes and
// interleaved on the store (the strided form `o[f·x]` did not vectorise). The softmax is recomputed in the
// backward instead of being saved: a fresh 9·f²×H×W buffer per call cost more in page faults than the
// exponentials. For float the exponential is a polynomial (relative error < 3e-7, tested), in 16 AVX-512 lanes
// where available; double uses std::exp. Backward, one pass per coarse row: the output gradient of its f×f
// sub-pixels de-interleaved once, the mask gradient (softmax Jacobian), and the row's contributions to the flow
// gradient of its three neighbour rows kept apart per neighbour row; a second pass sums each row's three parts in a
// fixed order. Every block writes only its own rows: deterministic for any thread count.
#include <cmath>
#include <cstring>
#include <vector>

#include "../core/instances.hpp"
#include "../core/scratch.hpp"
#include "correlation_kernels.hpp"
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

#if GATEDRCCB_CORR_VEC
// The same polynomial on 16 lanes (GCC 12 left the scalar loop over softmax_exp scalar: the clamps compile to
// branches). Masked forms with a full mask avoid GCC 12's -Wuninitialized on _mm512_undefined_ps.
inline __m512 softmax_exp16(__m512 x) {
  const __mmask16 all = 0xFFFF;
  // The clamp with x as the second operand: MAXPS/MINPS return the second operand when one is NaN, so a NaN stays
  // NaN as in the scalar form (and a non-finite mask cannot turn into finite weights).
  x = _mm512_maskz_min_ps(all, _mm512_set1_ps(88.0f), _mm512_maskz_max_ps(all, _mm512_set1_ps(-87.0f), x));
  const __m512 n = _mm512_maskz_roundscale_ps(
      all, _mm512_add_ps(_mm512_mul_ps(x, _mm512_set1_ps(1.44269504088896341f)), _mm512_set1_ps(0.5f)), 0x09);
  const __m512 r = _mm512_sub_ps(_mm512_sub_ps(x, _mm512_mul_ps(n, _mm512_set1_ps(0.693145751953125f))),
                                 _mm512_mul_ps(n, _mm512_set1_ps(1.42860682030941723212e-6f)));
  __m512 p = _mm512_set1_ps(1.0f / 720);
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(1.0f / 120));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(1.0f / 24));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(1.0f / 6));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(0.5f));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(1.0f));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(1.0f));
  const __m512i bits =
      _mm512_maskz_slli_epi32(all, _mm512_add_epi32(_mm512_maskz_cvttps_epi32(all, n), _mm512_set1_epi32(127)), 23);
  return _mm512_mul_ps(p, _mm512_castsi512_ps(bits));
}
#endif
// e[x] = exp(m[x] - mx[x]) for x < W.
inline void softmax_exp_row(const float* m, const float* mx, float* e, int64_t W) {
  int64_t x = 0;
#if GATEDRCCB_CORR_VEC
  for (; x + 16 <= W; x += 16)
    _mm512_storeu_ps(e + x, softmax_exp16(_mm512_sub_ps(_mm512_loadu_ps(m + x), _mm512_loadu_ps(mx + x))));
#endif
  for (; x < W; ++x) e[x] = softmax_exp(m[x] - mx[x]);
}
inline void softmax_exp_row(const double* m, const double* mx, double* e, int64_t W) {
  for (int64_t x = 0; x < W; ++x) e[x] = softmax_exp(m[x] - mx[x]);
}

// Per-thread scratch (core/scratch.hpp).
struct ConvexScratch;
template <class V>
inline V* convex_scratch(int slot, size_t n) {
  return thread_scratch<ConvexScratch, V>(slot, n);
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
    softmax_exp_row(mk, mx, ek, W);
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

// Output row f·y + i of every channel of image n, from the zero-padded neighbour rows `pad` (convex_pad_rows for
// each channel, C blocks of 3·(W+2)). e: the f sub-pixels' softmax weights of this i, e[(j·9 + k)·W + x]; v: f·W
// scratch. The f sub-pixel planes are computed with contiguous loops over x and interleaved on the store.
template <class T>
void convex_out_row(const T* e, const T* pad, int64_t C, int64_t W, int64_t f, T* v, T* Y, int64_t ldc) {
  for (int64_t c = 0; c < C; ++c) {
    const T* pc = pad + c * 3 * (W + 2);
    for (int64_t j = 0; j < f; ++j) {
      const T* ej = e + j * 9 * W;
      T* vj = v + j * W;
      for (int64_t x = 0; x < W; ++x) vj[x] = T(0);
      for (int k = 0; k < 9; ++k) {
        const T* ek = ej + k * W;
        const T* pk = pc + (k / 3) * (W + 2) + k % 3;
        for (int64_t x = 0; x < W; ++x) vj[x] += ek[x] * pk[x];
      }
    }
    T* o = Y + c * ldc;
    for (int64_t x = 0; x < W; ++x)
      for (int64_t j = 0; j < f; ++j) o[f * x + j] = v[j * W + x];
  }
}

}  // namespace detail

template <class T>
Tensor<T> convex_upsample(const Tensor<T>& flow, const Tensor<T>& mask, int64_t factor) {
  GATEDRCCB_PROFILE("convex_upsample");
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
      T* e = detail::convex_scratch<T>(0, size_t((9 * f + 2) * W));
      T* pad = detail::convex_scratch<T>(1, size_t(3 * (W + 2) * C));
      T* v = detail::convex_scratch<T>(2, size_t(f * W));
      for (int64_t r = r0; r < r1; ++r) {
        const int64_t n = r / H, y = r % H;
        for (int64_t c = 0; c < C; ++c) detail::convex_pad_rows(Fp + (n * C + c) * P, y, H, W, scale, pad + c * 3 * (W + 2));
        for (int64_t i = 0; i < f; ++i) {
          for (int64_t j = 0; j < f; ++j) detail::convex_weights(M, n, y, i * f + j, F2, H, W, e + j * 9 * W, e + 9 * f * W);
          detail::convex_out_row(e, pad, C, W, f, v, Y + (n * C * Ho + f * y + i) * Wo, Ho * Wo);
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
      Tensor<T> gflow, gmask;
      if (need[1]) gmask = Tensor<T>::empty({N, 9 * F2, H, W});
      T* DM = need[1] ? gmask.data() : nullptr;
      // The flow gradient of target row yq gathers from source rows y = yq - ky + 1 (neighbour row ky). Each source
      // row first adds its share for neighbour row ky into part[(r·3 + ky)·C + c] (W + 2 columns: neighbour column
      // x + kx lands at x + kx), then every target row sums its three parts in ky order.
      const int64_t PW = W + 2;
      T* part = need[0] ? detail::convex_scratch<T>(3, size_t(N * H * 3 * C * PW)) : nullptr;
      // One pass per source row: the softmax recomputed (not saved: a 9·f²×H×W buffer costs more in page faults
      // than the exponentials), the output gradient of its f×f sub-pixels de-interleaved once, then the mask
      // gradient (softmax Jacobian) and the flow-gradient parts.
      parallel_for(0, N * H, 1, [&](int64_t r0, int64_t r1) {
        T* e = detail::convex_scratch<T>(0, size_t((9 * f + 2) * W));
        T* pad = detail::convex_scratch<T>(1, size_t(3 * PW * C));
        T* gj = detail::convex_scratch<T>(2, size_t((C * f + 10) * W));  // g[(c·f + j)·W + x], then gs (9·W), dot
        T* gs = gj + C * f * W;
        T* dot = gs + 9 * W;
        for (int64_t r = r0; r < r1; ++r) {
          const int64_t n = r / H, y = r % H;
          if (need[1])
            for (int64_t c = 0; c < C; ++c)
              detail::convex_pad_rows(Fp + (n * C + c) * P, y, H, W, scale, pad + c * 3 * PW);
          T* pr = need[0] ? part + r * 3 * C * PW : nullptr;
          if (pr) std::fill_n(pr, 3 * C * PW, T(0));
          for (int64_t i = 0; i < f; ++i) {
            const int64_t oy = f * y + i;
            for (int64_t c = 0; c < C; ++c) {
              const T* go = G + ((n * C + c) * Ho + oy) * Wo;
              for (int64_t x = 0; x < W; ++x)
                for (int64_t j = 0; j < f; ++j) gj[(c * f + j) * W + x] = go[f * x + j];
            }
            for (int64_t j = 0; j < f; ++j) {
              const int64_t s = i * f + j;
              T* ej = e;
              detail::convex_weights(M, n, y, s, F2, H, W, ej, e + 9 * W);
              if (need[1]) {
                // gs_k = Σ_c g · f·flow(neighbour k); d mask_k = e_k (gs_k - Σ_k' e_k' gs_k')
                for (int k = 0; k < 9; ++k) {
                  T* gk = gs + k * W;
                  for (int64_t x = 0; x < W; ++x) gk[x] = T(0);
                  for (int64_t c = 0; c < C; ++c) {
                    const T* pk = pad + c * 3 * PW + (k / 3) * PW + k % 3;
                    const T* g1 = gj + (c * f + j) * W;
                    for (int64_t x = 0; x < W; ++x) gk[x] += g1[x] * pk[x];
                  }
                }
                for (int64_t x = 0; x < W; ++x) dot[x] = T(0);
                for (int k = 0; k < 9; ++k)
                  for (int64_t x = 0; x < W; ++x) dot[x] += ej[k * W + x] * gs[k * W + x];
                for (int k = 0; k < 9; ++k) {
                  T* dk = DM + ((n * 9 + k) * F2 + s) * P + y * W;
                  for (int64_t x = 0; x < W; ++x) dk[x] = ej[k * W + x] * (gs[k * W + x] - dot[x]);
                }
              }
              if (pr)
                for (int64_t c = 0; c < C; ++c) {
                  const T* g1 = gj + (c * f + j) * W;
                  for (int k = 0; k < 9; ++k) {
                    T* pk = pr + ((k / 3) * C + c) * PW + k % 3;
                    const T* ek = ej + k * W;
                    for (int64_t x = 0; x < W; ++x) pk[x] += ek[x] * g1[x];
                  }
                }
            }
          }
        }
      });
      if (need[0]) {
        gflow = Tensor<T>::empty({N, C, H, W});
        T* D = gflow.data();
        parallel_for(0, N * H, 16, [&](int64_t r0, int64_t r1) {
          for (int64_t r = r0; r < r1; ++r) {
            const int64_t n = r / H, yq = r % H;
            for (int64_t c = 0; c < C; ++c) {
              T* d = D + ((n * C + c) * H + yq) * W;
              for (int64_t x = 0; x < W; ++x) d[x] = T(0);
              for (int ky = 0; ky < 3; ++ky) {
                const int64_t y = yq - ky + 1;
                if (y < 0 || y >= H) continue;
                const T* pk = part + (((n * H + y) * 3 + ky) * C + c) * PW + 1;
                for (int64_t x = 0; x < W; ++x) d[x] += pk[x];
              }
              for (int64_t x = 0; x < W; ++x) d[x] *= scale;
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

// The specialisations the compiled component instantiates once (core/instances.hpp).
#define GATEDRCCB_CONVEX_UPSAMPLE_INSTANCES(X, T) \
  X Tensor<T> convex_upsample<T>(const Tensor<T>&, const Tensor<T>&, int64_t);
namespace gatedrccb {
GATEDRCCB_EXTERN_INSTANCES(GATEDRCCB_CONVEX_UPSAMPLE_INSTANCES)
}  // namespace gatedrccb
