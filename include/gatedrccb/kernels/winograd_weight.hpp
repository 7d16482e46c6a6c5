#pragma once
// The fp32 weight gradient of 3×3 stride-1 convolutions by F(2×2, 3×3), on the outer-product kernel of
// conv_weight_avx512.hpp — the transpose of the
// forward's algorithm (winograd.hpp). The forward is, per tile and pair (k, c), Y = Aᵀ (U ⊙ V) A with
// U = G g Gᵀ and V = Bᵀ d B; so with Q = A gY Aᵀ (the 2×2 output gradient of the tile, 4×4 after the transform)
//   gW_kc = Gᵀ [ Σ_n Σ_tiles Q_k ⊙ V_c ] G,
// 16 GEMMs P_ξ (C × C_out) = Σ_tiles V_ξ[c][t] · Q_ξ[t][k] reducing over the tiles: 16 multiplies per (tile, c, k)
// where the direct weight gradient has 36. They run on the outer-product kernel of the direct path: Qᵀ vectors of
// 16 output channels (from gYᵀ, so the Q transform needs no transpose of its own) times the broadcast V values,
// V in the forward's layout (lanes along the tiles). Tiles past the output (padding to whole groups, an odd last
// row or column) get Q = 0.
// Blocks of groups in order (about 512 KiB of one ξ's operands); per block the transforms run over channels and
// groups, then the (ξ, output-channel block, input-channel chunk) items, each owning its P entries and adding its
// block's sum to them (the first block stores): results depend on the sizes only, bitwise identical for any
// thread count.
// The final Gᵀ P G runs in double. Tiles summed per item in order, like the direct kernel's positions.
// Empty without AVX-512.
#include <algorithm>
#include <cstdint>

#include "../core/parallel.hpp"
#include "conv_spec.hpp"
#include "conv_weight_avx512.hpp"
#include "winograd.hpp"

