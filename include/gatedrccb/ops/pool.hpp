#pragma once
// Pooling as torch.nn.functional: avg_pool2d, max_pool2d, adaptive_avg_pool2d on (N×)C×H×W.
// Output sizes follow PyTorch exactly: floor((H + 2p - d·(k-1) - 1 + (ceil_mode ? s-1 : 0)) / s) + 1, and in
// ceil_mode the last window must start inside the input or the left padding (else it is dropped); padding at most
// half the kernel. avg_pool2d's divisor: the window clipped to the padded input (count_include_pad) or to the input.
// max_pool2d routes the gradient to the first maximum of each window (NaN counts as the maximum), as PyTorch.
// Every plane is computed (and its gradient scattered) by one block, so results do not depend on the thread count.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <type_traits>
#include <vector>

#include "../core/instances.hpp"
#include "../core/tensor.hpp"

#if defined(__AVX512F__)
#include <immintrin.h>
#endif

namespace gatedrccb {

namespace detail {

struct PoolGeom {
  int64_t planes = 0, H = 0, W = 0, Ho = 0, Wo = 0;
  int64_t kh = 1, kw = 1, sh = 1, sw = 1, ph = 0, pw = 0, dh = 1, dw = 1;
  Shape out_shape;
};

inline int64_t pool_out_size(int64_t in, int64_t k, int64_t s, int64_t p, int64_t d, bool ceil_mode) {
  const int64_t num = in + 2 * p - d * (k - 1) - 1 + (ceil_mode ? s - 1 : 0);
  // floor division (num may be negative for a too-small input)
  int64_t out = (num >= 0 ? num / s : -((-num + s - 1) / s)) + 1;
  if (ceil_mode && (out - 1) * s >= in + p) --out;
  return out;
}

inline PoolGeom pool_geom(const char* op, const Shape& in, Int2 k, Int2 s, Int2 p, Int2 d, bool ceil_mode) {
  check(in.size() == 3 || in.size() == 4, op, "input must be C×H×W or N×C×H×W, got ", in);
  check(k.h > 0 && k.w > 0, op, "kernel_size must be positive, got (", k.h, ",", k.w, ") for input ", in);
  check(s.h > 0 && s.w > 0, op, "stride must be positive, got (", s.h, ",", s.w, ") for input ", in);
  check(d.h > 0 && d.w > 0, op, "dilation must be positive, got (", d.h, ",", d.w, ") for input ", in);
  check(p.h >= 0 && p.w >= 0 && p.h <= k.h / 2 && p.w <= k.w / 2, op, "padding (", p.h, ",", p.w,
        ") must be non-negative and at most half the kernel size (", k.h, ",", k.w, ") for input ", in);
  PoolGeom g;
  g.H = in[in.size() - 2];
  g.W = in[in.size() - 1];
  check(g.H > 0 && g.W > 0, op, "input ", in, " has an empty plane");
  g.planes = shape_numel(in) / (g.H * g.W);
  g.kh = k.h, g.kw = k.w, g.sh = s.h, g.sw = s.w, g.ph = p.h, g.pw = p.w, g.dh = d.h, g.dw = d.w;
  g.Ho = pool_out_size(g.H, g.kh, g.sh, g.ph, g.dh, ceil_mode);
  g.Wo = pool_out_size(g.W, g.kw, g.sw, g.pw, g.dw, ceil_mode);
  if (g.Ho < 1 || g.Wo < 1)
    fail(op, "input ", in, " is too small for kernel (", k.h, ",", k.w, "), stride (", s.h, ",", s.w, "), padding (",
         p.h, ",", p.w, "), dilation (", d.h, ",", d.w, "): output would be ", g.Ho, "×", g.Wo);
  g.out_shape = in;
  g.out_shape[in.size() - 2] = g.Ho;
  g.out_shape[in.size() - 1] = g.Wo;
  return g;
}

// The fp32 forwards of max_pool2d and avg_pool2d, and avg_pool2d's gradient where windows do not overlap, 16 columns
// at a time (AVX-512 builds); a knob so that tests can compare them with the scalar loops, which they reproduce bit
// for bit (max_pool2d: the maxima and the indices the gradient is routed by; avg_pool2d: each window summed in the
// same order, the missing taps as + 0, which leaves a sum that starts at + 0 unchanged; its gradient 0 + gy / div).
inline bool& pool_avx512_enabled() {
  static bool on = true;
  return on;
}

// Whether the vector paths' 32-bit lane arithmetic holds: every tap column (from -pw to the last chunk's last lane
// at the last kernel column) and the flat index h·W + column fit an int32.
inline bool pool_fits_int32(const PoolGeom& g) {
  constexpr int64_t lim = std::numeric_limits<int32_t>::max();
  const int64_t last_col = (g.Wo + 15) * g.sw + (g.kw - 1) * g.dw;
  return last_col < lim && g.H * g.W + last_col < lim;
}

#if defined(__AVX512F__)
// Lanes t of a 16-float load at column off with 0 <= off + t < W.
inline __mmask16 pool_row_mask(int64_t off, int64_t W) {
  const int64_t lo = std::clamp<int64_t>(-off, 0, 16), hi = std::clamp<int64_t>(W - off, 0, 16);
  return hi > lo ? __mmask16(((1u << hi) - 1) & ~((1u << lo) - 1)) : __mmask16(0);
}

// The taps of one kernel column j for 16 output columns: lane l reads input column c0 + sw·l (col), valid where
// that lies in [0, W) and the lane is one of the first n; ma and mb mask the two loads of the stride-2 path.
// Depends on the output columns and j only, so it is set up once per chunk and reused for every kernel row.
struct PoolTap {
  int64_t c0 = 0;
  __m512i col = _mm512_setzero_si512();
  __mmask16 valid = 0, ma = 0, mb = 0;
};
inline PoolTap pool_tap(int64_t c0, int64_t sw, int64_t W, int64_t n) {
  const __m512i iota = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
  PoolTap t;
  t.c0 = c0;
  t.col = _mm512_add_epi32(_mm512_set1_epi32(int32_t(c0)), _mm512_mullo_epi32(iota, _mm512_set1_epi32(int32_t(sw))));
  const __mmask16 live = n >= 16 ? __mmask16(0xFFFF) : __mmask16((1u << n) - 1);
  t.valid = live & _mm512_cmpge_epi32_mask(t.col, _mm512_setzero_si512()) &
            _mm512_cmplt_epi32_mask(t.col, _mm512_set1_epi32(int32_t(W)));
  if (sw == 2) t.ma = pool_row_mask(c0, W), t.mb = pool_row_mask(c0 + 16, W);
  return t;
}

// The input row's values at the tap's columns where valid (0 elsewhere): strides 1 and 2 load the row (stride 2:
// 32 floats, the even ones permuted out), others gather.
inline __m512 pool_taps(const float* row, int64_t sw, const PoolTap& t) {
  if (sw == 1) return _mm512_maskz_loadu_ps(t.valid, row + t.c0);
  if (sw == 2) {
    const __m512i even = _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30);
    if (t.ma == 0xFFFF && t.mb == 0xFFFF && t.valid == 0xFFFF)
      return _mm512_permutex2var_ps(_mm512_loadu_ps(row + t.c0), even, _mm512_loadu_ps(row + t.c0 + 16));
    const __m512 a = _mm512_maskz_loadu_ps(t.ma, row + t.c0), b = _mm512_maskz_loadu_ps(t.mb, row + t.c0 + 16);
    return _mm512_maskz_permutex2var_ps(t.valid, a, even, b);
  }
  return _mm512_mask_i32gather_ps(_mm512_setzero_ps(), t.valid, t.col, row, 4);
}

// The taps of the kernel columns j < kw for the 16 output columns from ow0 (at most 8 kept; kw > 8 sets them up
// per use).
struct PoolTaps {
  PoolTap t[8];
  const PoolGeom& g;
  int64_t ow0, n, dw;
  PoolTaps(const PoolGeom& geom, int64_t ow0_, int64_t n_, int64_t dw_) : g(geom), ow0(ow0_), n(n_), dw(dw_) {
    for (int64_t j = 0; j < std::min<int64_t>(g.kw, 8); ++j) t[j] = pool_tap(ow0 * g.sw - g.pw + j * dw, g.sw, g.W, n);
  }
  PoolTap operator[](int64_t j) const { return j < 8 ? t[j] : pool_tap(ow0 * g.sw - g.pw + j * dw, g.sw, g.W, n); }
};

// max_pool2d, output row oh of one input plane xpl: out[ow] and (arg not null) arg[ow], ow < Wo. Per lane the taps
// run in the scalar loop's order (rows i, then columns j); a lane takes a tap inside the input where it is its
// first such tap, or greater than its maximum so far, or NaN: the scalar loop's rule, so the same first maximum
// (and last NaN).
inline void max_pool_row_avx512(const float* xpl, const PoolGeom& g, int64_t oh, float* out, int32_t* arg) {
  for (int64_t ow0 = 0; ow0 < g.Wo; ow0 += 16) {
    const int64_t n = std::min<int64_t>(16, g.Wo - ow0);
    const __mmask16 live = __mmask16((1u << n) - 1);
    const PoolTaps taps(g, ow0, n, g.dw);
    __m512 best = _mm512_set1_ps(-std::numeric_limits<float>::infinity());
    __m512i at = _mm512_set1_epi32(-1);
    __mmask16 have = 0;
    for (int64_t i = 0; i < g.kh; ++i) {
      const int64_t h = oh * g.sh - g.ph + i * g.dh;
      if (h < 0 || h >= g.H) continue;
      const float* row = xpl + h * g.W;
      const __m512i hw = _mm512_set1_epi32(int32_t(h * g.W));
      for (int64_t j = 0; j < g.kw; ++j) {
        const PoolTap t = taps[j];
        if (!t.valid) continue;
        const __m512 v = pool_taps(row, g.sw, t);
        const __mmask16 upd = t.valid & __mmask16(~have | _mm512_cmp_ps_mask(v, best, _CMP_GT_OQ) |
                                                  _mm512_cmp_ps_mask(v, v, _CMP_UNORD_Q));
        best = _mm512_mask_mov_ps(best, upd, v);
        at = _mm512_mask_mov_epi32(at, upd, _mm512_add_epi32(t.col, hw));
        have = __mmask16(have | t.valid);
      }
    }
    _mm512_mask_storeu_ps(out + ow0, live, best);
    if (arg) _mm512_mask_storeu_epi32(arg + ow0, live, at);
  }
}
#endif

inline int64_t plane_grain(int64_t work_per_plane) { return std::max<int64_t>(1, 16384 / std::max<int64_t>(work_per_plane, 1)); }

// avg_pool2d's window for output (oh, ow): [h0, h1) × [w0, w1) inside the input, and the divisor.
struct AvgWin {
  int64_t h0, h1, w0, w1;
  int64_t div;
};
inline AvgWin avg_window(const PoolGeom& g, int64_t oh, int64_t ow, bool count_include_pad) {
  int64_t h0 = oh * g.sh - g.ph, w0 = ow * g.sw - g.pw;
  int64_t h1 = std::min(h0 + g.kh, g.H + g.ph), w1 = std::min(w0 + g.kw, g.W + g.pw);
  const int64_t padded = (h1 - h0) * (w1 - w0);
  h0 = std::max<int64_t>(h0, 0), w0 = std::max<int64_t>(w0, 0);
  h1 = std::min(h1, g.H), w1 = std::min(w1, g.W);
  return {h0, h1, w0, w1, count_include_pad ? padded : (h1 - h0) * (w1 - w0)};
}

// Every output's divisor as the scalar loops convert it, T(div) (the same for every plane).
template <class T>
std::vector<T> avg_divisors(const PoolGeom& g, bool count_include_pad) {
  std::vector<T> d(size_t(g.Ho * g.Wo));
  for (int64_t oh = 0; oh < g.Ho; ++oh)
    for (int64_t ow = 0; ow < g.Wo; ++ow) d[size_t(oh * g.Wo + ow)] = T(avg_window(g, oh, ow, count_include_pad).div);
  return d;
}

#if defined(__AVX512F__)
// Column stride 4: the taps j < 4 of 16 output columns from input column c0 (lane l: column c0 + 4l + j; 0 outside
// [0, W)): four row loads, deinterleaved by two rounds of even/odd permutes.
inline void pool_taps_s4(const float* row, int64_t c0, int64_t W, __m512 tap[4]) {
  const __m512i even = _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30);
  const __m512i odd = _mm512_add_epi32(even, _mm512_set1_epi32(1));
  __m512 r[4];
  for (int q = 0; q < 4; ++q) r[q] = _mm512_maskz_loadu_ps(pool_row_mask(c0 + 16 * q, W), row + c0 + 16 * q);
  const __m512 e01 = _mm512_permutex2var_ps(r[0], even, r[1]), o01 = _mm512_permutex2var_ps(r[0], odd, r[1]);
  const __m512 e23 = _mm512_permutex2var_ps(r[2], even, r[3]), o23 = _mm512_permutex2var_ps(r[2], odd, r[3]);
  tap[0] = _mm512_permutex2var_ps(e01, even, e23);  // columns 4l
  tap[1] = _mm512_permutex2var_ps(o01, even, o23);  // 4l + 1
  tap[2] = _mm512_permutex2var_ps(e01, odd, e23);   // 4l + 2
  tap[3] = _mm512_permutex2var_ps(o01, odd, o23);   // 4l + 3
}

