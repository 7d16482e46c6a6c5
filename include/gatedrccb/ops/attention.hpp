#pragma once
// Attention primitives, each one fused op with its own backward (docs/ARCHITECTURE.md, "Fused kernels").
//
// scaled_dot_product_attention(q, k, v): q B×L×E, k B×S×E, v B×S×Ev for any leading batch dims B (PyTorch 2's
//   layout N×H×L×E): out = softmax(q kᵀ / sqrt(E)) v, B×L×Ev. No mask, no dropout.
//
// linear_attention(q, k, v): LoFTR's linear attention (Katharopoulos et al.; docs/CRESTEREO.md) in
//   LoFTR's layout, q N×L×H×D, k N×S×H×D, v N×S×H×Dv -> N×L×H×Dv. With φ(t) = elu(t) + 1, per sample and head:
//     v' = v / S,  KV = Σ_s φ(k_s) ⊗ v'_s  (D×Dv),  Z_l = 1 / (φ(q_l) · Σ_s φ(k_s) + 1e-6),
//     out_l = (φ(q_l)ᵀ KV) · Z_l · S.
//   The division by S before and the multiplication after are LoFTR's fp16 safeguard, kept for parity.
//
// Work is split over the (sample, head) pairs; each pair runs serial GEMMs (detail::gemm_serial) whose tiling
// depends only on the sizes, so results are bitwise identical for any thread count.
#include <cmath>
#include <memory>
#include <vector>

#include "../core/instances.hpp"
#include "gemm.hpp"
#include "kernels.hpp"

// As in gemm.hpp: GCC 12's -Wmaybe-uninitialized false positive inside Eigen's inlined AVX-512 code (the
// vectorised exp of φ below), silenced for this header only.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#endif
#include <Eigen/Core>

