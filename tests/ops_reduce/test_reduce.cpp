// Reductions: sum, mean, amax (all / one dim / several dims, keepdim), norm: values, accuracy, determinism,
// gradients in double, errors.
#include <doctest/doctest.h>

#include <cmath>

#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/ops/reduce.hpp>
#include <gatedrccb/ops/shape_ops.hpp>

#include "gradcheck.hpp"

using gatedrccb::Shape;
using gatedrccb::Tensor;
namespace gr = gatedrccb;
using TD = Tensor<double>;
using TF = Tensor<float>;


TEST_CASE("full sum and mean return 0-dim tensors") {
  TF x = gradcheck::iota<float>({2, 3});  // 0..5
  TF s = gr::sum(x);
  CHECK(s.dim() == 0);
  CHECK(s.item() == 15.0f);
  CHECK(gr::mean(x).item() == 2.5f);
  CHECK(gr::sum(gr::transpose(x, 0, 1)).item() == 15.0f);
  CHECK(gr::sum(TF::zeros({0, 3})).item() == 0.0f);
  CHECK(std::isnan(gr::mean(TF::zeros({0})).item()));
  CHECK(gr::sum(TF::scalar(4)).item() == 4.0f);
  CHECK(gr::norm(TF::from_vector({2}, {3, 4})).item() == 5.0f);
  CHECK(gr::norm(gr::expand(TF::from_vector({1}, {2}), {4})).item() == 4.0f);
}

TEST_CASE("full sums are accurate and deterministic across block counts and thread counts") {
  // 1e6 values of 0.1f: a naive float accumulation drifts by ~1 %, ours accumulates in double per block.
  const int64_t n = 1000003;
  TF x = TF::full({n}, 0.1f);
  const double exact = double(n) * double(0.1f);
  CHECK(std::abs(double(gr::sum(x).item()) - exact) <= 1e-7 * exact);
  CHECK(std::abs(double(gr::mean(x).item()) - double(0.1f)) <= 1e-7);
  CHECK(std::abs(double(gr::norm(x).item()) - std::sqrt(double(n)) * double(0.1f)) <= 1e-6 * std::sqrt(double(n)));
  // Double: 3e5 values of 0.1 in blocked partials, well inside the naive bound n*eps*sum.
  TD y = TD::full({300000}, 0.1);
  CHECK(std::abs(gr::sum(y).item() - 30000.0) < 1e-9);
  // Same bits with 1 and 2 threads.
  gr::Generator g(7);
  TF r = TF::randn({n}, g);
  const int before = gr::get_num_threads();
  gr::set_num_threads(1);
  const float s1 = gr::sum(r).item(), n1 = gr::norm(r).item();
  const float d1 = gr::sum(gr::reshape(r, {1000003, 1}), 0).item();
  gr::set_num_threads(2);
  const int64_t calls = gr::detail::multi_block_calls().load();
  const float s2 = gr::sum(r).item(), n2 = gr::norm(r).item();
  CHECK(gr::detail::multi_block_calls().load() > calls);  // the full sum really ran in several blocks
  const float d2 = gr::sum(gr::reshape(r, {1000003, 1}), 0).item();
  gr::set_num_threads(before);
  CHECK(s1 == s2);
  CHECK(n1 == n2);
  CHECK(d1 == d2);
}

