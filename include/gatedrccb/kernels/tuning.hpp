#pragma once
// The tuning knobs of the convolution kernels, in one place. Run-time knobs are function-local statics behind
// inline functions (one object per program, also across translation units built with different flags: they are
// outside the per-ISA namespaces of isa.hpp); tests and bench/bench_conv.cpp set them to reach or compare paths,
// the library itself never changes them. Their measured effect is in bench/conv.md.
//
//   knob                       default  read by
//   conv_avx512_enabled()      true     the fp32 dispatch (conv_avx512.hpp, conv_depthwise.hpp): false runs the
//                                       portable paths (Eigen GEMM, direct depthwise) in an AVX-512 build
//   conv_winograd_enabled()    true     conv_avx512.hpp, conv_dense_avx512.hpp: false runs the implicit GEMM
//                                       where Winograd would apply
//   conv_tile_target()         0        set_conv_tiles (conv_spec.hpp): im2col elements per tile, 0 = 2^20
//   conv_local_copy_floats()   0        conv_forward_implicit_avx512: per-block phase copy below this size,
//                                       0 = 65536 floats (256 KiB), negative = never
//   conv_wg_tile_floats()      0        wg_outer_plan (conv_weight_avx512.hpp): transposed operand per tile,
//                                       0 = 98304 floats (384 KiB)
//
// Compile-time constants (-D on the command line; the kernels' block sizes):
//   GATEDRCCB_CONV_KC   256   K chunk of the packed 8×48 kernel (kConvKC, conv_packed_avx512.hpp)
//   GATEDRCCB_CONV_KCI  512   K chunk of the implicit kernel, in input rows (kConvKCi, conv_implicit_avx512.hpp)
// and, fixed in their headers: kConvMR × kConvNR = 8 × 48 (the register block), kWinogradOutPanels = 2
// (winograd_schemes.hpp), the depthwise kernels' kDwMaxKw = 8.
#include <cstdint>

#ifndef GATEDRCCB_CONV_KC
#define GATEDRCCB_CONV_KC 256
#endif
// K chunk of the implicit kernel, in input rows: kConvKCi · kw taps (the kw taps of a row share its cache lines).
#ifndef GATEDRCCB_CONV_KCI
#define GATEDRCCB_CONV_KCI 512
#endif

namespace gatedrccb {
namespace kernels {

// The AVX-512 kernels for fp32 where they are compiled in (false: use the portable paths). A knob turns them off so
// that tests and benchmarks can compare them with the Eigen / portable direct paths.
inline bool& conv_avx512_enabled() {
  static bool on = true;
  return on;
}

// Winograd for the convolutions that qualify (winograd_forward_ok); a knob so that tests and bench/ can compare it
// with the direct implicit GEMM.
inline bool& conv_winograd_enabled() {
  static bool on = true;
  return on;
}

// Elements of im2col buffer a tile aims for (0: the default, 2^20); a knob for bench/ experiments only.
inline int64_t& conv_tile_target() {
  static int64_t v = 0;
  return v;
}

// AVX-512 builds: floats of phase copy per block below which each block of the implicit forward copies just the
// phase rows it reads into a per-thread buffer (0: the default, 65536 = 256 KiB; negative: never); a knob for
// tests and bench/.
inline int64_t& conv_local_copy_floats() {
  static int64_t v = 0;
  return v;
}

// AVX-512 builds: floats of the weight gradient's transposed operand per tile (0: the default, 98304 = 384 KiB,
// which stays in L2 while every item of the tile reads it); a knob for tests (many tiles on small shapes) and
// bench/ experiments.
inline int64_t& conv_wg_tile_floats() {
  static int64_t v = 0;
  return v;
}

}  // namespace kernels
}  // namespace gatedrccb
