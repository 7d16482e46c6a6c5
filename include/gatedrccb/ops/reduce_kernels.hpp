#pragma once
// A faster reduce_dims for contiguous inputs (no autograd here). Same contract as detail::reduce_dims in
// kernels.hpp (keepdim-shaped result, acc = step(acc, x) per element, out = finish(acc, count)) plus a `combine`
// of two partial accumulators. The dims are first collapsed into alternating kept/reduced groups; then
//   - last group kept (e.g. sum over dim 0 of N×F, a bias gradient): the reduced rows are accumulated into a
//     block of output columns at a time, walking memory in order (reduce_dims walks each column with a stride);
//   - last group reduced (e.g. sum over the last dim, mean over H×W): each output's contiguous runs are
//     accumulated in 8 interleaved lanes (vectorisable), combined in a fixed order at the end.
// Every output's order of operations depends only on the shape, so results are identical for any thread count.
// Non-contiguous inputs fall back to reduce_dims.
#include <vector>

#include "kernels.hpp"

namespace gatedrccb {
namespace detail {

template <class T, class Acc, class Step, class Combine, class Finish>
Tensor<T> reduce_dims_fast(const Tensor<T>& x, const std::vector<bool>& reduce, Acc init, Step step, Combine combine,
                           Finish finish) {
  const Shape& sh = x.shape();
  const int64_t nd = int64_t(sh.size());
  if (!x.is_contiguous() || x.numel() == 0) return reduce_dims(x, reduce, init, step, finish);
  // Collapse into groups of adjacent dims of one kind (size-1 dims dropped).
  Shape gsize;
  std::vector<bool> gred;
  for (int64_t d = 0; d < nd; ++d) {
    if (sh[size_t(d)] == 1) continue;
    const bool r = reduce[size_t(d)];
    if (!gsize.empty() && gred.back() == r)
      gsize.back() *= sh[size_t(d)];
    else {
      gsize.push_back(sh[size_t(d)]);
      gred.push_back(r);
    }
  }
  int64_t nred = 1;
  bool any_red = false;
  for (size_t g = 0; g < gsize.size(); ++g)
    if (gred[g]) {
      nred *= gsize[g];
      any_red = true;
    }
  if (!any_red) return reduce_dims(x, reduce, init, step, finish);
  const int64_t ng = int64_t(gsize.size());
  Shape gstride(size_t(ng), 1);
  for (int64_t g = ng - 2; g >= 0; --g) gstride[size_t(g)] = gstride[size_t(g + 1)] * gsize[size_t(g + 1)];

  Shape out_shape = sh;
  for (int64_t d = 0; d < nd; ++d)
    if (reduce[size_t(d)]) out_shape[size_t(d)] = 1;
  Tensor<T> out = Tensor<T>::empty(out_shape);
  T* o = out.data();
  const T* p = x.data();
  const bool last_kept = !gred.back();
  const int64_t inner = last_kept ? gsize.back() : 1;  // kept columns after the last reduced group
  const int64_t run = last_kept ? 1 : gsize.back();    // contiguous reduced run (case B)
  // Outer kept groups (all kept groups except a trailing one) and the reduced groups walked by the odometer
  // (in case B all but the trailing run).
  Shape ksz, kst, rsz, rst;
  for (int64_t g = 0; g < ng; ++g) {
    if (last_kept && g == ng - 1) continue;
    if (!last_kept && g == ng - 1) continue;
    if (gred[size_t(g)]) {
      rsz.push_back(gsize[size_t(g)]);
      rst.push_back(gstride[size_t(g)]);
    } else {
      ksz.push_back(gsize[size_t(g)]);
      kst.push_back(gstride[size_t(g)]);
    }
  }
  const int64_t nouter = shape_numel(ksz), nodo = shape_numel(rsz);
  auto outer_offset = [&](int64_t j) {
    int64_t off = 0;
    for (int64_t d = int64_t(ksz.size()) - 1; d >= 0; --d) {
      off += (j % ksz[size_t(d)]) * kst[size_t(d)];
      j /= ksz[size_t(d)];
    }
    return off;
  };
  // Visits the odometer's reduced offsets in row-major order.
  auto for_each_reduced = [&](auto&& f) {
    std::vector<int64_t> idx(rsz.size(), 0);
    int64_t off = 0;
    for (int64_t r = 0; r < nodo; ++r) {
      f(off);
      for (int64_t d = int64_t(rsz.size()) - 1; d >= 0; --d) {
        if (++idx[size_t(d)] < rsz[size_t(d)]) {
          off += rst[size_t(d)];
          break;
        }
        off -= (rsz[size_t(d)] - 1) * rst[size_t(d)];
        idx[size_t(d)] = 0;
      }
    }
  };
  if (last_kept) {
    constexpr int64_t kCols = 4096;  // 32 KiB of double accumulators stay in L1
    const int64_t ncb = (inner + kCols - 1) / kCols;
    parallel_for(0, nouter * ncb, grain_for(nred * std::min(inner, kCols)), [&](int64_t t0, int64_t t1) {
      std::vector<Acc> acc(size_t(std::min(inner, kCols)));
      for (int64_t t = t0; t < t1; ++t) {
        const int64_t j = t / ncb, c0 = (t % ncb) * kCols, nc = std::min(kCols, inner - c0);
        const T* base = p + outer_offset(j) + c0;
        std::fill(acc.begin(), acc.begin() + nc, init);
        Acc* a = acc.data();
        for_each_reduced([&](int64_t off) {
          const T* q = base + off;
          for (int64_t c = 0; c < nc; ++c) a[c] = step(a[c], q[c]);
        });
        for (int64_t c = 0; c < nc; ++c) o[j * inner + c0 + c] = finish(a[c], nred);
      }
    });
  } else {
    parallel_for(0, nouter, grain_for(nred), [&](int64_t j0, int64_t j1) {
      for (int64_t j = j0; j < j1; ++j) {
        const T* base = p + outer_offset(j);
        Acc lane[8] = {init, init, init, init, init, init, init, init};
        for_each_reduced([&](int64_t off) {
          const T* q = base + off;
          int64_t i = 0;
          for (; i + 8 <= run; i += 8)
            for (int k = 0; k < 8; ++k) lane[k] = step(lane[k], q[i + k]);
          for (int k = 0; i < run; ++i, ++k) lane[k] = step(lane[k], q[i]);
        });
        const Acc s = combine(combine(combine(lane[0], lane[1]), combine(lane[2], lane[3])),
                              combine(combine(lane[4], lane[5]), combine(lane[6], lane[7])));
        o[j] = finish(s, nred);
      }
    });
  }
  return out;
}

}  // namespace detail
}  // namespace gatedrccb