#if GATEDRCCB_KERNELS_AVX512
namespace gatedrccb {
namespace kernels {
GATEDRCCB_KERNELS_ISA_BEGIN

// Where the forward's scheme applies (winograd_scheme_ok) and with >= 96 channels each way: the transformed
// operands are 4× gY's and x's size and go through L3 (block by block), which at 64 channels costs what the FMAs
// save. Smaller blocks ran slower: P's traffic per block grows, and so do the parallel regions (figures:
// bench/conv.md, "Notes moved from the headers").
inline bool winograd_weight_ok(const ConvSpec& s) {
  return winograd_scheme_ok<WinogradF2x2K3x3>(s) && s.C >= 96 && s.Cout >= 96;
}

// Q = A gY Aᵀ of one tile for 16 output channels (lanes), gY = [a b; c d] its 2×2 output gradients; A has the rows
// [1 0], [1 1], [1 -1], [0 -1]. Q_ξ (ξ = 4i + j) stored at q + ξ·qstride.
inline void winograd_weight_q(__m512 a, __m512 b, __m512 c, __m512 d, float* q, int64_t qstride) {
  const __m512 z = _mm512_setzero_ps();
  // Rows of A gY: (a, b), (a + c, b + d), (a - c, b - d), (-c, -d); each row (p, r) becomes [p, p + r, p - r, -r].
  const __m512 p[4] = {a, _mm512_add_ps(a, c), _mm512_sub_ps(a, c), _mm512_sub_ps(z, c)};
  const __m512 r[4] = {b, _mm512_add_ps(b, d), _mm512_sub_ps(b, d), _mm512_sub_ps(z, d)};
  for (int i = 0; i < 4; ++i) {
    _mm512_store_ps(q + (4 * i + 0) * qstride, p[i]);
    _mm512_store_ps(q + (4 * i + 1) * qstride, _mm512_add_ps(p[i], r[i]));
    _mm512_store_ps(q + (4 * i + 2) * qstride, _mm512_sub_ps(p[i], r[i]));
    _mm512_store_ps(q + (4 * i + 3) * qstride, _mm512_sub_ps(z, r[i]));
  }
}

// gW (C_out × C × 3 × 3) for winograd_weight_ok(s).
inline void conv_backward_weight_winograd_avx512(const ConvSpec& s, const float* gy, const float* x, float* gw) {
  using S = WinogradF2x2K3x3;
  const Window2d& g = s.g;
  const int64_t C = s.C, Cout = s.Cout, L = g.L(), HW = g.H * g.W, Ho = g.Ho, Wo = g.Wo;
  const int64_t Cp = (Cout + 15) / 16 * 16, nv = Cp / 16;
  const WinogradGrid t = winograd_grid_for<S>(g);
  // Groups per block: one ξ's V and Q slices ((C + Cp)·tiles floats) about 512 KiB, in L2 while the items of
  // that ξ run on them; every block reads and writes all of P (16·C·Cp floats) once.
  const int64_t GB = std::clamp<int64_t>((int64_t(1) << 17) / ((C + Cp) * 16), 1, t.NG), TB = GB * 16;
  const int64_t nblk = (t.NG + GB - 1) / GB;
  float* gyt = thread_scratch<WinogradScratch, float>(4, size_t(L * Cp));  // one image's gYᵀ [l][Cp]
  float* vb = thread_scratch<WinogradScratch, float>(5, size_t(16 * C * TB));   // V_ξ [c][TB]
  float* qb = thread_scratch<WinogradScratch, float>(6, size_t(16 * TB * Cp));  // Q_ξ [TB][Cp]
  float* P = thread_scratch<WinogradScratch, float>(7, size_t(16 * C * Cp));    // P_ξ [c][Cp]
  // Items per ξ: output-channel blocks of <= 4 vectors × chunks of nb input channels (nb·ov <= 24 accumulators).
  const int64_t nob = (nv + 3) / 4, ov_base = nv / nob, ov_rem = nv % nob;
  const int64_t ovmax = ov_base + (ov_rem > 0), nb = ovmax == 4 ? 6 : ovmax == 3 ? 8 : 12;
  const int64_t items = nob * ((C + nb - 1) / nb);
  for (int64_t n = 0; n < s.N; ++n) {
    const int64_t pb = 256, npb = (L + pb - 1) / pb;
    parallel_for(0, npb, 1, [&](int64_t b0, int64_t b1) {
      for (int64_t b = b0; b < b1; ++b) {
        const int64_t l0 = b * pb, l1 = std::min(L, l0 + pb);
        transpose_2d(gy + n * Cout * L + l0, L, gyt + l0 * Cp, Cp, Cout, l1 - l0);
        if (Cp > Cout)
          for (int64_t l = l0; l < l1; ++l) std::fill_n(gyt + l * Cp + Cout, Cp - Cout, 0.f);
      }
    });
    for (int64_t blk = 0; blk < nblk; ++blk) {
      const int64_t g0 = blk * GB, ng = std::min(GB, t.NG - g0);
      // Transforms: V of every channel (one block each), then Q of every (group, vector of 16 output channels).
      parallel_for(0, C, 1, [&](int64_t c0, int64_t c1) {
        for (int64_t c = c0; c < c1; ++c)
          for (int64_t q = 0; q < ng; ++q) {
            const int64_t gi = g0 + q, oh0 = gi / t.GR * S::TM, ow0 = gi % t.GR * S::COLS;
            __mmask16 m[S::NMASK];
            S::masks(ow0 - g.pw, g.W, m);
            S::input(x + (n * C + c) * HW, g.H, g.W, oh0 - g.ph, ow0 - g.pw, m, vb + c * TB + q * 16, C * TB);
          }
      });
      parallel_for(0, ng * nv, 1, [&](int64_t i0, int64_t i1) {
        for (int64_t i = i0; i < i1; ++i) {
          const int64_t q = i / nv, v = i % nv, gi = g0 + q, oh0 = gi / t.GR * S::TM, ow0 = gi % t.GR * S::COLS;
          for (int64_t l = 0; l < 16; ++l) {
            const int64_t ow = ow0 + 2 * l;
            const bool in[4] = {ow < Wo, ow + 1 < Wo, ow < Wo && oh0 + 1 < Ho, ow + 1 < Wo && oh0 + 1 < Ho};
            const int64_t pos[4] = {oh0 * Wo + ow, oh0 * Wo + ow + 1, (oh0 + 1) * Wo + ow, (oh0 + 1) * Wo + ow + 1};
            __m512 e[4];
            for (int k = 0; k < 4; ++k)
              e[k] = in[k] ? _mm512_loadu_ps(gyt + pos[k] * Cp + 16 * v) : _mm512_setzero_ps();
            winograd_weight_q(e[0], e[1], e[2], e[3], qb + (q * 16 + l) * Cp + 16 * v, TB * Cp);
          }
        }
      });
      // The 16 GEMMs, ξ-major (one thread's items share their ξ's operands).
      const bool first = n == 0 && blk == 0;
      parallel_for(0, 16 * items, 1, [&](int64_t i0, int64_t i1) {
        const float* bp[12];
        for (int64_t it = i0; it < i1; ++it) {
          const int64_t xi = it / items, r = it % items, ob = r % nob, c0 = r / nob * nb;
          const int64_t v0 = ob * ov_base + std::min(ob, ov_rem), ov = ov_base + (ob < ov_rem);
          const int64_t nbj = std::min(nb, C - c0);
          for (int64_t j = 0; j < nbj; ++j) bp[j] = vb + (xi * C + c0 + j) * TB;
          wg_outer_for(ov, nbj)(qb + xi * TB * Cp + 16 * v0, Cp, bp, 0, 1, ng * 16, P + (xi * C + c0) * Cp + 16 * v0,
                                Cp, first);
        }
      });
    }
  }
  // gW_kc = Gᵀ P_kc G, Gᵀ = [1 ½ ½ 0; 0 ½ -½ 0; 0 ½ ½ 1], in double.
  parallel_for(0, Cout, 8, [&](int64_t k0, int64_t k1) {
    for (int64_t k = k0; k < k1; ++k)
      for (int64_t c = 0; c < C; ++c) {
        double p[16], rr[3][4];
        for (int xi = 0; xi < 16; ++xi) p[xi] = P[(xi * C + c) * Cp + k];
        for (int j = 0; j < 4; ++j) {
          const double p0 = p[j], p1 = p[4 + j], p2 = p[8 + j], p3 = p[12 + j];
          rr[0][j] = p0 + 0.5 * (p1 + p2), rr[1][j] = 0.5 * (p1 - p2), rr[2][j] = 0.5 * (p1 + p2) + p3;
        }
        float* d = gw + (k * C + c) * 9;
        for (int i = 0; i < 3; ++i) {
          const double r0 = rr[i][0], r1 = rr[i][1], r2 = rr[i][2], r3 = rr[i][3];
          d[i * 3 + 0] = static_cast<float>(r0 + 0.5 * (r1 + r2));
          d[i * 3 + 1] = static_cast<float>(0.5 * (r1 - r2));
          d[i * 3 + 2] = static_cast<float>(0.5 * (r1 + r2) + r3);
        }
      }
  });
}

GATEDRCCB_KERNELS_ISA_END
}  // namespace kernels
}  // namespace gatedrccb
#endif