// avg_pool2d, output row oh of one input plane xpl into out[ow], ow < Wo: per lane the window's rows, then its
// columns, in the scalar loop's order; div the divisors of the row's outputs (avg_divisors).
inline void avg_pool_row_avx512(const float* xpl, const PoolGeom& g, int64_t oh, const float* div, float* out) {
  const AvgWin w = avg_window(g, oh, 0, true);  // the rows [h0, h1) (the same for every column)
  for (int64_t ow0 = 0; ow0 < g.Wo; ow0 += 16) {
    const int64_t n = std::min<int64_t>(16, g.Wo - ow0);
    const __mmask16 live = __mmask16((1u << n) - 1);
    __m512 s = _mm512_setzero_ps();
    if (g.sw == 4) {  // kw <= 4
      for (int64_t h = w.h0; h < w.h1; ++h) {
        __m512 tap[4];
        pool_taps_s4(xpl + h * g.W, ow0 * 4 - g.pw, g.W, tap);
        for (int64_t j = 0; j < g.kw; ++j) s = _mm512_add_ps(s, tap[j]);
      }
    } else {
      const PoolTaps taps(g, ow0, n, 1);
      for (int64_t h = w.h0; h < w.h1; ++h)
        for (int64_t j = 0; j < g.kw; ++j) {
          const PoolTap t = taps[j];
          if (t.valid) s = _mm512_add_ps(s, pool_taps(xpl + h * g.W, g.sw, t));
        }
    }
    _mm512_mask_storeu_ps(out + ow0, live, _mm512_maskz_div_ps(live, s, _mm512_maskz_loadu_ps(live, div + ow0)));
  }
}

