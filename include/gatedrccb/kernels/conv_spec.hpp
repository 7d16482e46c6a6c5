#pragma once
// What every convolution kernel takes and shares: the spec (sizes, groups, the tiling of the output positions),
// the tiles chosen from the sizes, the per-thread scratch buffers and the fixed-order lane sum. The kernels take
// raw pointers to contiguous N×C×H×W input, C_out×(C/groups)×kh×kw weight and N×C_out×H_out×W_out output, and a
// spec; ops/conv2d.hpp checks the arguments, builds the spec and picks the kernel.
#include <algorithm>
#include <cstddef>
#include <cstdint>

#include "../core/scratch.hpp"
// Window2d, im2col_tile, col2im_rows, valid_range: shared with ops/unfold.hpp, where they still live.
#include "../ops/unfold.hpp"
#include "isa.hpp"
#include "tuning.hpp"

// The fp32 AVX-512 conv kernels are compiled in (the tests' guard for calling them directly).
#if GATEDRCCB_KERNELS_AVX512
#define GATEDRCCB_CONV_AVX512 1
#else
#define GATEDRCCB_CONV_AVX512 0
#endif

namespace gatedrccb {
namespace kernels {

using detail::col2im_rows;
using detail::im2col_tile;
using detail::thread_scratch;
using detail::valid_range;
using detail::Window2d;

struct ConvSpec {
  Window2d g;
  int64_t N = 0, C = 0, Cout = 0, groups = 1;
  int64_t Cg = 0, Coutg = 0;  // channels per group, in and out
  int64_t K = 0;              // Cg·kh·kw: the GEMM's inner size per group
  bool pointwise = false, depthwise = false;
  // Output positions per tile: whole output rows, about `cols` columns (a few MiB of im2col buffer).
  int64_t rows_per_tile = 1, tiles = 1;
  int64_t tile_cols() const { return rows_per_tile * g.Wo; }
};

struct ConvScratch;

GATEDRCCB_KERNELS_ISA_BEGIN

// The tiles of ops/conv2d.hpp's specs, from the sizes only (and conv_tile_target(), the im2col elements a tile aims
// for): about 1 MiB of im2col buffer, 256-2048 positions.
inline void set_conv_tiles(ConvSpec& s) {
  const Window2d& g = s.g;
  const int64_t cols = conv_tile_target() > 0
                           ? std::max<int64_t>(16, conv_tile_target() / std::max<int64_t>(s.K, 1))
                           : std::clamp<int64_t>((int64_t(1) << 20) / std::max<int64_t>(s.K, 1), 256, 2048);
  s.rows_per_tile = std::clamp<int64_t>(g.Wo > 0 ? cols / g.Wo : 1, 1, std::max<int64_t>(g.Ho, 1));
  s.tiles = (g.Ho + s.rows_per_tile - 1) / s.rows_per_tile;
}

// Tiles as conv_spec chooses them (sizes only), for a spec built by hand.
inline void set_default_tiles(ConvSpec& t) {
  const int64_t cols = std::clamp<int64_t>((int64_t(1) << 20) / std::max<int64_t>(t.K, 1), 256, 2048);
  t.rows_per_tile = std::clamp<int64_t>(cols / std::max<int64_t>(t.g.Wo, 1), 1, std::max<int64_t>(t.g.Ho, 1));
  t.tiles = (t.g.Ho + t.rows_per_tile - 1) / t.rows_per_tile;
}

// A per-thread scratch buffer (core/scratch.hpp; slot: independent buffers for uses alive at the same time),
// grown on demand and kept for reuse (fresh pages are expensive here: first touch of 1 MiB costs ~10 ms on the
// shared VM). 64-byte aligned. Slots 0-3 the GEMM paths' panels and copies; 4-6 the implicit kernels' weights and
// outputs; 7 the implicit forward's per-block local copy; 9-11 the weight gradient's transposed operand, partial
// sums and per-thread tile (one slot per buffer). The Winograd kernels have their own (WinogradScratch).
template <class T>
T* conv_scratch(size_t n, int slot) {
  return thread_scratch<ConvScratch, T>(slot, n);
}

template <class T>
T sum_lanes(const T* acc) {
  T r = 0;
  for (int k = 0; k < 16; ++k) r += acc[k];
  return r;
}

GATEDRCCB_KERNELS_ISA_END
}  // namespace kernels
}  // namespace gatedrccb