TEST_CASE("sum, mean, amax over dims with keepdim") {
  TF x = gradcheck::iota<float>({2, 3, 4});  // x[i][j][k] = 12 i + 4 j + k
  TF s = gr::sum(x, 1);
  CHECK(s.shape() == Shape{2, 4});
  // sum_j (12 i + 4 j + k) = 36 i + 12 + 3 k
  CHECK(s.to_vector() == std::vector<float>{12, 15, 18, 21, 48, 51, 54, 57});
  CHECK(gr::sum(x, -1, true).shape() == Shape{2, 3, 1});
  CHECK(gr::sum(x, -1, true).to_vector() == std::vector<float>{6, 22, 38, 54, 70, 86});
  TF s02 = gr::sum(x, {0, 2});
  CHECK(s02.shape() == Shape{3});
  // sum_{i,k} = 4*12 + 2*4*4 j*... : sum_i sum_k (12 i + 4 j + k) = 4*12 + 8*4 j + 2*6 = 60 + 32 j
  CHECK(s02.to_vector() == std::vector<float>{60, 92, 124});
  CHECK(gr::sum(x, {2, -3}, true).shape() == Shape{1, 3, 1});
  CHECK(gr::sum(x, {0, 1, 2}).dim() == 0);
  CHECK(gr::sum(x, {0, 1, 2}).item() == 276.0f);
  CHECK(gr::mean(x, 2).to_vector() == std::vector<float>{1.5f, 5.5f, 9.5f, 13.5f, 17.5f, 21.5f});
  CHECK(gr::mean(x, {0, 1}).to_vector() == std::vector<float>{10, 11, 12, 13});
  CHECK(gr::amax(x, 1).to_vector() == std::vector<float>{8, 9, 10, 11, 20, 21, 22, 23});
  CHECK(gr::amax(x, {0, 2}, true).shape() == Shape{1, 3, 1});
  CHECK(gr::amax(x, {0, 2}, true).to_vector() == std::vector<float>{15, 19, 23});
  CHECK(gr::amax(x).item() == 23.0f);
  // Non-contiguous input: the transpose of x, reduced over its first dim.
  // sum over k of x^T[k][j][i] = the transpose of sum(x, 2).
  CHECK(gr::sum(gr::transpose(x, 0, 2), 0).to_vector() == std::vector<float>{6, 54, 22, 70, 38, 86});
  // 0-dim input: dim 0 / -1 reduce the single element.
  CHECK(gr::sum(TF::scalar(3), 0).item() == 3.0f);
  CHECK(gr::amax(TF::scalar(3), -1, true).dim() == 0);
  // Empty dims: sums are 0, means NaN.
  CHECK(gr::sum(TF::zeros({2, 0}), 1).to_vector() == std::vector<float>{0, 0});
  CHECK(std::isnan(gr::mean(TF::zeros({2, 0}), 1).to_vector()[0]));
  // NaN wins in amax; Inf passes through sums.
  TF n = TF::from_vector({3}, {1, NAN, 2});
  CHECK(std::isnan(gr::amax(n, 0).item()));
  CHECK(std::isinf(gr::sum(TF::from_vector({2}, {1, INFINITY})).item()));
}

TEST_CASE("reduction errors name the op and the shape") {
  TF x = gradcheck::iota<float>({2, 3});
  CHECK_GR_ERROR(gr::sum(x, std::vector<int64_t>{}), "sum:", "empty dims", "[2,3]");
  CHECK_GR_ERROR(gr::mean(x, std::vector<int64_t>{}), "mean:", "empty dims", "[2,3]");
  CHECK_GR_ERROR(gr::amax(x, std::vector<int64_t>{}), "amax:", "empty dims", "[2,3]");
  CHECK(gr::sum(x, {1}).shape() == Shape{2});
  CHECK(gr::mean(x, int64_t(0), true).shape() == Shape{1, 3});
  CHECK_GR_ERROR(gr::sum(x, 2), "sum:", "dim 2", "[2,3]");
  CHECK_GR_ERROR(gr::mean(x, -3), "mean:", "dim -3", "[2,3]");
  CHECK_GR_ERROR(gr::sum(x, {0, -2}), "sum:", "repeats", "[2,3]");
  CHECK_GR_ERROR(gr::amax(TF::zeros({2, 0}), 1), "amax:", "size 0", "[2,0]");
  CHECK_GR_ERROR(gr::amax(TF::zeros({0})), "amax:", "[0]");
}

TEST_CASE("amax splits the gradient evenly among ties") {
  TD x = TD::from_vector({2, 3}, {1, 5, 5, 2, 2, 2});
  x.requires_grad_(true);
  gr::amax(x, 1).backward(TD::from_vector({2}, {1, 3}));
  CHECK(x.grad().to_vector() == std::vector<double>{0, 0.5, 0.5, 1, 1, 1});
  TD y = TD::from_vector({4}, {3, 1, 3, 3});
  y.requires_grad_(true);
  gr::amax(y).backward();
  auto g = y.grad().to_vector();
  CHECK_CLOSE(g[0], 1.0 / 3, 1e-15);
  CHECK(g[1] == 0.0);
  CHECK_CLOSE(g[3], 1.0 / 3, 1e-15);
}

TEST_CASE("norm's gradient is zero at zero (PyTorch)") {
  TD x = TD::zeros({3});
  x.requires_grad_(true);
  gr::norm(x).backward();
  CHECK(x.grad().to_vector() == std::vector<double>{0, 0, 0});
}

