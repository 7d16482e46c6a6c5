#pragma once
// matmul (torch.matmul semantics) and linear (torch.nn.functional.linear), forward and backward through the
// deterministic detail::gemm.
//
// matmul(a, b):
//   1-D · 1-D            -> 0-dim dot product
//   a 1-D (k)            -> treated as 1×k, the 1 removed from the result
//   b 1-D (k)            -> treated as k×1, the 1 removed from the result
//   a ...×m×k, b ...×k×n -> ...×m×n, the batch dims (all but the last two) broadcast like NumPy
// Transposed or otherwise strided views are read in place when their last two dims are a row-major matrix or its
// transpose (one unit stride); anything else is copied first.
// linear(x, weight, bias): x ...×in, weight out×in, bias out (optional) -> ...×out  (y = x Wᵀ + b).
#include <vector>

#include "../core/instances.hpp"
#include "gemm.hpp"
#include "kernels.hpp"

namespace gatedrccb {
namespace detail {

// How a rows×cols view with strides (s_r, s_c) is passed to gemm: as a row-major matrix (trans = false, leading
// dim ld = s_r) or as the transpose of one (trans = true, ld = s_c). ok = false: neither; copy it first.
struct MatLayout {
  bool ok = false, trans = false;
  int64_t ld = 0;
};
inline MatLayout mat_layout(int64_t rows, int64_t cols, int64_t s_r, int64_t s_c) {
  if (cols == 1 || s_c == 1) {
    const int64_t ld = rows == 1 ? cols : s_r;
    if (ld >= 1) return {true, false, ld};
  }
  if (rows == 1 || s_r == 1) {
    const int64_t ld = cols == 1 ? rows : s_c;
    if (ld >= 1) return {true, true, ld};
  }
  return {};
}

// A rows×cols matrix ready for gemm: its pointer and layout; `hold` keeps a copy alive when one was needed.
template <class T>
struct GemmOperand {
  const T* p = nullptr;
  MatLayout lay;
  Tensor<T> hold;
};

// The last two dims of x as a gemm operand; `batch_strides` receive x's strides of its leading dims.
template <class T>
GemmOperand<T> gemm_operand(Tensor<T>& x) {
  const int64_t d = x.dim();
  const int64_t rows = x.shape()[size_t(d - 2)], cols = x.shape()[size_t(d - 1)];
  GemmOperand<T> op;
  op.lay = mat_layout(rows, cols, x.strides()[size_t(d - 2)], x.strides()[size_t(d - 1)]);
  if (!op.lay.ok) {
    x = x.detached_contiguous();
    op.lay = {true, false, cols};
  }
  op.p = x.strided_data();
  op.hold = x;
  return op;
}

// a_p: ...×m×k, b_p: ...×k×n (both at least 2-D; batch dims broadcast to `batch`). No autograd.
template <class T>
Tensor<T> matmul_nd(Tensor<T> a_p, Tensor<T> b_p, const Shape& batch) {
  const int64_t da = a_p.dim(), db = b_p.dim();
  const int64_t m = a_p.shape()[size_t(da - 2)], k = a_p.shape()[size_t(da - 1)], n = b_p.shape()[size_t(db - 1)];
  Shape out_shape = batch;
  out_shape.push_back(m);
  out_shape.push_back(n);
  Tensor<T> out = Tensor<T>::empty(out_shape);
  if (out.numel() == 0) return out;
  T* o = out.data();
  const int64_t nbatch = shape_numel(batch);
  // b a plain matrix and a contiguous: the batch folds into the rows, one (nbatch·m)×k · k×n product.
  if (db == 2 && a_p.is_contiguous()) {
    GemmOperand<T> B = gemm_operand(b_p);
    gemm(false, B.lay.trans, nbatch * m, n, k, T(1), a_p.data(), k, B.p, B.lay.ld, T(0), o, n);
    return out;
  }
  GemmOperand<T> A = gemm_operand(a_p), B = gemm_operand(b_p);
  // Strides of a and b along the output's batch dims (0 where broadcast).
  const int64_t nbd = int64_t(batch.size());
  Shape sa(size_t(nbd), 0), sb(size_t(nbd), 0);
  for (int64_t i = 0; i < nbd; ++i) {
    const int64_t ia = i - (nbd - (da - 2)), ib = i - (nbd - (db - 2));
    if (ia >= 0 && a_p.shape()[size_t(ia)] != 1) sa[size_t(i)] = a_p.strides()[size_t(ia)];
    if (ib >= 0 && b_p.shape()[size_t(ib)] != 1) sb[size_t(i)] = b_p.strides()[size_t(ib)];
  }
  auto one = [&](int64_t bi, bool serial) {
    int64_t oa = 0, ob = 0, rem = bi;
    for (int64_t i = nbd - 1; i >= 0; --i) {
      const int64_t idx = rem % batch[size_t(i)];
      rem /= batch[size_t(i)];
      oa += idx * sa[size_t(i)];
      ob += idx * sb[size_t(i)];
    }
    auto f = serial ? &gemm_serial<T> : &gemm<T>;
    f(A.lay.trans, B.lay.trans, m, n, k, T(1), A.p + oa, A.lay.ld, B.p + ob, B.lay.ld, T(0), o + bi * m * n, n);
  };
  const int64_t macs = m * n * std::max<int64_t>(k, 1);
  if (nbatch == 1 || macs > kGemmSerialMacs) {
    // Large products: one after the other, each tiled over the threads.
    for (int64_t bi = 0; bi < nbatch; ++bi) one(bi, false);
  } else {
    // Many small products: blocks of whole products, each serial (gemm_serial is bitwise equal to gemm).
    parallel_for(0, nbatch, std::max<int64_t>(1, kGemmSerialMacs / macs), [&](int64_t b0, int64_t b1) {
      for (int64_t bi = b0; bi < b1; ++bi) one(bi, true);
    });
  }
  return out;
}

// The last two dims swapped (a view).
template <class T>
Tensor<T> swap_last2(const Tensor<T>& x) {
  Shape sh = x.shape(), st = x.strides();
  const size_t d = sh.size();
  std::swap(sh[d - 1], sh[d - 2]);
  std::swap(st[d - 1], st[d - 2]);
  return Tensor<T>::make_view(x, sh, st, x.offset());
}

// x with a size-1 dim inserted at `dim` (a view).
template <class T>
Tensor<T> insert_unit_dim(const Tensor<T>& x, size_t dim) {
  Shape sh = x.shape(), st = x.strides();
  const int64_t s = dim < st.size() ? st[dim] * sh[dim] : 1;
  sh.insert(sh.begin() + int64_t(dim), 1);
  st.insert(st.begin() + int64_t(dim), s);
  return Tensor<T>::make_view(x, sh, st, x.offset());
}

// A contiguous tensor seen with another shape of the same numel (a view).
template <class T>
Tensor<T> view_as_shape(const Tensor<T>& x, const Shape& shape) {
  Tensor<T> c = x.is_contiguous() ? x : x.detached_contiguous();
  return Tensor<T>::make_view(c, shape, contiguous_strides(shape), c.offset());
}

}  // namespace detail

template <class T>
Tensor<T> matmul(const Tensor<T>& a, const Tensor<T>& b) {
  GATEDRCCB_PROFILE("matmul");
  const int64_t da = a.dim(), db = b.dim();
  if (da == 0 || db == 0) fail("matmul", a.shape(), " and ", b.shape(), ": both arguments need at least 1 dim");
  const int64_t ka = a.shape()[size_t(da - 1)];
  const int64_t kb = db == 1 ? b.shape()[0] : b.shape()[size_t(db - 2)];
  if (ka != kb) fail("matmul", a.shape(), " and ", b.shape(), ": inner sizes ", ka, " and ", kb, " differ");
  // Promote 1-D operands to matrices: a (k) -> 1×k, b (k) -> k×1.
  Tensor<T> a_p = da == 1 ? detail::insert_unit_dim(a.detach(), 0) : a.detach();
  Tensor<T> b_p = db == 1 ? detail::insert_unit_dim(b.detach(), 1) : b.detach();
  const Shape ba(a_p.shape().begin(), a_p.shape().end() - 2), bb(b_p.shape().begin(), b_p.shape().end() - 2);
  const size_t nb = std::max(ba.size(), bb.size());
  Shape batch(nb);
  for (size_t i = 0; i < nb; ++i) {
    const int64_t x = i < nb - ba.size() ? 1 : ba[i - (nb - ba.size())];
    const int64_t y = i < nb - bb.size() ? 1 : bb[i - (nb - bb.size())];
    if (x != y && x != 1 && y != 1)
      fail("matmul", a.shape(), " and ", b.shape(), ": batch dims ", ba, " and ", bb, " do not broadcast");
    batch[i] = x == 1 ? y : x;
  }
  Tensor<T> out_p = detail::matmul_nd(a_p, b_p, batch);
  // Drop the promoted unit dims.
  Shape out_shape = batch;
  if (da > 1) out_shape.push_back(a_p.shape()[size_t(a_p.dim() - 2)]);
  if (db > 1) out_shape.push_back(b_p.shape()[size_t(b_p.dim() - 1)]);
  Tensor<T> out = Tensor<T>::make_view(out_p, out_shape, contiguous_strides(out_shape), out_p.offset());
  if (autograd::should_record<T>({&a, &b})) {
    Tensor<T> sa = b.requires_grad() ? a_p : Tensor<T>();
    Tensor<T> sb = a.requires_grad() ? b_p : Tensor<T>();
    const Shape sha = a.shape(), shb = b.shape(), shap = a_p.shape(), shbp = b_p.shape(), shp = out_p.shape();
    autograd::record<T>(out, "matmul", {a, b}, [=](const Tensor<T>& g, const std::vector<bool>& need) {
      const Tensor<T> gp = detail::view_as_shape(g, shp);  // batch×m×n
      Tensor<T> ga, gb;
      if (need[0]) {
        // dA = dC · Bᵀ, summed over the batch dims A was broadcast along.
        Tensor<T> full = detail::matmul_nd(gp, detail::swap_last2(sb), batch);
        ga = detail::view_as_shape(detail::sum_to_shape(full, shap), sha);
      }
      if (need[1]) {
        // dB = Aᵀ · dC, summed likewise. A plain matrix B times a batched A: one product with the batch folded
        // into the reduction dim (k × batch·m · batch·m × n), no batch×k×n temporary.
        Tensor<T> red;
        if (shbp.size() == 2 && shap.size() > 2) {
          const int64_t k = shbp[0], n = shbp[1], rows = gp.numel() / std::max<int64_t>(n, 1);
          const Tensor<T> ac = detail::view_as_shape(sa, Shape{shape_numel(shap) / std::max<int64_t>(k, 1), k});
          red = Tensor<T>::empty({k, n});
          detail::gemm(true, false, k, n, rows, T(1), ac.strided_data(), k, gp.strided_data(), n, T(0),
                       red.data(), n);
        } else {
          red = detail::sum_to_shape(detail::matmul_nd(detail::swap_last2(sa), gp, batch), shbp);
        }
        gb = detail::view_as_shape(red, shb);
      }
      return std::vector<Tensor<T>>{ga, gb};
    });
    autograd::save_versions(out, {sa, sb});
  }
  return out;
}

// y = x Wᵀ + b: x ...×in, weight out×in, bias out (undefined: none) -> ...×out.
template <class T>
Tensor<T> linear(const Tensor<T>& x, const Tensor<T>& weight, const Tensor<T>& bias = {}) {
  GATEDRCCB_PROFILE("linear");
  if (!weight.defined() || weight.dim() != 2)
    fail("linear", "weight ", weight.defined() ? weight.shape() : Shape{}, " must be 2-D (out×in)");
  if (x.dim() == 0) fail("linear", "input ", x.shape(), " needs at least 1 dim");
  const int64_t out_f = weight.shape()[0], in_f = weight.shape()[1];
  const int64_t xin = x.shape()[size_t(x.dim() - 1)];
  if (xin != in_f)
    fail("linear", "input ", x.shape(), " and weight ", weight.shape(), ": in-features ", xin, " and ", in_f,
         " differ");
  if (bias.defined() && !(bias.dim() == 1 && bias.shape()[0] == out_f))
    fail("linear", "bias ", bias.shape(), " does not match weight ", weight.shape(), " (expected [", out_f, "])");
  Shape out_shape = x.shape();
  out_shape.back() = out_f;
  Tensor<T> out = Tensor<T>::empty(out_shape);
  const int64_t nrows = shape_numel(Shape(x.shape().begin(), x.shape().end() - 1));  // all leading dims as rows
  const Tensor<T> xc = x.detached_contiguous();
  Tensor<T> w = weight.detach();
  const detail::GemmOperand<T> W = detail::gemm_operand(w);  // out×in: op(B) = Wᵀ flips its layout
  T* o = out.data();
  T beta = T(0);
  if (bias.defined() && out.numel() > 0) {
    const Tensor<T> bc = bias.detached_contiguous();
    const T* pb = bc.data();
    parallel_for(0, nrows, grain_for(out_f), [&](int64_t r0, int64_t r1) {
      for (int64_t r = r0; r < r1; ++r)
        for (int64_t j = 0; j < out_f; ++j) o[r * out_f + j] = pb[j];
    });
    beta = T(1);
  }
  detail::gemm(false, !W.lay.trans, nrows, out_f, in_f, T(1), xc.strided_data(), in_f, W.p, W.lay.ld, beta, o,
               out_f);
  if (autograd::should_record<T>({&x, &weight, &bias})) {
    Tensor<T> sx = weight.requires_grad() ? xc : Tensor<T>();
    Tensor<T> sw = x.requires_grad() ? w : Tensor<T>();
    const Shape shx = x.shape();
    autograd::record<T>(out, "linear", {x, weight, bias},
                        [sx, sw, shx, nrows, in_f, out_f](const Tensor<T>& g, const std::vector<bool>& need) {
                          const Tensor<T> gc = g.detached_contiguous();  // nrows×out
                          Tensor<T> gx, gw, gbias;
                          if (need[0]) {
                            // dx = dY · W (nrows×out · out×in)
                            Tensor<T> wv = sw;
                            const detail::GemmOperand<T> W = detail::gemm_operand(wv);
                            gx = Tensor<T>::empty(shx);
                            detail::gemm(false, W.lay.trans, nrows, in_f, out_f, T(1), gc.strided_data(), out_f, W.p,
                                         W.lay.ld, T(0), gx.data(), in_f);
                          }
                          if (need[1]) {
                            // dW = dYᵀ · x (out×nrows · nrows×in)
                            gw = Tensor<T>::empty({out_f, in_f});
                            detail::gemm(true, false, out_f, in_f, nrows, T(1), gc.strided_data(), out_f,
                                         sx.strided_data(), in_f, T(0), gw.data(), in_f);
                          }
                          if (need[2]) {
                            // db = the sum of dY over all rows
                            const Tensor<T> g2 =
                                Tensor<T>::make_view(gc, {nrows, out_f}, contiguous_strides({nrows, out_f}), gc.offset());
                            gbias = detail::view_as_shape(detail::sum_to_shape(g2, Shape{out_f}), Shape{out_f});
                          }
                          return std::vector<Tensor<T>>{gx, gw, gbias};
                        });
    autograd::save_versions(out, {sx, sw});
  }
  return out;
}

}  // namespace gatedrccb

// The specialisations the compiled component instantiates once (core/instances.hpp).
#define GATEDRCCB_MATMUL_INSTANCES(X, T) \
  X Tensor<T> matmul<T>(const Tensor<T>&, const Tensor<T>&);                                                   \
  X Tensor<T> linear<T>(const Tensor<T>&, const Tensor<T>&, const Tensor<T>&);
namespace gatedrccb {
GATEDRCCB_EXTERN_INSTANCES(GATEDRCCB_MATMUL_INSTANCES)
}  // namespace gatedrccb
