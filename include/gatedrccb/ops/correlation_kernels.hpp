#pragma once
// Building blocks of the fused correlation kernels (correlation.hpp, convex_upsample.hpp); internal, no autograd:
//  * Lanes<T>: one 512-bit vector of T (16 floats / 8 doubles) with by-value arithmetic. With AVX-512 and
//    GCC/Clang it is a vector-extension type; otherwise a lane array that the compiler may vectorise for what
//    the target has. Either way lane l of a sum is the same sequence of operations, so results do not depend on
//    the thread count. (The vector type is only used where AVX-512 is enabled, so no -Wpsabi ABI notes.)
//  * reduce_lanes: the horizontal sums of many vectors at once. A kernel that dots 64-channel groups produces one
//    accumulator per (candidate, group); summing each alone costs ~30 µops (extracts and a serial add chain) against
//    ~20 for the dot itself. Reducing 16 accumulators together with a transpose-add tree costs 15 adds and 30
//    shuffles for all 16, about 3 µops each.
//  * NCHW <-> channels-last transposes in 16×16 tiles (AVX-512 shuffles for float; scalar tiles otherwise).
#include <algorithm>
#include <cstdint>
#include <cstring>
#include <type_traits>
#include <vector>

#include "../core/parallel.hpp"

#if defined(__AVX512F__) || defined(__AVX2__)
#include <immintrin.h>
#endif

