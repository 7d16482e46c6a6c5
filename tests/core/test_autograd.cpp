// The autograd engine: recording rules, accumulation, graph freeing, NoGradGuard, detach, retain_grad, anomaly mode.
#include <doctest/doctest.h>

#include <cmath>
#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/arithmetic.hpp>

#include "gradcheck.hpp"

using gatedrccb::Tensor;
using TF = Tensor<float>;
using TD = Tensor<double>;

TEST_CASE("nothing is recorded when no input requires grad or under NoGradGuard") {
  auto a = TF::ones({3}), b = TF::ones({3});
  auto c = a * b + 1.0f;
  CHECK_FALSE(c.requires_grad());
  CHECK(c.grad_fn_name().empty());
  a.requires_grad_();
  {
    gatedrccb::NoGradGuard ng;
    CHECK_FALSE(gatedrccb::is_grad_enabled());
    auto d = a * b;
    CHECK_FALSE(d.requires_grad());
  }
  CHECK(gatedrccb::is_grad_enabled());
  auto e = a * b;
  CHECK(e.requires_grad());
  CHECK(e.grad_fn_name() == "mul");
  CHECK_FALSE(e.is_leaf());
  CHECK(a.is_leaf());
}

TEST_CASE("gradients accumulate across backward calls and through shared subexpressions") {
  auto x = TD::from_vector({2}, {3, -1});
  x.requires_grad_();
  auto y = x * x;      // dy/dx = 2x
  auto z = y + y * x;  // x^2 + x^3: dz/dx = 2x + 3x^2
  z.backward(TD::ones({2}));
  CHECK(x.grad().to_vector() == std::vector<double>{6 + 27, -2 + 3});
  auto w = x * 2.0;  // a fresh graph: adds 2 to every element
  w.backward(TD::ones({2}));
  CHECK(x.grad().to_vector() == std::vector<double>{35, 3});
  x.zero_grad();
  CHECK(x.grad().to_vector() == std::vector<double>{0, 0});
}

TEST_CASE("the same tensor twice as inputs of one op gets both contributions") {
  auto x = TD::from_vector({1}, {4});
  x.requires_grad_();
  (x * x).backward(TD::ones({1}));
  CHECK(x.grad().item() == 8);
}

TEST_CASE("a second backward through a freed graph throws a clear error") {
  auto x = TF::ones({2});
  x.requires_grad_();
  auto y = x * 3.0f;
  auto z = y * y;
  z.backward(TF::ones({2}));
  CHECK_GR_ERROR(z.backward(TF::ones({2})), "backward:", "already freed");
  auto w = y + 1.0f;  // y's node was freed by the first backward
  CHECK_GR_ERROR(w.backward(TF::ones({2})), "backward:", "'mul_scalar'");
}

TEST_CASE("backward on a non-scalar without grad_output, a mis-shaped grad_output, and a tensor without grad throw") {
  auto x = TF::ones({2, 2});
  x.requires_grad_();
  auto y = x * 2.0f;
  CHECK_GR_ERROR(y.backward(), "backward:", "[2,2]", "grad_output");
  CHECK_GR_ERROR(y.backward(TF::ones({4})), "backward:", "[4]", "[2,2]");
  CHECK_GR_ERROR(TF::ones({1}).backward(), "backward:", "does not require grad");
  CHECK_GR_ERROR(y.requires_grad_(false), "requires_grad_:", "only leaf");
}

TEST_CASE("backward() on a one-element tensor seeds with one; 0-dim tensors work") {
  auto x = TD::scalar(3.0);
  x.requires_grad_();
  auto y = x * x * x;
  CHECK(y.dim() == 0);
  y.backward();
  CHECK(x.grad().item() == 27);
  CHECK(x.grad().dim() == 0);
}

TEST_CASE("detach cuts the graph but shares storage") {
  auto x = TF::from_vector({2}, {1, 2});
  x.requires_grad_();
  auto d = (x * 2.0f).detach();
  CHECK_FALSE(d.requires_grad());
  auto y = x * d;  // d is a constant here
  y.backward(TF::ones({2}));
  CHECK(x.grad().to_vector() == std::vector<float>{2, 4});
  auto e = x.detach();
  CHECK(e.shares_storage(x));
}

TEST_CASE("retain_grad keeps the gradient of an intermediate tensor; leaves only otherwise") {
  auto x = TD::from_vector({2}, {1, 2});
  x.requires_grad_();
  auto y = x * 3.0;
  y.retain_grad();
  auto u = x * 5.0;
  auto z = y * y + u;
  z.backward(TD::ones({2}));
  CHECK(y.grad().to_vector() == std::vector<double>{6, 12});
  CHECK_FALSE(u.grad().defined());
  CHECK(x.grad().to_vector() == std::vector<double>{18 + 5, 36 + 5});
  CHECK_GR_ERROR(TD::ones({1}).retain_grad(), "retain_grad:");
}

