// Tests only: the library's AVX-512 intrinsics emulated by SIMDe (Debian: libsimde-dev) on a CPU without AVX-512,
// so that the fp32 AVX-512 kernels are compiled and tested on every machine (CMake: -DGATEDRCCB_EMULATE_AVX512=ON,
// which puts this folder first on the include path and defines __AVX512F__, SIMDE_X86_AVX512F_NO_NATIVE and
// EIGEN_DONT_VECTORIZE for the test targets). The real <immintrin.h> is included with __AVX512F__ undefined, then
// SIMDe; the _mm512_* names the library uses map onto SIMDe's, and the ~15 that SIMDe 0.7.4 lacks are written
// lane by lane below (masked loads read only their live lanes, as the hardware does; _mm512_reduce_add_ps adds in
// GCC's order). Every _mm512_* name under include/ must appear here: a new one fails to compile in the emulated
// build until it is added. Emulated kernels are slow (per-lane code): only the fast-path suites run this way.
#ifndef GATEDRCCB_SIMDE_SHIM
#define GATEDRCCB_SIMDE_SHIM
#pragma push_macro("__AVX512F__")
#undef __AVX512F__
#include_next <immintrin.h>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <simde/x86/avx512.h>
#pragma pop_macro("__AVX512F__")
#define __m512 simde__m512
#define __m512i simde__m512i
#define __m512d simde__m512d
static inline simde__m512 gshim_maskz_loadu_ps(simde__mmask16 k, const void* p) {
  simde__m512_private r; const float* f = static_cast<const float*>(p);
  for (int i = 0; i < 16; ++i) r.f32[i] = ((k >> i) & 1) ? f[i] : 0.f;
  return simde__m512_from_private(r);
}
static inline simde__m512 gshim_mask_loadu_ps(simde__m512 src, simde__mmask16 k, const void* p) {
  simde__m512_private r = simde__m512_to_private(src); const float* f = static_cast<const float*>(p);
  for (int i = 0; i < 16; ++i) if ((k >> i) & 1) r.f32[i] = f[i];
  return simde__m512_from_private(r);
}
static inline void gshim_mask_storeu_ps(void* p, simde__mmask16 k, simde__m512 a) {
  simde__m512_private r = simde__m512_to_private(a); float* f = static_cast<float*>(p);
  for (int i = 0; i < 16; ++i) if ((k >> i) & 1) f[i] = r.f32[i];
}
static inline void gshim_mask_storeu_epi32(void* p, simde__mmask16 k, simde__m512i a) {
  simde__m512i_private r = simde__m512i_to_private(a); int32_t* f = static_cast<int32_t*>(p);
  for (int i = 0; i < 16; ++i) if ((k >> i) & 1) f[i] = r.i32[i];
}
static inline simde__m512 gshim_mask3_fmadd_ps(simde__m512 a, simde__m512 b, simde__m512 c, simde__mmask16 k) {
  simde__m512_private A = simde__m512_to_private(a), B = simde__m512_to_private(b), C = simde__m512_to_private(c);
  for (int i = 0; i < 16; ++i) if ((k >> i) & 1) C.f32[i] = std::fma(A.f32[i], B.f32[i], C.f32[i]);
  return simde__m512_from_private(C);
}
static inline simde__m256 gshim_maskz_cvtpd_ps(simde__mmask8 k, simde__m512d a) {
  simde__m512d_private A = simde__m512d_to_private(a); float o[8];
  for (int i = 0; i < 8; ++i) o[i] = ((k >> i) & 1) ? static_cast<float>(A.f64[i]) : 0.f;
  return simde_mm256_loadu_ps(o);
}
static inline simde__m512d gshim_maskz_cvtps_pd(simde__mmask8 k, simde__m256 a) {
  float in[8]; simde_mm256_storeu_ps(in, a); simde__m512d_private r;
  for (int i = 0; i < 8; ++i) r.f64[i] = ((k >> i) & 1) ? static_cast<double>(in[i]) : 0.0;
  return simde__m512d_from_private(r);
}
static inline simde__m512i gshim_maskz_cvttps_epi32(simde__mmask16 k, simde__m512 a) {
  simde__m512_private A = simde__m512_to_private(a); simde__m512i_private r;
  for (int i = 0; i < 16; ++i) {
    const float v = A.f32[i];
    r.i32[i] = !((k >> i) & 1) ? 0 : (v != v || v >= 2147483648.f || v < -2147483648.f) ? INT32_MIN : static_cast<int32_t>(v);
  }
  return simde__m512i_from_private(r);
}
static inline simde__m512 gshim_maskz_shuffle_ps(simde__mmask16 k, simde__m512 a, simde__m512 b, int imm) {
  simde__m512_private A = simde__m512_to_private(a), B = simde__m512_to_private(b), r;
  for (int l = 0; l < 4; ++l) {
    r.f32[4 * l + 0] = A.f32[4 * l + (imm & 3)], r.f32[4 * l + 1] = A.f32[4 * l + ((imm >> 2) & 3)];
    r.f32[4 * l + 2] = B.f32[4 * l + ((imm >> 4) & 3)], r.f32[4 * l + 3] = B.f32[4 * l + ((imm >> 6) & 3)];
  }
  for (int i = 0; i < 16; ++i) if (!((k >> i) & 1)) r.f32[i] = 0.f;
  return simde__m512_from_private(r);
}
static inline simde__m512i gshim_maskz_slli_epi32(simde__mmask16 k, simde__m512i a, unsigned n) {
  simde__m512i_private A = simde__m512i_to_private(a), r;
  for (int i = 0; i < 16; ++i) r.u32[i] = ((k >> i) & 1) && n < 32 ? A.u32[i] << n : 0u;
  return simde__m512i_from_private(r);
}
static inline simde__mmask16 gshim_cmplt_epi32_mask(simde__m512i a, simde__m512i b) {
  simde__m512i_private A = simde__m512i_to_private(a), B = simde__m512i_to_private(b); unsigned m = 0;
  for (int i = 0; i < 16; ++i) m |= unsigned(A.i32[i] < B.i32[i]) << i;
  return simde__mmask16(m);
}
static inline simde__m512 gshim_mask_i32gather_ps(simde__m512 src, simde__mmask16 k, simde__m512i idx, const void* base, int scale) {
  simde__m512_private r = simde__m512_to_private(src); simde__m512i_private I = simde__m512i_to_private(idx);
  for (int i = 0; i < 16; ++i)
    if ((k >> i) & 1) std::memcpy(&r.f32[i], static_cast<const char*>(base) + int64_t(I.i32[i]) * scale, 4);
  return simde__m512_from_private(r);
}
static inline float gshim_reduce_add_ps(simde__m512 a) {  // GCC's order: halves, quarters, pairs
  simde__m512_private A = simde__m512_to_private(a); float t3[8], t6[4];
  for (int i = 0; i < 8; ++i) t3[i] = A.f32[8 + i] + A.f32[i];
  for (int i = 0; i < 4; ++i) t6[i] = t3[4 + i] + t3[i];
  const float t8_0 = t6[0] + t6[2], t8_1 = t6[1] + t6[3];
  return t8_0 + t8_1;
}
static inline void gshim_stream_ps(void* p, simde__m512 a) { simde_mm512_storeu_ps(p, a); }
static inline simde__m512 gshim_undefined_ps() { return simde_mm512_setzero_ps(); }
#define _mm512_maskz_loadu_ps gshim_maskz_loadu_ps
#define _mm512_mask_loadu_ps gshim_mask_loadu_ps
#define _mm512_mask_storeu_ps gshim_mask_storeu_ps
#define _mm512_mask_storeu_epi32 gshim_mask_storeu_epi32
#define _mm512_mask3_fmadd_ps gshim_mask3_fmadd_ps
#define _mm512_maskz_cvtpd_ps gshim_maskz_cvtpd_ps
#define _mm512_maskz_cvtps_pd gshim_maskz_cvtps_pd
#define _mm512_maskz_cvttps_epi32 gshim_maskz_cvttps_epi32
#define _mm512_maskz_shuffle_ps gshim_maskz_shuffle_ps
#define _mm512_maskz_slli_epi32 gshim_maskz_slli_epi32
#define _mm512_cmplt_epi32_mask gshim_cmplt_epi32_mask
#define _mm512_mask_i32gather_ps gshim_mask_i32gather_ps
#define _mm512_reduce_add_ps gshim_reduce_add_ps
#define _mm512_stream_ps gshim_stream_ps
#define _mm512_undefined_ps gshim_undefined_ps
#define _mm512_add_epi32 simde_mm512_add_epi32
#define _mm512_add_pd simde_mm512_add_pd
#define _mm512_add_ps simde_mm512_add_ps
#define _mm512_castpd_ps simde_mm512_castpd_ps
#define _mm512_castps_pd simde_mm512_castps_pd
#define _mm512_castsi512_ps simde_mm512_castsi512_ps
#define _mm512_cmp_ps_mask simde_mm512_cmp_ps_mask
#define _mm512_cmpge_epi32_mask simde_mm512_cmpge_epi32_mask
#define _mm512_fmadd_ps simde_mm512_fmadd_ps
#define _mm512_load_ps simde_mm512_load_ps
#define _mm512_loadu_ps simde_mm512_loadu_ps
#define _mm512_loadu_si512 simde_mm512_loadu_si512
#define _mm512_mask_blend_ps simde_mm512_mask_blend_ps
#define _mm512_mask_mov_epi32 simde_mm512_mask_mov_epi32
#define _mm512_mask_mov_ps simde_mm512_mask_mov_ps
#define _mm512_maskz_div_ps simde_mm512_maskz_div_ps
#define _mm512_maskz_extractf64x4_pd simde_mm512_maskz_extractf64x4_pd
#define _mm512_maskz_max_ps simde_mm512_maskz_max_ps
#define _mm512_maskz_min_ps simde_mm512_maskz_min_ps
#define _mm512_maskz_permutex2var_ps simde_mm512_maskz_permutex2var_ps
#define _mm512_maskz_permutexvar_ps simde_mm512_maskz_permutexvar_ps
#define _mm512_maskz_roundscale_ps simde_mm512_maskz_roundscale_ps
#define _mm512_maskz_shuffle_f32x4 simde_mm512_maskz_shuffle_f32x4
#define _mm512_maskz_unpackhi_pd simde_mm512_maskz_unpackhi_pd
#define _mm512_maskz_unpackhi_ps simde_mm512_maskz_unpackhi_ps
#define _mm512_maskz_unpacklo_pd simde_mm512_maskz_unpacklo_pd
#define _mm512_maskz_unpacklo_ps simde_mm512_maskz_unpacklo_ps
#define _mm512_mul_pd simde_mm512_mul_pd
#define _mm512_mul_ps simde_mm512_mul_ps
#define _mm512_mullo_epi32 simde_mm512_mullo_epi32
#define _mm512_permutex2var_ps simde_mm512_permutex2var_ps
#define _mm512_set1_epi32 simde_mm512_set1_epi32
#define _mm512_set1_pd simde_mm512_set1_pd
#define _mm512_set1_ps simde_mm512_set1_ps
#define _mm512_setr_epi32 simde_mm512_setr_epi32
#define _mm512_setzero_pd simde_mm512_setzero_pd
#define _mm512_setzero_ps simde_mm512_setzero_ps
#define _mm512_setzero_si512 simde_mm512_setzero_si512
#define _mm512_store_ps simde_mm512_store_ps
#define _mm512_storeu_ps simde_mm512_storeu_ps
#define _mm512_sub_pd simde_mm512_sub_pd
#define _mm512_sub_ps simde_mm512_sub_ps
#endif