namespace gatedrccb {

namespace detail {
// A 64-byte-aligned scratch buffer (Tensor storage) with the std::vector-like access the kernels use.
template <class T>
struct Scratch {
  Tensor<T> t;
  T* p;
  explicit Scratch(int64_t n) : t(Tensor<T>::empty({n})), p(t.data()) {}
  T* data() { return p; }
  T& operator[](size_t i) { return p[i]; }
};

}  // namespace detail

// ---- scaled dot-product attention -----------------------------------------------------------------------------

template <class T>
Tensor<T> scaled_dot_product_attention(const Tensor<T>& q, const Tensor<T>& k, const Tensor<T>& v) {
  GATEDRCCB_PROFILE("scaled_dot_product_attention");
  const char* op = "scaled_dot_product_attention";
  if (q.dim() < 2 || k.dim() != q.dim() || v.dim() != q.dim())
    fail(op, "q ", q.shape(), ", k ", k.shape(), " and v ", v.shape(), " must have the same number (>= 2) of dims");
  const int64_t nd = q.dim();
  for (int64_t d = 0; d < nd - 2; ++d)
    if (k.size(d) != q.size(d) || v.size(d) != q.size(d))
      fail(op, "batch dims of q ", q.shape(), ", k ", k.shape(), " and v ", v.shape(), " differ");
  const int64_t L = q.size(-2), E = q.size(-1), S = k.size(-2), Ev = v.size(-1);
  if (k.size(-1) != E) fail(op, "q ", q.shape(), " and k ", k.shape(), " differ in the embedding size");
  if (v.size(-2) != S) fail(op, "k ", k.shape(), " and v ", v.shape(), " differ in the source length");
  if (S == 0) fail(op, "k ", k.shape(), " has no source positions");
  int64_t batch = 1;
  for (int64_t d = 0; d < nd - 2; ++d) batch *= q.size(d);
  Shape os = q.shape();
  os[size_t(nd - 1)] = Ev;
  const Tensor<T> qc = q.detached_contiguous(), kc = k.detached_contiguous(), vc = v.detached_contiguous();
  Shape ps = q.shape();
  ps[size_t(nd - 1)] = S;
  Tensor<T> P = Tensor<T>::empty(ps);  // the attention weights, batch×L×S
  Tensor<T> out = Tensor<T>::empty(os);
  const T scale = T(1) / std::sqrt(T(E));
  using A = detail::acc_t<T>;
  // Pairs per block from the work per pair only (small problems run as one block: no thread fork).
  const int64_t grain = grain_for(L * S * (E + Ev) + 1, 32768, 1);
  {
    const T *pq = qc.data(), *pk = kc.data(), *pv = vc.data();
    T *pp = P.data(), *po = out.data();
    parallel_for(0, batch, grain, [&](int64_t b0, int64_t b1) {
      for (int64_t b = b0; b < b1; ++b) {
        T* pb = pp + b * L * S;
        detail::gemm_serial<T>(false, true, L, S, E, scale, pq + b * L * E, E, pk + b * S * E, E, T(0), pb, S);
        for (int64_t l = 0; l < L; ++l) {  // row softmax, max-subtracted
          T* row = pb + l * S;
          T mx = row[0];
          for (int64_t s = 1; s < S; ++s) mx = std::max(mx, row[s]);
          Eigen::Map<Eigen::Array<T, Eigen::Dynamic, 1>> r(row, S);
          r = (r - mx).exp();  // Eigen's vectorised exp; rows sit at fixed offsets of aligned storage
          A sum = 0;
          for (int64_t s = 0; s < S; ++s) sum += A(row[s]);
          const T inv = T(A(1) / sum);
          for (int64_t s = 0; s < S; ++s) row[s] *= inv;
        }
        detail::gemm_serial<T>(false, false, L, Ev, S, T(1), pb, S, pv + b * S * Ev, Ev, T(0), po + b * L * Ev, Ev);
      }
    });
  }
  if (autograd::should_record<T>({&q, &k, &v})) {
    Tensor<T> qs = qc.detach(), ks = kc.detach(), vs = vc.detach(), Ps = P;
    const Shape qsh = q.shape(), ksh = k.shape(), vsh = v.shape();
    autograd::record<T>(out, op, {q, k, v}, [=](const Tensor<T>& g_in, const std::vector<bool>& need) {
      const Tensor<T> g = g_in.detached_contiguous();
      Tensor<T> dq = need[0] ? Tensor<T>::empty(qsh) : Tensor<T>();
      Tensor<T> dk = need[1] ? Tensor<T>::empty(ksh) : Tensor<T>();
      Tensor<T> dv = need[2] ? Tensor<T>::empty(vsh) : Tensor<T>();
      const T *pq = qs.data(), *pk = ks.data(), *pv = vs.data(), *pp = Ps.data(), *pg = g.data();
      T* pdq = need[0] ? dq.data() : nullptr;
      T* pdk = need[1] ? dk.data() : nullptr;
      T* pdv = need[2] ? dv.data() : nullptr;
      parallel_for(0, batch, grain, [&](int64_t b0, int64_t b1) {
        detail::Scratch<T> dS(L * S);
        for (int64_t b = b0; b < b1; ++b) {
          const T* pb = pp + b * L * S;
          const T* gb = pg + b * L * Ev;
          if (pdv) detail::gemm_serial<T>(true, false, S, Ev, L, T(1), pb, S, gb, Ev, T(0), pdv + b * S * Ev, Ev);
          if (!pdq && !pdk) continue;
          // dP = g vᵀ; dScores = P ⊙ (dP - rowsum(dP ⊙ P))
          detail::gemm_serial<T>(false, true, L, S, Ev, T(1), gb, Ev, pv + b * S * Ev, Ev, T(0), dS.data(), S);
          for (int64_t l = 0; l < L; ++l) {
            T* r = dS.data() + l * S;
            const T* p = pb + l * S;
            A dot = 0;
            for (int64_t s = 0; s < S; ++s) dot += A(r[s]) * A(p[s]);
            const T d = T(dot);
            for (int64_t s = 0; s < S; ++s) r[s] = p[s] * (r[s] - d);
          }
          if (pdq)
            detail::gemm_serial<T>(false, false, L, E, S, scale, dS.data(), S, pk + b * S * E, E, T(0), pdq + b * L * E, E);
          if (pdk)
            detail::gemm_serial<T>(true, false, S, E, L, scale, dS.data(), S, pq + b * L * E, E, T(0), pdk + b * S * E, E);
        }
      });
      return std::vector<Tensor<T>>{dq, dk, dv};
    });
  }
  return out;
}

// ---- LoFTR linear attention ---------------------------------------------------------------------------------

namespace detail {
// φ(t) = elu(t) + 1 = t + 1 for t > 0, exp(t) otherwise; φ'(t) = 1 for t > 0, exp(t) = φ(t) otherwise, so the
// derivative is recovered from φ alone: φ > 1 exactly when t > 0.
template <class T>
T elu_plus_one_grad_from_phi(T phi) {
  return phi > T(1) ? T(1) : phi;
}
constexpr double kLinearAttentionEps = 1e-6;

// dst (rows×cols, contiguous) = φ(src) for a row-strided src (row r at src + r·ld); Eigen's vectorised exp.
template <class T>
void phi_rows(const T* src, int64_t rows, int64_t cols, int64_t ld, T* dst) {
  using Arr = Eigen::Array<T, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  Eigen::Map<const Arr, 0, Eigen::OuterStride<>> in(src, rows, cols, Eigen::OuterStride<>(ld));
  Eigen::Map<Arr> out(dst, rows, cols);
  // max(t, 0) + exp(min(t, 0)) is t + 1 for t > 0 and exp(t) otherwise, exactly (exp(0) = 1), and vectorises.
  out = in.max(T(0)) + in.min(T(0)).exp();
}
// dst (rows×cols, contiguous) = src / div for a row-strided src.
template <class T>
void scaled_rows(const T* src, int64_t rows, int64_t cols, int64_t ld, T div, T* dst) {
  for (int64_t r = 0; r < rows; ++r)
    for (int64_t c = 0; c < cols; ++c) dst[r * cols + c] = src[r * ld + c] / div;
}
}  // namespace detail

template <class T>
Tensor<T> linear_attention(const Tensor<T>& q, const Tensor<T>& k, const Tensor<T>& v) {
  GATEDRCCB_PROFILE("linear_attention");
  const char* op = "linear_attention";
  if (q.dim() != 4 || k.dim() != 4 || v.dim() != 4)
    fail(op, "q ", q.shape(), ", k ", k.shape(), " and v ", v.shape(), " must be N×L×H×D, N×S×H×D, N×S×H×Dv");
  const int64_t N = q.size(0), L = q.size(1), H = q.size(2), D = q.size(3);
  const int64_t S = k.size(1), Dv = v.size(3);
  if (k.size(0) != N || k.size(2) != H || k.size(3) != D)
    fail(op, "k ", k.shape(), " does not match q ", q.shape(), " in batch, heads or head size");
  if (v.size(0) != N || v.size(1) != S || v.size(2) != H)
    fail(op, "v ", v.shape(), " does not match k ", k.shape(), " in batch, length or heads");
  if (S == 0) fail(op, "k ", k.shape(), " has no source positions");
  using A = detail::acc_t<T>;
  const int64_t HD = H * D, HDv = H * Dv;
  const int64_t grain = grain_for((L + S) * D * Dv + 1, 32768, 1);
  const Tensor<T> qc = q.detached_contiguous(), kc = k.detached_contiguous(), vc = v.detached_contiguous();
  const T Sd = T(S);
  // Per (n, h): KV (D×Dv), Σ_s φ(k_s) (D) and Z (L), kept for backward (which recomputes φ from q, k, v).
  auto KV = std::make_shared<std::vector<T>>(size_t(N * H * D * Dv));
  auto ksum = std::make_shared<std::vector<T>>(size_t(N * H * D));
  auto Z = std::make_shared<std::vector<T>>(size_t(N * H * L));
  Tensor<T> out = Tensor<T>::empty({N, L, H, Dv});
  {
    const T *rq = qc.data(), *rk = kc.data(), *rv = vc.data();
    T* po = out.data();
    parallel_for(0, N * H, grain, [&](int64_t b0, int64_t b1) {
      // Scratch from Tensor storage: 64-byte aligned, so Eigen's vectorised φ peels the same elements whatever
      // the block and thread (an element's φ must not depend on where its scratch happened to be allocated).
      detail::Scratch<T> fq(L * D), fk(S * D), fv(S * Dv);
      std::vector<A> acc(static_cast<size_t>(D));
      for (int64_t b = b0; b < b1; ++b) {
        const int64_t n = b / H, h = b % H;
        T* ob = po + n * L * HDv + h * Dv;  // rows l at stride H·Dv
        T* kv = KV->data() + b * D * Dv;
        T* ks = ksum->data() + b * D;
        T* z = Z->data() + b * L;
        detail::phi_rows(rk + n * S * HD + h * D, S, D, HD, fk.data());
        detail::scaled_rows(rv + n * S * HDv + h * Dv, S, Dv, HDv, Sd, fv.data());  // v' = v / S
        detail::phi_rows(rq + n * L * HD + h * D, L, D, HD, fq.data());
        detail::gemm_serial<T>(true, false, D, Dv, S, T(1), fk.data(), D, fv.data(), Dv, T(0), kv, Dv);
        std::fill(acc.begin(), acc.end(), A(0));
        for (int64_t s2 = 0; s2 < S; ++s2)
          for (int64_t d = 0; d < D; ++d) acc[size_t(d)] += A(fk[size_t(s2 * D + d)]);
        for (int64_t d = 0; d < D; ++d) ks[d] = T(acc[size_t(d)]);
        for (int64_t l = 0; l < L; ++l) {
          A den = 0;
          for (int64_t d = 0; d < D; ++d) den += A(fq[size_t(l * D + d)]) * A(ks[d]);
          z[l] = T(A(1) / (den + A(detail::kLinearAttentionEps)));
        }
        detail::gemm_serial<T>(false, false, L, Dv, D, T(1), fq.data(), D, kv, Dv, T(0), ob, HDv);
        for (int64_t l = 0; l < L; ++l) {
          const T f = z[l] * Sd;
          for (int64_t e = 0; e < Dv; ++e) ob[l * HDv + e] *= f;
        }
      }
    });
  }
  if (autograd::should_record<T>({&q, &k, &v})) {
    const Tensor<T> qs = qc.detach(), ks_in = kc.detach(), vs_in = vc.detach();
    autograd::record<T>(out, op, {q, k, v}, [=](const Tensor<T>& g_in, const std::vector<bool>& need) {
      const Tensor<T> g = g_in.detached_contiguous();
      Tensor<T> dq = need[0] ? Tensor<T>::empty({N, L, H, D}) : Tensor<T>();
      Tensor<T> dk = need[1] ? Tensor<T>::empty({N, S, H, D}) : Tensor<T>();
      Tensor<T> dv = need[2] ? Tensor<T>::empty({N, S, H, Dv}) : Tensor<T>();
      const T *rq = qs.data(), *rk = ks_in.data(), *rv = vs_in.data(), *pg = g.data();
      parallel_for(0, N * H, grain, [&](int64_t b0, int64_t b1) {
        detail::Scratch<T> fq(L * D), fk(S * D), fv(S * Dv), num(L * Dv), dnum(L * Dv), dden(L), dkv(D * Dv), dks(D),
            tmp(std::max(L, S) * D);
        std::vector<A> acc(static_cast<size_t>(D));
        for (int64_t b = b0; b < b1; ++b) {
          const int64_t n = b / H, h = b % H;
          const T* gb = pg + n * L * HDv + h * Dv;
          const T* kv = KV->data() + b * D * Dv;
          const T* ks = ksum->data() + b * D;
          const T* z = Z->data() + b * L;
          detail::phi_rows(rq + n * L * HD + h * D, L, D, HD, fq.data());
          // out = S · num · Z with num = φ(q) KV:  dnum = g · S · Z,  dden = -(Σ_e g·num) · S · Z²
          detail::gemm_serial<T>(false, false, L, Dv, D, T(1), fq.data(), D, kv, Dv, T(0), num.data(), Dv);
          for (int64_t l = 0; l < L; ++l) {
            A a = 0;
            const T f = Sd * z[l];
            for (int64_t e = 0; e < Dv; ++e) {
              const T ge = gb[l * HDv + e];
              a += A(ge) * A(num[size_t(l * Dv + e)]);
              dnum[size_t(l * Dv + e)] = ge * f;
            }
            dden[size_t(l)] = T(-a * A(Sd) * A(z[l]) * A(z[l]));
          }
          // dKV = φ(q)ᵀ dnum, dΣφ(k) = φ(q)ᵀ dden
          detail::gemm_serial<T>(true, false, D, Dv, L, T(1), fq.data(), D, dnum.data(), Dv, T(0), dkv.data(), Dv);
          std::fill(acc.begin(), acc.end(), A(0));
          for (int64_t l = 0; l < L; ++l) {
            const A dl = A(dden[size_t(l)]);
            for (int64_t d = 0; d < D; ++d) acc[size_t(d)] += dl * A(fq[size_t(l * D + d)]);
          }
          for (int64_t d = 0; d < D; ++d) dks[size_t(d)] = T(acc[size_t(d)]);
          if (need[0]) {  // dφ(q) = dnum KVᵀ + dden ⊗ Σφ(k), times φ'(q)
            detail::gemm_serial<T>(false, true, L, D, Dv, T(1), dnum.data(), Dv, kv, Dv, T(0), tmp.data(), D);
            T* dqb = dq.data() + n * L * HD + h * D;
            for (int64_t l = 0; l < L; ++l)
              for (int64_t d = 0; d < D; ++d)
                dqb[l * HD + d] = (tmp[size_t(l * D + d)] + dden[size_t(l)] * ks[d]) *
                                  detail::elu_plus_one_grad_from_phi(fq[size_t(l * D + d)]);
          }
          if (need[1] || need[2]) detail::phi_rows(rk + n * S * HD + h * D, S, D, HD, fk.data());
          if (need[1]) {  // dφ(k) = v' dKVᵀ + 1 ⊗ dΣφ(k), times φ'(k)
            detail::scaled_rows(rv + n * S * HDv + h * Dv, S, Dv, HDv, Sd, fv.data());
            detail::gemm_serial<T>(false, true, S, D, Dv, T(1), fv.data(), Dv, dkv.data(), Dv, T(0), tmp.data(), D);
            T* dkb = dk.data() + n * S * HD + h * D;
            for (int64_t s2 = 0; s2 < S; ++s2)
              for (int64_t d = 0; d < D; ++d)
                dkb[s2 * HD + d] = (tmp[size_t(s2 * D + d)] + dks[size_t(d)]) *
                                   detail::elu_plus_one_grad_from_phi(fk[size_t(s2 * D + d)]);
          }
          if (need[2]) {  // dv' = φ(k) dKV, dv = dv' / S
            T* dvb = dv.data() + n * S * HDv + h * Dv;
            detail::gemm_serial<T>(false, false, S, Dv, D, T(1) / Sd, fk.data(), D, dkv.data(), Dv, T(0), dvb, HDv);
          }
        }
      });
      return std::vector<Tensor<T>>{dq, dk, dv};
    });
  }
  return out;
}

}  // namespace gatedrccb

#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif

// The specialisations the compiled component instantiates once (core/instances.hpp).
#define GATEDRCCB_ATTENTION_INSTANCES(X, T) \
  X Tensor<T> scaled_dot_product_attention<T>(const Tensor<T>&, const Tensor<T>&, const Tensor<T>&);           \
  X Tensor<T> linear_attention<T>(const Tensor<T>&, const Tensor<T>&, const Tensor<T>&);
namespace gatedrccb {
GATEDRCCB_EXTERN_INSTANCES(GATEDRCCB_ATTENTION_INSTANCES)
}  // namespace gatedrccb
