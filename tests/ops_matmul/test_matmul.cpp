// matmul and linear: hand-computed forward values (2-D, 1-D, batched, broadcast, transposed views, empty sizes),
// gradients in double for every case, and the error messages.
#include <doctest/doctest.h>

#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/matmul.hpp>
#include <gatedrccb/ops/shape_ops.hpp>

#include "gradcheck.hpp"

namespace gr = gatedrccb;
using gr::Tensor;
using TD = Tensor<double>;
using TF = Tensor<float>;
using gradcheck::uniform;

namespace {

// Reference: out[b][i][j] = sum_p a[b][i][p] * bm[b][p][j] on plain vectors, batch already expanded.
std::vector<double> naive_bmm(const std::vector<double>& a, const std::vector<double>& b, int64_t nb, int64_t m,
                              int64_t k, int64_t n) {
  std::vector<double> c(size_t(nb * m * n), 0.0);
  for (int64_t q = 0; q < nb; ++q)
    for (int64_t i = 0; i < m; ++i)
      for (int64_t j = 0; j < n; ++j) {
        double s = 0;
        for (int64_t p = 0; p < k; ++p) s += a[size_t((q * m + i) * k + p)] * b[size_t((q * k + p) * n + j)];
        c[size_t((q * m + i) * n + j)] = s;
      }
  return c;
}

// Inputs are O(1) and k <= 5: atol 1e-15 covers an element that cancels to near 0.
void check_close(const std::vector<double>& got, const std::vector<double>& want, double rtol = 1e-12,
                 double atol = 1e-15) {
  CHECK_ALL_CLOSE(got, want, rtol, atol);
}

}  // namespace

TEST_CASE("matmul forward: hand-computed 2-D, dot, vector-matrix, matrix-vector") {
  auto a = TF::from_vector({2, 2}, {1, 2, 3, 4}), b = TF::from_vector({2, 2}, {5, 6, 7, 8});
  auto c = gr::matmul(a, b);
  CHECK(c.shape() == gr::Shape{2, 2});
  CHECK(c.to_vector() == std::vector<float>{19, 22, 43, 50});

  auto d = gr::matmul(TD::from_vector({3}, {1, 2, 3}), TD::from_vector({3}, {4, 5, 6}));
  CHECK(d.dim() == 0);
  CHECK(d.item() == 32.0);

  auto m23 = TD::from_vector({2, 3}, {1, 2, 3, 4, 5, 6});
  auto vm = gr::matmul(TD::from_vector({2}, {1, 2}), m23);
  CHECK(vm.shape() == gr::Shape{3});
  CHECK(vm.to_vector() == std::vector<double>{9, 12, 15});

  auto mv = gr::matmul(m23, TD::from_vector({3}, {1, 0, -1}));
  CHECK(mv.shape() == gr::Shape{2});
  CHECK(mv.to_vector() == std::vector<double>{-2, -2});
}

TEST_CASE("matmul forward: transposed (non-contiguous) operands are read in place or copied correctly") {
  auto a = TF::from_vector({2, 3}, {1, 2, 3, 4, 5, 6});
  auto at = gr::transpose(a, 0, 1);  // 3×2 view: [[1,4],[2,5],[3,6]]
  REQUIRE_FALSE(at.is_contiguous());
  auto g = gr::matmul(at, a);  // AᵀA
  CHECK(g.to_vector() == std::vector<float>{17, 22, 27, 22, 29, 36, 27, 36, 45});
  auto h = gr::matmul(a, at);  // AAᵀ
  CHECK(h.to_vector() == std::vector<float>{14, 32, 32, 77});
  // A view with no unit stride at all (every other column): copied first.
  auto w = TD::from_vector({2, 4}, {1, 9, 2, 9, 3, 9, 4, 9});
  auto odd = TD::make_view(w, {2, 2}, {4, 2}, 0);  // [[1,2],[3,4]]
  CHECK(gr::matmul(odd, TD::from_vector({2, 2}, {1, 0, 0, 1})).to_vector() == std::vector<double>{1, 2, 3, 4});
}

