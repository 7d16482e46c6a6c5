#pragma once
// group_correlation: CREStereo's adaptive group correlation lookup (AGCL, docs/CRESTEREO.md), fused.
//
//   left N×C×H×W, right N×C×H_r×W_r, flow N×2×H×W (x, y in pixels: where in `right` pixel p matches),
//   offsets N×2K×H×W or undefined (channel 2k = x, 2k+1 = y of candidate k), window rows×cols (odd) with dilation.
//   -> N×(G·K)×H×W, channel g·K + k, candidate k = (dy + rows/2)·cols + (dx + cols/2) (dy outer), shift
//   (dx, dy)·dilation. Each value is the mean over group g's C/G channels (contiguous chunks) of left(p)·right(q).
//   Sample:        q = p + flow(p) + shift_k + offset_k(p), bilinear, zero outside, integer coords = pixel centres.
//   WarpThenShift: w = right warped by the flow (bilinear, zero outside), edge-replicated; q = clamp(p + shift_k)
//                  on w (the 1/4-level "iterative" mode; offsets must be undefined; H_r×W_r = H×W).
//
// Memory layout (chosen by measurement: bench_correlation --layout; figures in bench/correlation.md). The kernels work
// on a channels-last (N×P×C) copy of right; left is transposed one row at a time into a block-local buffer when
// nothing is recorded, and copied channels-last in full when recording (the backward reads it at every pixel).
// In NCHW every bilinear tap of one pixel is C loads H·W elements apart; the best NCHW variant (taps precomputed
// per row and candidate, channel-outer loop over planes) measured 2.4× slower than this whole channels-last path.
// Channels-last makes each tap one
// contiguous C-vector, so the lookup is, per (pixel, candidate, group),
//   out = (1/C_g) Σ_{c∈g} L[p,c] · (Σ_j w_j R[tap_j, c]),
// with the left vector hot in L1 and consecutive pixels reusing the same right rows from L2. The transpose of
// right costs one pass over it (~1.5 ms here at C = 256, 96×128, in 16×16 register tiles), less than the strided
// gathers it removes. The channel loops are bound by loads (one 512-bit load per cycle on these machines), so a
// chunk of up to four vectors of the left vector (and, in the backward, of its gradient) stays in registers
// across all candidates and each candidate costs only its four tap loads; one vector accumulator per (candidate,
// group) is kept and all G·K of a pixel are reduced together (correlation_kernels.hpp). The backward's
// left/flow/offset pass computes the four tap dot products D_j = L[p]·R[tap_j] per (candidate, group), from which
// d out/d q = Σ_j (dw_j/dq)·D_j / C_g, and adds (dL/dout / C_g)·Σ_j w_j R[tap_j] to the left gradient in the same
// sweep. No integer division by a runtime value in the pixel loops (tens of cycles each): shifts come from a
// table, and index splits in the gathers use FastDiv.
//
// Determinism: every output and every left/flow/offset gradient is written by the one block that owns its pixel.
// The right gradient is a scatter (many (pixel, candidate, tap) hit one right pixel); it is done as a gather:
// the bilinear samples are bucketed by their top-left tap with a stable counting sort (parallel over fixed blocks
// of samples), and each right pixel then sums the four buckets that cover it in a fixed order (gather_scatter).
// No atomics; bitwise identical for any thread count.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <type_traits>
#include <vector>

#include "../core/instances.hpp"
#include "../core/scratch.hpp"
#include "correlation_kernels.hpp"
#include "grid_sample.hpp"
#include "kernels.hpp"

