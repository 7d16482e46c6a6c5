#pragma once
// fp32, AVX-512: the weight gradient of every non-depthwise convolution as outer products over the output
// positions (the Winograd one, winograd_weight.hpp, runs on its kernel). Empty without AVX-512.
#include <algorithm>
#include <cstdint>
#include <vector>

#include "../core/parallel.hpp"
#include "../ops/correlation_kernels.hpp"  // transpose_2d: 16×16 register transposes
#include "conv_implicit_avx512.hpp"
#include "conv_spec.hpp"

namespace gatedrccb {
namespace kernels {
using detail::transpose_2d;
}  // namespace kernels
}  // namespace gatedrccb

#if GATEDRCCB_KERNELS_AVX512
namespace gatedrccb {
namespace kernels {
GATEDRCCB_KERNELS_ISA_BEGIN

// ---- fp32 weight gradient: outer products over the output positions -----------------------------------------
// gW_g[o][k] = Σ_{n, oh, ow} gY[n][o][oh][ow] · xph_n[off[k] + oh·Ws + ow], xph the zero-padded (phase-split) input
// copy of the implicit forward, off[k] its tap offsets (implicit_offsets). gY is first transposed to gYᵀ (positions ×
// Cp, Cp = C_out/groups rounded up to 16, zero lanes): OV vectors of 16 output channels are loaded per position and
// multiplied by the broadcast input value of each of NB taps, OV·NB accumulators in zmm over a tile of output rows.
// No horizontal sums and no misaligned vector loads (the taps are scalar broadcasts), so the kernel runs at the
// FMA limit (215-221 GFLOP/s of ~224 measured in isolation), where the dot-product form (vectors along the
// positions) lost ~20 % to one horizontal sum per output and tile.
// Work: (tap chunk, channel block) items, each owning its outputs and summing the tiles in order into gWᵀ (K × Cp);
// with fewer than 16 items, 16 position parts instead, each running every item into its own gWᵀ, the parts added
// in order at the end. Everything depends on the sizes only: bitwise identical results for any thread count.

// acc[j·ldacc + 16·i + lane] (+)= Σ_{r < rows, ow < Wo} gyt[(r·Wo + ow)·ldo + 16·i + lane] · xp[j][r·xrow + ow]
// for i < OV, j < NB: gyt at the tile's first position and block's first channel, xp[j] tap j at the tile's first
// row. first: overwrite acc (the part's first tile), else add.
template <int OV, int NB>
inline void wg_outer_kernel(const float* gyt, int64_t ldo, const float* const* xp, int64_t xrow, int64_t rows,
                            int64_t Wo, float* acc, int64_t ldacc, bool first) {
  __m512 s[OV][NB];
#pragma GCC unroll 4
  for (int i = 0; i < OV; ++i)
#pragma GCC unroll 12
    for (int j = 0; j < NB; ++j) s[i][j] = _mm512_setzero_ps();
  for (int64_t r = 0; r < rows; ++r) {
    const float* p[NB];
#pragma GCC unroll 12
    for (int j = 0; j < NB; ++j) p[j] = xp[j] + r * xrow;
    const float* g = gyt + r * Wo * ldo;
    for (int64_t ow = 0; ow < Wo; ++ow, g += ldo) {
      __m512 a[OV];
#pragma GCC unroll 4
      for (int i = 0; i < OV; ++i) a[i] = _mm512_loadu_ps(g + 16 * i);
#pragma GCC unroll 12
      for (int j = 0; j < NB; ++j) {
        const __m512 bj = _mm512_set1_ps(p[j][ow]);
#pragma GCC unroll 4
        for (int i = 0; i < OV; ++i) s[i][j] = _mm512_fmadd_ps(a[i], bj, s[i][j]);
      }
    }
  }
#pragma GCC unroll 12
  for (int j = 0; j < NB; ++j)
#pragma GCC unroll 4
    for (int i = 0; i < OV; ++i) {
      float* d = acc + j * ldacc + 16 * i;
      _mm512_storeu_ps(d, first ? s[i][j] : _mm512_add_ps(_mm512_loadu_ps(d), s[i][j]));
    }
}

using WgOuterFn = void (*)(const float*, int64_t, const float* const*, int64_t, int64_t, int64_t, float*, int64_t,
                           bool);
// NB up to 24 / OV accumulators' worth of taps (12 at most: one pointer register per tap).
template <int OV>
inline WgOuterFn wg_outer_for(int64_t nb) {
  constexpr int kMax = OV == 4 ? 6 : OV == 3 ? 8 : 12;
  switch (std::min<int64_t>(nb, kMax)) {
    case 1: return wg_outer_kernel<OV, 1>;
    case 2: return wg_outer_kernel<OV, 2>;
    case 3: return wg_outer_kernel<OV, 3>;
    case 4: return wg_outer_kernel<OV, 4>;
    case 5: return wg_outer_kernel<OV, 5>;
    case 6: return wg_outer_kernel<OV, 6>;
    case 7: return wg_outer_kernel<OV, kMax < 7 ? kMax : 7>;
    case 8: return wg_outer_kernel<OV, kMax < 8 ? kMax : 8>;
    case 9: return wg_outer_kernel<OV, kMax < 9 ? kMax : 9>;
    case 10: return wg_outer_kernel<OV, kMax < 10 ? kMax : 10>;
    case 11: return wg_outer_kernel<OV, kMax < 11 ? kMax : 11>;
    default: return wg_outer_kernel<OV, kMax>;
  }
}
inline WgOuterFn wg_outer_for(int64_t ov, int64_t nb) {
  switch (ov) {
    case 1: return wg_outer_for<1>(nb);
    case 2: return wg_outer_for<2>(nb);
    case 3: return wg_outer_for<3>(nb);
    default: return wg_outer_for<4>(nb);
  }
}

// The blocking of conv_backward_weight_outer_avx512, from the sizes only: nvec vectorised outputs (C_out/groups, or
// for swapped pointwise convolutions C/groups) × ntaps broadcast ones, over the output positions.
struct WgOuterPlan {
  int64_t Cp = 0, nob = 0, ov_base = 0, ov_rem = 0;  // channel blocks: the first ov_rem have ov_base + 1 vectors
  int64_t nb = 0, ntc = 0, items = 0;                // taps per chunk, chunks, items = chunks × channel blocks
  int64_t tile_rows = 0, tpi = 0, T = 0, P = 1;      // output rows per tile, tiles per image, tiles, parts
  int64_t blocks = 1;                                // P > 1: one per part; else items in blocks of ±1
};
inline WgOuterPlan wg_outer_plan(const ConvSpec& s, int64_t nvec, int64_t ntaps) {
  WgOuterPlan pl;
  const int64_t nv = (nvec + 15) / 16;
  pl.Cp = nv * 16;
  pl.nob = (nv + 3) / 4;
  pl.ov_base = nv / pl.nob, pl.ov_rem = nv % pl.nob;
  const int64_t ovmax = pl.ov_base + (pl.ov_rem > 0);
  pl.nb = ovmax == 4 ? 6 : ovmax == 3 ? 8 : 12;
  pl.ntc = (ntaps + pl.nb - 1) / pl.nb;
  pl.items = pl.ntc * pl.nob;
  // 16 position parts instead (one block each, tiles small enough for >= 4 per part, so that parts differ by
  // <= 25 %) where there are fewer than 16 items, or where 16 partial gWᵀ are small next to the transposed operand
  // (the stems, convf1: few taps over many positions), which each part then transposes tile by tile in cache.
  const int64_t rows = s.N * s.g.Ho;
  pl.P = pl.items < 16 || 16 * 4 * ntaps <= s.N * s.g.L() ? std::min<int64_t>(rows, 16) : 1;
  const int64_t tile = conv_wg_tile_floats() > 0 ? conv_wg_tile_floats() : 98304;
  int64_t tr = tile / pl.Cp / std::max<int64_t>(s.g.Wo, 1);
  if (pl.P > 1) tr = std::min(tr, rows / (4 * pl.P));
  pl.tile_rows = std::clamp<int64_t>(tr, 1, s.g.Ho);
  pl.tpi = (s.g.Ho + pl.tile_rows - 1) / pl.tile_rows;
  pl.T = s.N * pl.tpi;
  pl.P = std::min(pl.P, pl.T);
  pl.blocks = pl.P > 1 ? pl.P : std::min<int64_t>(pl.items, 16);
  return pl;
}

// Weight gradient of any non-depthwise convolution (fp32, AVX-512). Pointwise convolutions read x in place, and
// with fewer input than output channels per group swap the roles: xᵀ is the (smaller) transposed operand, the gY
// planes are broadcast.
inline void conv_backward_weight_outer_avx512(const ConvSpec& s, const float* gy, const float* x, float* gw) {
  const Window2d& g = s.g;
  const int64_t L = g.L(), K = s.K, Ho = g.Ho, Wo = g.Wo;
  const bool swap = s.pointwise && s.Cg < s.Coutg;
  const int64_t nvec = swap ? s.Cg : s.Coutg, ntaps = swap ? s.Coutg : K;
  const WgOuterPlan pl = wg_outer_plan(s, nvec, ntaps);
  const int64_t Cp = pl.Cp;
  // The broadcast operand: tap k of image n, group grp, output row oh, column ow at
  // bsrc + (n·bimg + grp·bgrp) + off[k] + oh·brow + ow.
  const float* bsrc = x;
  int64_t bimg = 0, bgrp = 0, brow = 0;
  std::vector<int64_t> off(static_cast<size_t>(ntaps));
  if (swap) {
    bsrc = gy, bimg = s.Cout * L, bgrp = s.Coutg * L, brow = Wo;
    for (int64_t o = 0; o < ntaps; ++o) off[size_t(o)] = o * L;
  } else if (s.pointwise) {
    bimg = s.C * L, bgrp = s.Cg * L, brow = g.W;
    for (int64_t c = 0; c < ntaps; ++c) off[size_t(c)] = c * L;
  } else {
    const ImplicitLayout lay = implicit_layout(g);
    float* buf = conv_scratch<float>(size_t(s.N * s.C * lay.CP + lay.slack), 3);
    implicit_phase_copy(g, lay, x, s.N * s.C, buf);
    bsrc = buf, bimg = s.C * lay.CP, bgrp = s.Cg * lay.CP, brow = lay.Ws;
    implicit_offsets(g, lay, s.Cg, off.data());
  }
  // The vectorised operand, transposed: [n][l][Cp] from nvec planes of L per image and group.
  const float* vsrc = swap ? x : gy;
  const int64_t vimg = swap ? s.C * L : s.Cout * L, vgrp = nvec * L;
  float* part = conv_scratch<float>(size_t(pl.P * ntaps * Cp), 10);
  for (int64_t grp = 0; grp < s.groups; ++grp) {
    // Positions [l0, l1) of image n of the vectorised operand, transposed into d ([l - l0][Cp], zero lanes).
    const auto transpose_rows = [&](int64_t n, int64_t l0, int64_t l1, float* d) {
      transpose_2d(vsrc + n * vimg + grp * vgrp + l0, L, d, Cp, nvec, l1 - l0);
      if (Cp > nvec)
        for (int64_t l = l0; l < l1; ++l) std::fill_n(d + (l - l0) * Cp + nvec, Cp - nvec, 0.f);
    };
    // Items [i0, i1) on tile t, the transposed operand of the tile at vtile; first: the part's first tile.
    const auto run_items = [&](int64_t t, const float* vtile, int64_t i0, int64_t i1, float* pacc, bool first) {
      const int64_t n = t / pl.tpi, oh0 = (t % pl.tpi) * pl.tile_rows;
      const int64_t rows = std::min(Ho, oh0 + pl.tile_rows) - oh0;
      const float* bn = bsrc + n * bimg + grp * bgrp + oh0 * brow;
      const float* bp[12];
      for (int64_t it = i0; it < i1; ++it) {
        const int64_t tc = it / pl.nob, ob = it % pl.nob;
        const int64_t j0 = tc * pl.nb, nbj = std::min(pl.nb, ntaps - j0);
        const int64_t v0 = ob * pl.ov_base + std::min(ob, pl.ov_rem), ov = pl.ov_base + (ob < pl.ov_rem);
        for (int64_t j = 0; j < nbj; ++j) bp[j] = bn + off[size_t(j0 + j)];
        wg_outer_for(ov, nbj)(vtile + 16 * v0, Cp, bp, brow, rows, Wo, pacc + j0 * Cp + 16 * v0, Cp, first);
      }
    };
    if (pl.P == 1) {
      // Many items: the whole operand transposed once ([n][l][Cp], blocks of 256 positions), then blocks of
      // consecutive items, each over every tile.
      float* vt = conv_scratch<float>(size_t(s.N * L * Cp), 9);
      const int64_t pb = 256, npb = (L + pb - 1) / pb;
      parallel_for(0, s.N * npb, 1, [&](int64_t b0, int64_t b1) {
        for (int64_t b = b0; b < b1; ++b) {
          const int64_t n = b / npb, l0 = (b % npb) * pb;
          transpose_rows(n, l0, std::min(L, l0 + pb), vt + (n * L + l0) * Cp);
        }
      });
      parallel_for(0, pl.blocks, 1, [&](int64_t b0, int64_t b1) {
        const int64_t i0 = b0 * pl.items / pl.blocks, i1 = b1 * pl.items / pl.blocks;
        for (int64_t t = 0; t < pl.T; ++t) {
          const int64_t n = t / pl.tpi, l0 = (t % pl.tpi) * pl.tile_rows * Wo;
          run_items(t, vt + (n * L + l0) * Cp, i0, i1, part, t == 0);
        }
      });
    } else {
      // One block per position part, which transposes its own tiles (into a per-thread buffer) and runs every
      // item on them.
      parallel_for(0, pl.P, 1, [&](int64_t p0, int64_t p1) {
        float* vtile = conv_scratch<float>(size_t(pl.tile_rows * Wo * Cp), 11);
        for (int64_t p = p0; p < p1; ++p) {
          const int64_t t0 = p * pl.T / pl.P, t1 = (p + 1) * pl.T / pl.P;
          for (int64_t t = t0; t < t1; ++t) {
            const int64_t n = t / pl.tpi, l0 = (t % pl.tpi) * pl.tile_rows * Wo;
            transpose_rows(n, l0, std::min(L, l0 + pl.tile_rows * Wo), vtile);
            run_items(t, vtile, 0, pl.items, part + p * ntaps * Cp, t == t0);
          }
        }
      });
    }
    // The parts added in order: gW[o][k] = Σ_p part[p][k][o] (swapped: Σ_p part[p][o][c]).
    float* gwg = gw + grp * s.Coutg * K;
    if (swap) {
      parallel_for(0, s.Coutg, 16, [&](int64_t o0, int64_t o1) {
        for (int64_t o = o0; o < o1; ++o)
          for (int64_t c = 0; c < K; ++c) {
            float v = part[o * Cp + c];
            for (int64_t p = 1; p < pl.P; ++p) v += part[(p * ntaps + o) * Cp + c];
            gwg[o * K + c] = v;
          }
      });
    } else {
      parallel_for(0, s.Coutg, 16, [&](int64_t o0, int64_t o1) {
        for (int64_t k = 0; k < K; ++k)
          for (int64_t o = o0; o < o1; ++o) {
            float v = part[k * Cp + o];
            for (int64_t p = 1; p < pl.P; ++p) v += part[(p * ntaps + k) * Cp + o];
            gwg[o * K + k] = v;
          }
      });
    }
  }
}

GATEDRCCB_KERNELS_ISA_END
}  // namespace kernels
}  // namespace gatedrccb
#endif
