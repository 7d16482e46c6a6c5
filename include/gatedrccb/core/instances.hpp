#pragma once
// Compile time: the heaviest op templates (GEMM and everything built on it, the fused vision kernels, the norms)
// take seconds and hundreds of MB to instantiate in every translation unit that uses them, in float and in double.
// The optional compiled component (CMake target gatedrccb::kernels, sources in src/) instantiates them once; a
// target that links it defines GATEDRCCB_COMPILED_INSTANCES, and each op header then declares those
// specialisations `extern template` (as fmt and spdlog do), so its TUs link them instead of compiling them.
// Without the define (a program compiled by hand against include/) nothing changes: the library is header-only and
// complete. Each op header lists its specialisations once, in a macro LIST(X, T) that src/ expands with
// X = `template` and this header with X = `extern template`. See docs/ARCHITECTURE.md, "Compile time".
#if defined(GATEDRCCB_COMPILED_INSTANCES)
#define GATEDRCCB_EXTERN_INSTANCES(LIST) LIST(extern template, float) LIST(extern template, double)
#else
#define GATEDRCCB_EXTERN_INSTANCES(LIST)
#endif