namespace gatedrccb {

struct CorrelationWindow {
  int64_t rows = 1, cols = 9, dilation = 1;
};
enum class CorrelationMode { Sample, WarpThenShift };

namespace detail {

// Per-thread scratch (core/scratch.hpp). Fresh multi-megabyte buffers cost more in page faults than the kernels
// themselves here (measured ~1600 faults, about half the forward time, at C = 256, 96×128). Slots (per element
// type): 0-1 forward maps, 2-4, 8 and 13 block rows, 5-7, 9 and 14 backward maps, 10-12 per-pixel values; int64
// 0-3 the gather's arrays.
struct CorrScratch;
template <class V>
inline V* corr_scratch(int slot, size_t n) {
  return thread_scratch<CorrScratch, V>(slot, n);
}

// Calls f(std::integral_constant<int, NV>(), v) over [0, nv) whole vectors in chunks of NV = 4, 2, 1 (v: the
// chunk's first vector): the register-blocked kernels below take NV as a template parameter.
template <class F>
inline void for_vector_chunks(int64_t nv, const F& f) {
  int64_t v = 0;
  for (; v + 4 <= nv; v += 4) f(std::integral_constant<int, 4>(), v);
  if (nv - v >= 2) f(std::integral_constant<int, 2>(), v), v += 2;
  if (nv - v >= 1) f(std::integral_constant<int, 1>(), v);
}

// Σ_{c0 <= c < n} a[c] · (Σ_j w_j b_j[c]) in scalar: the ragged tail of a group (fwd_chunk does whole vectors).
template <class T>
inline T interp_dot_tail(const T* a, const T* const* b, const T* w, int64_t c0, int64_t n) {
  T s = T(0);
  for (int64_t c = c0; c < n; ++c) s += a[c] * (w[0] * b[0][c] + w[1] * b[1][c] + w[2] * b[2][c] + w[3] * b[3][c]);
  return s;
}

// One sample of gather_scatter: a bilinear sample whose four taps are the 2×2 block with top-left corner (x0, y0)
// of image n (tap j at (x0 + j % 2, y0 + j / 2), weight w[j]; taps outside the image are dropped), reading source
// row `row`.
template <class T>
struct GatherSample {
  int64_t n, x0, y0, row;
  T w[4];
};

// Deterministic scatter-add as a gather. S samples (sample(s, gs, coef) fills gs and one coefficient per channel
// group, G groups of C/G channels) add to the pixels of an N×C×H×W result dst (NCHW):
//   dst[n, c, q] = Σ_{taps j of samples s onto q} w_j(s) · coef_s[g(c)] · src[row(s)][c],
// src being channels-last rows of C values. The samples are bucketed by their top-left corner (one entry per
// sample, corners from (-1, -1)) with a stable counting sort, itself parallel over fixed blocks of samples
// (per-block counts, then per-block offsets in block order); the sort moves each sample's record (row, weights,
// coefficients) to its bucket. A pixel q then reads the four buckets whose 2×2 blocks cover it, tap j from the
// bucket at q - (j % 2, j / 2), in that order and in sample order within a bucket: the same for any thread count.
// Each block of dst rows sums into a channels-last row (register accumulators over up to four vectors of
// channels) and writes it transposed.
template <class T, class Sample>
void gather_scatter(int64_t S, int64_t N, int64_t C, int64_t G, int64_t H, int64_t W, const T* src, T* dst,
                    const Sample& sample) {
  constexpr int L = Lanes<T>::L;
  const int64_t Hq = H + 1, Wq = W + 1, keys = N * Hq * Wq, Cg = C / G;
  const int64_t grain = std::max<int64_t>(8192, (S + 15) / 16), nb = num_blocks(0, S, grain);
  int64_t* key = corr_scratch<int64_t>(0, size_t(2 * S));  // key, row per sample
  T* rec = corr_scratch<T>(7, size_t(S * (4 + G)));         // w[4], coef[G] per sample
  int64_t* cnt = corr_scratch<int64_t>(1, size_t(nb * keys + keys + 1));
  int64_t* start = cnt + nb * keys;  // keys + 1 bucket starts
  parallel_for(0, nb, 1, [&](int64_t b0, int64_t b1) {
    GatherSample<T> gs;
    for (int64_t b = b0; b < b1; ++b) {
      int64_t* c = cnt + b * keys;
      std::fill_n(c, keys, int64_t(0));
      for (int64_t s = b * grain; s < std::min(S, (b + 1) * grain); ++s) {
        T* r = rec + s * (4 + G);
        sample(s, gs, r + 4);
        const bool in = gs.x0 >= -1 && gs.x0 < W && gs.y0 >= -1 && gs.y0 < H;
        const int64_t k = in ? (gs.n * Hq + gs.y0 + 1) * Wq + gs.x0 + 1 : -1;
        key[2 * s] = k, key[2 * s + 1] = gs.row;
        for (int j = 0; j < 4; ++j) r[j] = gs.w[j];
        if (k >= 0) ++c[k];
      }
    }
  });
  // Bucket starts, and each block's first slot in every bucket (cnt becomes offsets).
  int64_t total = 0;
  for (int64_t t = 0; t < keys; ++t) {
    start[t] = total;
    for (int64_t b = 0; b < nb; ++b) {
      const int64_t k = cnt[b * keys + t];
      cnt[b * keys + t] = total;
      total += k;
    }
  }
  start[keys] = total;
  int64_t* srow = corr_scratch<int64_t>(2, size_t(total));
  T* srec = corr_scratch<T>(9, size_t(total * (4 + G)));
  parallel_for(0, nb, 1, [&](int64_t b0, int64_t b1) {
    for (int64_t b = b0; b < b1; ++b) {
      int64_t* off = cnt + b * keys;
      for (int64_t s = b * grain; s < std::min(S, (b + 1) * grain); ++s) {
        const int64_t k = key[2 * s];
        if (k < 0) continue;
        const int64_t i = off[k]++;
        srow[i] = key[2 * s + 1];
        std::copy_n(rec + s * (4 + G), 4 + G, srec + i * (4 + G));
      }
    }
  });
  parallel_for(0, N * H, std::max<int64_t>(1, 16384 / std::max<int64_t>(W * C, 1)), [&](int64_t r0, int64_t r1) {
    T* buf = corr_scratch<T>(8, size_t(W * C));
    for (int64_t r = r0; r < r1; ++r) {
      const int64_t n = r / H, y = r % H;
      for (int64_t x = 0; x < W; ++x) {
        // This pixel's taps from the four buckets, in order: source rows and per-group coefficients.
        int64_t m = 0;
        for (int j = 0; j < 4; ++j) {
          const int64_t k = (n * Hq + y - j / 2 + 1) * Wq + x - j % 2 + 1;
          m += start[k + 1] - start[k];
        }
        int64_t* from = corr_scratch<int64_t>(3, size_t(std::max<int64_t>(m, 1)));
        T* coef = corr_scratch<T>(10, size_t(std::max<int64_t>(m * G, 1)));
        int64_t i1 = 0;
        for (int j = 0; j < 4; ++j) {
          const int64_t k = (n * Hq + y - j / 2 + 1) * Wq + x - j % 2 + 1;
          for (int64_t e = start[k]; e < start[k + 1]; ++e, ++i1) {
            const T* sr = srec + e * (4 + G);
            from[i1] = srow[e];
            for (int64_t g = 0; g < G; ++g) coef[i1 * G + g] = sr[j] * sr[4 + g];
          }
        }
        const int64_t i0 = 0;
        T* out = buf + x * C;
        for (int64_t g = 0; g < G; ++g) {
          int64_t c = g * Cg;
          const int64_t ce = c + Cg;
          for (; c + 4 * L <= ce; c += 4 * L) {
            Lanes<T> a0 = Lanes<T>::zero(), a1 = a0, a2 = a0, a3 = a0;
            for (int64_t i = i0; i < i1; ++i) {
              const T a = coef[i * G + g];
              const T* sp = src + from[i] * C + c;
              a0 += a * Lanes<T>::load(sp), a1 += a * Lanes<T>::load(sp + L);
              a2 += a * Lanes<T>::load(sp + 2 * L), a3 += a * Lanes<T>::load(sp + 3 * L);
            }
            a0.store(out + c), a1.store(out + c + L), a2.store(out + c + 2 * L), a3.store(out + c + 3 * L);
          }
          for (; c + L <= ce; c += L) {
            Lanes<T> a0 = Lanes<T>::zero();
            for (int64_t i = i0; i < i1; ++i) a0 += coef[i * G + g] * Lanes<T>::load(src + from[i] * C + c);
            a0.store(out + c);
          }
          for (; c < ce; ++c) {
            T a0 = T(0);
            for (int64_t i = i0; i < i1; ++i) a0 += coef[i * G + g] * src[from[i] * C + c];
            out[c] = a0;
          }
        }
      }
      store_row_nchw(buf, dst, C, H, W, r / H, r % H, true);
    }
  });
}

// n / d and n % d for 0 <= n < 2^52 by a double multiply and one correction step: an integer division by a
// runtime divisor costs tens of cycles, and the gathers split an index per tap.
struct FastDiv {
  int64_t d;
  double inv;
  explicit FastDiv(int64_t divisor) : d(divisor), inv(1.0 / double(divisor)) {}
  int64_t div(int64_t n, int64_t& rem) const {
    int64_t q = int64_t(double(n) * inv);
    rem = n - q * d;
    if (rem < 0) --q, rem += d;
    else if (rem >= d) ++q, rem -= d;
    return q;
  }
};

// Problem description shared by forward and backward; call init() once the sizes are set.
struct CorrGeom {
  int64_t N, C, H, W, Hr, Wr, G, Cg, K, rows, cols, dil;
  bool has_off;
  std::vector<int64_t> sx, sy;  // shift of candidate k, (dx, dy)·dilation (no division in the pixel loops)
  void init() {
    sx.resize(size_t(K)), sy.resize(size_t(K));
    for (int64_t k = 0; k < K; ++k) sx[size_t(k)] = (k % cols - cols / 2) * dil, sy[size_t(k)] = (k / cols - rows / 2) * dil;
  }
  int64_t P() const { return H * W; }
  int64_t Pr() const { return Hr * Wr; }
  int64_t dx(int64_t k) const { return sx[size_t(k)]; }
  int64_t dy(int64_t k) const { return sy[size_t(k)]; }
  int64_t row_grain() const { return std::max<int64_t>(1, 262144 / std::max<int64_t>(W * K * C, 1)); }
};

// Per-pixel maps (flow, offsets, the output's gradient) are read channels-last too (N×P×2, N×P×2K, N×P×G·K):
// a pixel's values in NCHW are H·W elements apart, and with H·W·sizeof(T) a multiple of 4 KiB (96×128 floats is
// 12 × 4 KiB) all of them map to one L1 set, so the 18 offset or 36 gradient planes evicted each other per pixel.

// Sample mode: bilinear taps of candidate k at pixel (x, y) of image n, i = n·H·W + y·W + x (indices into the
// channels-last right, rows).
template <class T>
inline void corr_sample_taps(const CorrGeom& g, const T* flow, const T* off, int64_t i, int64_t x, int64_t y,
                             int64_t k, BilinearTaps<T>& tp) {
  T qx = T(x) + flow[2 * i] + T(g.dx(k));
  T qy = T(y) + flow[2 * i + 1] + T(g.dy(k));
  if (g.has_off) {
    qx += off[(i * g.K + k) * 2];
    qy += off[(i * g.K + k) * 2 + 1];
  }
  bilinear_taps(qx, qy, g.Hr, g.Wr, tp);
}

// WarpThenShift: taps of the warp at pixel (x, y), i as above (q = p + flow(p) in an H×W right image).
template <class T>
inline void corr_warp_taps(const CorrGeom& g, const T* flow, int64_t i, int64_t x, int64_t y, BilinearTaps<T>& tp) {
  bilinear_taps(T(x) + flow[2 * i], T(y) + flow[2 * i + 1], g.Hr, g.Wr, tp);
}

// Pixel of the edge-replicated shift: clamp(p + shift_k), p = (x, y).
inline int64_t corr_shift_pixel(const CorrGeom& g, int64_t x, int64_t y, int64_t k) {
  return std::clamp<int64_t>(y + g.dy(k), 0, g.H - 1) * g.W + std::clamp<int64_t>(x + g.dx(k), 0, g.W - 1);
}

// Candidate taps of one pixel: the four tap vectors in the channels-last right (the zero vector outside) and the
// bilinear weights and their derivatives.
template <class T>
struct CandTaps {
  const T* r[4];
  BilinearTaps<T> t;
};
template <class T>
inline void sample_candidates(const CorrGeom& g, const T* R, const T* zero, const T* F, const T* O, int64_t n,
                              int64_t x, int64_t y, CandTaps<T>* ct) {
  const int64_t i = n * g.P() + y * g.W + x;
  for (int64_t k = 0; k < g.K; ++k) {
    corr_sample_taps(g, F, O, i, x, y, k, ct[k].t);
    for (int j = 0; j < 4; ++j) ct[k].r[j] = ct[k].t.idx[j] >= 0 ? R + (n * g.Pr() + ct[k].t.idx[j]) * g.C : zero;
  }
}

// The backward's work for one pixel and group over NV whole vectors of channels [c0, c0 + NV·L), every candidate:
//   D_{k,j} (+)= Σ_c a[c] · b_{k,j}[c]     (four tap dot products per candidate, as lane partials; first: assign)
//   out[c]    += Σ_k Σ_j s_{k,j} b_{k,j}[c]  (the left gradient, s_{k,j} = w_{k,j} · dL/dout_{g,k} / C_g)
// The NV vectors of a and of out stay in registers across the candidates; each tap vector is loaded once for
// both sums. D_{k,j} is at D[k·ldd + j].
template <class T, int NV, bool WithD, bool WithL>
inline void grad_chunk(const T* a, const CandTaps<T>* ct, int64_t K, int64_t c0, const T* s, Lanes<T>* D, int64_t ldd,
                       bool first, T* out) {
  constexpr int L = Lanes<T>::L;
  // The left-gradient sums alternate between two register sets (taps 0, 1 and 2, 3): a chain of 2·K instead of
  // 4·K dependent FMAs per vector.
  Lanes<T> av[NV], gv[NV], gw[NV];
  GATEDRCCB_UNROLL
  for (int m = 0; m < NV; ++m) {
    if (WithD) av[m] = Lanes<T>::load(a + c0 + m * L);
    if (WithL) gv[m] = Lanes<T>::load(out + c0 + m * L), gw[m] = Lanes<T>::zero();
  }
  for (int64_t k = 0; k < K; ++k) {
    const T* const* r = ct[k].r;
    GATEDRCCB_UNROLL
    for (int j = 0; j < 4; ++j) {
      const T* rj = r[j] + c0;
      const T sj = WithL ? s[4 * k + j] : T(0);
      Lanes<T> d = Lanes<T>::zero();
      GATEDRCCB_UNROLL
      for (int m = 0; m < NV; ++m) {
        const Lanes<T> rv = Lanes<T>::load(rj + m * L);
        if (WithD) d += av[m] * rv;
        if (WithL) {
          if (j < 2)
            gv[m] += sj * rv;
          else
            gw[m] += sj * rv;
        }
      }
      if (WithD) D[k * ldd + j] = first ? d : D[k * ldd + j] + d;
    }
  }
  if (WithL) {
    GATEDRCCB_UNROLL
    for (int m = 0; m < NV; ++m) (gv[m] + gw[m]).store(out + c0 + m * L);
  }
}

// grad_chunk over channels [c0, c0 + n) of one pixel: whole vectors in chunks of 4, 2, 1 (D as lane partials), the
// ragged rest in scalar (Dt). D_{k,j} is at D[k·ldd + j], its scalar part at Dt[k·ldd + j].
template <class T, bool WithD, bool WithL>
inline void tap_grads(const T* a, const CandTaps<T>* ct, int64_t K, int64_t c0, int64_t n, const T* s, Lanes<T>* D,
                      T* Dt, int64_t ldd, T* out) {
  constexpr int L = Lanes<T>::L;
  const int64_t nv = n / L;
  for_vector_chunks(nv, [&](auto NV, int64_t v) {
    grad_chunk<T, decltype(NV)::value, WithD, WithL>(a, ct, K, c0 + v * L, s, D, ldd, v == 0, out);
  });
  if (WithD && nv == 0)
    for (int64_t k = 0; k < K; ++k)
      for (int j = 0; j < 4; ++j) D[k * ldd + j] = Lanes<T>::zero();
  for (int64_t k = 0; k < K; ++k) {
    T t[4] = {T(0), T(0), T(0), T(0)};
    const T* const* b = ct[k].r;
    for (int64_t c = c0 + nv * L; c < c0 + n; ++c) {
      if (WithD)
        for (int j = 0; j < 4; ++j) t[j] += a[c] * b[j][c];
      if (WithL) {
        const T* sj = s + 4 * k;
        out[c] += sj[0] * b[0][c] + sj[1] * b[1][c] + sj[2] * b[2][c] + sj[3] * b[3][c];
      }
    }
    if (WithD)
      for (int j = 0; j < 4; ++j) Dt[k * ldd + j] = t[j];
  }
}

// The forward's work for one pixel and group over NV whole vectors of channels [c0, c0 + NV·L), every candidate:
// acc[k] (+)= Σ_c a[c] · Σ_j w_{k,j} b_{k,j}[c] as lane partials (first: assign). The NV vectors of a stay in
// registers across the candidates, so each candidate costs its four tap loads per vector only (the loads, one
// 512-bit vector per cycle here, bound this loop).
template <class T, int NV>
inline void fwd_chunk(const T* a, const CandTaps<T>* ct, int64_t K, int64_t c0, Lanes<T>* acc, bool first) {
  constexpr int L = Lanes<T>::L;
  Lanes<T> av[NV];
  GATEDRCCB_UNROLL
  for (int m = 0; m < NV; ++m) av[m] = Lanes<T>::load(a + c0 + m * L);
  for (int64_t k = 0; k < K; ++k) {
    const T* const* r = ct[k].r;
    const T* w = ct[k].t.w;
    Lanes<T> s = Lanes<T>::zero();
    GATEDRCCB_UNROLL
    for (int m = 0; m < NV; ++m) {
      const int64_t c = c0 + m * L;
      s += av[m] * ((w[0] * Lanes<T>::load(r[0] + c) + w[1] * Lanes<T>::load(r[1] + c)) +
                    (w[2] * Lanes<T>::load(r[2] + c) + w[3] * Lanes<T>::load(r[3] + c)));
    }
    acc[k] = first ? s : acc[k] + s;
  }
}

// The same for WarpThenShift: candidate k reads one vector of the warped map, wq[k].
template <class T, int NV>
inline void fwd_chunk_warp(const T* a, const T* const* wq, int64_t K, int64_t c0, Lanes<T>* acc, bool first) {
  constexpr int L = Lanes<T>::L;
  Lanes<T> av[NV];
  GATEDRCCB_UNROLL
  for (int m = 0; m < NV; ++m) av[m] = Lanes<T>::load(a + c0 + m * L);
  for (int64_t k = 0; k < K; ++k) {
    Lanes<T> s = Lanes<T>::zero();
    GATEDRCCB_UNROLL
    for (int m = 0; m < NV; ++m) s += av[m] * Lanes<T>::load(wq[k] + c0 + m * L);
    acc[k] = first ? s : acc[k] + s;
  }
}

// Forward of image rows [r0, r1) (r = n·H + y). Each row of the NCHW left is first transposed channels-last, into
// its rows of Lc when recording (the copy the backward keeps) or else into a block-local buffer. Per pixel: the
// left vector (hot in L1), the candidates' taps, one accumulator per (group, candidate) over the group's channels, then all G·K horizontal sums
// at once. Sample: bilinear sample of the channels-last right R; WarpThenShift: the channels-last warped map Wd at
// clamp(p + shift_k).
template <class T>
void corr_forward_rows(const CorrGeom& g, bool sample, const T* left, T* Lc, const T* R, const T* Wd,
                       const T* F, const T* O, T* Y, int64_t r0, int64_t r1) {
  constexpr int L = Lanes<T>::L;
  const int64_t C = g.C, H = g.H, W = g.W, P = g.P(), K = g.K, G = g.G, Cg = g.Cg, GK = G * K, nv = Cg / L;
  T* zero = corr_scratch<T>(4, size_t(C));
  std::fill_n(zero, C, T(0));
  T* lrow = corr_scratch<T>(2, size_t(W * C));
  CandTaps<T>* ct = corr_scratch<CandTaps<T>>(0, size_t(K));
  const T** wq = corr_scratch<const T*>(0, size_t(K));  // WarpThenShift: candidate k's vector of the warped map
  Lanes<T>* acc = corr_scratch<Lanes<T>>(0, size_t(GK));
  T* sums = corr_scratch<T>(11, size_t(GK));
  T* tails = corr_scratch<T>(12, size_t(GK));
  T* orow = corr_scratch<T>(13, size_t(W * GK));  // the row's outputs, channels-last
  std::fill_n(tails, GK, T(0));
  for (int64_t r = r0; r < r1; ++r) {
    const int64_t n = r / H, y = r % H;
    T* lr = Lc ? Lc + (n * P + y * W) * C : lrow;
    load_row_cl(left, lr, C, H, W, n, y);
    for (int64_t x = 0; x < W; ++x) {
      const T* lp = lr + x * C;
      if (sample) {
        sample_candidates(g, R, zero, F, O, n, x, y, ct);
        for (int64_t gi = 0; gi < G; ++gi) {
          const int64_t c0 = gi * Cg;
          for_vector_chunks(nv, [&](auto NV, int64_t v) {
            fwd_chunk<T, decltype(NV)::value>(lp, ct, K, c0 + v * L, acc + gi * K, v == 0);
          });
          if (nv == 0)
            for (int64_t k = 0; k < K; ++k) acc[gi * K + k] = Lanes<T>::zero();
          if (nv * L < Cg)
            for (int64_t k = 0; k < K; ++k) {
              const T* b[4] = {ct[k].r[0] + c0, ct[k].r[1] + c0, ct[k].r[2] + c0, ct[k].r[3] + c0};
              tails[gi * K + k] = interp_dot_tail(lp + c0, b, ct[k].t.w, nv * L, Cg);
            }
        }
      }
      if (!sample) {
        for (int64_t k = 0; k < K; ++k) wq[k] = Wd + (n * P + corr_shift_pixel(g, x, y, k)) * C;
        for (int64_t gi = 0; gi < G; ++gi) {
          const int64_t c0 = gi * Cg;
          for_vector_chunks(nv, [&](auto NV, int64_t v) {
            fwd_chunk_warp<T, decltype(NV)::value>(lp, wq, K, c0 + v * L, acc + gi * K, v == 0);
          });
          if (nv == 0)
            for (int64_t k = 0; k < K; ++k) acc[gi * K + k] = Lanes<T>::zero();
          if (nv * L < Cg)
            for (int64_t k = 0; k < K; ++k) {
              T t = T(0);
              for (int64_t c = c0 + nv * L; c < c0 + Cg; ++c) t += lp[c] * wq[k][c];
              tails[gi * K + k] = t;
            }
        }
      }
      reduce_lanes(acc, GK, sums);
      for (int64_t i = 0; i < GK; ++i) orow[x * GK + i] = sums[i] + tails[i];
    }
    for (int64_t i = 0; i < W * GK; ++i) orow[i] /= T(Cg);  // the means, one vector division per 16 outputs
    store_row_nchw(orow, Y, GK, H, W, n, y);
  }
}

// Backward pass 1 of the Sample mode over image rows [r0, r1) (Lc: channels-last left): the left gradient (WithL)
// and the flow/offset gradients (WithD, from the four tap dot products D_j of every (candidate, group):
// d out/d q = Σ_j (dw_j/dq) D_j / C_g), in the same sweep over the taps.
template <class T, bool WithD, bool WithL>
void corr_backward_sample_rows(const CorrGeom& g, const T* Lc, const T* R, const T* F, const T* O, const T* GOc,
                               T* gleft, T* gflow, T* goff, int64_t r0, int64_t r1) {
  const int64_t C = g.C, H = g.H, W = g.W, P = g.P(), K = g.K, G = g.G, Cg = g.Cg, GK = G * K;
  T* zero = corr_scratch<T>(4, size_t(C));
  std::fill_n(zero, C, T(0));
  T* grow = corr_scratch<T>(3, size_t(W * C));
  CandTaps<T>* ct = corr_scratch<CandTaps<T>>(0, size_t(K));
  Lanes<T>* D = corr_scratch<Lanes<T>>(1, size_t(4 * GK));
  T* Ds = corr_scratch<T>(11, size_t(4 * GK));
  T* Dt = corr_scratch<T>(12, size_t(4 * GK));
  T* orow = corr_scratch<T>(13, size_t(W * 2 * K));  // the row's offset gradients, channels-last
  T* sk = corr_scratch<T>(10, size_t(4 * K));         // s_j = w_j · a_{g,k} of one group, all candidates
  // GOc holds dL/dout / C_g (channels-last), i.e. a_{g,k}(p).
  auto coef = [&](int64_t n, int64_t gi, int64_t k, int64_t p) { return GOc[(n * P + p) * GK + gi * K + k]; };
  for (int64_t r = r0; r < r1; ++r) {
    const int64_t n = r / H, y = r % H;
    if (WithL) std::fill_n(grow, W * C, T(0));
    for (int64_t x = 0; x < W; ++x) {
      const int64_t p = y * W + x;
      const T* lp = Lc + (n * P + p) * C;
      T* gl = grow + x * C;
      sample_candidates(g, R, zero, F, O, n, x, y, ct);
      for (int64_t gi = 0; gi < G; ++gi) {
        const int64_t c0 = gi * Cg;
        for (int64_t k = 0; k < K; ++k) {
          const T a = coef(n, gi, k, p);
          for (int j = 0; j < 4; ++j) sk[4 * k + j] = ct[k].t.w[j] * a;
        }
        tap_grads<T, WithD, WithL>(lp, ct, K, c0, Cg, sk, D + 4 * gi, Dt + 4 * gi, 4 * G, gl);
      }
      if (!WithD) continue;
      reduce_lanes(D, 4 * GK, Ds);
      T gfx = T(0), gfy = T(0);
      for (int64_t k = 0; k < K; ++k) {
        const BilinearTaps<T>& tp = ct[k].t;
        T gqx = T(0), gqy = T(0);
        for (int64_t gi = 0; gi < G; ++gi) {
          const int64_t i4 = 4 * (k * G + gi);
          const T d0 = Ds[i4] + Dt[i4], d1 = Ds[i4 + 1] + Dt[i4 + 1], d2 = Ds[i4 + 2] + Dt[i4 + 2],
                  d3 = Ds[i4 + 3] + Dt[i4 + 3];
          const T a = coef(n, gi, k, p);
          gqx += a * (tp.dwx[0] * d0 + tp.dwx[1] * d1 + tp.dwx[2] * d2 + tp.dwx[3] * d3);
          gqy += a * (tp.dwy[0] * d0 + tp.dwy[1] * d1 + tp.dwy[2] * d2 + tp.dwy[3] * d3);
        }
        orow[x * 2 * K + 2 * k] = gqx;
        orow[x * 2 * K + 2 * k + 1] = gqy;
        gfx += gqx;
        gfy += gqy;
      }
      if (gflow) {
        gflow[(n * 2 + 0) * P + p] = gfx;
        gflow[(n * 2 + 1) * P + p] = gfy;
      }
    }
    if (WithL) store_row_nchw(grow, gleft, C, H, W, n, y, true);
    if (WithD && goff) store_row_nchw(orow, goff, 2 * K, H, W, n, y);
  }
}

inline void corr_validate(const Shape& ls, const Shape& rs, const Shape& fs, const Shape* os, CorrelationWindow w,
                          int64_t groups, CorrelationMode mode) {
  const char* op = "group_correlation";
  check(ls.size() == 4, op, "left must be N×C×H×W, got ", ls);
  check(rs.size() == 4, op, "right must be N×C×H_r×W_r, got ", rs, " (left ", ls, ")");
  check(rs[0] == ls[0] && rs[1] == ls[1], op, "right ", rs, " must have left ", ls, "'s batch size and channels");
  check(groups >= 1 && ls[1] % groups == 0, op, "left ", ls, " has C=", ls[1], " channels, not divisible by groups=",
        groups);
  check(w.rows >= 1 && w.cols >= 1 && w.rows % 2 == 1 && w.cols % 2 == 1, op, "window must have odd rows and cols, got ",
        w.rows, "x", w.cols);
  check(w.dilation >= 1, op, "window dilation must be >= 1, got ", w.dilation);
  const int64_t K = w.rows * w.cols;
  check(fs == Shape{ls[0], 2, ls[2], ls[3]}, op, "flow must be N×2×H×W = ", Shape{ls[0], 2, ls[2], ls[3]}, ", got ", fs,
        " (left ", ls, ")");
  if (mode == CorrelationMode::WarpThenShift) {
    check(os == nullptr, op, "offsets ", os ? *os : Shape{}, " given in WarpThenShift mode; they must be undefined");
    check(rs[2] == ls[2] && rs[3] == ls[3], op, "WarpThenShift needs right ", rs, " of left ", ls, "'s size");
  } else {
    check(rs[2] > 0 && rs[3] > 0, op, "right ", rs, " has an empty plane");
    if (os)
      check(*os == Shape{ls[0], 2 * K, ls[2], ls[3]}, op, "offsets must be N×2K×H×W = ",
            Shape{ls[0], 2 * K, ls[2], ls[3]}, " for a ", w.rows, "x", w.cols, " window, got ", *os, " (left ", ls, ")");
  }
}

}  // namespace detail

// The right map in the layout the correlation reads (channels-last, N×(H_r·W_r)×C), prepared once for a cascade
// whose right features do not change between iterations (CREStereo calls the correlation every iteration with the
// same right map); `right` is the map itself, through which the gradient flows. The copy is a snapshot: prepare
// again after writing into `right` in place.
template <class T>
struct CorrelationRight {
  Tensor<T> right;
  Tensor<T> channels_last;
};

template <class T>
CorrelationRight<T> prepare_correlation_right(const Tensor<T>& right) {
  check(right.defined() && right.dim() == 4, "prepare_correlation_right", "right ",
        right.defined() ? right.shape() : Shape{}, " must be N×C×H×W");
  const Shape& rs = right.shape();
  Tensor<T> cl = Tensor<T>::empty({rs[0], rs[2] * rs[3], rs[1]});
  detail::to_channels_last(right.detached_contiguous().data(), cl.data(), rs[0], rs[1], rs[2] * rs[3]);
  return {right, cl};
}

// group_correlation with a prepared right map (the same result as with `prepared.right`, without its copy).
template <class T>
Tensor<T> group_correlation(const Tensor<T>& left, const CorrelationRight<T>& prepared, const Tensor<T>& flow,
                            const Tensor<T>& offsets, CorrelationWindow window, int64_t groups, CorrelationMode mode) {
  GATEDRCCB_PROFILE("group_correlation");
  const Tensor<T>& right = prepared.right;
  check(left.defined() && right.defined() && flow.defined(), "group_correlation", "left, right and flow must be defined");
  check(prepared.channels_last.defined() &&
            prepared.channels_last.shape() == Shape{right.size(0), right.size(2) * right.size(3), right.size(1)},
        "group_correlation", "the prepared right map does not match right ", right.shape(),
        " (make it with prepare_correlation_right)");
  const Shape os = offsets.defined() ? offsets.shape() : Shape{};
  detail::corr_validate(left.shape(), right.shape(), flow.shape(), offsets.defined() ? &os : nullptr, window, groups,
                        mode);
  const Shape& ls = left.shape();
  detail::CorrGeom geo{ls[0], ls[1], ls[2], ls[3], right.size(2), right.size(3), groups, ls[1] / groups,
                       window.rows * window.cols, window.rows, window.cols, window.dilation, offsets.defined(), {}, {}};
  geo.init();
  const int64_t N = geo.N, C = geo.C, H = geo.H, P = geo.P(), Pr = geo.Pr(), K = geo.K, G = geo.G;
  const bool sample = mode == CorrelationMode::Sample;

  Tensor<T> out = Tensor<T>::empty({N, G * K, H, geo.W});
  const Tensor<T> lt = left.detached_contiguous();
  // Flow and offsets channels-last (N×P×2, N×P×2K; see corr_sample_taps).
  Tensor<T> fl = Tensor<T>::empty({N, P, 2}), of;
  detail::to_channels_last(flow.detached_contiguous().data(), fl.data(), N, 2, P);
  if (offsets.defined()) {
    of = Tensor<T>::empty({N, P, 2 * K});
    detail::to_channels_last(offsets.detached_contiguous().data(), of.data(), N, 2 * K, P);
  }
  // Channels-last right (N×P_r×C), randomly accessed by the taps. Left: when recording, a full channels-last copy
  // `lc` that the backward reuses (its left/flow pass and its right-gradient gather read whole pixel vectors);
  // otherwise transposed one row at a time into a block-local buffer (no full copy). In WarpThenShift `wc` holds
  // the warped right map, channels-last.
  const bool rec = autograd::should_record<T>({&left, &right, &flow, &offsets});
  // Kept for the backward when recording, else per-thread scratch.
  Tensor<T> rc, lc, wc;
  if (rec) lc = Tensor<T>::empty({N, P, C});  // written row by row by the forward's blocks
  // The prepared copy is never written, so the backward may keep it as is.
  if (rec) rc = prepared.channels_last;
  const T* R = prepared.channels_last.data();
  T* Wd = nullptr;
  const T* F = fl.data();
  const T* O = of.defined() ? of.data() : nullptr;

  if (!sample) {
    // Warp: wc[n, p] = Σ_j w_j right[n, tap_j] (zero outside).
    if (rec) wc = Tensor<T>::empty({N, P, C});
    Wd = rec ? wc.data() : detail::corr_scratch<T>(1, size_t(N * P * C));
    parallel_for(0, N * P, std::max<int64_t>(1, 8192 / std::max<int64_t>(C, 1)), [&](int64_t a, int64_t b) {
      detail::BilinearTaps<T> tp;
      for (int64_t i = a; i < b; ++i) {
        const int64_t n = i / P, p = i - n * P, y = p / geo.W;
        detail::corr_warp_taps(geo, F, i, p - y * geo.W, y, tp);
        T* d = Wd + i * C;
        std::fill_n(d, C, T(0));
        for (int j = 0; j < 4; ++j) {
          if (tp.idx[j] < 0) continue;
          const T* r = R + (n * Pr + tp.idx[j]) * C;
          const T wj = tp.w[j];
          for (int64_t c = 0; c < C; ++c) d[c] += wj * r[c];
        }
      }
    });
  }

  parallel_for(0, N * H, geo.row_grain(), [&](int64_t r0, int64_t r1) {
    detail::corr_forward_rows(geo, sample, lt.data(), rec ? lc.data() : nullptr, R, Wd, F, O, out.data(), r0, r1);
  });

  if (rec) {
    // Saved: left and right channels-last, and in WarpThenShift the warped map.
    autograd::record<T>(
        out, "group_correlation", {left, right, flow, offsets},
        [geo, lc, rc, fl, of, wc, sample](const Tensor<T>& gout, const std::vector<bool>& need) {
          const int64_t N = geo.N, C = geo.C, H = geo.H, W = geo.W, P = geo.P(), Pr = geo.Pr(), K = geo.K,
                        G = geo.G, Cg = geo.Cg;
          // a_{g,k}(p) = dL/dout[g·K + k](p) / C_g, channels-last (N×P×G·K; see corr_sample_taps).
          T* GO = detail::corr_scratch<T>(14, size_t(N * P * G * K));
          detail::to_channels_last(gout.detached_contiguous().data(), GO, N, G * K, P);
          parallel_for(0, N * P * G * K, detail::kElemGrain, [&](int64_t a, int64_t b) {
            for (int64_t i = a; i < b; ++i) GO[i] /= T(Cg);
          });
          const T* R = rc.data();
          const T* F = fl.data();
          const T* O = of.defined() ? of.data() : nullptr;
          Tensor<T> gleft, gright, gflow, goff;
          if (need[0]) gleft = Tensor<T>::empty({N, C, H, W});
          if (need[1]) gright = Tensor<T>::empty({N, C, geo.Hr, geo.Wr});
          if (need[2]) gflow = Tensor<T>::empty({N, 2, H, W});
          if (need[3]) goff = Tensor<T>::empty({N, 2 * K, H, W});
          // a_{g,k}(p) = dL/dout[g·K + k](p) / C_g
          auto coef = [&](int64_t n, int64_t g, int64_t k, int64_t p) { return GO[(n * P + p) * G * K + g * K + k]; };
          const detail::FastDiv divK(K), divP(P), divW(W);
          const T* Lw = lc.data();

          if (sample) {
            // Pass 1, per row: left gradient, and flow/offset gradients from the same tap dot products.
            const bool wd = need[2] || need[3];
            if (need[0] || wd) {
              T* gl = need[0] ? gleft.data() : nullptr;
              T* gf = need[2] ? gflow.data() : nullptr;
              T* gof = need[3] ? goff.data() : nullptr;
              parallel_for(0, N * H, geo.row_grain(), [&](int64_t r0, int64_t r1) {
                if (wd && need[0])
                  detail::corr_backward_sample_rows<T, true, true>(geo, Lw, R, F, O, GO, gl, gf, gof, r0, r1);
                else if (wd)
                  detail::corr_backward_sample_rows<T, true, false>(geo, Lw, R, F, O, GO, gl, gf, gof, r0, r1);
                else
                  detail::corr_backward_sample_rows<T, false, true>(geo, Lw, R, F, O, GO, gl, gf, gof, r0, r1);
              });
            }
            // Pass 2: right gradient, gathered per right pixel from the bucketed taps of all (n, p, k).
            if (need[1]) {
              detail::gather_scatter<T>(N * P * K, N, C, G, geo.Hr, geo.Wr, Lw, gright.data(),
                                        [&](int64_t s, detail::GatherSample<T>& gs, T* cs) {
                                          int64_t k, p, x;
                                          const int64_t np = divK.div(s, k);
                                          gs.n = divP.div(np, p);
                                          const int64_t y = divW.div(p, x);
                                          detail::BilinearTaps<T> tp;
                                          detail::corr_sample_taps(geo, F, O, np, x, y, k, tp);
                                          gs.x0 = tp.x0, gs.y0 = tp.y0, gs.row = np;
                                          for (int j = 0; j < 4; ++j) gs.w[j] = tp.w[j];
                                          for (int64_t g = 0; g < G; ++g) cs[g] = GO[np * G * K + g * K + k];
                                        });
            }
          } else {
            const T* Wd = wc.data();
            // Left gradient, per row: Σ_k a_k(p) · warped[clamp(p + shift_k)].
            if (need[0]) {
              parallel_for(0, N * H, geo.row_grain(), [&](int64_t r0, int64_t r1) {
                T* grow = detail::corr_scratch<T>(3, size_t(W * C));
                for (int64_t r = r0; r < r1; ++r) {
                  const int64_t n = r / H, y = r % H;
                  std::fill_n(grow, W * C, T(0));
                  for (int64_t x = 0; x < W; ++x) {
                    const int64_t p = y * W + x;
                    T* gl = grow + x * C;
                    for (int64_t k = 0; k < K; ++k) {
                      const T* wq = Wd + (n * P + detail::corr_shift_pixel(geo, x, y, k)) * C;
                      for (int64_t g = 0; g < G; ++g) {
                        const T a = coef(n, g, k, p);
                        for (int64_t c = g * Cg; c < (g + 1) * Cg; ++c) gl[c] += a * wq[c];
                      }
                    }
                  }
                  detail::store_row_nchw(grow, gleft.data(), C, H, W, n, y, true);
                }
              });
            }
            if (need[1] || need[2]) {
              // Gradient of the warped map, gathered: the pixels p with clamp(p + shift_k) = q form a rectangle.
              const T* L = Lw;
              T* GW = detail::corr_scratch<T>(6, size_t(N * P * C));
              auto range = [](int64_t q, int64_t d, int64_t size, int64_t& lo, int64_t& hi) {
                lo = q == 0 ? 0 : q - d;
                hi = q == size - 1 ? size - 1 : q - d;
                lo = std::max<int64_t>(lo, 0);
                hi = std::min<int64_t>(hi, size - 1);
              };
              parallel_for(0, N * P, std::max<int64_t>(1, 8192 / std::max<int64_t>(K * C, 1)), [&](int64_t a, int64_t b) {
                for (int64_t i = a; i < b; ++i) {
                  const int64_t n = i / P, q = i % P, qy = q / W, qx = q % W;
                  T* gw = GW + i * C;
                  std::fill_n(gw, C, T(0));
                  for (int64_t k = 0; k < K; ++k) {
                    int64_t y0, y1, x0, x1;
                    range(qy, geo.dy(k), H, y0, y1);
                    range(qx, geo.dx(k), W, x0, x1);
                    for (int64_t y = y0; y <= y1; ++y)
                      for (int64_t x = x0; x <= x1; ++x) {
                        const int64_t p = y * W + x;
                        const T* lp = L + (n * P + p) * C;
                        for (int64_t g = 0; g < G; ++g) {
                          const T a = coef(n, g, k, p);
                          for (int64_t c = g * Cg; c < (g + 1) * Cg; ++c) gw[c] += a * lp[c];
                        }
                      }
                  }
                }
              });
              if (need[2]) {
                // d warped(p) / d flow(p) = Σ_j (dw_j/dq) right[tap_j]: the four tap dot products with the warped
                // map's gradient, reduced for a whole block of pixels at once.
                parallel_for(0, N * P, std::max<int64_t>(1, 4096 / std::max<int64_t>(C, 1)), [&](int64_t a, int64_t b) {
                  detail::CandTaps<T>* ct = detail::corr_scratch<detail::CandTaps<T>>(0, size_t(b - a));
                  detail::Lanes<T>* D = detail::corr_scratch<detail::Lanes<T>>(1, size_t(4 * (b - a)));
                  T* Ds = detail::corr_scratch<T>(11, size_t(4 * (b - a)));
                  T* Dt = detail::corr_scratch<T>(12, size_t(4 * (b - a)));
                  T* zero = detail::corr_scratch<T>(4, size_t(C));
                  std::fill_n(zero, C, T(0));
                  for (int64_t i = a; i < b; ++i) {
                    int64_t p, x;
                    const int64_t n = divP.div(i, p), y = divW.div(p, x);
                    detail::CandTaps<T>& c = ct[i - a];
                    detail::corr_warp_taps(geo, F, i, x, y, c.t);
                    for (int j = 0; j < 4; ++j) c.r[j] = c.t.idx[j] >= 0 ? R + (n * Pr + c.t.idx[j]) * C : zero;
                    detail::tap_grads<T, true, false>(GW + i * C, &c, 1, 0, C, nullptr, D + 4 * (i - a),
                                                      Dt + 4 * (i - a), 4, nullptr);
                  }
                  detail::reduce_lanes(D, 4 * (b - a), Ds);
                  for (int64_t i = a; i < b; ++i) {
                    const int64_t n = i / P, p = i % P;
                    const detail::BilinearTaps<T>& tp = ct[i - a].t;
                    const T* d = Ds + 4 * (i - a);
                    const T* t = Dt + 4 * (i - a);
                    const T d0 = d[0] + t[0], d1 = d[1] + t[1], d2 = d[2] + t[2], d3 = d[3] + t[3];
                    gflow.data()[(n * 2 + 0) * P + p] = tp.dwx[0] * d0 + tp.dwx[1] * d1 + tp.dwx[2] * d2 + tp.dwx[3] * d3;
                    gflow.data()[(n * 2 + 1) * P + p] = tp.dwy[0] * d0 + tp.dwy[1] * d1 + tp.dwy[2] * d2 + tp.dwy[3] * d3;
                  }
                });
              }
              if (need[1]) {
                detail::gather_scatter<T>(N * P, N, C, 1, geo.Hr, geo.Wr, GW, gright.data(),
                                          [&](int64_t s, detail::GatherSample<T>& gs, T* cs) {
                                            int64_t p, x;
                                            gs.n = divP.div(s, p);
                                            const int64_t y = divW.div(p, x);
                                            detail::BilinearTaps<T> tp;
                                            detail::corr_warp_taps(geo, F, s, x, y, tp);
                                            gs.x0 = tp.x0, gs.y0 = tp.y0, gs.row = s;
                                            for (int j = 0; j < 4; ++j) gs.w[j] = tp.w[j];
                                            cs[0] = T(1);
                                          });
              }
            }
          }
          return std::vector<Tensor<T>>{gleft, gright, gflow, goff};
        });
  }
  return out;
}

template <class T>
Tensor<T> group_correlation(const Tensor<T>& left, const Tensor<T>& right, const Tensor<T>& flow,
                            const Tensor<T>& offsets, CorrelationWindow window, int64_t groups, CorrelationMode mode) {
  check(left.defined() && right.defined() && flow.defined(), "group_correlation", "left, right and flow must be defined");
  const Shape os = offsets.defined() ? offsets.shape() : Shape{};
  detail::corr_validate(left.shape(), right.shape(), flow.shape(), offsets.defined() ? &os : nullptr, window, groups,
                        mode);
  return group_correlation(left, prepare_correlation_right(right), flow, offsets, window, groups, mode);
}

}  // namespace gatedrccb

// The specialisations the compiled component instantiates once (core/instances.hpp).
#define GATEDRCCB_CORRELATION_INSTANCES(X, T) \
  X Tensor<T> group_correlation<T>(const Tensor<T>&, const Tensor<T>&, const Tensor<T>&, const Tensor<T>&,       \
                                    CorrelationWindow, int64_t, CorrelationMode);                                   \
  X Tensor<T> group_correlation<T>(const Tensor<T>&, const CorrelationRight<T>&, const Tensor<T>&,                \
                                    const Tensor<T>&, CorrelationWindow, int64_t, CorrelationMode);                 \
  X CorrelationRight<T> prepare_correlation_right<T>(const Tensor<T>&);
namespace gatedrccb {
GATEDRCCB_EXTERN_INSTANCES(GATEDRCCB_CORRELATION_INSTANCES)
}  // namespace gatedrccb