TEST_CASE("gradients of the reductions (double, every element)") {
  using gradcheck::uniform;
  using V = std::vector<TD>;
  TD x = uniform({2, 3, 4}, 11);
  // amax inputs without ties (central differences are only valid away from them).
  TD m = uniform({3, 4, 2}, 13);
  gradcheck::check_all({
      {"sum all", [](const V& v) { return gr::sum(v[0]); }, {x}},
      {"sum all non-contiguous", [](const V& v) { return gr::sum(gr::transpose(v[0], 0, 2)); }, {x}},
      {"mean all", [](const V& v) { return gr::mean(v[0]); }, {x}},
      {"sum dim 1", [](const V& v) { return gr::sum(v[0], 1); }, {x}},
      {"sum dim -1 keepdim", [](const V& v) { return gr::sum(v[0], -1, true); }, {x}},
      {"sum dims {0,2}", [](const V& v) { return gr::sum(v[0], {0, 2}); }, {x}},
      {"sum dims {-1,0} keepdim", [](const V& v) { return gr::sum(v[0], {-1, 0}, true); }, {x}},
      {"sum dims non-contiguous", [](const V& v) { return gr::sum(gr::permute(v[0], {2, 0, 1}), {0, 2}); }, {x}},
      {"sum all dims", [](const V& v) { return gr::sum(v[0], {0, 1, 2}); }, {x}},
      {"mean dim 0", [](const V& v) { return gr::mean(v[0], 0); }, {x}},
      {"mean dims keepdim", [](const V& v) { return gr::mean(v[0], {1, 2}, true); }, {x}},
      {"mean dim -2 of transpose", [](const V& v) { return gr::mean(gr::transpose(v[0], 1, 2), -2); }, {x}},
      {"amax dim 1", [](const V& v) { return gr::amax(v[0], 1); }, {m}},
      {"amax dim -1 keepdim", [](const V& v) { return gr::amax(v[0], -1, true); }, {m}},
      {"amax dims {0,2}", [](const V& v) { return gr::amax(v[0], {0, 2}); }, {m}},
      {"amax all", [](const V& v) { return gr::amax(v[0]); }, {m}},
      {"amax non-contiguous", [](const V& v) { return gr::amax(gr::transpose(v[0], 0, 1), {1}); }, {m}},
      {"norm", [](const V& v) { return gr::norm(v[0]); }, {x}},
      {"norm non-contiguous", [](const V& v) { return gr::norm(gr::transpose(v[0], 0, 1)); }, {x}},
      {"reductions chained", [](const V& v) { return gr::sum(gr::mean(v[0], 2) * gr::amax(v[0], 2)); }, {m}},
  });
}

TEST_CASE("the fast reduction kernel agrees with reduce_dims on every dim pattern, and across thread counts") {
  using gr::detail::acc_t;
  gr::Generator g(5);
  TD x = TD::randn({3, 1, 4, 5, 6}, g);
  auto plus = [](double a, double v) { return a + v; };
  auto fin = [](double a, int64_t) { return a; };
  // Every subset of dims (non-empty), against the plain row-major kernel.
  for (int mask = 1; mask < 32; ++mask) {
    std::vector<bool> red(5);
    for (int d = 0; d < 5; ++d) red[size_t(d)] = (mask >> d) & 1;
    TD a = gr::detail::reduce_dims(x, red, 0.0, plus, fin);
    TD b = gr::detail::reduce_dims_fast(x, red, 0.0, plus, plus, fin);
    REQUIRE(a.shape() == b.shape());
    auto va = a.to_vector(), vb = b.to_vector();
    CHECK_ALL_CLOSE(vb, va, 1e-13, 1e-14);  // atol: a sum of O(1) terms may cancel to near 0 (another order)
    auto pick = [](double m, double v) { return v > m ? v : m; };
    TD c = gr::detail::reduce_dims(x, red, -1e300, pick, fin);
    TD e = gr::detail::reduce_dims_fast(x, red, -1e300, pick, pick, fin);
    CHECK(c.to_vector() == e.to_vector());
  }
  // Large enough to split into many blocks: 1 and 2 threads give the same bits.
  TF y = TF::randn({64, 3000}, g);
  const int before = gr::get_num_threads();
  gr::set_num_threads(1);
  auto s0 = gr::sum(y, 0).to_vector(), s1 = gr::sum(y, 1).to_vector(), m0 = gr::amax(y, 0).to_vector();
  gr::set_num_threads(2);
  CHECK(gr::sum(y, 0).to_vector() == s0);
  CHECK(gr::sum(y, 1).to_vector() == s1);
  CHECK(gr::amax(y, 0).to_vector() == m0);
  gr::set_num_threads(before);
}