// avg_pool2d's input gradient where the windows do not overlap (kh <= sh, kw <= sw): each input element lies in at
// most one window, so the scalar loop's gx = 0 + gy / div is one addition. For 16 input columns from c0 the
// window of lane c is output column (c + pw) / sw where (c + pw) % sw < kw; AvgGradCols holds, per chunk of 16
// columns, the first such output column, the lanes' offsets from it and the covered lanes.
struct AvgGradCols {
  std::vector<int64_t> base;
  std::vector<int32_t> rel;
  std::vector<__mmask16> cov;
  explicit AvgGradCols(const PoolGeom& g) {
    const int64_t nch = (g.W + 15) / 16;
    base.resize(size_t(nch)), rel.resize(size_t(nch * 16)), cov.resize(size_t(nch));
    for (int64_t q = 0; q < nch; ++q) {
      base[size_t(q)] = (16 * q + g.pw) / g.sw;
      unsigned m = 0;
      for (int64_t l = 0; l < 16; ++l) {
        const int64_t c = 16 * q + l, o = (c + g.pw) / g.sw;
        rel[size_t(16 * q + l)] = int32_t(o - base[size_t(q)]);
        if (c < g.W && o < g.Wo && (c + g.pw) % g.sw < g.kw) m |= 1u << l;
      }
      cov[size_t(q)] = __mmask16(m);
    }
  }
};

