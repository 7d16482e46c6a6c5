// scaled_dot_product_attention and LoFTR linear attention: hand-computed cases, agreement (values and gradients)
// with implementations composed from basic ops, gradient checks in double, errors, thread determinism.
#include <doctest/doctest.h>

#include <cmath>

#include <gatedrccb/ops/activation.hpp>
#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/ops/attention.hpp>
#include <gatedrccb/ops/reduce.hpp>
#include <gatedrccb/ops/shape_ops.hpp>
#include <gatedrccb/ops/softmax.hpp>

#include "gradcheck.hpp"

using gatedrccb::Tensor;
using TD = Tensor<double>;
using TF = Tensor<float>;
using gradcheck::uniform;
namespace gr = gatedrccb;

namespace {
// LoFTR's LinearAttention.forward written with broadcasting ops (the oracle): q N×L×H×D, k N×S×H×D, v N×S×H×Dv.
TD composed_linear_attention(const TD& q, const TD& k, const TD& v) {
  const double S = double(k.size(1));
  TD Q = gr::elu(q) + 1.0, K = gr::elu(k) + 1.0;
  TD values = v / S;
  // KV[n,h,d,e] = Σ_s K[n,s,h,d] values[n,s,h,e]
  TD KV = gr::sum(gr::unsqueeze(K, 4) * gr::unsqueeze(values, 3), 1);        // N×H×D×Dv
  TD ksum = gr::sum(K, 1);                                                   // N×H×D
  TD Z = 1.0 / (gr::sum(Q * gr::unsqueeze(ksum, 1), 3) + 1e-6);             // N×L×H
  TD num = gr::sum(gr::unsqueeze(Q, 4) * gr::unsqueeze(KV, 1), 3);           // N×L×H×Dv
  return num * gr::unsqueeze(Z, 3) * S;
}
TD composed_sdpa(const TD& q, const TD& k, const TD& v) {
  // softmax(q kᵀ / sqrt(E)) v with broadcasting: q B×L×1×E * k B×1×S×E summed over E.
  const int64_t nd = q.dim();
  const double scale = 1 / std::sqrt(double(q.size(-1)));
  TD scores = gr::sum(gr::unsqueeze(q, nd - 1) * gr::unsqueeze(k, nd - 2), nd) * scale;  // B×L×S
  TD P = gr::softmax(scores, -1);
  return gr::sum(gr::unsqueeze(P, nd) * gr::unsqueeze(v, nd - 2), nd - 1);             // B×L×Ev
}
void check_close(const TD& a, const TD& b, double tol) {
  REQUIRE(a.shape() == b.shape());
  auto va = a.to_vector(), vb = b.to_vector();
  for (size_t i = 0; i < va.size(); ++i)
    CHECK_MESSAGE(std::abs(va[i] - vb[i]) <= tol * (1 + std::abs(vb[i])), i << ": " << va[i] << " vs " << vb[i]);
}
}  // namespace

TEST_CASE("sdpa: hand-computed weights") {
  // E = 1: scores ln3 * 1 and 0 -> softmax 3/4, 1/4
  auto q = TD::from_vector({1, 1, 1, 1}, {std::log(3.0)});
  auto k = TD::from_vector({1, 1, 2, 1}, {1, 0});
  auto v = TD::from_vector({1, 1, 2, 2}, {4, 8, 0, -4});
  check_close(gr::scaled_dot_product_attention(q, k, v), TD::from_vector({1, 1, 1, 2}, {3, 5}), 1e-14);
  // S = 1: the output is v whatever q is
  auto y = gr::scaled_dot_product_attention(uniform({2, 3, 2}, 1), uniform({2, 1, 2}, 2), TD::ones({2, 1, 4}) * 2.0);
  for (double e : y.to_vector()) CHECK_CLOSE(e, 2.0, 1e-15);
}