TEST_CASE("broadcast operands receive gradients summed over the broadcast dims") {
  auto a = TD::from_vector({2, 3}, {1, 2, 3, 4, 5, 6});
  auto b = TD::from_vector({3}, {10, 20, 30});
  auto s = TD::scalar(2);
  a.requires_grad_();
  b.requires_grad_();
  s.requires_grad_();
  auto y = (a * b) / s;
  y.backward(TD::ones({2, 3}));
  CHECK(b.grad().to_vector() == std::vector<double>{2.5, 3.5, 4.5});
  CHECK(a.grad().to_vector() == std::vector<double>{5, 10, 15, 5, 10, 15});
  // d/ds sum(a*b/s) = -sum(a*b)/s^2
  CHECK_CLOSE(s.grad().item(), -(10 + 40 + 90 + 40 + 100 + 180) / 4.0, 1e-15);
}

TEST_CASE("anomaly mode names the op whose gradient is not finite") {
  auto x = TD::from_vector({2}, {0, 1});
  x.requires_grad_();
  auto y = 1.0 / x;  // d/dx = -1/x^2: -inf at 0
  gatedrccb::detect_anomaly(true);
  CHECK_GR_ERROR(y.backward(TD::ones({2})), "backward:", "anomaly", "'rdiv_scalar'");
  gatedrccb::detect_anomaly(false);
  auto x2 = TD::from_vector({2}, {0, 1});
  x2.requires_grad_();
  (1.0 / x2).backward(TD::ones({2}));  // without anomaly mode the Inf passes through, as in PyTorch
  CHECK(std::isinf(x2.grad().to_vector()[0]));
}

TEST_CASE("deep chains do not recurse: 100000 nodes backward fine") {
  auto x = TD::scalar(1.0);
  x.requires_grad_();
  auto y = x;
  for (int i = 0; i < 100000; ++i) y = y + 1e-5;
  y.backward();
  CHECK(x.grad().item() == 1.0);
  CHECK_CLOSE(y.item(), 2.0, 1e-10);  // 1e5 additions, each rounding by at most 2⁻⁵³·2: below 2.2e-11
}

TEST_CASE("a deep graph dropped without backward is freed without recursion") {
  auto x = TF::scalar(1.0f);
  x.requires_grad_();
  {
    auto y = x;
    for (int i = 0; i < 300000; ++i) y = y * 1.0f;
    CHECK(y.requires_grad());
  }  // destroying y frees 300000 nodes
  CHECK(x.requires_grad());
}

TEST_CASE("arithmetic: gradient check of every operator, with broadcasting and scalars on both sides") {
  using gradcheck::Case;
  using V = std::vector<TD>;
  auto A = gradcheck::uniform({2, 3}, 1), B = gradcheck::uniform({3}, 2, 0.5, 2.0), C = gradcheck::uniform({2, 1}, 3, 0.5, 2);
  gradcheck::check_all({
      Case{"add", [](const V& v) { return v[0] + v[1]; }, {A, B}},
      Case{"sub", [](const V& v) { return v[0] - v[1]; }, {A, C}},
      Case{"mul", [](const V& v) { return v[0] * v[1]; }, {C, B}},
      Case{"div", [](const V& v) { return v[0] / v[1]; }, {A, B}},
      Case{"div broadcast both", [](const V& v) { return v[0] / v[1]; }, {C, B}},
      Case{"neg", [](const V& v) { return -v[0]; }, {A}},
      Case{"scalar ops", [](const V& v) { return (2.0 - v[0]) * 3.0 + v[0] / 4.0 - 1.5 + (0.5 + v[0]); }, {A}},
      Case{"rdiv", [](const V& v) { return 2.0 / v[0]; }, {B}},
      Case{"mul, one side constant", [](const V& v) { return v[0] * v[1]; }, {A, B}, {true, false}},
  });
}

TEST_CASE("arithmetic: forward values and shape errors") {
  auto a = TF::from_vector({2, 1}, {1, 2});
  auto b = TF::from_vector({1, 3}, {10, 20, 30});
  CHECK((a + b).to_vector() == std::vector<float>{11, 21, 31, 12, 22, 32});
  CHECK((a * b).shape() == gatedrccb::Shape{2, 3});
  CHECK((b / 10.0).to_vector() == std::vector<float>{1, 2, 3});
  CHECK((60.0 / b).to_vector() == std::vector<float>{6, 3, 2});
  CHECK((1 - a).to_vector() == std::vector<float>{0, -1});
  CHECK_GR_ERROR(TF::ones({2, 3}) + TF::ones({4}), "add:", "[2,3]", "[4]");
  CHECK_GR_ERROR(TF::ones({2, 3}) * TF::ones({3, 2}), "mul:", "[2,3]", "[3,2]");
  CHECK_GR_ERROR(TF::ones({2}) - TF::ones({3}), "sub:");
  CHECK_GR_ERROR(TF::ones({2}) / TF::ones({3}), "div:");
}
