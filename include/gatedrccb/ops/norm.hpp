#pragma once
// Normalisation ops with fused forward and backward kernels (docs/API.md, "Functional ops"):
//   batch_norm(input N×C×*, running_mean C, running_var C, weight C, bias C, training, momentum, eps)
//   instance_norm(input N×C×*, eps)                       (non-affine, no running stats: the networks' form)
//   layer_norm(input *×normalized_shape, normalized_shape, weight, bias, eps)
//   group_norm(input N×C×*, num_groups, weight C, bias C, eps)
// Variances are biased (divide by the count) as in PyTorch; batch_norm's running_var update uses the unbiased one.
//
// Determinism: statistics are computed per segment (a contiguous run of at most kNormChunk elements whose
// boundaries depend only on the shape), each segment's (count, mean, M2) in the accumulator type (double for
// float), and segments are combined per statistic in a fixed order with Chan's pairwise formula. Parameter
// gradients are built the same way. So every result is bitwise identical for any thread count.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <memory>
#include <type_traits>
#include <vector>

#include "../core/instances.hpp"
#include "../core/scratch.hpp"
#include "kernels.hpp"

namespace gatedrccb {
namespace detail {

constexpr int64_t kNormChunk = 8192;  // elements per statistics segment
struct NormScratch;  // thread_scratch tag: 0 the moments, 1 the backward sums, 2 their means, 3 layer norm's dw, db

// A contiguous run of elements [off, off+len) whose affine index (channel, or element of normalized_shape) starts
// at `aff`; `group` is the statistics group (channel for batch norm, row for the others).
struct NormSeg {
  int64_t off, len, aff, group;
};

template <class A>
struct Moments {
  A n = 0, mean = 0, m2 = 0;
};

// Chan et al.'s pairwise combination of two sets' moments.
template <class A>
Moments<A> combine(const Moments<A>& a, const Moments<A>& b) {
  if (a.n == 0) return b;
  if (b.n == 0) return a;
  Moments<A> r;
  r.n = a.n + b.n;
  const A d = b.mean - a.mean;
  r.mean = a.mean + d * (b.n / r.n);
  r.m2 = a.m2 + b.m2 + d * d * (a.n * b.n / r.n);
  return r;
}

// Σ_k f(k) over [0, n) as 16 interleaved partial sums (lane k mod 16), added up pairwise at the end: a fixed order
// that depends on n only, and 16 independent chains where one serial chain of double adds ran at an add per ~4
// cycles (layer norm over 256 features was 3-4× slower than PyTorch's).
constexpr int kSumLanes = 16;
template <class A>
A reduce_lanes(A* acc) {
  for (int w = kSumLanes / 2; w >= 1; w /= 2)
    for (int j = 0; j < w; ++j) acc[j] += acc[j + w];
  return acc[0];
}
template <class A, class F>
A lane_sum(int64_t n, const F& f) {
  A acc[kSumLanes] = {};
  int64_t k = 0;
  for (; k + kSumLanes <= n; k += kSumLanes)
    for (int j = 0; j < kSumLanes; ++j) acc[j] += f(k + j);
  for (int j = 0; k + j < n; ++j) acc[j] += f(k + j);
  return reduce_lanes(acc);
}

#if defined(__GNUC__) && (defined(__AVX512F__) || defined(__AVX__))
// The same lanes for float data summed in double, as 16 / kNormVW vectors of kNormVW doubles (GCC/Clang vector
// extensions: they compile to the target's SIMD without the SLP vectoriser, which CMakeLists.txt turns off for GCC
// 12; only where vectors of that width are native, so no function passes one in a changed ABI).
#if defined(__AVX512F__)
constexpr int kNormVW = 8;
#else
constexpr int kNormVW = 4;
#endif
typedef double NormVd __attribute__((vector_size(8 * kNormVW)));
typedef float NormVf __attribute__((vector_size(4 * kNormVW)));
#define GATEDRCCB_NORM_VSUM 1
#else
#define GATEDRCCB_NORM_VSUM 0
#endif

// Σ_k term(ld, k) over [0, n) in lane_sum's lanes and order, where term reads its operands through ld: ld(p)
// is A(*p), or (float data summed in double, where vectors are native) the kNormVW elements from p as doubles,
// so one term serves both the vector body and the scalar tail.
template <class A, class T, class Term>
A lane_sum_terms(int64_t n, const Term& term) {
  auto scalar = [](const T* p) { return A(*p); };
#if GATEDRCCB_NORM_VSUM
  if constexpr (std::is_same_v<T, float> && std::is_same_v<A, double>) {
    auto vec = [](const float* p) {
      NormVf v;
      std::memcpy(&v, p, sizeof v);
      return __builtin_convertvector(v, NormVd);
    };
    constexpr int V = kSumLanes / kNormVW;
    NormVd a[V] = {};
    int64_t k = 0;
    for (; k + kSumLanes <= n; k += kSumLanes)
      for (int q = 0; q < V; ++q) a[q] += term(vec, k + q * kNormVW);
    double acc[kSumLanes];
    std::memcpy(acc, a, sizeof a);  // lane q·kNormVW + j of acc: element (q·kNormVW + j) mod 16, as in lane_sum
    for (int j = 0; k + j < n; ++j) acc[j] += term(scalar, k + j);
    return reduce_lanes(acc);
  }
#endif
  return lane_sum<A>(n, [&](int64_t k) { return term(scalar, k); });
}

// Two passes over one segment (it sits in cache): mean, then the sum of squared deviations.
template <class A, class T>
Moments<A> segment_moments(const T* p, int64_t len) {
  Moments<A> m;
  if (len == 0) return m;
  m.n = A(len);
  m.mean = lane_sum_terms<A, T>(len, [p](auto ld, int64_t k) { return ld(p + k); }) / m.n;
  const A mean = m.mean;
  m.m2 = lane_sum_terms<A, T>(len, [p, mean](auto ld, int64_t k) {
    const auto d = ld(p + k) - mean;
    return d * d;
  });
  return m;
}

// The segment layout of a norm. Data is viewed as `outer` × `groups_per_outer` × `per_group` where each group has
// `channels_per_group` affine channels of `spatial` contiguous elements each (per_elem_affine: affine index is the
// element index inside the group, layer norm). Batch norm instead gathers, per channel, the `outer` runs.
struct NormLayout {
  // Stats groups and how their segments are ordered.
  int64_t groups = 0;  // number of statistics (C for batch norm, rows for the others)
  int64_t parts = 0;   // segments per group
  int64_t count = 0;   // elements per group
  // Segment i of groups * parts, group-major, each group's segments in summation order: computed from the shape
  // (a list of them was a per-call heap block of 32 B per segment, which page-faulted again whenever glibc trimmed
  // the heap; see bench/norm_attention.md).
  enum class Kind { Batch, RowElem, RowChan } kind = Kind::Batch;
  int64_t C = 0, S = 0, K = 0, G = 1, Cg = 1, J = 0;
  int64_t size() const { return groups * parts; }
  NormSeg seg(int64_t i) const {
    switch (kind) {
      case Kind::Batch: {  // i = (c·N + n)·J + j
        const int64_t c = i / parts, n = i % parts / J, j = i % J;
        return {(n * C + c) * S + j * kNormChunk, std::min(kNormChunk, S - j * kNormChunk), c, c};
      }
      case Kind::RowElem: {  // i = r·J + j
        const int64_t r = i / J, j = i % J;
        return {r * K + j * kNormChunk, std::min(kNormChunk, K - j * kNormChunk), j * kNormChunk, r};
      }
      default: {  // i = (r·Cg + cg)·J + j
        const int64_t r = i / parts, cg = i % parts / J, j = i % J;
        return {r * K + cg * S + j * kNormChunk, std::min(kNormChunk, S - j * kNormChunk), (r % G) * Cg + cg, r};
      }
    }
  }
};

// Batch norm: x is N×C×S; group c gathers x[n, c, :] for every n, each cut into chunks.
inline NormLayout batch_layout(int64_t N, int64_t C, int64_t S) {
  NormLayout l;
  l.kind = NormLayout::Kind::Batch;
  l.J = S == 0 ? 0 : (S + kNormChunk - 1) / kNormChunk;
  l.C = C, l.S = S;
  l.groups = C;
  l.parts = N * l.J;
  l.count = N * S;
  return l;
}

// Row norms: R rows of K = Cg*S elements; row r belongs to group g = r % G, whose affine channels are
// g*Cg .. g*Cg+Cg-1, each spanning S contiguous elements. per_elem: the affine index is the element index in the row
// (layer norm; then G = 1 and the row is cut into plain chunks).
inline NormLayout row_layout(int64_t R, int64_t G, int64_t Cg, int64_t S, bool per_elem) {
  NormLayout l;
  l.K = Cg * S, l.G = G, l.Cg = Cg, l.S = S;
  l.groups = R;
  l.count = l.K;
  if (per_elem) {
    l.kind = NormLayout::Kind::RowElem;
    l.J = l.K == 0 ? 0 : (l.K + kNormChunk - 1) / kNormChunk;
    l.parts = l.J;
  } else {
    l.kind = NormLayout::Kind::RowChan;
    l.J = S == 0 ? 0 : (S + kNormChunk - 1) / kNormChunk;
    l.parts = Cg * l.J;
  }
  return l;
}

inline int64_t seg_grain(const NormLayout& l) {
  const int64_t len = l.size() == 0 ? 1 : l.seg(0).len;
  return grain_for(std::max<int64_t>(len, 1), 32768, 1);
}

// Per-group mean and 1/sqrt(var + eps) (biased variance), plus the variance itself.
template <class T>
struct NormStats {
  std::vector<acc_t<T>> mean, var, rstd, m2;  // m2: the sum of squared deviations (unbiased var = m2 / (n - 1))
};

template <class T>
NormStats<T> norm_stats(const NormLayout& l, const T* x, double eps) {
  using A = acc_t<T>;
  // Per-segment moments in the calling thread's scratch (see NormLayout on per-call heap blocks).
  Moments<A>* part = thread_scratch<NormScratch, Moments<A>>(0, size_t(l.size()));
  parallel_for(0, l.size(), seg_grain(l), [&](int64_t a, int64_t b) {
    for (int64_t i = a; i < b; ++i) {
      const NormSeg sg = l.seg(i);
      part[size_t(i)] = segment_moments<A>(x + sg.off, sg.len);
    }
  });
  NormStats<T> st;
  st.mean.resize(size_t(l.groups));
  st.var.resize(size_t(l.groups));
  st.rstd.resize(size_t(l.groups));
  st.m2.resize(size_t(l.groups));
  for (int64_t g = 0; g < l.groups; ++g) {
    Moments<A> m;
    for (int64_t p = 0; p < l.parts; ++p) m = combine(m, part[size_t(g * l.parts + p)]);
    st.mean[size_t(g)] = m.mean;
    st.m2[size_t(g)] = m.m2;
    st.var[size_t(g)] = m.n > 0 ? m.m2 / m.n : A(0);
    st.rstd[size_t(g)] = A(1) / std::sqrt(st.var[size_t(g)] + A(eps));
  }
  return st;
}

// y = (x - mean_g) * rstd_g * w[aff] + b[aff] over every segment (w, b: the affine vectors, ones/zeros if absent).
template <class T, bool PerElem>
void norm_apply(const NormLayout& l, const NormStats<T>& st, const T* x, const T* w, const T* b, T* y) {
  parallel_for(0, l.size(), seg_grain(l), [&](int64_t s0, int64_t s1) {
    for (int64_t i = s0; i < s1; ++i) {
      const NormSeg sg = l.seg(i);
      const T mean = T(st.mean[size_t(sg.group)]), rstd = T(st.rstd[size_t(sg.group)]);
      const T* xs = x + sg.off;
      T* ys = y + sg.off;
      if constexpr (PerElem) {
        const T* ws = w + sg.aff;
        const T* bs = b + sg.aff;
        for (int64_t k = 0; k < sg.len; ++k) ys[k] = (xs[k] - mean) * rstd * ws[k] + bs[k];
      } else {
        const T scale = rstd * w[sg.aff], shift = b[sg.aff] - mean * scale;
        for (int64_t k = 0; k < sg.len; ++k) ys[k] = xs[k] * scale + shift;
      }
    }
  });
}

// Per-segment sums for the backward pass: s_dy = Σ dy·w, s_dyx = Σ dy·w·xhat; and, for per-channel affine, the
// raw Σ dy and Σ dy·xhat that make the weight and bias gradients.
template <class A>
struct SegSums {
  A dyw = 0, dywx = 0, dy = 0, dyx = 0;
};

// In the calling thread's scratch: valid until its next norm_seg_sums.
template <class T, bool PerElem>
const SegSums<acc_t<T>>* norm_seg_sums(const NormLayout& l, const NormStats<T>& st, const T* x, const T* g,
                                       const T* w) {
  using A = acc_t<T>;
  SegSums<A>* part = thread_scratch<NormScratch, SegSums<A>>(1, size_t(l.size()));
  parallel_for(0, l.size(), seg_grain(l), [&](int64_t s0, int64_t s1) {
    for (int64_t i = s0; i < s1; ++i) {
      const NormSeg sg = l.seg(i);
      const A mean = st.mean[size_t(sg.group)], rstd = st.rstd[size_t(sg.group)];
      const T* xs = x + sg.off;
      const T* gs = g + sg.off;
      SegSums<A> r;
      // Σ dy·w (PerElem; dy alone otherwise) and Σ dy·w·(x - mean).
      const T* ws = PerElem ? w + sg.aff : nullptr;
      auto gw = [=](auto ld, int64_t k) {  // (ws unused without PerElem)
        if constexpr (PerElem)
          return ld(gs + k) * ld(ws + k);
        else
          return ld(gs + k);
      };
      const A s_gw = lane_sum_terms<A, T>(sg.len, gw);
      const A s_gwx = lane_sum_terms<A, T>(sg.len, [gw, xs, mean](auto ld, int64_t k) {
        return gw(ld, k) * (ld(xs + k) - mean);
      });
      if constexpr (PerElem) {
        r.dyw = s_gw;
        r.dywx = s_gwx * rstd;
      } else {
        r.dy = s_gw;
        r.dyx = s_gwx * rstd;
        r.dyw = r.dy * A(w[sg.aff]);
        r.dywx = r.dyx * A(w[sg.aff]);
      }
      part[size_t(i)] = r;
    }
  });
  return part;
}

// The input gradient of a norm that normalises with batch statistics:
//   dx = rstd * (dy·w - mean(dy·w) - xhat * mean(dy·w·xhat))   (means over the statistics group)
template <class T, bool PerElem>
void norm_input_grad(const NormLayout& l, const NormStats<T>& st, const SegSums<acc_t<T>>* part,
                     const T* x, const T* g, const T* w, T* dx) {
  using A = acc_t<T>;
  A* m_dyw = thread_scratch<NormScratch, A>(2, size_t(2 * l.groups));
  A* m_dywx = m_dyw + l.groups;
  for (int64_t gr = 0; gr < l.groups; ++gr) {
    A a = 0, b = 0;
    for (int64_t p = 0; p < l.parts; ++p) {
      a += part[size_t(gr * l.parts + p)].dyw;
      b += part[size_t(gr * l.parts + p)].dywx;
    }
    m_dyw[size_t(gr)] = l.count > 0 ? a / A(l.count) : A(0);
    m_dywx[size_t(gr)] = l.count > 0 ? b / A(l.count) : A(0);
  }
  parallel_for(0, l.size(), seg_grain(l), [&](int64_t s0, int64_t s1) {
    for (int64_t i = s0; i < s1; ++i) {
      const NormSeg sg = l.seg(i);
      const size_t gr = size_t(sg.group);
      const T mean = T(st.mean[gr]), rstd = T(st.rstd[gr]);
      const T ma = T(m_dyw[gr]), mb = T(m_dywx[gr]);
      const T* xs = x + sg.off;
      const T* gs = g + sg.off;
      T* ds = dx + sg.off;
      if constexpr (PerElem) {
        const T* ws = w + sg.aff;
        for (int64_t k = 0; k < sg.len; ++k) {
          const T xh = (xs[k] - mean) * rstd;
          ds[k] = rstd * (gs[k] * ws[k] - ma - xh * mb);
        }
      } else {
        const T wc = w[sg.aff];
        for (int64_t k = 0; k < sg.len; ++k) {
          const T xh = (xs[k] - mean) * rstd;
          ds[k] = rstd * (gs[k] * wc - ma - xh * mb);
        }
      }
    }
  });
}

// Weight and bias gradients of a per-channel affine: the segments of each channel summed in a fixed order
// (channel-major over the layout's segment list).
template <class T>
void per_channel_param_grads(const NormLayout& l, const SegSums<acc_t<T>>* part, int64_t C, T* dw,
                             T* db) {
  using A = acc_t<T>;
  std::vector<A> sw(size_t(C), A(0)), sb(size_t(C), A(0));
  for (int64_t i = 0; i < l.size(); ++i) {
    const size_t aff = size_t(l.seg(i).aff);
    sw[aff] += part[size_t(i)].dyx;
    sb[aff] += part[size_t(i)].dy;
  }
  for (int64_t c = 0; c < C; ++c) {
    if (dw) dw[c] = T(sw[size_t(c)]);
    if (db) db[c] = T(sb[size_t(c)]);
  }
}

// Weight and bias gradients of layer norm's per-element affine: dw[k] = Σ_r dy[r,k]·xhat[r,k], db[k] = Σ_r dy[r,k].
// Blocks of rows (at most kMaxRowBlocks, sizes from R and K only) keep partial sums over all K, combined in block
// order afterwards.
constexpr int64_t kMaxRowBlocks = 64;
template <class T>
void per_elem_param_grads(const NormStats<T>& st, int64_t R, int64_t K, const T* x, const T* g, T* dw, T* db) {
  using A = acc_t<T>;
  if (K == 0) return;
  const int64_t rows = std::max<int64_t>({int64_t(1), (R + kMaxRowBlocks - 1) / kMaxRowBlocks, 32768 / K});
  const int64_t nb = num_blocks(0, R, rows);
  A* pw = thread_scratch<NormScratch, A>(3, size_t(2 * nb * K));  // per-call heap blocks fault again: scratch
  A* pb = pw + nb * K;
  std::fill(pw, pw + 2 * nb * K, A(0));
  parallel_for(0, R, rows, [&](int64_t r0, int64_t r1) {
    const int64_t blk = r0 / rows;
    A* sw = pw + blk * K;
    A* sb = pb + blk * K;
    for (int64_t r = r0; r < r1; ++r) {
      const A mean = st.mean[size_t(r)], rstd = st.rstd[size_t(r)];
      const T* xr = x + r * K;
      const T* gr = g + r * K;
      for (int64_t k = 0; k < K; ++k) {
        sw[k] += A(gr[k]) * (A(xr[k]) - mean) * rstd;
        sb[k] += A(gr[k]);
      }
    }
  });
  parallel_for(0, K, 4096, [&](int64_t k0, int64_t k1) {
    for (int64_t k = k0; k < k1; ++k) {
      A w = 0, b = 0;
      for (int64_t blk = 0; blk < nb; ++blk) {
        w += pw[size_t(blk * K + k)];
        b += pb[size_t(blk * K + k)];
      }
      if (dw) dw[k] = T(w);
      if (db) db[k] = T(b);
    }
  });
}

// A contiguous copy of an optional affine vector, or `fill` repeated n times when it is absent.
template <class T>
std::shared_ptr<std::vector<T>> affine_or(const Tensor<T>& t, int64_t n, T fill) {
  auto v = std::make_shared<std::vector<T>>(size_t(n), fill);
  if (t.defined()) {
    Tensor<T> c = t.detached_contiguous();
    std::copy(c.data(), c.data() + n, v->begin());
  }
  return v;
}

// The row norms (instance, layer, group): statistics per row of R rows × (Cg·S) elements.
template <class T>
Tensor<T> row_norm(const char* op, const Tensor<T>& input, int64_t R, int64_t G, int64_t Cg, int64_t S, bool per_elem,
                   const Tensor<T>& weight, const Tensor<T>& bias, double eps) {
  const Tensor<T> x = input.detached_contiguous();
  const int64_t naff = per_elem ? Cg * S : G * Cg;
  auto layout = std::make_shared<NormLayout>(row_layout(R, G, Cg, S, per_elem));
  auto st = std::make_shared<NormStats<T>>(norm_stats(*layout, x.data(), eps));
  auto w = affine_or(weight, naff, T(1));
  auto b = affine_or(bias, naff, T(0));
  Tensor<T> out = Tensor<T>::empty(input.shape());
  if (per_elem)
    norm_apply<T, true>(*layout, *st, x.data(), w->data(), b->data(), out.data());
  else
    norm_apply<T, false>(*layout, *st, x.data(), w->data(), b->data(), out.data());
  if (autograd::should_record<T>({&input, &weight, &bias})) {
    Tensor<T> xs = x.detach();
    const Shape xshape = input.shape();
    const Shape wshape = weight.defined() ? weight.shape() : Shape{};
    const Shape bshape = bias.defined() ? bias.shape() : Shape{};
    autograd::record<T>(out, op, {input, weight, bias},
                        [=](const Tensor<T>& g_in, const std::vector<bool>& need) {
                          const Tensor<T> g = g_in.detached_contiguous();
                          std::vector<Tensor<T>> grads(3);
                          const SegSums<acc_t<T>>* part =
                              per_elem ? norm_seg_sums<T, true>(*layout, *st, xs.data(), g.data(), w->data())
                                       : norm_seg_sums<T, false>(*layout, *st, xs.data(), g.data(), w->data());
                          if (need[0]) {
                            grads[0] = Tensor<T>::empty(xshape);
                            if (per_elem)
                              norm_input_grad<T, true>(*layout, *st, part, xs.data(), g.data(), w->data(),
                                                       grads[0].data());
                            else
                              norm_input_grad<T, false>(*layout, *st, part, xs.data(), g.data(), w->data(),
                                                        grads[0].data());
                          }
                          const bool nw = need.size() > 1 && need[1], nb = need.size() > 2 && need[2];
                          if (nw || nb) {
                            Tensor<T> dw = nw ? Tensor<T>::empty(wshape) : Tensor<T>();
                            Tensor<T> db = nb ? Tensor<T>::empty(bshape) : Tensor<T>();
                            if (per_elem)
                              per_elem_param_grads<T>(*st, R, Cg * S, xs.data(), g.data(), nw ? dw.data() : nullptr,
                                                      nb ? db.data() : nullptr);
                            else
                              per_channel_param_grads<T>(*layout, part, naff, nw ? dw.data() : nullptr,
                                                         nb ? db.data() : nullptr);
                            grads[1] = dw;
                            grads[2] = db;
                          }
                          return grads;
                        });
    autograd::save_versions(out, {xs});  // weight and bias were copied (affine_or): only x can change under it
  }
  return out;
}

inline int64_t spatial_of(const Shape& s) {
  int64_t n = 1;
  for (size_t i = 2; i < s.size(); ++i) n *= s[i];
  return n;
}

template <class T>
void check_channel_vector(const char* op, const char* what, const Tensor<T>& t, const Shape& input, int64_t C) {
  if (!t.defined()) return;
  if (t.dim() != 1 || t.size(0) != C)
    fail(op, what, " of shape ", t.shape(), " does not match the ", C, " channels of input ", input);
}

}  // namespace detail

// Batch normalisation over N×C×* (statistics per channel over N and the spatial dims). Training: batch statistics;
// running_mean/running_var (either may be undefined) are updated IN PLACE as
//   running = (1 - momentum) * running + momentum * stat   with the unbiased variance for running_var.
// Eval: the running statistics normalise. Differentiable with respect to input, weight and bias.
template <class T>
Tensor<T> batch_norm(const Tensor<T>& input, const Tensor<T>& running_mean, const Tensor<T>& running_var,
                     const Tensor<T>& weight = {}, const Tensor<T>& bias = {}, bool training = false,
                     type_identity_t<T> momentum = T(0.1), type_identity_t<T> eps = T(1e-5)) {
  GATEDRCCB_PROFILE("batch_norm");
  using A = detail::acc_t<T>;
  const char* op = "batch_norm";
  const Shape& sh = input.shape();
  if (input.dim() < 2) fail(op, "input of shape ", sh, " needs at least 2 dims (N×C×...)");
  const int64_t N = sh[0], C = sh[1], S = detail::spatial_of(sh);
  detail::check_channel_vector(op, "weight", weight, sh, C);
  detail::check_channel_vector(op, "bias", bias, sh, C);
  detail::check_channel_vector(op, "running_mean", running_mean, sh, C);
  detail::check_channel_vector(op, "running_var", running_var, sh, C);
  for (const Tensor<T>* r : {&running_mean, &running_var})
    if (r->defined() && training && !r->is_contiguous())
      fail(op, "running statistics of shape ", r->shape(), " must be contiguous to be updated in place");
  if (training && N * S <= 1)
    fail(op, "expected more than 1 value per channel when training, got input size ", sh);
  if (!training && (!running_mean.defined() || !running_var.defined()))
    fail(op, "running_mean and running_var must be defined in evaluation mode (input ", sh, ")");

  const Tensor<T> x = input.detached_contiguous();
  auto layout = std::make_shared<detail::NormLayout>(detail::batch_layout(N, C, S));
  auto st = std::make_shared<detail::NormStats<T>>();
  if (training) {
    *st = detail::norm_stats(*layout, x.data(), double(eps));
    const A m = A(momentum), cnt = A(N * S);
    if (running_mean.defined()) {
      T* rm = running_mean.strided_data();
      for (int64_t c = 0; c < C; ++c) rm[c] = T(m * st->mean[size_t(c)] + (A(1) - m) * A(rm[c]));
      running_mean.bump_version();
    }
    if (running_var.defined()) {
      T* rv = running_var.strided_data();
      for (int64_t c = 0; c < C; ++c)
        rv[c] = T(m * (st->m2[size_t(c)] / (cnt - A(1))) + (A(1) - m) * A(rv[c]));
      running_var.bump_version();
    }
  } else {
    const Tensor<T> rm = running_mean.detached_contiguous(), rv = running_var.detached_contiguous();
    st->mean.resize(size_t(C));
    st->var.resize(size_t(C));
    st->rstd.resize(size_t(C));
    for (int64_t c = 0; c < C; ++c) {
      st->mean[size_t(c)] = A(rm.data()[c]);
      st->var[size_t(c)] = A(rv.data()[c]);
      st->rstd[size_t(c)] = A(1) / std::sqrt(A(rv.data()[c]) + A(eps));
    }
  }
  auto w = detail::affine_or(weight, C, T(1));
  auto b = detail::affine_or(bias, C, T(0));
  Tensor<T> out = Tensor<T>::empty(sh);
  detail::norm_apply<T, false>(*layout, *st, x.data(), w->data(), b->data(), out.data());

  if (autograd::should_record<T>({&input, &weight, &bias})) {
    Tensor<T> xs = x.detach();
    autograd::record<T>(out, op, {input, weight, bias}, [=](const Tensor<T>& g_in, const std::vector<bool>& need) {
      const Tensor<T> g = g_in.detached_contiguous();
      std::vector<Tensor<T>> grads(3);
      auto part = detail::norm_seg_sums<T, false>(*layout, *st, xs.data(), g.data(), w->data());
      if (need[0]) {
        grads[0] = Tensor<T>::empty(sh);
        if (training) {
          detail::norm_input_grad<T, false>(*layout, *st, part, xs.data(), g.data(), w->data(), grads[0].data());
        } else {
          // Eval: the statistics are constants, dx = dy * w * rstd.
          T* d = grads[0].data();
          const T* gp = g.data();
          parallel_for(0, layout->size(), detail::seg_grain(*layout), [&](int64_t s0, int64_t s1) {
            for (int64_t i = s0; i < s1; ++i) {
              const detail::NormSeg sg = layout->seg(i);
              const T k = T(st->rstd[size_t(sg.group)]) * (*w)[size_t(sg.aff)];
              for (int64_t e = 0; e < sg.len; ++e) d[sg.off + e] = gp[sg.off + e] * k;
            }
          });
        }
      }
      if (need[1] || need[2]) {
        Tensor<T> dw = need[1] ? Tensor<T>::empty({C}) : Tensor<T>();
        Tensor<T> db = need[2] ? Tensor<T>::empty({C}) : Tensor<T>();
        detail::per_channel_param_grads<T>(*layout, part, C, need[1] ? dw.data() : nullptr,
                                           need[2] ? db.data() : nullptr);
        grads[1] = dw;
        grads[2] = db;
      }
      return grads;
    });
    autograd::save_versions(out, {xs});  // weight, bias and the running statistics were copied
  }
  return out;
}

// Instance normalisation over N×C×* without affine parameters or running statistics (the networks' form;
// deviation from PyTorch's argument list): each (n, c) plane is normalised by its own mean and variance.
template <class T>
Tensor<T> instance_norm(const Tensor<T>& input, type_identity_t<T> eps = T(1e-5)) {
  GATEDRCCB_PROFILE("instance_norm");
  const char* op = "instance_norm";
  const Shape& sh = input.shape();
  if (input.dim() < 3) fail(op, "input of shape ", sh, " needs at least 3 dims (N×C×spatial)");
  const int64_t S = detail::spatial_of(sh);
  if (S <= 1) fail(op, "expected more than 1 spatial element when training, got input size ", sh);
  return detail::row_norm<T>(op, input, sh[0] * sh[1], sh[1], 1, S, false, Tensor<T>(), Tensor<T>(), double(eps));
}

// Layer normalisation over the trailing dims given by normalized_shape; weight and bias (optional) have that shape.
template <class T>
Tensor<T> layer_norm(const Tensor<T>& input, Shape normalized_shape, const Tensor<T>& weight = {},
                     const Tensor<T>& bias = {}, type_identity_t<T> eps = T(1e-5)) {
  GATEDRCCB_PROFILE("layer_norm");
  const char* op = "layer_norm";
  const Shape& sh = input.shape();
  const size_t k = normalized_shape.size();
  if (k == 0) fail(op, "normalized_shape is empty (input ", sh, ")");
  bool match = k <= sh.size();
  for (size_t i = 0; match && i < k; ++i) match = sh[sh.size() - k + i] == normalized_shape[i];
  if (!match) fail(op, "normalized_shape ", normalized_shape, " does not match the trailing dims of input ", sh);
  for (const Tensor<T>* p : {&weight, &bias})
    if (p->defined() && p->shape() != normalized_shape)
      fail(op, p == &weight ? "weight" : "bias", " of shape ", p->shape(), " does not match normalized_shape ",
           normalized_shape, " (input ", sh, ")");
  const int64_t K = shape_numel(normalized_shape);
  const int64_t R = K == 0 ? 0 : input.numel() / K;
  return detail::row_norm<T>(op, input, R, 1, K, 1, true, weight, bias, double(eps));
}

// Group normalisation over N×C×*: the C channels are split into num_groups groups, each normalised over its
// channels and the spatial dims; weight and bias (optional) are per channel.
template <class T>
Tensor<T> group_norm(const Tensor<T>& input, int64_t num_groups, const Tensor<T>& weight = {},
                     const Tensor<T>& bias = {}, type_identity_t<T> eps = T(1e-5)) {
  GATEDRCCB_PROFILE("group_norm");
  const char* op = "group_norm";
  const Shape& sh = input.shape();
  if (input.dim() < 2) fail(op, "input of shape ", sh, " needs at least 2 dims (N×C×...)");
  const int64_t N = sh[0], C = sh[1];
  if (num_groups <= 0 || C % num_groups != 0)
    fail(op, "expected the ", C, " channels of input ", sh, " to be divisible by num_groups=", num_groups);
  detail::check_channel_vector(op, "weight", weight, sh, C);
  detail::check_channel_vector(op, "bias", bias, sh, C);
  const int64_t S = detail::spatial_of(sh);
  return detail::row_norm<T>(op, input, N * num_groups, num_groups, C / num_groups, S, false, weight, bias,
                             double(eps));
}

}  // namespace gatedrccb

// The specialisations the compiled component instantiates once (core/instances.hpp).
#define GATEDRCCB_NORM_INSTANCES(X, T) \
  X Tensor<T> batch_norm<T>(const Tensor<T>&, const Tensor<T>&, const Tensor<T>&, const Tensor<T>&,              \
                             const Tensor<T>&, bool, T, T);                                                     \
  X Tensor<T> instance_norm<T>(const Tensor<T>&, T);                                                           \
  X Tensor<T> layer_norm<T>(const Tensor<T>&, Shape, const Tensor<T>&, const Tensor<T>&, T);                  \
  X Tensor<T> group_norm<T>(const Tensor<T>&, int64_t, const Tensor<T>&, const Tensor<T>&, T);
namespace gatedrccb {
GATEDRCCB_EXTERN_INSTANCES(GATEDRCCB_NORM_INSTANCES)
}  // namespace gatedrccb
