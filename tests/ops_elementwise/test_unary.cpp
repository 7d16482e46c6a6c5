// exp log sqrt abs pow clamp sin cos maximum minimum: hand-computed values, edge cases, gradients at the kinks
// (PyTorch 1.13's values), gradient checks in double and errors.
#include <doctest/doctest.h>

#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/ops/unary.hpp>

#include "elementwise_util.hpp"
#include "gradcheck.hpp"

using namespace ew_test;
namespace gr = gatedrccb;

TEST_CASE("exp, log, sqrt, abs, sin, cos: values and special cases") {
  check_values(gr::exp(vec({0, 1, -kInf, kInf, kNaN})), {1, 2.718281828459045, 0, kInf, kNaN});
  check_values(gr::log(vec({1, 2.718281828459045, 0, -1, kInf})), {0, 1, -kInf, kNaN, kInf});
  check_values(gr::sqrt(vec({4, 0, 2.25, -1, kNaN})), {2, 0, 1.5, kNaN, kNaN});
  check_values(gr::abs(vec({-2, 0, 3, -kInf})), {2, 0, 3, kInf});
  const double pi = 3.141592653589793;
  check_values(gr::sin(vec({0, pi / 2, pi / 6})), {0, 1, 0.5}, 1e-12);
  check_values(gr::cos(vec({0, pi, pi / 3})), {1, -1, 0.5}, 1e-12);
}

TEST_CASE("pow with a scalar exponent") {
  TD x = vec({-2, 0, 0.25, 3});
  check_values(gr::pow(x, 2), {4, 0, 0.0625, 9});
  check_values(gr::pow(x, 3), {-8, 0, 0.015625, 27});
  check_values(gr::pow(x, 0.5), {kNaN, 0, 0.5, 1.7320508075688772});
  check_values(gr::pow(x, 0), {1, 1, 1, 1});  // 0^0 = 1 as std::pow and PyTorch
  check_values(gr::pow(x, -1), {-0.5, kInf, 4, 1.0 / 3});
  check_values(gr::pow(vec({-8}), 1.0 / 3), {kNaN});  // negative base, non-integer exponent
  // float tensors take double literals (the scalar is not deduced)
  TF xf = TF::from_vector({2}, {2.f, 3.f});
  check_values(gr::pow(xf, 2.0), {4, 9}, 1e-7);
}

TEST_CASE("clamp: bounds inclusive in the gradient, NaN passes, lo > hi gives hi as PyTorch") {
  TD x = vec({-2, -1, 0, 1, 2, kNaN});
  check_values(gr::clamp(x, -1, 1), {-1, -1, 0, 1, 1, kNaN});
  check_values(grad_of_sum(x, [](const TD& t) { return gr::clamp(t, -1, 1); }), {0, 1, 1, 1, 0, 0});
  TD y = vec({-2, 0, 1.5, 3});
  check_values(gr::clamp(y, 2, 1), {1, 1, 1, 1});
  check_values(grad_of_sum(y, [](const TD& t) { return gr::clamp(t, 2, 1); }), {0, 0, 0, 0});
  check_values(gr::clamp_min(y, 0), {0, 0, 1.5, 3});
  check_values(gr::clamp_max(y, 0), {-2, 0, 0, 0});
  check_values(grad_of_sum(y, [](const TD& t) { return gr::clamp_min(t, 0); }), {0, 1, 1, 1});
  check_values(grad_of_sum(y, [](const TD& t) { return gr::clamp_max(t, 0); }), {1, 1, 0, 0});
  TF f = TF::from_vector({3}, {-0.5f, 0.25f, 7.f});
  check_values(gr::clamp(f, 0, 1), {0, 0.25, 1}, 0);  // int literals compile for Tensor<float>
}

TEST_CASE("gradients at the special points are PyTorch's") {
  check_values(grad_of_sum(vec({-3, 0, 2}), [](const TD& t) { return gr::abs(t); }), {-1, 0, 1});
  check_values(grad_of_sum(vec({0, 4}), [](const TD& t) { return gr::sqrt(t); }), {kInf, 0.25});
  check_values(grad_of_sum(vec({0, -2, 5}), [](const TD& t) { return gr::pow(t, 0); }), {0, 0, 0});
  check_values(grad_of_sum(vec({0, -2}), [](const TD& t) { return gr::pow(t, 2); }), {0, -4});
  check_values(grad_of_sum(vec({0, 4}), [](const TD& t) { return gr::pow(t, 0.5); }), {kInf, 0.25});
  check_values(grad_of_sum(vec({0, 1}), [](const TD& t) { return gr::log(t); }), {kInf, 1});
}

TEST_CASE("maximum and minimum: broadcasting, NaN, ties split the gradient") {
  TD a = TD::from_vector({2, 1}, {1, 5});
  TD b = vec({0, 1, 7});
  check_values(gr::maximum(a, b), {1, 1, 7, 5, 5, 7});
  check_values(gr::minimum(a, b), {0, 1, 1, 0, 1, 5});
  CHECK(gr::maximum(a, b).shape() == gr::Shape{2, 3});
  check_values(gr::maximum(vec({kNaN, 1}), vec({1, kNaN})), {kNaN, kNaN});
  check_values(gr::minimum(vec({kNaN, 1}), vec({1, kNaN})), {kNaN, kNaN});

  // PyTorch 1.13: x = [-3, 0, 3, 1, 2], y = [1, 0, 2, 1, nan]
  TD x = vec({-3, 0, 3, 1, 2}), y = vec({1, 0, 2, 1, kNaN});
  for (bool is_max : {true, false}) {
    CAPTURE(is_max);
    TD xl = x.clone().requires_grad_(true), yl = y.clone().requires_grad_(true);
    TD out = is_max ? gr::maximum(xl, yl) : gr::minimum(xl, yl);
    out.backward(TD::ones(out.shape()));
    if (is_max) {
      check_values(xl.grad(), {0, 0.5, 1, 0.5, 1});
      check_values(yl.grad(), {1, 0.5, 0, 0.5, 1});
    } else {
      check_values(xl.grad(), {1, 0.5, 0, 0.5, 1});
      check_values(yl.grad(), {0, 0.5, 1, 0.5, 1});
    }
  }
  // A broadcast operand sums its gradient: a [2,1] against b [3] with a tie at (0, 1).
  TD al = a.clone().requires_grad_(true), bl = b.clone().requires_grad_(true);
  gr::maximum(al, bl).backward(TD::ones({2, 3}));
  check_values(al.grad(), {1.5, 2});
  check_values(bl.grad(), {0, 0.5, 2});
}