TEST_CASE("sdpa agrees with the composed softmax(q kᵀ/√E) v, values and gradients") {
  auto q = uniform({2, 2, 3, 4}, 3, -2, 2), k = uniform({2, 2, 5, 4}, 4, -2, 2), v = uniform({2, 2, 5, 3}, 5);
  check_close(gr::scaled_dot_product_attention(q, k, v), composed_sdpa(q, k, v), 1e-12);
  gradcheck::check_all({
      {"sdpa 2x2x3x4 / 5x4 / 5x3",
       [](const std::vector<TD>& a) { return gr::scaled_dot_product_attention(a[0], a[1], a[2]); }, {q, k, v}},
      {"sdpa 3-D, L = 1", [](const std::vector<TD>& a) { return gr::scaled_dot_product_attention(a[0], a[1], a[2]); },
       {uniform({2, 1, 3}, 6), uniform({2, 4, 3}, 7), uniform({2, 4, 2}, 8)}},
      {"sdpa S = 1", [](const std::vector<TD>& a) { return gr::scaled_dot_product_attention(a[0], a[1], a[2]); },
       {uniform({1, 2, 2}, 9), uniform({1, 1, 2}, 10), uniform({1, 1, 3}, 11)}},
  });
}

TEST_CASE("sdpa errors name the op and the shapes") {
  CHECK_GR_ERROR(gr::scaled_dot_product_attention(TF::ones({1, 2, 3}), TF::ones({1, 2, 4}), TF::ones({1, 2, 4})),
                 "scaled_dot_product_attention:", "[1,2,3]", "[1,2,4]");
  CHECK_GR_ERROR(gr::scaled_dot_product_attention(TF::ones({1, 2, 3}), TF::ones({1, 4, 3}), TF::ones({1, 5, 3})),
                 "scaled_dot_product_attention:", "[1,5,3]");
  CHECK_GR_ERROR(gr::scaled_dot_product_attention(TF::ones({2, 2, 3}), TF::ones({1, 4, 3}), TF::ones({1, 4, 3})),
                 "scaled_dot_product_attention:", "batch");
}

TEST_CASE("linear_attention: hand-computed case") {
  // N = H = D = Dv = 1, S = 2, L = 1. q = 0 -> φ = 1; k = 0, ln2 -> φ = 1, 2 (ln2 < 0? no: ln2 > 0 -> 1 + ln2).
  // Use k = 0 and -ln2 (both <= 0): φ(k) = 1, 1/2. v = 3, 6 -> v' = 1.5, 3.
  // KV = 1*1.5 + 0.5*3 = 3; Σφ(k) = 1.5; Z = 1/(1.5 + 1e-6); out = 1 * 3 * Z * 2.
  auto q = TD::from_vector({1, 1, 1, 1}, {0});
  auto k = TD::from_vector({1, 2, 1, 1}, {0, -std::log(2.0)});
  auto v = TD::from_vector({1, 2, 1, 1}, {3, 6});
  auto y = gr::linear_attention(q, k, v);
  CHECK_CLOSE(y.item(), 6.0 / (1.5 + 1e-6), 1e-14);
  // positive inputs take the t + 1 branch: q = 1 -> φ = 2; k = 1 -> φ = 2, S = 1: out = 2*2*v / (2*2 + 1e-6)
  auto y2 = gr::linear_attention(TD::from_vector({1, 1, 1, 1}, {1}), TD::from_vector({1, 1, 1, 1}, {1}),
                                 TD::from_vector({1, 1, 1, 1}, {5}));
  CHECK_CLOSE(y2.item(), 20.0 / (4 + 1e-6), 1e-14);
}

