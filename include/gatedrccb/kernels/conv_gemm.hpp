#pragma once
// The portable convolution kernels (double, and float without AVX-512 or with conv_avx512_enabled() off), all on
// the library's deterministic serial GEMM: pointwise (1×1, stride 1, no padding: the input planes already are the
// GEMM operand, Y_n = W · X_n) and general (im2col of a tile of output positions into a per-thread buffer, then
// one GEMM per tile); their input, weight and bias gradients.
#include <algorithm>
#include <cstdint>

#include "../core/parallel.hpp"
#include "../ops/gemm.hpp"
#include "conv_spec.hpp"

namespace gatedrccb {
namespace kernels {

using detail::gemm_serial;

GATEDRCCB_KERNELS_ISA_BEGIN

// ---- general / pointwise forward -----------------------------------------------------------------------------

template <class T>
void conv_forward_gemm(const ConvSpec& s, const T* x, const T* w, const T* bias, T* y) {
  const Window2d& g = s.g;
  const int64_t L = g.L(), HW = g.H * g.W, G = s.groups, nt = s.tiles;
  parallel_for(0, s.N * G * nt, 1, [&](int64_t b0, int64_t b1) {
    for (int64_t blk = b0; blk < b1; ++blk) {
      const int64_t n = blk / (G * nt), grp = (blk / nt) % G, ti = blk % nt;
      const int64_t l0 = ti * s.tile_cols(), l1 = std::min(L, l0 + s.tile_cols()), t = l1 - l0;
      const T* xin = x + (n * s.C + grp * s.Cg) * HW;
      const T* B;
      int64_t ldb;
      if (s.pointwise) {
        B = xin + l0;
        ldb = L;
      } else {
        T* col = conv_scratch<T>(size_t(s.K * t), 0);
        im2col_tile(xin, s.Cg, g, l0, l1, col, t);
        B = col;
        ldb = t;
      }
      T* out = y + (n * s.Cout + grp * s.Coutg) * L + l0;
      gemm_serial<T>(false, false, s.Coutg, t, s.K, T(1), w + grp * s.Coutg * s.K, s.K, B, ldb, T(0), out, L);
      if (bias)
        for (int64_t r = 0; r < s.Coutg; ++r) {
          const T bv = bias[grp * s.Coutg + r];
          T* o = out + r * L;
          for (int64_t l = 0; l < t; ++l) o[l] += bv;
        }
    }
  });
}

// ---- general / pointwise backward ----------------------------------------------------------------------------

// Input gradient. Pointwise: gX_n = Wᵀ gY_n per tile. General: one block per (image, group, chunk of input
// channels) walks the output tiles in order: dcol = W[:, chunk]ᵀ · gY[:, tile], scattered into the chunk's planes.
// A block owns its planes, so the overlap of neighbouring tiles is summed in a fixed order.
template <class T>
void conv_backward_input_gemm(const ConvSpec& s, const T* gy, const T* w, T* gx) {
  const Window2d& g = s.g;
  const int64_t L = g.L(), HW = g.H * g.W, G = s.groups, taps = g.taps();
  if (s.pointwise) {
    const int64_t nt = s.tiles;
    parallel_for(0, s.N * G * nt, 1, [&](int64_t b0, int64_t b1) {
      for (int64_t blk = b0; blk < b1; ++blk) {
        const int64_t n = blk / (G * nt), grp = (blk / nt) % G, ti = blk % nt;
        const int64_t l0 = ti * s.tile_cols(), t = std::min(L, l0 + s.tile_cols()) - l0;
        gemm_serial<T>(true, false, s.Cg, t, s.Coutg, T(1), w + grp * s.Coutg * s.K, s.K,
                       gy + (n * s.Cout + grp * s.Coutg) * L + l0, L, T(0), gx + (n * s.C + grp * s.Cg) * L + l0, L);
      }
    });
    return;
  }
  // Channels per chunk: enough rows (cc·taps >= 64) for an efficient GEMM, few enough for parallel blocks.
  const int64_t cc = std::min<int64_t>(s.Cg, std::max<int64_t>(1, (64 + taps - 1) / taps));
  const int64_t chunks = (s.Cg + cc - 1) / cc;
  parallel_for(0, s.N * G * chunks, 1, [&](int64_t b0, int64_t b1) {
    for (int64_t blk = b0; blk < b1; ++blk) {
      const int64_t n = blk / (G * chunks), grp = (blk / chunks) % G, ch = blk % chunks;
      const int64_t c0 = ch * cc, nc = std::min(s.Cg, c0 + cc) - c0;
      T* planes = gx + (n * s.C + grp * s.Cg + c0) * HW;
      std::fill_n(planes, nc * HW, T(0));
      T* dcol = conv_scratch<T>(size_t(nc * taps * s.tile_cols()), 1);
      for (int64_t ti = 0; ti < s.tiles; ++ti) {
        const int64_t oh0 = ti * s.rows_per_tile, oh1 = std::min(g.Ho, oh0 + s.rows_per_tile);
        const int64_t l0 = oh0 * g.Wo, t = (oh1 - oh0) * g.Wo;
        // dcol (nc·taps × t) = W_g[:, c0·taps ..]ᵀ (stored Coutg × K) · gY_g[:, l0 .. l0+t]
        gemm_serial<T>(true, false, nc * taps, t, s.Coutg, T(1), w + grp * s.Coutg * s.K + c0 * taps, s.K,
                       gy + (n * s.Cout + grp * s.Coutg) * L + l0, L, T(0), dcol, t);
        for (int64_t c = 0; c < nc; ++c) col2im_rows(dcol + c * taps * t, t, g, oh0, oh1, planes + c * HW);
      }
    }
  });
}

// Weight gradient: blocks of consecutive (image, tile) items, one partial gW per block, summed in block order.
template <class T>
void conv_backward_weight_gemm(const ConvSpec& s, const T* gy, const T* x, T* gw) {
  const Window2d& g = s.g;
  const int64_t L = g.L(), HW = g.H * g.W, G = s.groups, nt = s.tiles;
  const int64_t items = s.N * nt;
  const int64_t per = (items + 7) / 8;
  const int64_t nblk = (items + per - 1) / per;  // every block has at least one item (an empty one left stale sums)
  const int64_t wsize = s.Cout * s.K;
  // The calling thread's buffer, kept between calls: fresh pages cost more than the sums on this machine.
  T* partial = conv_scratch<T>(size_t(nblk * wsize), 7);
  parallel_for(0, nblk, 1, [&](int64_t b0, int64_t b1) {
    for (int64_t blk = b0; blk < b1; ++blk) {
      T* acc = partial + blk * wsize;
      const int64_t it0 = blk * per, it1 = std::min(items, it0 + per);
      for (int64_t it = it0; it < it1; ++it) {
        const int64_t n = it / nt, ti = it % nt;
        const int64_t l0 = ti * s.tile_cols(), t = std::min(L, l0 + s.tile_cols()) - l0;
        const T beta = it == it0 ? T(0) : T(1);
        const T* col = nullptr;
        int64_t ldb = L;
        if (!s.pointwise) {
          T* buf = conv_scratch<T>(size_t(s.C * g.taps() * t), 0);
          im2col_tile(x + n * s.C * HW, s.C, g, l0, l0 + t, buf, t);
          col = buf;
          ldb = t;
        }
        for (int64_t grp = 0; grp < G; ++grp) {
          // gW_g (Coutg × K) += gY_g[:, tile] (Coutg × t) · col_g[:, tile]ᵀ (col_g stored K × t)
          const T* B = s.pointwise ? x + (n * s.C + grp * s.Cg) * HW + l0 : col + grp * s.K * t;
          gemm_serial<T>(false, true, s.Coutg, s.K, t, T(1), gy + (n * s.Cout + grp * s.Coutg) * L + l0, L, B, ldb,
                         beta, acc + grp * s.Coutg * s.K, s.K);
        }
      }
    }
  });
  parallel_for(0, wsize, 4096, [&](int64_t a, int64_t b) {
    for (int64_t i = a; i < b; ++i) {
      T v = partial[i];
      for (int64_t blk = 1; blk < nblk; ++blk) v += partial[blk * wsize + i];
      gw[i] = v;
    }
  });
}

// gBias[oc] = Σ_n Σ_l gY[n, oc, l], one block per channel.
template <class T>
void conv_backward_bias(const ConvSpec& s, const T* gy, T* gb) {
  const int64_t L = s.g.L();
  parallel_for(0, s.Cout, 1, [&](int64_t b0, int64_t b1) {
    for (int64_t oc = b0; oc < b1; ++oc) {
      T acc[16] = {};
      for (int64_t n = 0; n < s.N; ++n) {
        const T* g = gy + (n * s.Cout + oc) * L;
        int64_t i = 0;
        for (; i + 16 <= L; i += 16)
          for (int k = 0; k < 16; ++k) acc[k] += g[i + k];
        for (int k = 0; i < L; ++i, ++k) acc[k] += g[i];
      }
      gb[oc] = sum_lanes(acc);
    }
  });
}

GATEDRCCB_KERNELS_ISA_END
}  // namespace kernels
}  // namespace gatedrccb