// Rows [h0, h1) of gx (plane layout, zero-filled) from v, the output row's gy / div.
inline void avg_pool_grad_rows_avx512(const float* v, const PoolGeom& g, const AvgGradCols& cols, int64_t h0,
                                      int64_t h1, float* gx) {
  for (size_t q = 0; q < cols.base.size(); ++q) {
    const int64_t ob = cols.base[q];
    const __m512 vv = _mm512_maskz_loadu_ps(pool_row_mask(ob, g.Wo), v + ob);
    const __m512i idx = _mm512_loadu_si512(cols.rel.data() + 16 * q);
    const __m512 val = _mm512_add_ps(_mm512_setzero_ps(), _mm512_maskz_permutexvar_ps(cols.cov[q], idx, vv));
    const __mmask16 in = pool_row_mask(int64_t(16 * q), g.W);
    for (int64_t h = h0; h < h1; ++h) _mm512_mask_storeu_ps(gx + h * g.W + int64_t(16 * q), in, val);
  }
}
#endif

}  // namespace detail

template <class T>
Tensor<T> avg_pool2d(const Tensor<T>& input, Int2 kernel_size, Int2 stride, Int2 padding = 0, bool ceil_mode = false,
                     bool count_include_pad = true) {
  GATEDRCCB_PROFILE("avg_pool2d");
  check(input.defined(), "avg_pool2d", "input is undefined");
  const detail::PoolGeom g = detail::pool_geom("avg_pool2d", input.shape(), kernel_size, stride, padding, 1, ceil_mode);
  Tensor<T> x = input.detached_contiguous();
  Tensor<T> out = Tensor<T>::empty(g.out_shape);
  const T* xp = x.data();
  T* op = out.data();
  const int64_t L = g.Ho * g.Wo, HW = g.H * g.W;
  bool done = false;
#if defined(__AVX512F__)
  if constexpr (std::is_same_v<T, float>)
    // Column strides 1 and 2 (row loads), and 4 with kw <= 4 (row loads deinterleaved): the gathers of the other
    // strides measured no faster than the scalar loop here (3×3 s3 and 4×4 s4 on 256×64×128: 3.9 against 3.5 ms,
    // one thread), unlike max_pool2d's.
    if (detail::pool_avx512_enabled() && (g.sw <= 2 || (g.sw == 4 && g.kw <= 4)) && detail::pool_fits_int32(g)) {
      done = true;
      const std::vector<float> divs = detail::avg_divisors<float>(g, count_include_pad);
      parallel_for(0, g.planes, detail::plane_grain(L * g.kh * g.kw), [&](int64_t b, int64_t e) {
        for (int64_t p = b; p < e; ++p)
          for (int64_t oh = 0; oh < g.Ho; ++oh)
            detail::avg_pool_row_avx512(xp + p * HW, g, oh, divs.data() + oh * g.Wo, op + p * L + oh * g.Wo);
      });
    }
#endif
  if (!done)
    parallel_for(0, g.planes, detail::plane_grain(L * g.kh * g.kw), [&](int64_t b, int64_t e) {
      for (int64_t p = b; p < e; ++p)
        for (int64_t oh = 0; oh < g.Ho; ++oh)
          for (int64_t ow = 0; ow < g.Wo; ++ow) {
            const auto w = detail::avg_window(g, oh, ow, count_include_pad);
            T s = 0;
            for (int64_t h = w.h0; h < w.h1; ++h)
              for (int64_t c = w.w0; c < w.w1; ++c) s += xp[p * HW + h * g.W + c];
            op[p * L + oh * g.Wo + ow] = s / T(w.div);
          }
    });
  if (autograd::should_record<T>({&input})) {
    Shape in_shape = input.shape();
    autograd::record<T>(out, "avg_pool2d", {input}, [g, in_shape, count_include_pad](const Tensor<T>& gout,
                                                                                      const std::vector<bool>&) {
      Tensor<T> gy = gout.detached_contiguous();
      Tensor<T> gx = Tensor<T>::zeros(in_shape);
      const T* gp = gy.data();
      T* xp = gx.data();
      const int64_t L = g.Ho * g.Wo, HW = g.H * g.W;
#if defined(__AVX512F__)
      if constexpr (std::is_same_v<T, float>)
        if (detail::pool_avx512_enabled() && g.kh <= g.sh && g.kw <= g.sw && detail::pool_fits_int32(g)) {
          const std::vector<float> divs = detail::avg_divisors<float>(g, count_include_pad);
          const detail::AvgGradCols cols(g);
          parallel_for(0, g.planes, detail::plane_grain(HW), [&](int64_t b, int64_t e) {
            std::vector<float> v(size_t(g.Wo));
            for (int64_t p = b; p < e; ++p)
              for (int64_t oh = 0; oh < g.Ho; ++oh) {
                for (int64_t ow = 0; ow < g.Wo; ++ow) v[size_t(ow)] = gp[p * L + oh * g.Wo + ow] / divs[size_t(oh * g.Wo + ow)];
                const auto w = detail::avg_window(g, oh, 0, true);
                detail::avg_pool_grad_rows_avx512(v.data(), g, cols, w.h0, w.h1, xp + p * HW);
              }
          });
          return std::vector<Tensor<T>>{gx};
        }
#endif
      parallel_for(0, g.planes, detail::plane_grain(L * g.kh * g.kw), [&](int64_t b, int64_t e) {
        for (int64_t p = b; p < e; ++p)
          for (int64_t oh = 0; oh < g.Ho; ++oh)
            for (int64_t ow = 0; ow < g.Wo; ++ow) {
              const auto w = detail::avg_window(g, oh, ow, count_include_pad);
              const T v = gp[p * L + oh * g.Wo + ow] / T(w.div);
              for (int64_t h = w.h0; h < w.h1; ++h)
                for (int64_t c = w.w0; c < w.w1; ++c) xp[p * HW + h * g.W + c] += v;
            }
      });
      return std::vector<Tensor<T>>{gx};
    });
  }
  return out;
}

