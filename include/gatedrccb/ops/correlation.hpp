#pragma once
// group_correlation: CREStereo's adaptive group correlation lookup (AGCL, reference/crestereo.md §2), fused.
//
//   left N×C×H×W, right N×C×H_r×W_r, flow N×2×H×W (x, y in pixels: where in `right` pixel p matches),
//   offsets N×2K×H×W or undefined (channel 2k = x, 2k+1 = y of candidate k), window rows×cols (odd) with dilation.
//   -> N×(G·K)×H×W, channel g·K + k, candidate k = (dy + rows/2)·cols + (dx + cols/2) (dy outer), shift
//   (dx, dy)·dilation. Each value is the mean over group g's C/G channels (contiguous chunks) of left(p)·right(q).
//   Sample:        q = p + flow(p) + shift_k + offset_k(p), bilinear, zero outside, integer coords = pixel centres.
//   WarpThenShift: w = right warped by the flow (bilinear, zero outside), edge-replicated; q = clamp(p + shift_k)
//                  on w (the 1/4-level "iterative" mode; offsets must be undefined; H_r×W_r = H×W).
//
// Memory layout (chosen by measurement: bench_correlation --layout; figures in bench/README.md). The kernels work
// on a channels-last (N×P×C) copy of right, and on left transposed one row at a time into a block-local buffer.
// In NCHW every bilinear tap of one pixel is C loads H·W elements apart; the best NCHW variant (taps precomputed
// per row and candidate, channel-outer loop over planes) measured 2.4× slower than this whole channels-last path
// (C = 256, 96×128, 4 groups, 1×9 with offsets, 1 thread: 57 vs 24 ms CPU). Channels-last makes each tap one
// contiguous C-vector, so the lookup is, per (pixel, candidate, group),
//   out = (1/C_g) Σ_{c∈g} L[p,c] · (Σ_j w_j R[tap_j, c]),
// with the left vector hot in L1 and consecutive pixels reusing the same right rows from L2. The transpose of
// right costs one pass over it (~2.5 ms here at C = 256, 96×128), less than the strided gathers it removes.
// The flow/offset gradients come from the same pass with the weight derivatives (dw_j/dq) in place of w_j.
//
// Determinism: every output and every left/flow/offset gradient is written by the one block that owns its pixel.
// The right gradient is a scatter (many (pixel, candidate, tap) hit one right pixel); it is done as a gather:
// the taps are bucketed by their target right pixel with a counting sort in sample order, and each right pixel
// then sums its bucket in that fixed order. No atomics; bitwise identical for any thread count.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <vector>

#include "grid_sample.hpp"
#include "kernels.hpp"