TEST_CASE("matmul forward: batched with broadcasting batch dims, and 1-D against batches") {
  // a 2×1×2×3, b 3×3×2 -> 2×3×2×2
  auto a = uniform({2, 1, 2, 3}, 1), b = uniform({3, 3, 2}, 2);
  auto c = gr::matmul(a, b);
  CHECK(c.shape() == gr::Shape{2, 3, 2, 2});
  auto av = a.to_vector(), bv = b.to_vector();
  std::vector<double> ae, be;  // expand the batch to 2×3 by hand
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 3; ++j) {
      ae.insert(ae.end(), av.begin() + i * 6, av.begin() + i * 6 + 6);
      be.insert(be.end(), bv.begin() + j * 6, bv.begin() + j * 6 + 6);
    }
  check_close(c.to_vector(), naive_bmm(ae, be, 6, 2, 3, 2));

  // batched a times a plain matrix (the folded path)
  auto x = uniform({4, 3, 5}, 3), w = uniform({5, 2}, 4);
  auto y = gr::matmul(x, w);
  CHECK(y.shape() == gr::Shape{4, 3, 2});
  std::vector<double> we;
  for (int i = 0; i < 4; ++i) {
    auto wv = w.to_vector();
    we.insert(we.end(), wv.begin(), wv.end());
  }
  check_close(y.to_vector(), naive_bmm(x.to_vector(), we, 4, 3, 5, 2));

  // 1-D times a batch of matrices, and a batch of matrices times 1-D
  auto v = TD::from_vector({2}, {1, -1});
  auto bm = TD::from_vector({2, 2, 3}, {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12});
  auto vb = gr::matmul(v, bm);
  CHECK(vb.shape() == gr::Shape{2, 3});
  CHECK(vb.to_vector() == std::vector<double>{-3, -3, -3, -3, -3, -3});
  auto bv2 = gr::matmul(bm, TD::from_vector({3}, {1, 0, 1}));
  CHECK(bv2.shape() == gr::Shape{2, 2});
  CHECK(bv2.to_vector() == std::vector<double>{4, 10, 16, 22});
}

TEST_CASE("matmul forward: empty sizes") {
  auto z = gr::matmul(TF::zeros({2, 0}), TF::zeros({0, 3}));  // k = 0: zeros, every element written
  CHECK(z.shape() == gr::Shape{2, 3});
  CHECK(z.to_vector() == std::vector<float>(6, 0.0f));
  CHECK(gr::matmul(TF::zeros({0, 4}), TF::zeros({4, 3})).shape() == gr::Shape{0, 3});
  CHECK(gr::matmul(TF::zeros({0, 2, 4}), TF::zeros({4, 3})).shape() == gr::Shape{0, 2, 3});
}

TEST_CASE("matmul gradients (double, every case)") {
  using gradcheck::Case;
  auto mm = [](const std::vector<TD>& v) { return gr::matmul(v[0], v[1]); };
  auto mm_ta = [](const std::vector<TD>& v) { return gr::matmul(gr::transpose(v[0], -1, -2), v[1]); };
  auto mm_tb = [](const std::vector<TD>& v) { return gr::matmul(v[0], gr::transpose(v[1], -1, -2)); };
  gradcheck::check_all({
      Case{"2-D", mm, {uniform({3, 4}, 1), uniform({4, 2}, 2)}},
      Case{"dot", mm, {uniform({5}, 3), uniform({5}, 4)}},
      Case{"vector-matrix", mm, {uniform({4}, 5), uniform({4, 3}, 6)}},
      Case{"matrix-vector", mm, {uniform({3, 4}, 7), uniform({4}, 8)}},
      Case{"batched", mm, {uniform({2, 3, 4}, 9), uniform({2, 4, 2}, 10)}},
      Case{"broadcast batch 2x1 vs 3", mm, {uniform({2, 1, 2, 3}, 11), uniform({3, 3, 2}, 12)}},
      Case{"batched times matrix", mm, {uniform({3, 2, 4}, 13), uniform({4, 3}, 14)}},
      Case{"matrix times batched", mm, {uniform({2, 4}, 15), uniform({3, 4, 3}, 16)}},
      Case{"vector times batched", mm, {uniform({4}, 17), uniform({2, 4, 3}, 18)}},
      Case{"batched times vector", mm, {uniform({2, 3, 4}, 19), uniform({4}, 20)}},
      Case{"transposed a", mm_ta, {uniform({4, 3}, 21), uniform({4, 2}, 22)}},
      Case{"transposed b", mm_tb, {uniform({3, 4}, 23), uniform({2, 4}, 24)}},
      Case{"transposed batched a, batched b", mm_ta, {uniform({2, 4, 3}, 25), uniform({2, 4, 2}, 26)}},
      Case{"only a differentiable", mm, {uniform({3, 4}, 27), uniform({4, 2}, 28)}, {true, false}},
      Case{"only b differentiable", mm, {uniform({2, 3, 4}, 29), uniform({4, 2}, 30)}, {false, true}},
  });
}