// stride = kernel_size, as PyTorch's default.
template <class T>
Tensor<T> avg_pool2d(const Tensor<T>& input, Int2 kernel_size) {
  return avg_pool2d(input, kernel_size, kernel_size);
}

template <class T>
Tensor<T> max_pool2d(const Tensor<T>& input, Int2 kernel_size, Int2 stride, Int2 padding = 0, Int2 dilation = 1,
                     bool ceil_mode = false) {
  GATEDRCCB_PROFILE("max_pool2d");
  check(input.defined(), "max_pool2d", "input is undefined");
  const detail::PoolGeom g =
      detail::pool_geom("max_pool2d", input.shape(), kernel_size, stride, padding, dilation, ceil_mode);
  Tensor<T> x = input.detached_contiguous();
  Tensor<T> out = Tensor<T>::empty(g.out_shape);
  const bool rec = autograd::should_record<T>({&input});
  const int64_t L = g.Ho * g.Wo, HW = g.H * g.W;
  // Index (within the plane) of each window's maximum, for backward.
  auto arg = rec ? std::make_shared<std::vector<int32_t>>(size_t(g.planes * L)) : nullptr;
  check(HW <= std::numeric_limits<int32_t>::max(), "max_pool2d", "input plane of ", input.shape(), " is too large");
  const T* xp = x.data();
  T* op = out.data();
  int32_t* ap = arg ? arg->data() : nullptr;
  // Taps of each output column that fall inside the input, computed once (the same for every row and plane).
  std::vector<int64_t> jlo(size_t(g.Wo)), jhi(size_t(g.Wo));
  for (int64_t ow = 0; ow < g.Wo; ++ow) {
    int64_t lo = 0, hi = g.kw;
    while (lo < hi && ow * g.sw - g.pw + lo * g.dw < 0) ++lo;
    while (hi > lo && ow * g.sw - g.pw + (hi - 1) * g.dw >= g.W) --hi;
    jlo[size_t(ow)] = lo, jhi[size_t(ow)] = hi;
  }
  parallel_for(0, g.planes, detail::plane_grain(L * g.kh * g.kw), [&](int64_t b, int64_t e) {
    for (int64_t p = b; p < e; ++p) {
      const T* xpl = xp + p * HW;
#if defined(__AVX512F__)
      if constexpr (std::is_same_v<T, float>)
        if (detail::pool_avx512_enabled() && detail::pool_fits_int32(g)) {
          for (int64_t oh = 0; oh < g.Ho; ++oh)
            detail::max_pool_row_avx512(xpl, g, oh, op + p * L + oh * g.Wo, ap ? ap + p * L + oh * g.Wo : nullptr);
          continue;
        }
#endif
      for (int64_t oh = 0; oh < g.Ho; ++oh)
        for (int64_t ow = 0; ow < g.Wo; ++ow) {
          T best = -std::numeric_limits<T>::infinity();
          int64_t at = -1;
          const int64_t j0 = jlo[size_t(ow)], j1 = jhi[size_t(ow)], cbase = ow * g.sw - g.pw;
          for (int64_t i = 0; i < g.kh; ++i) {
            const int64_t h = oh * g.sh - g.ph + i * g.dh;
            if (h < 0 || h >= g.H) continue;
            for (int64_t j = j0; j < j1; ++j) {
              const int64_t c = cbase + j * g.dw;
              const T v = xpl[h * g.W + c];
              if (at < 0 || v > best || std::isnan(v)) {
                best = v;
                at = h * g.W + c;
              }
            }
          }
          op[p * L + oh * g.Wo + ow] = best;  // -inf (index -1) only for a dilated window that misses the input
          if (ap) ap[p * L + oh * g.Wo + ow] = int32_t(at);
        }
    }
  });
  if (rec) {
    Shape in_shape = input.shape();
    autograd::record<T>(out, "max_pool2d", {input}, [g, in_shape, arg](const Tensor<T>& gout, const std::vector<bool>&) {
      Tensor<T> gy = gout.detached_contiguous();
      Tensor<T> gx = Tensor<T>::zeros(in_shape);
      const T* gp = gy.data();
      T* xp = gx.data();
      const int32_t* ap = arg->data();
      const int64_t L = g.Ho * g.Wo, HW = g.H * g.W;
      parallel_for(0, g.planes, detail::plane_grain(L), [&](int64_t b, int64_t e) {
        for (int64_t p = b; p < e; ++p)
          for (int64_t l = 0; l < L; ++l)
            if (ap[p * L + l] >= 0) xp[p * HW + ap[p * L + l]] += gp[p * L + l];
      });
      return std::vector<Tensor<T>>{gx};
    });
  }
  return out;
}

