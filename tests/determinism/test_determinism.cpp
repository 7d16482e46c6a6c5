// Bitwise-identical results for 1 and 2 threads (docs/ARCHITECTURE.md: block boundaries depend only on the sizes).
// A small network-like computation with its backward: linear (tiled GEMM), a chain of elementwise ops, a plain
// matmul, a batched matmul of many small products (blocks of whole products), softmax, and sums/means over dims
// and in full. The sizes are chosen so that parallel_for really cuts the work into several blocks, and the test
// asserts that it did. A second case runs conv2d and group_norm, whose backward sums per-block partials. Without OpenMP everything runs serially; the test then still checks that setting 2 threads
// changes nothing and says so.
#include <doctest/doctest.h>

#include <cstring>
#include <vector>

#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/activation.hpp>
#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/ops/conv2d.hpp>
#include <gatedrccb/ops/gemm.hpp>
#include <gatedrccb/ops/kernels.hpp>
#include <gatedrccb/ops/matmul.hpp>
#include <gatedrccb/ops/norm.hpp>
#include <gatedrccb/ops/reduce.hpp>
#include <gatedrccb/ops/shape_ops.hpp>
#include <gatedrccb/ops/softmax.hpp>
#include <gatedrccb/ops/unary.hpp>

#include "gradcheck.hpp"

namespace gr = gatedrccb;
using TF = gr::Tensor<float>;

namespace {

struct Result {
  std::vector<std::vector<float>> values;  // outputs, then the gradients of every leaf
  int64_t multi_block_calls = 0;           // parallel_for calls that made more than one block
};

Result run(int threads) {
  const int before = gr::get_num_threads();
  gr::set_num_threads(threads);
  gr::Generator gen(2024);
  TF x = TF::randn({256, 384}, gen);
  TF w1 = TF::randn({256, 384}, gen) * 0.05f;
  TF b1 = TF::randn({256}, gen);
  TF w2 = TF::randn({256, 128}, gen) * 0.05f;
  for (TF* t : {&x, &w1, &b1, &w2}) t->requires_grad_(true);
  const int64_t calls0 = gr::detail::multi_block_calls().load();

  TF h = gr::linear(x, w1, b1);                                   // 256×256: two GEMM tiles
  TF a = gr::tanh(h) * gr::sigmoid(h) + gr::relu(h) * 0.5f;       // 65536 elements: several blocks each
  a = gr::exp(-gr::abs(a) * 0.1f) * a;
  TF y = gr::matmul(a, w2);                                       // 256×128
  TF r = gr::reshape(y, {128, 16, 16});
  TF att = gr::softmax(gr::matmul(r, gr::transpose(r, 1, 2)), -1);  // 128 products of 16×16·16×16
  TF loss = gr::mean(att * gr::matmul(att, r)) + gr::sum(gr::mean(y * y, 0)) * 0.01f +
            gr::sum(gr::sum(a, 1) * 0.001f);
  loss.backward();

  Result res;
  res.multi_block_calls = gr::detail::multi_block_calls().load() - calls0;
  for (const TF* t : {&loss, &y, &att})
    res.values.push_back(t->to_vector());
  for (const TF* t : {&x, &w1, &b1, &w2}) res.values.push_back(t->grad().to_vector());
  gr::set_num_threads(before);
  return res;
}

// Convolution and normalisation: their weight gradients and statistics are per-block partial sums combined in
// block order, the place where a thread-dependent split would change the bits.
Result run_conv(int threads) {
  const int before = gr::get_num_threads();
  gr::set_num_threads(threads);
  gr::Generator gen(7);
  TF x = TF::randn({2, 8, 32, 32}, gen);
  TF w = TF::randn({16, 8, 3, 3}, gen) * 0.1f;
  TF b = TF::randn({16}, gen);
  TF gw = TF::randn({16}, gen);
  TF gb = TF::randn({16}, gen);
  for (TF* t : {&x, &w, &b, &gw, &gb}) t->requires_grad_(true);
  const int64_t calls0 = gr::detail::multi_block_calls().load();
  TF c = gr::conv2d(x, w, b, 1, 1);                 // 2×16×32×32
  TF n = gr::gelu(gr::group_norm(c, 4, gw, gb));
  TF loss = gr::mean(n * n) + gr::sum(gr::mean(c, {0, 2, 3}));
  loss.backward();
  Result res;
  res.multi_block_calls = gr::detail::multi_block_calls().load() - calls0;
  for (const TF* t : {&loss, &n}) res.values.push_back(t->to_vector());
  for (const TF* t : {&x, &w, &b, &gw, &gb}) res.values.push_back(t->grad().to_vector());
  gr::set_num_threads(before);
  return res;
}

bool bitwise_equal(const std::vector<float>& a, const std::vector<float>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0;
}

}  // namespace

TEST_CASE("1 and 2 threads give bitwise-identical forward and backward results") {
  const Result one = run(1);
  const Result two = run(2);
  // The computation was cut into blocks: GEMM tiles, elementwise blocks, reductions, batches of products.
  CHECK(one.multi_block_calls >= 10);
  CHECK(two.multi_block_calls == one.multi_block_calls);
  if (!gr::has_openmp()) MESSAGE("built without OpenMP: 2 threads run serially; checking serial equality only");
  REQUIRE(one.values.size() == two.values.size());
  const char* names[] = {"loss", "y", "att", "grad x", "grad w1", "grad b1", "grad w2"};
  for (size_t i = 0; i < one.values.size(); ++i) {
    CAPTURE(names[i]);
    CHECK(!one.values[i].empty());
    CHECK(bitwise_equal(one.values[i], two.values[i]));
  }
  // And a rerun on 2 threads repeats itself exactly (no dependence on scheduling).
  const Result again = run(2);
  for (size_t i = 0; i < one.values.size(); ++i) CHECK(bitwise_equal(two.values[i], again.values[i]));
}

TEST_CASE("conv2d and group_norm with their backward: bitwise-identical for 1 and 2 threads") {
  const Result one = run_conv(1);
  const Result two = run_conv(2);
  CHECK(one.multi_block_calls >= 4);
  CHECK(two.multi_block_calls == one.multi_block_calls);
  if (!gr::has_openmp()) MESSAGE("built without OpenMP: 2 threads run serially; checking serial equality only");
  REQUIRE(one.values.size() == two.values.size());
  const char* names[] = {"loss", "out", "grad x", "grad w", "grad b", "grad gn weight", "grad gn bias"};
  for (size_t i = 0; i < one.values.size(); ++i) {
    CAPTURE(names[i]);
    CHECK(!one.values[i].empty());
    CHECK(bitwise_equal(one.values[i], two.values[i]));
  }
}

TEST_CASE("the GEMM tiles and the elementwise blocks really split at these sizes") {
  CHECK(gr::detail::gemm_tiling(256, 256, 384).tiles() == 2);
  CHECK(gr::num_blocks(0, 256 * 256, gr::detail::kElemGrain) >= 4);
}