TEST_CASE("linear_attention agrees with LoFTR's formula composed from basic ops, values and gradients") {
  struct Sz {
    int64_t N, L, S, H, D, Dv;
  };
  for (Sz z : {Sz{2, 3, 4, 2, 3, 3}, Sz{1, 1, 1, 1, 1, 1}, Sz{1, 5, 2, 3, 2, 4}}) {
    CAPTURE(z.N);
    CAPTURE(z.L);
    CAPTURE(z.S);
    auto q = uniform({z.N, z.L, z.H, z.D}, 20, -2, 2);
    auto k = uniform({z.N, z.S, z.H, z.D}, 21, -2, 2);
    auto v = uniform({z.N, z.S, z.H, z.Dv}, 22, -2, 2);
    check_close(gr::linear_attention(q, k, v), composed_linear_attention(q, k, v), 1e-12);
    // gradients of the fused op against the composed graph's
    auto qa = q.clone().requires_grad_(), ka = k.clone().requires_grad_(), va = v.clone().requires_grad_();
    auto qb = q.clone().requires_grad_(), kb = k.clone().requires_grad_(), vb = v.clone().requires_grad_();
    auto cot = uniform({z.N, z.L, z.H, z.Dv}, 23);
    gr::linear_attention(qa, ka, va).backward(cot);
    composed_linear_attention(qb, kb, vb).backward(cot);
    check_close(qa.grad(), qb.grad(), 1e-10);
    check_close(ka.grad(), kb.grad(), 1e-10);
    check_close(va.grad(), vb.grad(), 1e-10);
  }
}

TEST_CASE("linear_attention gradient checks in double") {
  auto f = [](const std::vector<TD>& a) { return gr::linear_attention(a[0], a[1], a[2]); };
  gradcheck::check_all({
      {"linear 2x3x2x3 / 4", f, {uniform({2, 3, 2, 3}, 30, -2, 2), uniform({2, 4, 2, 3}, 31, -2, 2), uniform({2, 4, 2, 2}, 32)}},
      {"linear sizes 1", f, {uniform({1, 1, 1, 1}, 33), uniform({1, 1, 1, 1}, 34), uniform({1, 1, 1, 1}, 35)}},
      {"linear only k, v", f, {uniform({1, 2, 1, 2}, 36), uniform({1, 3, 1, 2}, 37), uniform({1, 3, 1, 2}, 38)}, {false, true, true}},
  });
}

TEST_CASE("linear_attention errors and thread determinism") {
  CHECK_GR_ERROR(gr::linear_attention(TF::ones({1, 2, 3}), TF::ones({1, 2, 3, 4}), TF::ones({1, 2, 3, 4})),
                 "linear_attention:", "[1,2,3]");
  CHECK_GR_ERROR(gr::linear_attention(TF::ones({1, 2, 2, 4}), TF::ones({1, 3, 2, 5}), TF::ones({1, 3, 2, 4})),
                 "linear_attention:", "[1,3,2,5]", "[1,2,2,4]");
  CHECK_GR_ERROR(gr::linear_attention(TF::ones({1, 2, 2, 4}), TF::ones({1, 3, 2, 4}), TF::ones({1, 2, 2, 4})),
                 "linear_attention:", "[1,2,2,4]", "[1,3,2,4]");
  const int saved = gr::get_num_threads();
  gr::Generator gen(4);
  auto q = TF::randn({2, 64, 8, 32}, gen), k = TF::randn({2, 48, 8, 32}, gen), v = TF::randn({2, 48, 8, 32}, gen);
  auto run = [&](int t) {
    gr::set_num_threads(t);
    auto qa = q.detach().clone().requires_grad_(), ka = k.detach().clone().requires_grad_();
    auto va = v.detach().clone().requires_grad_();
    auto y = gr::linear_attention(qa, ka, va);
    y.backward(y.detach());
    auto s = gr::scaled_dot_product_attention(gr::reshape(q, {2, 8, 64, 32}), gr::reshape(k, {2, 8, 48, 32}),
                                              gr::reshape(v, {2, 8, 48, 32}));
    return std::vector<std::vector<float>>{y.to_vector(), qa.grad().to_vector(), ka.grad().to_vector(),
                                           va.grad().to_vector(), s.to_vector()};
  };
  auto a = run(1), b = run(2);
  gr::set_num_threads(saved);
  for (size_t i = 0; i < a.size(); ++i) CHECK(a[i] == b[i]);
}