// stride = kernel_size, as PyTorch's default.
template <class T>
Tensor<T> max_pool2d(const Tensor<T>& input, Int2 kernel_size) {
  return max_pool2d(input, kernel_size, kernel_size);
}

// Output cell (o) averages input rows [floor(o·H/Ho), ceil((o+1)·H/Ho)), likewise columns (PyTorch's bins,
// which overlap when H is not a multiple of Ho).
template <class T>
Tensor<T> adaptive_avg_pool2d(const Tensor<T>& input, Int2 output_size) {
  const char* op = "adaptive_avg_pool2d";
  check(input.defined(), op, "input is undefined");
  const Shape& in = input.shape();
  check(in.size() == 3 || in.size() == 4, op, "input must be C×H×W or N×C×H×W, got ", in);
  check(output_size.h > 0 && output_size.w > 0, op, "output_size must be positive, got (", output_size.h, ",",
        output_size.w, ") for input ", in);
  const int64_t H = in[in.size() - 2], W = in[in.size() - 1], Ho = output_size.h, Wo = output_size.w;
  check(H > 0 && W > 0, op, "input ", in, " has an empty plane");
  const int64_t planes = shape_numel(in) / (H * W), L = Ho * Wo, HW = H * W;
  Shape out_shape = in;
  out_shape[in.size() - 2] = Ho;
  out_shape[in.size() - 1] = Wo;
  Tensor<T> x = input.detached_contiguous();
  Tensor<T> out = Tensor<T>::empty(out_shape);
  auto lo = [](int64_t o, int64_t n_in, int64_t n_out) { return (o * n_in) / n_out; };
  auto hi = [](int64_t o, int64_t n_in, int64_t n_out) { return ((o + 1) * n_in + n_out - 1) / n_out; };
  const T* xp = x.data();
  T* opp = out.data();
  parallel_for(0, planes, detail::plane_grain(HW + L), [&](int64_t b, int64_t e) {
    for (int64_t p = b; p < e; ++p)
      for (int64_t oh = 0; oh < Ho; ++oh) {
        const int64_t h0 = lo(oh, H, Ho), h1 = hi(oh, H, Ho);
        for (int64_t ow = 0; ow < Wo; ++ow) {
          const int64_t w0 = lo(ow, W, Wo), w1 = hi(ow, W, Wo);
          T s = 0;
          for (int64_t h = h0; h < h1; ++h)
            for (int64_t c = w0; c < w1; ++c) s += xp[p * HW + h * W + c];
          opp[p * L + oh * Wo + ow] = s / T((h1 - h0) * (w1 - w0));
        }
      }
  });
  if (autograd::should_record<T>({&input})) {
    autograd::record<T>(out, op, {input}, [in, planes, H, W, Ho, Wo, lo, hi](const Tensor<T>& gout,
                                                                          const std::vector<bool>&) {
      Tensor<T> gy = gout.detached_contiguous();
      Tensor<T> gx = Tensor<T>::zeros(in);
      const T* gp = gy.data();
      T* xp = gx.data();
      const int64_t L = Ho * Wo, HW = H * W;
      parallel_for(0, planes, detail::plane_grain(HW + L), [&](int64_t b, int64_t e) {
        for (int64_t p = b; p < e; ++p)
          for (int64_t oh = 0; oh < Ho; ++oh) {
            const int64_t h0 = lo(oh, H, Ho), h1 = hi(oh, H, Ho);
            for (int64_t ow = 0; ow < Wo; ++ow) {
              const int64_t w0 = lo(ow, W, Wo), w1 = hi(ow, W, Wo);
              const T v = gp[p * L + oh * Wo + ow] / T((h1 - h0) * (w1 - w0));
              for (int64_t h = h0; h < h1; ++h)
                for (int64_t c = w0; c < w1; ++c) xp[p * HW + h * W + c] += v;
            }
          }
      });
      return std::vector<Tensor<T>>{gx};
    });
  }
  return out;
}

}  // namespace gatedrccb

// The specialisations the compiled component instantiates once (core/instances.hpp).
#define GATEDRCCB_POOL_INSTANCES(X, T) \
  X Tensor<T> avg_pool2d<T>(const Tensor<T>&, Int2, Int2, Int2, bool, bool);                                   \
  X Tensor<T> avg_pool2d<T>(const Tensor<T>&, Int2);                                                           \
  X Tensor<T> max_pool2d<T>(const Tensor<T>&, Int2, Int2, Int2, Int2, bool);                                   \
  X Tensor<T> max_pool2d<T>(const Tensor<T>&, Int2);                                                           \
  X Tensor<T> adaptive_avg_pool2d<T>(const Tensor<T>&, Int2);
namespace gatedrccb {
GATEDRCCB_EXTERN_INSTANCES(GATEDRCCB_POOL_INSTANCES)
}  // namespace gatedrccb