namespace gatedrccb {

struct CorrelationWindow {
  int64_t rows = 1, cols = 9, dilation = 1;
};
enum class CorrelationMode { Sample, WarpThenShift };

namespace detail {

template <class T>
constexpr int kCorrLanes = int(64 / sizeof(T));  // one 512-bit vector

// N×C×P -> N×P×C, tiled so that both sides stream.
template <class T>
void to_channels_last(const T* src, T* dst, int64_t N, int64_t C, int64_t P) {
  constexpr int64_t TP = 64;
  const int64_t pb = (P + TP - 1) / TP;
  parallel_for(0, N * pb, std::max<int64_t>(1, 4096 / std::max<int64_t>(C, 1)), [&](int64_t b0, int64_t b1) {
    for (int64_t b = b0; b < b1; ++b) {
      const int64_t n = b / pb, p0 = (b % pb) * TP, p1 = std::min(P, p0 + TP);
      const T* s = src + n * C * P;
      T* d = dst + n * P * C;
      for (int64_t c0 = 0; c0 < C; c0 += 16) {
        const int64_t c1 = std::min(C, c0 + 16);
        for (int64_t p = p0; p < p1; ++p)
          for (int64_t c = c0; c < c1; ++c) d[p * C + c] = s[c * P + p];
      }
    }
  });
}
// The dot-product kernels below use GCC/Clang vector extensions (one 512-bit vector of lanes, lowered to
// whatever the target has): GCC 12 did not vectorise the plain lane-array form of dot4 (-fopt-info-vec), and the
// explicit vectors make the kernel independent of that. Vectors are only passed by reference (no -Wpsabi ABI
// notes). Other compilers take the scalar lane-array path, with the same summation order.
#if defined(__GNUC__) || defined(__clang__)
#define GATEDRCCB_CORR_VEC 1
template <class T>
struct CorrVec;
template <>
struct CorrVec<float> {
  typedef float type __attribute__((vector_size(64)));
};
template <>
struct CorrVec<double> {
  typedef double type __attribute__((vector_size(64)));
};
template <class T>
using corr_vec_t = typename CorrVec<T>::type;
template <class T>
inline void vload(corr_vec_t<T>& v, const T* p) {
  std::memcpy(&v, p, sizeof v);
}
template <class T>
inline void vadd_to(T* p, const corr_vec_t<T>& v) {
  corr_vec_t<T> o;
  std::memcpy(&o, p, sizeof o);
  o += v;
  std::memcpy(p, &o, sizeof o);
}
template <class T>
inline T vsum(const corr_vec_t<T>& v) {
  T t[kCorrLanes<T>];
  std::memcpy(t, &v, sizeof t);
  T s = T(0);
  for (int l = 0; l < kCorrLanes<T>; ++l) s += t[l];
  return s;
}
#else
#define GATEDRCCB_CORR_VEC 0
#endif

template <class T>
inline T lane_sum(const T* acc) {
  T s = T(0);
  for (int l = 0; l < kCorrLanes<T>; ++l) s += acc[l];
  return s;
}

// D[j] = Σ_{c<n} a[c]·b_j[c], j = 0..3 (fixed lane-blocked order).
template <class T>
inline void dot4(const T* a, const T* const* b, int64_t n, T* D) {
  constexpr int L = kCorrLanes<T>;
  const T *b0 = b[0], *b1 = b[1], *b2 = b[2], *b3 = b[3];
  int64_t c = 0;
#if GATEDRCCB_CORR_VEC
  using V = corr_vec_t<T>;
  V acc0 = {}, acc1 = {}, acc2 = {}, acc3 = {}, av, r;
  for (; c + L <= n; c += L) {
    vload(av, a + c);
    vload(r, b0 + c), acc0 += av * r;
    vload(r, b1 + c), acc1 += av * r;
    vload(r, b2 + c), acc2 += av * r;
    vload(r, b3 + c), acc3 += av * r;
  }
  D[0] = vsum<T>(acc0), D[1] = vsum<T>(acc1), D[2] = vsum<T>(acc2), D[3] = vsum<T>(acc3);
#else
  T acc0[L] = {}, acc1[L] = {}, acc2[L] = {}, acc3[L] = {};
  for (; c + L <= n; c += L)
    for (int l = 0; l < L; ++l) {
      const T av = a[c + l];
      acc0[l] += av * b0[c + l];
      acc1[l] += av * b1[c + l];
      acc2[l] += av * b2[c + l];
      acc3[l] += av * b3[c + l];
    }
  D[0] = lane_sum(acc0), D[1] = lane_sum(acc1), D[2] = lane_sum(acc2), D[3] = lane_sum(acc3);
#endif
  for (; c < n; ++c) {
    D[0] += a[c] * b0[c], D[1] += a[c] * b1[c], D[2] += a[c] * b2[c], D[3] += a[c] * b3[c];
  }
}

template <class T>
inline T dot1(const T* a, const T* b, int64_t n) {
  constexpr int L = kCorrLanes<T>;
  int64_t c = 0;
#if GATEDRCCB_CORR_VEC
  using V = corr_vec_t<T>;
  V acc = {}, av, r;
  for (; c + L <= n; c += L) {
    vload(av, a + c), vload(r, b + c);
    acc += av * r;
  }
  T s = vsum<T>(acc);
#else
  T acc[L] = {};
  for (; c + L <= n; c += L)
    for (int l = 0; l < L; ++l) acc[l] += a[c + l] * b[c + l];
  T s = lane_sum(acc);
#endif
  for (; c < n; ++c) s += a[c] * b[c];
  return s;
}

// Σ_{c<n} a[c] · (Σ_j w_j b_j[c]): a bilinear sample of four tap vectors, dotted with a. Interpolating first
// keeps one accumulator and one horizontal sum per call (the sum of four separate dot products cost more than the
// products themselves at C_g = 64).
template <class T>
inline T interp_dot(const T* a, const T* const* b, const T* w, int64_t n) {
  constexpr int L = kCorrLanes<T>;
  const T *b0 = b[0], *b1 = b[1], *b2 = b[2], *b3 = b[3];
  const T w0 = w[0], w1 = w[1], w2 = w[2], w3 = w[3];
  int64_t c = 0;
#if GATEDRCCB_CORR_VEC
  using V = corr_vec_t<T>;
  V acc = {}, av, r0, r1, r2, r3;
  for (; c + L <= n; c += L) {
    vload(av, a + c), vload(r0, b0 + c), vload(r1, b1 + c), vload(r2, b2 + c), vload(r3, b3 + c);
    acc += av * (w0 * r0 + w1 * r1 + w2 * r2 + w3 * r3);
  }
  T s = vsum<T>(acc);
#else
  T acc[L] = {};
  for (; c + L <= n; c += L)
    for (int l = 0; l < L; ++l)
      acc[l] += a[c + l] * (w0 * b0[c + l] + w1 * b1[c + l] + w2 * b2[c + l] + w3 * b3[c + l]);
  T s = lane_sum(acc);
#endif
  for (; c < n; ++c) s += a[c] * (w0 * b0[c] + w1 * b1[c] + w2 * b2[c] + w3 * b3[c]);
  return s;
}

// The backward's per-(pixel, candidate, group) work in one pass over the channels:
//   gx = Σ_c a[c] · Σ_j dwx_j b_j[c],  gy = Σ_c a[c] · Σ_j dwy_j b_j[c]   (d out / d q, before the scale)
//   out[c] += s · Σ_j w_j b_j[c]                                          (the left gradient)
template <class T>
inline void interp_grad(const T* a, const T* const* b, const T* w, const T* dwx, const T* dwy, T s, int64_t n, T& gx,
                        T& gy, T* out) {
  constexpr int L = kCorrLanes<T>;
  const T *b0 = b[0], *b1 = b[1], *b2 = b[2], *b3 = b[3];
  const T w0 = w[0] * s, w1 = w[1] * s, w2 = w[2] * s, w3 = w[3] * s;
  const T x0 = dwx[0], x1 = dwx[1], x2 = dwx[2], x3 = dwx[3], y0 = dwy[0], y1 = dwy[1], y2 = dwy[2], y3 = dwy[3];
  int64_t c = 0;
#if GATEDRCCB_CORR_VEC
  using V = corr_vec_t<T>;
  V ax = {}, ay = {}, av, r0, r1, r2, r3;
  for (; c + L <= n; c += L) {
    vload(av, a + c), vload(r0, b0 + c), vload(r1, b1 + c), vload(r2, b2 + c), vload(r3, b3 + c);
    ax += av * (x0 * r0 + x1 * r1 + x2 * r2 + x3 * r3);
    ay += av * (y0 * r0 + y1 * r1 + y2 * r2 + y3 * r3);
    const V g = w0 * r0 + w1 * r1 + w2 * r2 + w3 * r3;
    vadd_to<T>(out + c, g);
  }
  gx = vsum<T>(ax), gy = vsum<T>(ay);
#else
  T ax[L] = {}, ay[L] = {};
  for (; c + L <= n; c += L)
    for (int l = 0; l < L; ++l) {
      const T av = a[c + l], r0 = b0[c + l], r1 = b1[c + l], r2 = b2[c + l], r3 = b3[c + l];
      ax[l] += av * (x0 * r0 + x1 * r1 + x2 * r2 + x3 * r3);
      ay[l] += av * (y0 * r0 + y1 * r1 + y2 * r2 + y3 * r3);
      out[c + l] += w0 * r0 + w1 * r1 + w2 * r2 + w3 * r3;
    }
  gx = lane_sum(ax), gy = lane_sum(ay);
#endif
  for (; c < n; ++c) {
    const T av = a[c], r0 = b0[c], r1 = b1[c], r2 = b2[c], r3 = b3[c];
    gx += av * (x0 * r0 + x1 * r1 + x2 * r2 + x3 * r3);
    gy += av * (y0 * r0 + y1 * r1 + y2 * r2 + y3 * r3);
    out[c] += w0 * r0 + w1 * r1 + w2 * r2 + w3 * r3;
  }
}

// Per-thread scratch that survives calls. Fresh multi-megabyte buffers cost more in page faults than the
// kernels themselves here (measured ~1600 faults, about half the forward time, at C = 256, 96×128), so
// temporaries live in these; every use overwrites what it reads. Slots: T 0-1 forward maps, 2-4 and 8 block rows,
// 5-7 backward maps; int64 0-3 the gather's bucket arrays.
template <class V>
inline V* corr_scratch(int slot, size_t n) {
  thread_local std::vector<V> bufs[10];
  std::vector<V>& b = bufs[slot];
  if (b.size() < n) b.resize(n);
  return b.data();
}

// Row y of image n of an N×C×H×W array, as a W×C channels-last row (and back).
template <class T>
void load_row_cl(const T* src, T* buf, int64_t C, int64_t H, int64_t W, int64_t n, int64_t y) {
  const T* s = src + n * C * H * W + y * W;
  for (int64_t c0 = 0; c0 < C; c0 += 16) {
    const int64_t c1 = std::min(C, c0 + 16);
    for (int64_t x = 0; x < W; ++x)
      for (int64_t c = c0; c < c1; ++c) buf[x * C + c] = s[c * H * W + x];
  }
}
template <class T>
void store_row_nchw(const T* buf, T* dst, int64_t C, int64_t H, int64_t W, int64_t n, int64_t y) {
  T* d = dst + n * C * H * W + y * W;
  for (int64_t c = 0; c < C; ++c)
    for (int64_t x = 0; x < W; ++x) d[c * H * W + x] = buf[x * C + c];
}

// Deterministic scatter-add as a gather. S samples, each with 4 bilinear taps onto the pixels of an N×C×H×W
// result dst (NCHW). taps(s, tgt[4], w[4]) gives a sample's target pixels n·H·W + y·W + x (-1: none) and weights;
// add(row_cl, s, w) adds sample s's contribution with weight w to one channels-last pixel row of C values. Each
// target pixel sums its taps in increasing (sample, tap) order whatever the thread count; each block owns whole
// rows of dst, accumulates them channels-last in a local buffer and writes them transposed.
template <class T, class Taps, class Add>
void gather_scatter(int64_t S, int64_t N, int64_t C, int64_t H, int64_t W, T* dst, const Taps& taps, const Add& add) {
  const int64_t E = 4 * S, targets = N * H * W;
  int64_t* tgt = corr_scratch<int64_t>(0, size_t(E));
  T* wt = corr_scratch<T>(7, size_t(E));
  parallel_for(0, S, 4096, [&](int64_t a, int64_t b) {
    for (int64_t s = a; s < b; ++s) taps(s, tgt + 4 * s, wt + 4 * s);
  });
  // Counting sort of the taps by target, stable in tap order.
  int64_t* start = corr_scratch<int64_t>(1, size_t(targets + 1));
  std::fill_n(start, targets + 1, int64_t(0));
  for (int64_t e = 0; e < E; ++e)
    if (tgt[size_t(e)] >= 0) ++start[size_t(tgt[size_t(e)] + 1)];
  for (int64_t t = 0; t < targets; ++t) start[size_t(t + 1)] += start[size_t(t)];
  int64_t* order = corr_scratch<int64_t>(2, size_t(start[size_t(targets)]));
  {
    int64_t* pos = corr_scratch<int64_t>(3, size_t(targets));
    std::copy_n(start, targets, pos);
    for (int64_t e = 0; e < E; ++e) {
      const int64_t t = tgt[size_t(e)];
      if (t >= 0) order[size_t(pos[size_t(t)]++)] = e;
    }
  }
  parallel_for(0, N * H, std::max<int64_t>(1, 16384 / std::max<int64_t>(W * C, 1)), [&](int64_t r0, int64_t r1) {
    T* buf = corr_scratch<T>(8, size_t(W * C));
    for (int64_t r = r0; r < r1; ++r) {
      std::fill_n(buf, W * C, T(0));
      for (int64_t x = 0; x < W; ++x) {
        const int64_t t = r * W + x;
        for (int64_t i = start[size_t(t)]; i < start[size_t(t + 1)]; ++i) {
          const int64_t e = order[size_t(i)];
          add(buf + x * C, e / 4, wt[size_t(e)]);
        }
      }
      store_row_nchw(buf, dst, C, H, W, r / H, r % H);
    }
  });
}

// Problem description shared by forward and backward.
struct CorrGeom {
  int64_t N, C, H, W, Hr, Wr, G, Cg, K, rows, cols, dil;
  bool has_off;
  int64_t P() const { return H * W; }
  int64_t Pr() const { return Hr * Wr; }
  int64_t dx(int64_t k) const { return (k % cols - cols / 2) * dil; }
  int64_t dy(int64_t k) const { return (k / cols - rows / 2) * dil; }
  int64_t row_grain() const { return std::max<int64_t>(1, 262144 / std::max<int64_t>(W * K * C, 1)); }
};

// Sample mode: bilinear taps of candidate k at pixel p of image n (indices into the channels-last right, rows).
template <class T>
inline void corr_sample_taps(const CorrGeom& g, const T* flow, const T* off, int64_t n, int64_t p, int64_t k,
                             BilinearTaps<T>& tp) {
  const int64_t P = g.P(), y = p / g.W, x = p % g.W;
  T qx = T(x) + flow[(n * 2 + 0) * P + p] + T(g.dx(k));
  T qy = T(y) + flow[(n * 2 + 1) * P + p] + T(g.dy(k));
  if (g.has_off) {
    qx += off[(n * 2 * g.K + 2 * k) * P + p];
    qy += off[(n * 2 * g.K + 2 * k + 1) * P + p];
  }
  bilinear_taps(qx, qy, g.Hr, g.Wr, tp);
}

// WarpThenShift: taps of the warp at pixel p (q = p + flow(p) in an H×W right image).
template <class T>
inline void corr_warp_taps(const CorrGeom& g, const T* flow, int64_t n, int64_t p, BilinearTaps<T>& tp) {
  const int64_t P = g.P(), y = p / g.W, x = p % g.W;
  bilinear_taps(T(x) + flow[(n * 2 + 0) * P + p], T(y) + flow[(n * 2 + 1) * P + p], g.Hr, g.Wr, tp);
}

// Pixel of the edge-replicated shift: clamp(p + shift_k).
inline int64_t corr_shift_pixel(const CorrGeom& g, int64_t p, int64_t k) {
  const int64_t y = std::clamp<int64_t>(p / g.W + g.dy(k), 0, g.H - 1);
  const int64_t x = std::clamp<int64_t>(p % g.W + g.dx(k), 0, g.W - 1);
  return y * g.W + x;
}

inline void corr_validate(const Shape& ls, const Shape& rs, const Shape& fs, const Shape* os, CorrelationWindow w,
                          int64_t groups, CorrelationMode mode) {
  const char* op = "group_correlation";
  check(ls.size() == 4, op, "left must be N×C×H×W, got ", ls);
  check(rs.size() == 4, op, "right must be N×C×H_r×W_r, got ", rs, " (left ", ls, ")");
  check(rs[0] == ls[0] && rs[1] == ls[1], op, "right ", rs, " must have left ", ls, "'s batch size and channels");
  check(groups >= 1 && ls[1] % groups == 0, op, "left ", ls, " has C=", ls[1], " channels, not divisible by groups=",
        groups);
  check(w.rows >= 1 && w.cols >= 1 && w.rows % 2 == 1 && w.cols % 2 == 1, op, "window must have odd rows and cols, got ",
        w.rows, "x", w.cols);
  check(w.dilation >= 1, op, "window dilation must be >= 1, got ", w.dilation);
  const int64_t K = w.rows * w.cols;
  check(fs == Shape{ls[0], 2, ls[2], ls[3]}, op, "flow must be N×2×H×W = ", Shape{ls[0], 2, ls[2], ls[3]}, ", got ", fs,
        " (left ", ls, ")");
  if (mode == CorrelationMode::WarpThenShift) {
    check(os == nullptr, op, "offsets ", os ? *os : Shape{}, " given in WarpThenShift mode; they must be undefined");
    check(rs[2] == ls[2] && rs[3] == ls[3], op, "WarpThenShift needs right ", rs, " of left ", ls, "'s size");
  } else {
    check(rs[2] > 0 && rs[3] > 0, op, "right ", rs, " has an empty plane");
    if (os)
      check(*os == Shape{ls[0], 2 * K, ls[2], ls[3]}, op, "offsets must be N×2K×H×W = ",
            Shape{ls[0], 2 * K, ls[2], ls[3]}, " for a ", w.rows, "x", w.cols, " window, got ", *os, " (left ", ls, ")");
  }
}

}  // namespace detail

template <class T>
Tensor<T> group_correlation(const Tensor<T>& left, const Tensor<T>& right, const Tensor<T>& flow,
                            const Tensor<T>& offsets, CorrelationWindow window, int64_t groups, CorrelationMode mode) {
  check(left.defined() && right.defined() && flow.defined(), "group_correlation", "left, right and flow must be defined");
  const Shape os = offsets.defined() ? offsets.shape() : Shape{};
  detail::corr_validate(left.shape(), right.shape(), flow.shape(), offsets.defined() ? &os : nullptr, window, groups,
                        mode);
  const Shape& ls = left.shape();
  detail::CorrGeom geo{ls[0], ls[1], ls[2], ls[3], right.size(2), right.size(3), groups, ls[1] / groups,
                       window.rows * window.cols, window.rows, window.cols, window.dilation, offsets.defined()};
  const int64_t N = geo.N, C = geo.C, H = geo.H, W = geo.W, P = geo.P(), Pr = geo.Pr(), K = geo.K, G = geo.G,
                Cg = geo.Cg;
  const bool sample = mode == CorrelationMode::Sample;

  Tensor<T> out = Tensor<T>::empty({N, G * K, H, W});
  const Tensor<T> lt = left.detached_contiguous();
  const Tensor<T> fl = flow.detached_contiguous();
  const Tensor<T> of = offsets.defined() ? offsets.detached_contiguous() : Tensor<T>();
  // Channels-last right (N×P_r×C), randomly accessed by the taps; left is transposed one row at a time into a
  // block-local buffer (no full copy). In WarpThenShift `wc` holds the warped right map, channels-last.
  const bool rec = autograd::should_record<T>({&left, &right, &flow, &offsets});
  // Kept for the backward when recording, else per-thread scratch.
  Tensor<T> rc, wc;
  if (rec) rc = Tensor<T>::empty({N, Pr, C});
  T* Rw = rec ? rc.data() : detail::corr_scratch<T>(0, size_t(N * Pr * C));
  detail::to_channels_last(right.detached_contiguous().data(), Rw, N, C, Pr);
  const T* R = Rw;
  T* Wd = nullptr;
  const T* F = fl.data();
  const T* O = of.defined() ? of.data() : nullptr;
  T* Y = out.data();

  if (!sample) {
    // Warp: wc[n, p] = Σ_j w_j right[n, tap_j] (zero outside).
    if (rec) wc = Tensor<T>::empty({N, P, C});
    Wd = rec ? wc.data() : detail::corr_scratch<T>(1, size_t(N * P * C));
    parallel_for(0, N * P, std::max<int64_t>(1, 8192 / std::max<int64_t>(C, 1)), [&](int64_t a, int64_t b) {
      detail::BilinearTaps<T> tp;
      for (int64_t i = a; i < b; ++i) {
        const int64_t n = i / P, p = i % P;
        detail::corr_warp_taps(geo, F, n, p, tp);
        T* d = Wd + i * C;
        std::fill_n(d, C, T(0));
        for (int j = 0; j < 4; ++j) {
          if (tp.idx[j] < 0) continue;
          const T* r = R + (n * Pr + tp.idx[j]) * C;
          const T wj = tp.w[j];
          for (int64_t c = 0; c < C; ++c) d[c] += wj * r[c];
        }
      }
    });
  }

  parallel_for(0, N * H, geo.row_grain(), [&](int64_t r0, int64_t r1) {
    detail::BilinearTaps<T> tp;
    const T* taps[4];
    T* zero = detail::corr_scratch<T>(4, size_t(C));
    std::fill_n(zero, C, T(0));
    T* lrow = detail::corr_scratch<T>(2, size_t(W * C));
    for (int64_t r = r0; r < r1; ++r) {
      const int64_t n = r / H, y = r % H;
      detail::load_row_cl(lt.data(), lrow, C, H, W, n, y);
      for (int64_t x = 0; x < W; ++x) {
        const int64_t p = y * W + x;
        const T* lp = lrow + x * C;
        T* yp = Y + n * G * K * P + p;
        for (int64_t k = 0; k < K; ++k) {
          if (sample) {
            detail::corr_sample_taps(geo, F, O, n, p, k, tp);
            for (int j = 0; j < 4; ++j) taps[j] = tp.idx[j] >= 0 ? R + (n * Pr + tp.idx[j]) * C : zero;
            for (int64_t g = 0; g < G; ++g) {
              const T* tg[4] = {taps[0] + g * Cg, taps[1] + g * Cg, taps[2] + g * Cg, taps[3] + g * Cg};
              yp[(g * K + k) * P] = detail::interp_dot(lp + g * Cg, tg, tp.w, Cg) / T(Cg);
            }
          } else {
            const T* wq = Wd + (n * P + detail::corr_shift_pixel(geo, p, k)) * C;
            for (int64_t g = 0; g < G; ++g) yp[(g * K + k) * P] = detail::dot1(lp + g * Cg, wq + g * Cg, Cg) / T(Cg);
          }
        }
      }
    }
  });

  if (rec) {
    // Saved: left as given (NCHW), right channels-last, and in WarpThenShift the warped map.
    autograd::record<T>(
        out, "group_correlation", {left, right, flow, offsets},
        [geo, lt = lt.detach(), rc, fl, of, wc, sample](const Tensor<T>& gout, const std::vector<bool>& need) {
          const int64_t N = geo.N, C = geo.C, H = geo.H, W = geo.W, P = geo.P(), Pr = geo.Pr(), K = geo.K,
                        G = geo.G, Cg = geo.Cg;
          const Tensor<T> go = gout.detached_contiguous();
          const T* GO = go.data();
          const T* R = rc.data();
          const T* F = fl.data();
          const T* O = of.defined() ? of.data() : nullptr;
          Tensor<T> gleft, gright, gflow, goff;
          if (need[0]) gleft = Tensor<T>::empty({N, C, H, W});
          if (need[1]) gright = Tensor<T>::empty({N, C, geo.Hr, geo.Wr});
          if (need[2]) gflow = Tensor<T>::empty({N, 2, H, W});
          if (need[3]) goff = Tensor<T>::empty({N, 2 * K, H, W});
          // a_{g,k}(p) = dL/dout[g·K + k](p) / C_g
          auto coef = [&](int64_t n, int64_t g, int64_t k, int64_t p) { return GO[((n * G + g) * K + k) * P + p] / T(Cg); };
          // Left channels-last in full, where a gather reads it at arbitrary pixels.
          T* Lw = nullptr;
          if (need[1] || (!sample && need[2])) {
            Lw = detail::corr_scratch<T>(5, size_t(N * P * C));
            detail::to_channels_last(lt.data(), Lw, N, C, P);
          }

          if (sample) {
            // Pass 1, per row: left gradient, and flow/offset gradients from the same four dot products.
            if (need[0] || need[2] || need[3]) {
              parallel_for(0, N * H, geo.row_grain(), [&](int64_t r0, int64_t r1) {
                detail::BilinearTaps<T> tp;
                const T* taps[4];
                T* zero = detail::corr_scratch<T>(4, size_t(C));
                std::fill_n(zero, C, T(0));
                T* lrow = detail::corr_scratch<T>(2, size_t(W * C));
                T* grow = detail::corr_scratch<T>(3, size_t(W * C));
                for (int64_t r = r0; r < r1; ++r) {
                  const int64_t n = r / H, y = r % H;
                  detail::load_row_cl(lt.data(), lrow, C, H, W, n, y);
                  std::fill_n(grow, W * C, T(0));
                  for (int64_t x = 0; x < W; ++x) {
                    const int64_t p = y * W + x;
                    const T* lp = lrow + x * C;
                    T* gl = grow + x * C;
                    T gfx = T(0), gfy = T(0);
                    for (int64_t k = 0; k < K; ++k) {
                      detail::corr_sample_taps(geo, F, O, n, p, k, tp);
                      for (int j = 0; j < 4; ++j) taps[j] = tp.idx[j] >= 0 ? R + (n * Pr + tp.idx[j]) * C : zero;
                      T gqx = T(0), gqy = T(0);
                      for (int64_t g = 0; g < G; ++g) {
                        const T a = coef(n, g, k, p);
                        const T* tg[4] = {taps[0] + g * Cg, taps[1] + g * Cg, taps[2] + g * Cg, taps[3] + g * Cg};
                        T gx, gy;
                        detail::interp_grad(lp + g * Cg, tg, tp.w, tp.dwx, tp.dwy, a, Cg, gx, gy, gl + g * Cg);
                        gqx += a * gx;
                        gqy += a * gy;
                      }
                      if (need[3]) {
                        goff.data()[(n * 2 * K + 2 * k) * P + p] = gqx;
                        goff.data()[(n * 2 * K + 2 * k + 1) * P + p] = gqy;
                      }
                      gfx += gqx;
                      gfy += gqy;
                    }
                    if (need[2]) {
                      gflow.data()[(n * 2 + 0) * P + p] = gfx;
                      gflow.data()[(n * 2 + 1) * P + p] = gfy;
                    }
                  }
                  if (need[0]) detail::store_row_nchw(grow, gleft.data(), C, H, W, n, y);
                }
              });
            }
            // Pass 2: right gradient, gathered per right pixel from the bucketed taps of all (n, p, k).
            if (need[1]) {
              const T* L = Lw;
              detail::gather_scatter<T>(
                  N * P * K, N, C, geo.Hr, geo.Wr, gright.data(),
                  [&](int64_t s, int64_t* tgt, T* w) {
                    const int64_t k = s % K, np = s / K, n = np / P, p = np % P;
                    detail::BilinearTaps<T> tp;
                    detail::corr_sample_taps(geo, F, O, n, p, k, tp);
                    for (int j = 0; j < 4; ++j) {
                      tgt[j] = tp.idx[j] >= 0 ? n * Pr + tp.idx[j] : -1;
                      w[j] = tp.w[j];
                    }
                  },
                  [&](T* row, int64_t s, T w) {
                    const int64_t k = s % K, np = s / K, n = np / P, p = np % P;
                    const T* lp = L + np * C;
                    for (int64_t g = 0; g < G; ++g) {
                      const T a = w * coef(n, g, k, p);
                      T* rg = row + g * Cg;
                      const T* lg = lp + g * Cg;
                      for (int64_t c = 0; c < Cg; ++c) rg[c] += a * lg[c];
                    }
                  });
            }
          } else {
            const T* Wd = wc.data();
            // Left gradient, per row: Σ_k a_k(p) · warped[clamp(p + shift_k)].
            if (need[0]) {
              parallel_for(0, N * H, geo.row_grain(), [&](int64_t r0, int64_t r1) {
                T* grow = detail::corr_scratch<T>(3, size_t(W * C));
                for (int64_t r = r0; r < r1; ++r) {
                  const int64_t n = r / H, y = r % H;
                  std::fill_n(grow, W * C, T(0));
                  for (int64_t x = 0; x < W; ++x) {
                    const int64_t p = y * W + x;
                    T* gl = grow + x * C;
                    for (int64_t k = 0; k < K; ++k) {
                      const T* wq = Wd + (n * P + detail::corr_shift_pixel(geo, p, k)) * C;
                      for (int64_t g = 0; g < G; ++g) {
                        const T a = coef(n, g, k, p);
                        for (int64_t c = g * Cg; c < (g + 1) * Cg; ++c) gl[c] += a * wq[c];
                      }
                    }
                  }
                  detail::store_row_nchw(grow, gleft.data(), C, H, W, n, y);
                }
              });
            }
            if (need[1] || need[2]) {
              // Gradient of the warped map, gathered: the pixels p with clamp(p + shift_k) = q form a rectangle.
              const T* L = Lw;
              T* GW = detail::corr_scratch<T>(6, size_t(N * P * C));
              auto range = [](int64_t q, int64_t d, int64_t size, int64_t& lo, int64_t& hi) {
                lo = q == 0 ? 0 : q - d;
                hi = q == size - 1 ? size - 1 : q - d;
                lo = std::max<int64_t>(lo, 0);
                hi = std::min<int64_t>(hi, size - 1);
              };
              parallel_for(0, N * P, std::max<int64_t>(1, 8192 / std::max<int64_t>(K * C, 1)), [&](int64_t a, int64_t b) {
                for (int64_t i = a; i < b; ++i) {
                  const int64_t n = i / P, q = i % P, qy = q / W, qx = q % W;
                  T* gw = GW + i * C;
                  std::fill_n(gw, C, T(0));
                  for (int64_t k = 0; k < K; ++k) {
                    int64_t y0, y1, x0, x1;
                    range(qy, geo.dy(k), H, y0, y1);
                    range(qx, geo.dx(k), W, x0, x1);
                    for (int64_t y = y0; y <= y1; ++y)
                      for (int64_t x = x0; x <= x1; ++x) {
                        const int64_t p = y * W + x;
                        const T* lp = L + (n * P + p) * C;
                        for (int64_t g = 0; g < G; ++g) {
                          const T a = coef(n, g, k, p);
                          for (int64_t c = g * Cg; c < (g + 1) * Cg; ++c) gw[c] += a * lp[c];
                        }
                      }
                  }
                }
              });
              if (need[2]) {
                parallel_for(0, N * P, std::max<int64_t>(1, 4096 / std::max<int64_t>(C, 1)), [&](int64_t a, int64_t b) {
                  detail::BilinearTaps<T> tp;
                  const T* taps[4];
                  T D[4];
                  T* zero = detail::corr_scratch<T>(4, size_t(C));
                  std::fill_n(zero, C, T(0));
                  for (int64_t i = a; i < b; ++i) {
                    const int64_t n = i / P, p = i % P;
                    detail::corr_warp_taps(geo, F, n, p, tp);
                    for (int j = 0; j < 4; ++j) taps[j] = tp.idx[j] >= 0 ? R + (n * Pr + tp.idx[j]) * C : zero;
                    detail::dot4(GW + i * C, taps, C, D);
                    gflow.data()[(n * 2 + 0) * P + p] =
                        tp.dwx[0] * D[0] + tp.dwx[1] * D[1] + tp.dwx[2] * D[2] + tp.dwx[3] * D[3];
                    gflow.data()[(n * 2 + 1) * P + p] =
                        tp.dwy[0] * D[0] + tp.dwy[1] * D[1] + tp.dwy[2] * D[2] + tp.dwy[3] * D[3];
                  }
                });
              }
              if (need[1]) {
                detail::gather_scatter<T>(
                    N * P, N, C, geo.Hr, geo.Wr, gright.data(),
                    [&](int64_t s, int64_t* tgt, T* w) {
                      const int64_t n = s / P, p = s % P;
                      detail::BilinearTaps<T> tp;
                      detail::corr_warp_taps(geo, F, n, p, tp);
                      for (int j = 0; j < 4; ++j) {
                        tgt[j] = tp.idx[j] >= 0 ? n * Pr + tp.idx[j] : -1;
                        w[j] = tp.w[j];
                      }
                    },
                    [&](T* row, int64_t s, T w) {
                      const T* gw = GW + s * C;
                      for (int64_t c = 0; c < C; ++c) row[c] += w * gw[c];
                    });
              }
            }
          }
          return std::vector<Tensor<T>>{gleft, gright, gflow, goff};
        });
  }
  return out;
}

}  // namespace gatedrccb