TEST_CASE("linear forward: y = x Wᵀ + b, hand-computed") {
  auto x = TF::from_vector({2, 3}, {1, 2, 3, 4, 5, 6});
  auto w = TF::from_vector({2, 3}, {1, 0, -1, 0.5f, 0.5f, 0.5f});
  auto b = TF::from_vector({2}, {10, 20});
  CHECK(gr::linear(x, w).to_vector() == std::vector<float>{-2, 3, -2, 7.5f});
  CHECK(gr::linear(x, w, b).to_vector() == std::vector<float>{8, 23, 8, 27.5f});
  auto v = gr::linear(TF::from_vector({3}, {1, 2, 3}), w, b);  // 1-D input -> out
  CHECK(v.shape() == gr::Shape{2});
  CHECK(v.to_vector() == std::vector<float>{8, 23});
  auto x3 = gr::linear(TF::ones({2, 2, 3}), w);  // leading dims kept
  CHECK(x3.shape() == gr::Shape{2, 2, 2});
  CHECK(x3.to_vector() == std::vector<float>{0, 1.5f, 0, 1.5f, 0, 1.5f, 0, 1.5f});
  // weight given as a transposed view (in×out storage)
  auto wt = gr::transpose(TF::from_vector({3, 2}, {1, 0.5f, 0, 0.5f, -1, 0.5f}), 0, 1);
  CHECK(gr::linear(x, wt, b).to_vector() == std::vector<float>{8, 23, 8, 27.5f});
  // in = 0: only the bias
  CHECK(gr::linear(TF::zeros({2, 0}), TF::zeros({2, 0}), b).to_vector() == std::vector<float>{10, 20, 10, 20});
}

TEST_CASE("linear gradients (double)") {
  using gradcheck::Case;
  auto lin = [](const std::vector<TD>& v) { return gr::linear(v[0], v[1], v[2]); };
  auto lin_nb = [](const std::vector<TD>& v) { return gr::linear(v[0], v[1]); };
  auto lin_wt = [](const std::vector<TD>& v) { return gr::linear(v[0], gr::transpose(v[1], 0, 1), v[2]); };
  auto lin_xt = [](const std::vector<TD>& v) { return gr::linear(gr::transpose(v[0], 0, 1), v[1], v[2]); };
  gradcheck::check_all({
      Case{"2-D with bias", lin, {uniform({3, 4}, 1), uniform({2, 4}, 2), uniform({2}, 3)}},
      Case{"3-D without bias", lin_nb, {uniform({2, 3, 4}, 4), uniform({5, 4}, 5)}},
      Case{"1-D input", lin, {uniform({4}, 6), uniform({3, 4}, 7), uniform({3}, 8)}},
      Case{"transposed weight view", lin_wt, {uniform({3, 4}, 9), uniform({4, 2}, 10), uniform({2}, 11)}},
      Case{"transposed input view", lin_xt, {uniform({4, 3}, 12), uniform({2, 4}, 13), uniform({2}, 14)}},
      Case{"only weight and bias", lin, {uniform({3, 4}, 15), uniform({2, 4}, 16), uniform({2}, 17)},
           {false, true, true}},
  });
}

TEST_CASE("matmul and linear errors name the op and the shapes") {
  CHECK_GR_ERROR(gr::matmul(TF::zeros({2, 3}), TF::zeros({4, 5})), "matmul: [2,3] and [4,5]: inner sizes 3 and 4 differ");
  CHECK_GR_ERROR(gr::matmul(TF::zeros({3}), TF::zeros({4})), "matmul:", "[3]", "[4]", "inner sizes 3 and 4");
  CHECK_GR_ERROR(gr::matmul(TF::zeros({2, 2, 3}), TF::zeros({3, 3, 2})), "matmul:", "[2,2,3]", "[3,3,2]",
                 "do not broadcast");
  CHECK_GR_ERROR(gr::matmul(TF::scalar(1), TF::zeros({3})), "matmul:", "[]", "[3]", "at least 1 dim");
  CHECK_GR_ERROR(gr::linear(TF::zeros({2, 3}), TF::zeros({4, 5})), "linear:", "[2,3]", "[4,5]", "3 and 5");
  CHECK_GR_ERROR(gr::linear(TF::zeros({2, 3}), TF::zeros({3})), "linear:", "weight [3]", "2-D");
  CHECK_GR_ERROR(gr::linear(TF::zeros({2, 3}), TF::zeros({4, 3}), TF::zeros({3})), "linear:", "bias [3]", "[4,3]");
  CHECK_GR_ERROR(gr::linear(TF::scalar(1), TF::zeros({4, 3})), "linear:", "[]");
}
