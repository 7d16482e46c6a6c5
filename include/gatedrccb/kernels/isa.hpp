#pragma once
// The instruction set the kernels of this folder are compiled for, and the inline namespace that keeps the builds
// apart. A program may link translation units built with different -march (a library built portable, a tool with
// -march=native): an inline function whose body depends on __AVX512F__ would then have one mangled name and two
// bodies, and the linker would keep either one for both. Every kernel function whose code depends on the ISA is
// declared between GATEDRCCB_KERNELS_ISA_BEGIN and GATEDRCCB_KERNELS_ISA_END, so that its mangled name carries the
// ISA (gatedrccb::kernels::avx512::... or gatedrccb::kernels::portable::...); callers name gatedrccb::kernels::f
// and get the one of their own build. Plain types (kernels::ConvSpec) and the tuning knobs (tuning.hpp: one state
// per program) stay outside.
// The emulated build (-DGATEDRCCB_EMULATE_AVX512=ON: tests/emulation/immintrin.h, SIMDe) defines __AVX512F__ and
// so compiles the avx512 namespace too.
#if defined(__AVX512F__)
#include <immintrin.h>
#define GATEDRCCB_KERNELS_AVX512 1
#define GATEDRCCB_KERNELS_ISA_BEGIN inline namespace avx512 {
#else
#define GATEDRCCB_KERNELS_AVX512 0
#define GATEDRCCB_KERNELS_ISA_BEGIN inline namespace portable {
#endif
#define GATEDRCCB_KERNELS_ISA_END }
