#pragma once
// fp32, AVX-512: the implicit-GEMM forward, which reads the im2col rows in place from a zero-padded (for strides:
// phase-split) copy of the input; also the phase copy and tap offsets that the weight gradient reuses
// (conv_weight_avx512.hpp) and the input gradients run as forwards (conv_dense_avx512.hpp). Empty without AVX-512.
#include <algorithm>
#include <cstdint>
#include <cstring>
#include <vector>

#include "../core/parallel.hpp"
#include "conv_packed_avx512.hpp"
#include "conv_spec.hpp"

#if GATEDRCCB_KERNELS_AVX512
namespace gatedrccb {
namespace kernels {
GATEDRCCB_KERNELS_ISA_BEGIN

// ---- fp32 forward, stride 1: implicit GEMM over a zero-padded copy of the input ---------------------------------
// With stride 1 and the input zero-padded to Hp × Wp, output (oh, ow) at the "padded position" q = oh·Wp + ow reads
// tap (c, i, j) at xpad[c][q + i·dh·Wp + j·dw]: for every row k of the im2col matrix, 48 consecutive padded positions
// are 48 consecutive floats of xpad. So the kernel loads B straight from xpad at a per-k offset (no im2col at all),
// and computes the Wp - Wo junk columns per output row on the way (dropped at the store: lane masks map each
// 16-lane run onto one or two output rows). Per output the sum runs over k in order, in chunks of 512 input rows
// (512·kw taps: 3×3 128→128 is one chunk, 5×1 384→128 four; 1 thread, whole K ran 10-20 % faster than 256-tap
// chunks on 3×3 but 30 % slower on 5×1) — a fixed order for any thread count, but not the packed kernel's
// 256-chunks, so the two paths agree to rounding only.
// K chunk of the implicit kernel, in input rows: kConvKCi · kw taps (the kw taps of a row share its cache lines).
constexpr int64_t kConvKCi = GATEDRCCB_CONV_KCI;
struct ImplicitStoreMap {
  int64_t oa[3] = {0, 0, 0}, ob[3] = {0, 0, 0};  // output offsets of lane 0 in each run's two parts
  __mmask16 ma[3] = {0, 0, 0}, mb[3] = {0, 0, 0};
};

inline void conv_kernel_8x48_implicit(int64_t kc, const float* a, const float* bbase, const int64_t* off, float* c,
                                      int64_t ldc, int64_t rows, const ImplicitStoreMap& sm, bool accumulate,
                                      const float* rbias) {
  __m512 acc[8][3];
#pragma GCC unroll 8
  for (int r = 0; r < 8; ++r) acc[r][0] = acc[r][1] = acc[r][2] = _mm512_setzero_ps();
  for (int64_t k = 0; k < kc; ++k) {
    const float* b = bbase + off[k];
    const __m512 b0 = _mm512_loadu_ps(b), b1 = _mm512_loadu_ps(b + 16), b2 = _mm512_loadu_ps(b + 32);
#pragma GCC unroll 8
    for (int r = 0; r < 8; ++r) {
      const __m512 av = _mm512_set1_ps(a[k * kConvMR + r]);
      acc[r][0] = _mm512_fmadd_ps(av, b0, acc[r][0]);
      acc[r][1] = _mm512_fmadd_ps(av, b1, acc[r][1]);
      acc[r][2] = _mm512_fmadd_ps(av, b2, acc[r][2]);
    }
  }
  for (int r = 0; r < 8; ++r) {
    if (r >= rows) break;
    float* cr = c + r * ldc;
    for (int v = 0; v < 3; ++v) {
      __m512 x = acc[r][v];
      if (accumulate) {
        __m512 old = _mm512_maskz_loadu_ps(sm.ma[v], cr + sm.oa[v]);
        if (sm.mb[v]) old = _mm512_mask_loadu_ps(old, sm.mb[v], cr + sm.ob[v]);
        x = _mm512_add_ps(old, x);
      }
      if (rbias) x = _mm512_add_ps(x, _mm512_set1_ps(rbias[r]));
      if (sm.ma[v]) _mm512_mask_storeu_ps(cr + sm.oa[v], sm.ma[v], x);
      if (sm.mb[v]) _mm512_mask_storeu_ps(cr + sm.ob[v], sm.mb[v], x);
    }
  }
}

// Strides: the padded input is split into sh × sw phases, phase (a, b) holding xpad[sh·r + a][sw·col + b] as an
// Hs × Ws plane; tap (i, j) of output (oh, ow) is then phase ((i·dh) % sh, (j·dw) % sw) at (oh + i·dh / sh,
// ow + j·dw / sw), so the output rows again read consecutive floats (space-to-depth, no extra taps).
struct ImplicitLayout {
  int64_t Hs = 0, Ws = 0, PPs = 0, CP = 0;  // phase plane, and floats per channel (sh·sw phase planes)
  int64_t Lp = 0;                           // padded positions to compute: up to the last real output
  int64_t slack = 0;                        // floats read past the last channel (junk lanes only)
};

inline ImplicitLayout implicit_layout(const Window2d& g) {
  ImplicitLayout l;
  const int64_t Hp = g.H + 2 * g.ph, Wp = g.W + 2 * g.pw;
  l.Hs = (Hp + g.sh - 1) / g.sh, l.Ws = (Wp + g.sw - 1) / g.sw, l.PPs = l.Hs * l.Ws, l.CP = g.sh * g.sw * l.PPs;
  l.Lp = (g.Ho - 1) * l.Ws + g.Wo;
  l.slack = (g.kw - 1) * g.dw + 2 * kConvNR;
  return l;
}

inline bool implicit_forward_ok(const ConvSpec& s) {
  const Window2d& g = s.g;
  return (g.W + 2 * g.pw + g.sw - 1) / g.sw >= 16 && g.Wo >= 1 && s.K >= 1;
}

// Row r of phase (a, b) of the zero-padded input plane src (H × W): Ws floats (zeros in the padding and for rows
// past the padded plane).
inline void implicit_phase_row(const Window2d& g, const ImplicitLayout& lay, const float* src, int64_t a, int64_t b,
                               int64_t r, float* row) {
  const int64_t h = g.sh * r + a - g.ph;
  if (h < 0 || h >= g.H) {
    std::fill_n(row, lay.Ws, 0.f);
    return;
  }
  // Columns col with 0 <= sw·col + b - pw < W: [lo, hi); a branch-free strided copy in between.
  const int64_t lo = std::min(lay.Ws, std::max<int64_t>(0, (g.pw - b + g.sw - 1) / g.sw));
  const int64_t hi = std::max(lo, std::min(lay.Ws, (g.W - 1 + g.pw - b) / g.sw + 1));
  const float* sr = src + h * g.W + b - g.pw;
  std::fill_n(row, lo, 0.f);
  if (g.sw == 1)
    std::memcpy(row + lo, sr + lo, size_t(hi - lo) * sizeof(float));
  else if (g.sw == 2)
    for (int64_t col = lo; col < hi; ++col) row[col] = sr[2 * col];
  else
    for (int64_t col = lo; col < hi; ++col) row[col] = sr[g.sw * col];
  std::fill_n(row + hi, lay.Ws - hi, 0.f);
}

// The phase copy of nplanes input planes (H × W each) into xph (nplanes · CP floats + slack).
inline void implicit_phase_copy(const Window2d& g, const ImplicitLayout& lay, const float* x, int64_t nplanes,
                                float* xph) {
  // Blocks of rows (of every phase plane) of one input plane: at least 8 blocks, so that a 3-channel stem input
  // does not copy in 2 + 1 planes' time on 2 cores.
  const int64_t R = lay.Hs;
  const int64_t nrb = std::min<int64_t>(R, nplanes >= 8 ? 1 : (8 + nplanes - 1) / nplanes);
  parallel_for(0, nplanes * nrb, 1, [&](int64_t b0, int64_t b1) {
    for (int64_t blk = b0; blk < b1; ++blk) {
      const int64_t pl = blk / nrb, r0 = blk % nrb * R / nrb, r1 = (blk % nrb + 1) * R / nrb;
      for (int64_t a = 0; a < g.sh; ++a)
        for (int64_t b = 0; b < g.sw; ++b) {
          float* d = xph + pl * lay.CP + (a * g.sw + b) * lay.PPs;
          for (int64_t r = r0; r < r1; ++r) implicit_phase_row(g, lay, x + pl * g.H * g.W, a, b, r, d + r * lay.Ws);
        }
    }
  });
  std::fill_n(xph + nplanes * lay.CP, lay.slack, 0.f);
}

// off[k] for k = (c·kh + i)·kw + j: where tap k of padded position 0 lies in the phase copy of a group's channels.
inline void implicit_offsets(const Window2d& g, const ImplicitLayout& lay, int64_t Cg, int64_t* off) {
  for (int64_t c = 0; c < Cg; ++c)
    for (int64_t i = 0; i < g.kh; ++i)
      for (int64_t j = 0; j < g.kw; ++j) {
        const int64_t a = i * g.dh, b = j * g.dw;
        off[(c * g.kh + i) * g.kw + j] =
            c * lay.CP + ((a % g.sh) * g.sw + b % g.sw) * lay.PPs + (a / g.sh) * lay.Ws + b / g.sw;
      }
}

// y = conv(x, w) + bias (implicit_forward_ok), w row-major Cout × K.
// prepadded: x's phase copy already built for this layout (its slack at least this kernel's), or null.
// Small inputs (the stems: 3 channels) take the local copy: each block copies the rows of every phase plane its
// panels read (a band of the plane, halo included) into a per-thread buffer that stays in L2, where the image's
// copy (1.6 MiB for the MPViT stem's 3×256×512 input) went out to memory and was read back, at 2 threads the
// largest part of a forward bound by memory traffic. The kernel reads the same values either way (bitwise
// identical results).
inline void conv_forward_implicit_avx512(const ConvSpec& s, const float* x, const float* w, const float* bias,
                                         float* y, const float* prepadded = nullptr) {
  const Window2d& g = s.g;
  const int64_t G = s.groups, K = s.K, L = g.L();
  const ImplicitLayout lay = implicit_layout(g);
  if (s.N > 1) {  // one image at a time: the padded copy (scratch kept per thread) stays one image large
    ConvSpec one = s;
    one.N = 1;
    for (int64_t n = 0; n < s.N; ++n)
      conv_forward_implicit_avx512(one, x + n * s.C * g.H * g.W, w, bias, y + n * s.Cout * L,
                                   prepadded ? prepadded + n * s.C * lay.CP : nullptr);
    return;
  }
  const int64_t Ws = lay.Ws;
  const int64_t mp = (s.Coutg + kConvMR - 1) / kConvMR;
  float* ap = conv_scratch<float>(size_t(G * mp * K * kConvMR), 2);
  for (int64_t grp = 0; grp < G; ++grp) pack_rows8(w + grp * s.Coutg * K, K, s.Coutg, K, ap + grp * mp * K * kConvMR);
  // Tiles of whole panels over the padded positions, from the sizes only: about tile_cols() positions each, an
  // even number of them once there are at least two panels, and the panels spread over the tiles within one (so
  // that the 2 cores' halves differ by at most a panel, not by the short last tile: 4 % of 3×3 128→128).
  const int64_t Lp = lay.Lp, np = (Lp + kConvNR - 1) / kConvNR;
  const int64_t tp0 = std::max<int64_t>(s.tile_cols(), kConvNR);
  int64_t nt = (Lp + tp0 - 1) / tp0;
  if (np >= 2) nt = (nt + 1) / 2 * 2;
  nt = std::min(nt, np);
  auto tile_range = [&](int64_t ti, int64_t& q0, int64_t& q1) {
    q0 = ti * np / nt * kConvNR, q1 = std::min(Lp, (ti + 1) * np / nt * kConvNR);
  };
  // Local copy: phase rows [q0 / Ws, q0 / Ws + Rl) per block, Rl covering the reads of the last panel (47 lanes
  // past its first position, kw - 1 taps along the row, kh - 1 down) in every block.
  int64_t Rl = 0;
  for (int64_t ti = 0; ti < nt; ++ti) {
    int64_t q0, q1;
    tile_range(ti, q0, q1);
    const int64_t last = q0 + (q1 - 1 - q0) / kConvNR * kConvNR;
    Rl = std::max(Rl, (last + kConvNR - 1 + (g.kw - 1) * g.dw / g.sw) / Ws + (g.kh - 1) * g.dh / g.sh + 1 - q0 / Ws);
  }
  ImplicitLayout lloc = lay;
  lloc.Hs = Rl, lloc.PPs = Rl * Ws, lloc.CP = g.sh * g.sw * lloc.PPs;
  const int64_t lim = conv_local_copy_floats() == 0 ? 65536 : conv_local_copy_floats();
  const bool local = !prepadded && s.Cg * lloc.CP <= lim;
  // Pointwise: the phase copy would be x itself (no padding, one phase), so the kernel reads x in place; only the
  // last panel, whose 48 lanes run past the last position (past the tensor's end for the last image and group),
  // reads a copy of its columns (tail, zero-padded). The live lanes see the same values either way.
  const bool inplace = s.pointwise && !prepadded && !local;
  const float* xpad = prepadded;
  if (!xpad && !local && !inplace) {
    float* buf = conv_scratch<float>(size_t(s.N * s.C * lay.CP + lay.slack), 3);
    implicit_phase_copy(g, lay, x, s.N * s.C, buf);
    xpad = buf;
  }
  std::vector<int64_t> off(static_cast<size_t>(K)), off_tail;
  implicit_offsets(g, local ? lloc : lay, s.Cg, off.data());
  if (inplace)
    for (int64_t c = 0; c < K; ++c) off_tail.push_back(c * kConvNR);
  const int64_t kc = kConvKCi * g.kw;
  parallel_for(0, s.N * G * nt, 1, [&](int64_t b0, int64_t b1) {
    for (int64_t blk = b0; blk < b1; ++blk) {
      const int64_t n = blk / (G * nt), grp = (blk / nt) % G, ti = blk % nt;
      int64_t q0, q1;
      tile_range(ti, q0, q1);
      const float* xg;
      int64_t shift = 0;  // padded position of the buffer's first float
      if (local) {
        float* buf = conv_scratch<float>(size_t(s.Cg * lloc.CP + lay.slack), 7);
        const int64_t r0 = q0 / Ws;
        for (int64_t c = 0; c < s.Cg; ++c)
          for (int64_t a = 0; a < g.sh; ++a)
            for (int64_t b = 0; b < g.sw; ++b) {
              float* d = buf + c * lloc.CP + (a * g.sw + b) * lloc.PPs;
              const float* src = x + (n * s.C + grp * s.Cg + c) * g.H * g.W;
              for (int64_t r = 0; r < Rl; ++r) implicit_phase_row(g, lay, src, a, b, r0 + r, d + r * Ws);
            }
        std::fill_n(buf + s.Cg * lloc.CP, lay.slack, 0.f);
        xg = buf, shift = r0 * Ws;
      } else if (inplace) {
        xg = x + (n * s.C + grp * s.Cg) * L;
      } else {
        xg = xpad + (n * s.C + grp * s.Cg) * lay.CP;
      }
      float* out = y + (n * s.Cout + grp * s.Coutg) * L;
      const float* apg = ap + grp * mp * K * kConvMR;
      for (int64_t P0 = q0; P0 < q1; P0 += kConvNR) {
        const float* bbase = xg + (P0 - shift);
        const int64_t* offs = off.data();
        if (inplace && P0 + kConvNR > L) {
          float* tail = conv_scratch<float>(size_t(K * kConvNR), 7);
          for (int64_t c = 0; c < K; ++c) {
            std::copy(xg + c * L + P0, xg + (c + 1) * L, tail + c * kConvNR);
            std::fill(tail + c * kConvNR + (L - P0), tail + (c + 1) * kConvNR, 0.f);
          }
          bbase = tail, offs = off_tail.data();
        }
        ImplicitStoreMap sm;
        for (int v = 0; v < 3; ++v) {
          const int64_t pos = P0 + 16 * v;
          if (pos >= q1) continue;
          const __mmask16 live = lane_mask(q1 - pos);
          const int64_t oh = pos / Ws, ow = pos - oh * Ws, na = std::min<int64_t>(16, Ws - ow);
          sm.oa[v] = oh * g.Wo + ow;
          sm.ma[v] = live & lane_mask(std::min(na, g.Wo - ow));
          sm.ob[v] = (oh + 1) * g.Wo - na;
          sm.mb[v] = live & __mmask16(~lane_mask(na)) & lane_mask(na + g.Wo);
        }
        for (int64_t d0 = 0; d0 < K; d0 += kc) {
          const int64_t dc = std::min(kc, K - d0);
          const bool last = d0 + dc == K;
          for (int64_t q = 0; q < mp; ++q)
            conv_kernel_8x48_implicit(dc, apg + (q * K + d0) * kConvMR, bbase, offs + d0,
                                      out + q * kConvMR * L, L, std::min(kConvMR, s.Coutg - q * kConvMR), sm, d0 > 0,
                                      bias && last ? bias + grp * s.Coutg + q * kConvMR : nullptr);
        }
      }
    }
  });
}

GATEDRCCB_KERNELS_ISA_END
}  // namespace kernels
}  // namespace gatedrccb
#endif