TEST_CASE("strided (non-contiguous) inputs give the same values as their contiguous copies") {
  TD base = gradcheck::uniform({3, 4}, 11, 0.1, 2);
  TD v = transposed_view(base);
  REQUIRE_FALSE(v.is_contiguous());
  TD c = v.contiguous();
  CHECK(gr::exp(v).to_vector() == gr::exp(c).to_vector());
  CHECK(gr::pow(v, 1.7).to_vector() == gr::pow(c, 1.7).to_vector());
  CHECK(gr::clamp(v, 0.5, 1.5).to_vector() == gr::clamp(c, 0.5, 1.5).to_vector());
  TD other = gradcheck::uniform({4, 3}, 12, 0.1, 2);
  CHECK(gr::maximum(v, other).to_vector() == gr::maximum(c, other).to_vector());
}

TEST_CASE("gradient checks in double") {
  using gradcheck::Case;
  using gradcheck::uniform;
  using V = std::vector<TD>;
  TD pos = uniform({2, 3, 2}, 1, 0.5, 2.0);
  TD any = uniform({2, 3, 2}, 2, -2.0, 2.0);
  TD nz = away_from(any, {0.0});
  std::vector<Case> cases = {
      {"exp", [](const V& v) { return gr::exp(v[0]); }, {any}},
      {"log", [](const V& v) { return gr::log(v[0]); }, {pos}},
      {"sqrt", [](const V& v) { return gr::sqrt(v[0]); }, {pos}},
      {"abs", [](const V& v) { return gr::abs(v[0]); }, {nz}},
      {"sin", [](const V& v) { return gr::sin(v[0]); }, {any}},
      {"cos", [](const V& v) { return gr::cos(v[0]); }, {any}},
      {"pow 2", [](const V& v) { return gr::pow(v[0], 2); }, {any}},
      {"pow 3", [](const V& v) { return gr::pow(v[0], 3); }, {any}},
      {"pow 0.5", [](const V& v) { return gr::pow(v[0], 0.5); }, {pos}},
      {"pow -1.5", [](const V& v) { return gr::pow(v[0], -1.5); }, {pos}},
      {"pow 2.7", [](const V& v) { return gr::pow(v[0], 2.7); }, {pos}},
      {"pow 0", [](const V& v) { return gr::pow(v[0], 0); }, {any}},
      {"clamp", [](const V& v) { return gr::clamp(v[0], -0.75, 1.25); }, {away_from(any, {-0.75, 1.25})}},
      {"clamp_min", [](const V& v) { return gr::clamp_min(v[0], 0.3); }, {away_from(any, {0.3})}},
      {"clamp_max", [](const V& v) { return gr::clamp_max(v[0], 0.3); }, {away_from(any, {0.3})}},
      {"maximum same shape", [](const V& v) { return gr::maximum(v[0], v[1]); }, {any, uniform({2, 3, 2}, 3, -2, 2)}},
      {"minimum same shape", [](const V& v) { return gr::minimum(v[0], v[1]); }, {any, uniform({2, 3, 2}, 4, -2, 2)}},
      {"maximum broadcast [2,1,3] x [4,1]",
       [](const V& v) { return gr::maximum(v[0], v[1]); },
       {uniform({2, 1, 3}, 5, -1, 1), uniform({4, 1}, 6, -1, 1)}},
      {"minimum broadcast [3] x [2,3]",
       [](const V& v) { return gr::minimum(v[0], v[1]); },
       {uniform({3}, 7, -1, 1), uniform({2, 3}, 8, -1, 1)}},
      {"maximum, only b differentiable",
       [](const V& v) { return gr::maximum(v[0], v[1]); },
       {uniform({2, 3}, 9, -1, 1), uniform({1, 3}, 10, -1, 1)},
       {false, true}},
      {"chain: sqrt(exp(x)) * cos(x)", [](const V& v) { return gr::sqrt(gr::exp(v[0])) * gr::cos(v[0]); }, {any}},
      {"0-dim", [](const V& v) { return gr::exp(v[0]) * gr::log(v[0]); }, {TD::scalar(1.3)}},
  };
  gradcheck::check_all(cases);
}

TEST_CASE("empty tensors map to empty tensors") {
  TD e = TD::zeros({0, 3});
  CHECK(gr::exp(e).shape() == gr::Shape{0, 3});
  CHECK(gr::maximum(e, vec({1, 2, 3})).shape() == gr::Shape{0, 3});
}

TEST_CASE("errors name the op and the shapes") {
  TD a = TD::zeros({2, 3}), b = TD::zeros({4});
  CHECK_GR_ERROR(gr::maximum(a, b), "maximum:", "[2,3]", "[4]");
  CHECK_GR_ERROR(gr::minimum(b, a), "minimum:", "[4]", "[2,3]");
  CHECK_GR_ERROR(gr::exp(TD()), "undefined");
}