namespace gatedrccb {
namespace detail {

#if defined(__AVX512F__) && (defined(__GNUC__) || defined(__clang__))
#define GATEDRCCB_CORR_VEC 1
#else
#define GATEDRCCB_CORR_VEC 0
#endif
// Without AVX-512 but with AVX2 (most x86 CPUs of the last ten years): Lanes<T> as two native 256-bit halves. A
// 512-bit vector-extension type without AVX-512 is lowered through the stack (four 128-bit stores, one 256-bit
// load: a failed store forward per operation), which made the correlation kernels 2-3x slower than this.
#if !GATEDRCCB_CORR_VEC && defined(__AVX2__) && (defined(__GNUC__) || defined(__clang__))
#define GATEDRCCB_CORR_AVX2 1
#else
#define GATEDRCCB_CORR_AVX2 0
#endif

// Before a loop over a compile-time number of vectors: unrolled at -O2 too. GCC 12 unrolls such loops only at -O3,
// and a loop left rolled keeps the register-held vectors (NV of them) in memory: compiled by hand at -O2, the
// correlation forward took 1.6x the CPU time of -O3 (bench/README.md, "Build flags").
#if defined(__clang__)
#define GATEDRCCB_UNROLL _Pragma("unroll")
#elif defined(__GNUC__)
#define GATEDRCCB_UNROLL _Pragma("GCC unroll 16")
#else
#define GATEDRCCB_UNROLL
#endif

// Small register kernels called per tile: inlined at -O2 too (GCC 12 at -O2 kept transpose_tile8 a call per 8×8
// tile: 9 % of the samples of a forward+backward benchmark run).
#if defined(__GNUC__) || defined(__clang__)
#define GATEDRCCB_ALWAYS_INLINE inline __attribute__((always_inline))
#else
#define GATEDRCCB_ALWAYS_INLINE inline
#endif

template <class T>
struct Lanes {
  static constexpr int L = int(64 / sizeof(T));
#if GATEDRCCB_CORR_VEC
  typedef T vec_t __attribute__((vector_size(64)));
  vec_t v;
  static Lanes zero() { return Lanes{vec_t{}}; }
  static Lanes load(const T* p) {
    Lanes r;
    std::memcpy(&r.v, p, sizeof r.v);
    return r;
  }
  void store(T* p) const { std::memcpy(p, &v, sizeof v); }
  Lanes& operator+=(const Lanes& o) {
    v += o.v;
    return *this;
  }
  friend Lanes operator+(const Lanes& a, const Lanes& b) { return Lanes{a.v + b.v}; }
  friend Lanes operator-(const Lanes& a, const Lanes& b) { return Lanes{a.v - b.v}; }
  friend Lanes operator*(const Lanes& a, const Lanes& b) { return Lanes{a.v * b.v}; }
  friend Lanes operator*(T s, const Lanes& b) { return Lanes{s * b.v}; }
  T sum() const {
    T t[L];
    std::memcpy(t, &v, sizeof t);
    T s = T(0);
    for (int l = 0; l < L; ++l) s += t[l];
    return s;
  }
#elif GATEDRCCB_CORR_AVX2
  typedef T half_t __attribute__((vector_size(32)));
  half_t lo, hi;  // lanes [0, L/2) and [L/2, L)
  static Lanes zero() { return Lanes{half_t{}, half_t{}}; }
  static Lanes load(const T* p) {
    Lanes r;
    std::memcpy(&r.lo, p, sizeof r.lo);
    std::memcpy(&r.hi, p + L / 2, sizeof r.hi);
    return r;
  }
  void store(T* p) const {
    std::memcpy(p, &lo, sizeof lo);
    std::memcpy(p + L / 2, &hi, sizeof hi);
  }
  Lanes& operator+=(const Lanes& o) {
    lo += o.lo, hi += o.hi;
    return *this;
  }
  friend Lanes operator+(const Lanes& a, const Lanes& b) { return Lanes{a.lo + b.lo, a.hi + b.hi}; }
  friend Lanes operator-(const Lanes& a, const Lanes& b) { return Lanes{a.lo - b.lo, a.hi - b.hi}; }
  friend Lanes operator*(const Lanes& a, const Lanes& b) { return Lanes{a.lo * b.lo, a.hi * b.hi}; }
  friend Lanes operator*(T s, const Lanes& b) { return Lanes{s * b.lo, s * b.hi}; }
  T sum() const {
    T t[L];
    std::memcpy(t, &lo, sizeof lo);
    std::memcpy(t + L / 2, &hi, sizeof hi);
    T s = T(0);
    for (int l = 0; l < L; ++l) s += t[l];
    return s;
  }
#else
  T v[L];
  static Lanes zero() { return Lanes{}; }
  static Lanes load(const T* p) {
    Lanes r;
    std::memcpy(r.v, p, sizeof r.v);
    return r;
  }
  void store(T* p) const { std::memcpy(p, v, sizeof v); }
  Lanes& operator+=(const Lanes& o) {
    for (int l = 0; l < L; ++l) v[l] += o.v[l];
    return *this;
  }
  friend Lanes operator+(Lanes a, const Lanes& b) { return a += b; }
  friend Lanes operator-(Lanes a, const Lanes& b) {
    for (int l = 0; l < L; ++l) a.v[l] -= b.v[l];
    return a;
  }
  friend Lanes operator*(Lanes a, const Lanes& b) {
    for (int l = 0; l < L; ++l) a.v[l] *= b.v[l];
    return a;
  }
  friend Lanes operator*(T s, Lanes b) {
    for (int l = 0; l < L; ++l) b.v[l] *= s;
    return b;
  }
  T sum() const {
    T s = T(0);
    for (int l = 0; l < L; ++l) s += v[l];
    return s;
  }
#endif
};

// sums[i] = Σ_l v[i].lane(l), i < n. The summation order of each sum is fixed by n's chunking into 16s only.
template <class T>
inline void reduce_lanes(const Lanes<T>* v, int64_t n, T* sums) {
  for (int64_t i = 0; i < n; ++i) sums[i] = v[i].sum();
}
#if GATEDRCCB_CORR_VEC
// The shuffles below through their zero-masked forms with a full mask: the plain intrinsics pass GCC 12's
// self-initialised _mm512_undefined_ps() through, which -Wuninitialized reports at every use.
template <int imm>
inline __m512 sh128(__m512 a, __m512 b) {
  return _mm512_maskz_shuffle_f32x4(__mmask16(0xFFFF), a, b, imm);
}
template <int imm>
inline __m512 sh32(__m512 a, __m512 b) {
  return _mm512_maskz_shuffle_ps(__mmask16(0xFFFF), a, b, imm);
}
inline __m512 unlo_ps(__m512 a, __m512 b) { return _mm512_maskz_unpacklo_ps(__mmask16(0xFFFF), a, b); }
inline __m512 unhi_ps(__m512 a, __m512 b) { return _mm512_maskz_unpackhi_ps(__mmask16(0xFFFF), a, b); }
inline __m512d unlo_pd(__m512d a, __m512d b) { return _mm512_maskz_unpacklo_pd(__mmask8(0xFF), a, b); }
inline __m512d unhi_pd(__m512d a, __m512d b) { return _mm512_maskz_unpackhi_pd(__mmask8(0xFF), a, b); }
// Sums of 16 vectors of 16 floats in one vector: four levels of pairwise adds that halve the partial sums per
// output while doubling the outputs per vector (128-bit blocks, then 64-bit pairs, then single lanes).
inline __m512 reduce16(const __m512* v) {
  __m512 a[8], b[4], c[2];
  for (int i = 0; i < 8; ++i)  // lanes 0-7: v[i]'s 8 partials, lanes 8-15: v[i + 8]'s
    a[i] = _mm512_add_ps(sh128<0x44>(v[i], v[i + 8]), sh128<0xEE>(v[i], v[i + 8]));
  for (int i = 0; i < 4; ++i)  // 128-bit block: {i, i + 8, i + 4, i + 12} (4 partials each)
    b[i] = _mm512_add_ps(sh128<0x88>(a[i], a[i + 4]), sh128<0xDD>(a[i], a[i + 4]));
  for (int i = 0; i < 2; ++i) {  // 2 partials per output, 2 outputs per block
    const __m512d x = _mm512_castps_pd(b[i]), y = _mm512_castps_pd(b[i + 2]);
    c[i] = _mm512_add_ps(_mm512_castpd_ps(unlo_pd(x, y)), _mm512_castpd_ps(unhi_pd(x, y)));
  }
  return _mm512_add_ps(sh32<0x88>(c[0], c[1]), sh32<0xDD>(c[0], c[1]));
}
// Lane of reduce16's result that holds the sum of input vector i (the tree's output order).
inline int reduce16_lane(int i) {
  // Level 1 puts v[i] (i < 8) in half 0 of a[i], v[i+8] in half 1; level 2 maps a[i] (i < 4) to blocks 0/2 (lo/hi
  // half) of b[i] and a[i+4] to blocks 1/3; level 3 puts b[i] (i < 2) at pair 0 and b[i+2] at pair 1 of c[i];
  // level 4 puts c[0] at lanes 0-1 and c[1] at lanes 2-3 of each block.
  const int half = i >> 3, ai = i & 7;           // a[ai], half
  const int bi = ai & 3, block = half + 2 * (ai >> 2);  // b[bi], 128-bit block
  const int ci = bi & 1, pair = bi >> 1;           // c[ci], 64-bit pair within the block
  return block * 4 + ci * 2 + pair;
}
template <>
inline void reduce_lanes<float>(const Lanes<float>* v, int64_t n, float* sums) {
  static const struct Perm {
    int lane[16];
    Perm() {
      for (int i = 0; i < 16; ++i) lane[i] = reduce16_lane(i);
    }
  } perm;
  __m512 in[16];
  alignas(64) float out[16];
  for (int64_t i0 = 0; i0 < n; i0 += 16) {
    const int64_t m = std::min<int64_t>(16, n - i0);
    for (int64_t j = 0; j < 16; ++j) in[j] = j < m ? __m512(v[i0 + j].v) : _mm512_setzero_ps();
    _mm512_store_ps(out, reduce16(in));
    for (int64_t j = 0; j < m; ++j) sums[i0 + j] = out[perm.lane[j]];
  }
}
#endif

#if GATEDRCCB_CORR_AVX2
// reduce_lanes<float> with AVX2, in the summation tree of reduce16 above, so that a sum is bitwise the same as on
// an AVX-512 CPU: p_l = v_l + v_{l+8}, q_m = p_m + p_{m+4}, r_n = q_n + q_{n+2}, sum = r_0 + r_1. Eight vectors at
// a time: the 128-bit halves of p, then 64-bit pairs, then single lanes, as in reduce16.
GATEDRCCB_ALWAYS_INLINE __m256 reduce8_avx2(const __m256* p) {
  __m256 t[4], u[2];
  for (int i = 0; i < 4; ++i)  // low half: q of p[i], high half: q of p[i + 4]
    t[i] = _mm256_add_ps(_mm256_permute2f128_ps(p[i], p[i + 4], 0x20), _mm256_permute2f128_ps(p[i], p[i + 4], 0x31));
  for (int i = 0; i < 2; ++i) {  // per half: r_0, r_1 of t[i], then of t[i + 2]
    const __m256d x = _mm256_castps_pd(t[i]), y = _mm256_castps_pd(t[i + 2]);
    u[i] = _mm256_add_ps(_mm256_castpd_ps(_mm256_unpacklo_pd(x, y)), _mm256_castpd_ps(_mm256_unpackhi_pd(x, y)));
  }
  return _mm256_add_ps(_mm256_shuffle_ps(u[0], u[1], 0x88), _mm256_shuffle_ps(u[0], u[1], 0xDD));
}
template <>
inline void reduce_lanes<float>(const Lanes<float>* v, int64_t n, float* sums) {
  // Lane of reduce8_avx2's result holding vector i's sum: per half {t0, t2, t1, t3} order.
  static constexpr int lane[8] = {0, 2, 1, 3, 4, 6, 5, 7};
  __m256 p[8];
  alignas(32) float out[8];
  for (int64_t i0 = 0; i0 < n; i0 += 8) {
    const int64_t m = std::min<int64_t>(8, n - i0);
    for (int64_t j = 0; j < 8; ++j) p[j] = j < m ? __m256(v[i0 + j].lo + v[i0 + j].hi) : _mm256_setzero_ps();
    _mm256_store_ps(out, reduce8_avx2(p));
    for (int64_t j = 0; j < m; ++j) sums[i0 + j] = out[lane[j]];
  }
}
#endif

// dst[c·lds + r] = src[r·lss + c] for r < rows, c < cols (a rows × cols tile, both at most 16).
template <class T>
inline void transpose_tile_scalar(const T* src, int64_t lss, T* dst, int64_t lds, int64_t rows, int64_t cols) {
  for (int64_t r = 0; r < rows; ++r)
    for (int64_t c = 0; c < cols; ++c) dst[c * lds + r] = src[r * lss + c];
}
template <class T>
inline void transpose_tile(const T* src, int64_t lss, T* dst, int64_t lds, int64_t rows, int64_t cols) {
  transpose_tile_scalar(src, lss, dst, lds, rows, cols);
}
#if GATEDRCCB_CORR_VEC
// A full 16×16 float tile in registers: interleave pairs of rows (32-bit, then 64-bit), then gather the 128-bit
// blocks. Stream: non-temporal stores (dst rows 64-byte aligned), for results not read again soon.
template <bool Stream = false>
inline void transpose_tile16(const float* src, int64_t lss, float* dst, int64_t lds) {
  __m512 r[16], t[16];
  for (int i = 0; i < 16; ++i) r[i] = _mm512_loadu_ps(src + i * lss);
  for (int i = 0; i < 16; i += 2) {
    t[i] = unlo_ps(r[i], r[i + 1]);
    t[i + 1] = unhi_ps(r[i], r[i + 1]);
  }
  // u[4q + m] per block k: rows 4q..4q+3 of column 4k + m.
  for (int q = 0; q < 4; ++q) {
    const __m512d a = _mm512_castps_pd(t[4 * q]), b = _mm512_castps_pd(t[4 * q + 1]),
                  c = _mm512_castps_pd(t[4 * q + 2]), d = _mm512_castps_pd(t[4 * q + 3]);
    r[4 * q + 0] = _mm512_castpd_ps(unlo_pd(a, c));
    r[4 * q + 1] = _mm512_castpd_ps(unhi_pd(a, c));
    r[4 * q + 2] = _mm512_castpd_ps(unlo_pd(b, d));
    r[4 * q + 3] = _mm512_castpd_ps(unhi_pd(b, d));
  }
  for (int m = 0; m < 4; ++m) {
    const __m512 v = sh128<0x88>(r[m], r[4 + m]), w = sh128<0xDD>(r[m], r[4 + m]);
    const __m512 x = sh128<0x88>(r[8 + m], r[12 + m]), y = sh128<0xDD>(r[8 + m], r[12 + m]);
    const __m512 o0 = sh128<0x88>(v, x), o8 = sh128<0xDD>(v, x), o4 = sh128<0x88>(w, y), o12 = sh128<0xDD>(w, y);
    if (Stream) {
      _mm512_stream_ps(dst + (0 + m) * lds, o0), _mm512_stream_ps(dst + (8 + m) * lds, o8);
      _mm512_stream_ps(dst + (4 + m) * lds, o4), _mm512_stream_ps(dst + (12 + m) * lds, o12);
    } else {
      _mm512_storeu_ps(dst + (0 + m) * lds, o0), _mm512_storeu_ps(dst + (8 + m) * lds, o8);
      _mm512_storeu_ps(dst + (4 + m) * lds, o4), _mm512_storeu_ps(dst + (12 + m) * lds, o12);
    }
  }
}
template <>
inline void transpose_tile<float>(const float* src, int64_t lss, float* dst, int64_t lds, int64_t rows, int64_t cols) {
  if (rows == 16 && cols == 16) return transpose_tile16(src, lss, dst, lds);
  transpose_tile_scalar(src, lss, dst, lds, rows, cols);
}
#endif

#if GATEDRCCB_CORR_AVX2
// An 8×8 float tile in registers: interleave pairs of rows (32-bit, then 64-bit), then swap the 128-bit halves.
GATEDRCCB_ALWAYS_INLINE void transpose_tile8(const float* src, int64_t lss, float* dst, int64_t lds) {
  __m256 r[8], t[8];
  for (int i = 0; i < 8; ++i) r[i] = _mm256_loadu_ps(src + i * lss);
  for (int i = 0; i < 8; i += 2) {
    t[i] = _mm256_unpacklo_ps(r[i], r[i + 1]);
    t[i + 1] = _mm256_unpackhi_ps(r[i], r[i + 1]);
  }
  for (int q = 0; q < 2; ++q) {  // rows 4q..4q+3 of columns {0,1,2,3} (low half) and {4,5,6,7} (high half)
    r[4 * q + 0] = _mm256_shuffle_ps(t[4 * q], t[4 * q + 2], 0x44);
    r[4 * q + 1] = _mm256_shuffle_ps(t[4 * q], t[4 * q + 2], 0xEE);
    r[4 * q + 2] = _mm256_shuffle_ps(t[4 * q + 1], t[4 * q + 3], 0x44);
    r[4 * q + 3] = _mm256_shuffle_ps(t[4 * q + 1], t[4 * q + 3], 0xEE);
  }
  for (int m = 0; m < 4; ++m) {
    _mm256_storeu_ps(dst + m * lds, _mm256_permute2f128_ps(r[m], r[4 + m], 0x20));
    _mm256_storeu_ps(dst + (4 + m) * lds, _mm256_permute2f128_ps(r[m], r[4 + m], 0x31));
  }
}
template <>
inline void transpose_tile<float>(const float* src, int64_t lss, float* dst, int64_t lds, int64_t rows, int64_t cols) {
  if (rows == 16 && cols == 16) {
    for (int a = 0; a < 16; a += 8)
      for (int b = 0; b < 16; b += 8) transpose_tile8(src + a * lss + b, lss, dst + b * lds + a, lds);
    return;
  }
  transpose_tile_scalar(src, lss, dst, lds, rows, cols);
}
#endif

// A rows × cols matrix (ld lss) transposed into dst (ld lds), tile by tile. stream: write full tiles with
// non-temporal stores where dst allows it (float with AVX-512, 64-byte aligned rows), for outputs that are not read
// again right away: it saves the read-for-ownership of every destination line.
template <class T>
inline void transpose_2d(const T* src, int64_t lss, T* dst, int64_t lds, int64_t rows, int64_t cols,
                         bool stream = false) {
#if GATEDRCCB_CORR_VEC
  if (std::is_same<T, float>::value && stream && reinterpret_cast<uintptr_t>(dst) % 64 == 0 && lds % 16 == 0) {
    const int64_t rf = rows / 16 * 16;
    for (int64_t r0 = 0; r0 < rf; r0 += 16)
      for (int64_t c0 = 0; c0 + 16 <= cols; c0 += 16)
        transpose_tile16<true>(reinterpret_cast<const float*>(src) + r0 * lss + c0, lss,
                               reinterpret_cast<float*>(dst) + c0 * lds + r0, lds);
    _mm_sfence();
    for (int64_t r0 = 0; r0 < rows; r0 += 16)
      for (int64_t c0 = 0; c0 < cols; c0 += 16)
        if (r0 >= rf || c0 + 16 > cols)
          transpose_tile(src + r0 * lss + c0, lss, dst + c0 * lds + r0, lds, std::min<int64_t>(16, rows - r0),
                         std::min<int64_t>(16, cols - c0));
    return;
  }
#else
  (void)stream;
#endif
  for (int64_t r0 = 0; r0 < rows; r0 += 16)
    for (int64_t c0 = 0; c0 < cols; c0 += 16)
      transpose_tile(src + r0 * lss + c0, lss, dst + c0 * lds + r0, lds, std::min<int64_t>(16, rows - r0),
                     std::min<int64_t>(16, cols - c0));
}

// N×C×P -> N×P×C, blocks of 64 pixels (each block reads 64-element runs of every channel plane).
template <class T>
void to_channels_last(const T* src, T* dst, int64_t N, int64_t C, int64_t P) {
  constexpr int64_t TP = 64;
  const int64_t pb = (P + TP - 1) / TP;
  parallel_for(0, N * pb, std::max<int64_t>(1, 4096 / std::max<int64_t>(C, 1)), [&](int64_t b0, int64_t b1) {
    for (int64_t b = b0; b < b1; ++b) {
      const int64_t n = b / pb, p0 = (b % pb) * TP, p1 = std::min(P, p0 + TP);
      transpose_2d(src + n * C * P + p0, P, dst + n * P * C + p0 * C, C, C, p1 - p0);
    }
  });
}

// Row y of image n of an N×C×H×W array as a W×C channels-last row, and back (stream: see transpose_2d).
template <class T>
void load_row_cl(const T* src, T* buf, int64_t C, int64_t H, int64_t W, int64_t n, int64_t y) {
  transpose_2d(src + n * C * H * W + y * W, H * W, buf, C, C, W);
}
template <class T>
void store_row_nchw(const T* buf, T* dst, int64_t C, int64_t H, int64_t W, int64_t n, int64_t y, bool stream = false) {
  transpose_2d(buf, C, dst + n * C * H * W + y * W, H * W, W, C, stream);
}

}  // namespace detail
}  // namespace gatedrccb
