// gt lt ge le eq ne and where: masks, broadcasting, NaN, no gradient through masks, where's gradients and errors.
#include <doctest/doctest.h>

#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/ops/compare.hpp>

#include "elementwise_util.hpp"
#include "gradcheck.hpp"

using namespace ew_test;
namespace gr = gatedrccb;

TEST_CASE("comparisons tensor-tensor give 0/1 masks, NaN compares false") {
  TD a = vec({1, 2, 3, kNaN}), b = vec({2, 2, 1, 1});
  check_values(gr::gt(a, b), {0, 0, 1, 0});
  check_values(gr::lt(a, b), {1, 0, 0, 0});
  check_values(gr::ge(a, b), {0, 1, 1, 0});
  check_values(gr::le(a, b), {1, 1, 0, 0});
  check_values(gr::eq(a, b), {0, 1, 0, 0});
  check_values(gr::ne(a, b), {1, 0, 1, 1});
  check_values(gr::eq(vec({kNaN}), vec({kNaN})), {0});
}

TEST_CASE("comparisons with a scalar and with broadcasting") {
  TD a = vec({-1, 0, 0.5, 2});
  check_values(gr::gt(a, 0), {0, 0, 1, 1});
  check_values(gr::le(a, 0.5), {1, 1, 1, 0});
  check_values(gr::eq(a, 0), {0, 1, 0, 0});
  TF f = TF::from_vector({3}, {0.2f, 0.5f, 0.9f});
  check_values(gr::ge(f, 0.5), {0, 1, 1}, 0);  // double literal on a float tensor
  TD col = TD::from_vector({2, 1}, {1, 3}), row = vec({0, 1, 2, 3});
  TD m = gr::lt(col, row);
  CHECK(m.shape() == gr::Shape{2, 4});
  check_values(m, {0, 0, 1, 1, 0, 0, 0, 0});
  // strided input
  TD base = TD::from_vector({2, 2}, {1, 2, 3, 4});
  check_values(gr::gt(transposed_view(base), 1.5), {0, 1, 1, 1});
}

TEST_CASE("masks are not differentiable") {
  TD a = vec({1, 2, 3}).requires_grad_(true);
  TD m = gr::gt(a, vec({2, 2, 2}));
  CHECK_FALSE(m.requires_grad());
  CHECK_FALSE(gr::eq(a, 2).requires_grad());
  // a mask times the input: the gradient is the mask
  TD y = gr::ge(a, 2) * a;
  y.backward(TD::ones({3}));
  check_values(a.grad(), {0, 1, 1});
}

TEST_CASE("where: broadcasting over all three, non-zero and NaN conditions pick a") {
  TD cond = TD::from_vector({2, 1}, {1, 0});
  TD a = TD::from_vector({1, 3}, {10, 20, 30});
  TD b = TD::scalar(-1);
  TD w = gr::where(cond, a, b);
  CHECK(w.shape() == gr::Shape{2, 3});
  check_values(w, {10, 20, 30, -1, -1, -1});
  check_values(gr::where(vec({kNaN, 0, -2}), vec({1, 2, 3}), vec({4, 5, 6})), {1, 5, 3});
  check_values(gr::where(vec({0, 1}), vec({1, 2}), 0.5), {0.5, 2});
  check_values(gr::where(vec({0, 1}), 7, vec({1, 2})), {1, 7});
  // broadcasting the condition across a strided a
  TD base = TD::from_vector({2, 2}, {1, 2, 3, 4});
  check_values(gr::where(vec({1, 0}), transposed_view(base), TD::zeros({2, 2})), {1, 0, 2, 0});
}

TEST_CASE("where: gradients go to the picked branch, summed over broadcast dims") {
  TD cond = TD::from_vector({2, 1}, {1, 0});
  TD a = TD::from_vector({1, 3}, {10, 20, 30}).requires_grad_(true);
  TD b = TD::scalar(-1).requires_grad_(true);
  TD g = TD::from_vector({2, 3}, {1, 2, 3, 4, 5, 6});
  gr::where(cond, a, b).backward(g);
  check_values(a.grad(), {1, 2, 3});
  check_values(b.grad(), {15});
  CHECK(b.grad().shape() == gr::Shape{});

  using gradcheck::Case;
  using gradcheck::uniform;
  using V = std::vector<TD>;
  TD c1 = gr::gt(uniform({2, 1, 3}, 1), 0);
  std::vector<Case> cases = {
      {"where same shape", [](const V& v) { return gr::where(v[0], v[1], v[2]); },
       {gr::gt(uniform({2, 3}, 2), 0), uniform({2, 3}, 3), uniform({2, 3}, 4)}, {false, true, true}},
      {"where broadcast c[2,1,3] a[4,1] b[3]", [](const V& v) { return gr::where(v[0], v[1], v[2]); },
       {c1, uniform({4, 1}, 5), uniform({3}, 6)}, {false, true, true}},
      {"where only b", [](const V& v) { return gr::where(v[0], v[1], v[2]); },
       {c1, uniform({2, 4, 3}, 7), uniform({1, 3}, 8)}, {false, false, true}},
      {"where scalar branch", [](const V& v) { return gr::where(v[0], v[1], 0.0); }, {c1, uniform({4, 3}, 9)},
       {false, true}},
  };
  gradcheck::check_all(cases);
}

TEST_CASE("errors name the op and the shapes") {
  TD a = TD::zeros({2, 3}), b = TD::zeros({4});
  CHECK_GR_ERROR(gr::gt(a, b), "gt:", "[2,3]", "[4]");
  CHECK_GR_ERROR(gr::eq(b, a), "eq:", "[4]", "[2,3]");
  CHECK_GR_ERROR(gr::where(TD::zeros({2, 1}), a, b), "where:", "[2,1]", "[2,3]", "[4]");
  CHECK_GR_ERROR(gr::where(TD::zeros({5}), a, TD::zeros({3})), "where:", "[5]", "[2,3]", "[3]");
}
