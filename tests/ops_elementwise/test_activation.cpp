// relu leaky_relu sigmoid tanh elu gelu hardswish softplus: hand-computed values, the gradients at the kinks that
// PyTorch 1.13 gives, and gradient checks in double away from the kinks.
#include <doctest/doctest.h>

#include <gatedrccb/ops/activation.hpp>
#include <gatedrccb/ops/arithmetic.hpp>

#include "elementwise_util.hpp"
#include "gradcheck.hpp"

using namespace ew_test;
namespace gr = gatedrccb;

TEST_CASE("forward values") {
  check_values(gr::relu(vec({-1, 0, 2, kNaN, -kInf})), {0, 0, 2, kNaN, 0});
  check_values(gr::leaky_relu(vec({-2, 0, 3})), {-0.02, 0, 3});
  check_values(gr::leaky_relu(vec({-2, 3}), 0.2), {-0.4, 3});
  check_values(gr::sigmoid(vec({0, -kInf, kInf, 2})), {0.5, 0, 1, 1 / (1 + std::exp(-2.0))});
  check_values(gr::sigmoid(vec({-800})), {0});  // exp overflows to inf: 1 / inf
  check_values(gr::tanh(vec({0, 1, -kInf})), {0, 0.7615941559557649, -1});
  // elu: alpha * (e^x - 1) below 0
  check_values(gr::elu(vec({-1, 0, 2})), {-0.6321205588285577, 0, 2});
  check_values(gr::elu(vec({-1}), 2), {-1.2642411176571153});
  // gelu(x) = x * Phi(x): Phi(1) = 0.8413447460685429, Phi(-1) = 0.15865525393145707
  check_values(gr::gelu(vec({0, 1, -1, 3})), {0, 0.8413447460685429, -0.15865525393145707, 3 * 0.9986501019683699},
               1e-14);
  // hardswish: 0 below -3, x (x+3)/6 between, x above 3
  check_values(gr::hardswish(vec({-4, -3, -1, 0, 1, 3, 4})), {0, 0, -1.0 / 3, 0, 2.0 / 3, 3, 4});
  // softplus = log(1 + e^x); identity above the threshold 20; tiny but positive far below
  check_values(gr::softplus(vec({0, 1, 20.5, -100})),
               {0.6931471805599453, 1.3132616875182228, 20.5, 3.720075976020836e-44}, 1e-13);
  check_values(gr::softplus(vec({1}), 2, 20), {std::log1p(std::exp(2.0)) / 2});
  check_values(gr::softplus(vec({11}), 2, 20), {11});  // beta x = 22 > 20
  TF f = TF::from_vector({2}, {-1.f, 1.f});
  check_values(gr::leaky_relu(f, 0.5), {-0.5, 1}, 0);
  check_values(gr::elu(f, 1), {-0.6321205588285577, 1}, 1e-6);
}

TEST_CASE("float results stay finite where double ones do") {
  TF x = TF::from_vector({4}, {-100.f, -30.f, 30.f, 100.f});
  for (auto y : {gr::sigmoid(x), gr::tanh(x), gr::softplus(x), gr::gelu(x), gr::elu(x)})
    for (float v : y.to_vector()) CHECK(std::isfinite(v));
}

TEST_CASE("gradients at the kinks are PyTorch's") {
  TD x = vec({-3, 0, 3});
  check_values(grad_of_sum(x, [](const TD& t) { return gr::relu(t); }), {0, 0, 1});
  check_values(grad_of_sum(x, [](const TD& t) { return gr::leaky_relu(t); }), {0.01, 0.01, 1});
  check_values(grad_of_sum(x, [](const TD& t) { return gr::elu(t, 2); }), {2 * std::exp(-3.0), 2, 1});
  check_values(grad_of_sum(x, [](const TD& t) { return gr::hardswish(t); }), {-0.5, 0.5, 1.5});
  check_values(grad_of_sum(vec({-3.5, 3.5}), [](const TD& t) { return gr::hardswish(t); }), {0, 1});
  check_values(grad_of_sum(vec({0, 25}), [](const TD& t) { return gr::softplus(t); }), {0.5, 1});
  check_values(grad_of_sum(vec({0}), [](const TD& t) { return gr::gelu(t); }), {0.5});
  check_values(grad_of_sum(vec({0}), [](const TD& t) { return gr::sigmoid(t); }), {0.25});
  check_values(grad_of_sum(vec({0}), [](const TD& t) { return gr::tanh(t); }), {1});
  // hand derivative of gelu at 1: Phi(1) + phi(1) = 0.8413447460685429 + 0.24197072451914337
  check_values(grad_of_sum(vec({1}), [](const TD& t) { return gr::gelu(t); }), {1.0833154705876864}, 1e-14);
}

TEST_CASE("gradient checks in double, away from the kinks") {
  using gradcheck::Case;
  using gradcheck::uniform;
  using V = std::vector<TD>;
  TD any = uniform({2, 3, 4}, 21, -4, 4);
  TD nz = away_from(any, {0.0});
  std::vector<Case> cases = {
      {"relu", [](const V& v) { return gr::relu(v[0]); }, {nz}},
      {"leaky_relu", [](const V& v) { return gr::leaky_relu(v[0]); }, {nz}},
      {"leaky_relu 0.3", [](const V& v) { return gr::leaky_relu(v[0], 0.3); }, {nz}},
      {"sigmoid", [](const V& v) { return gr::sigmoid(v[0]); }, {any}},
      {"tanh", [](const V& v) { return gr::tanh(v[0]); }, {any}},
      {"elu", [](const V& v) { return gr::elu(v[0]); }, {nz}},
      {"elu 0.5", [](const V& v) { return gr::elu(v[0], 0.5); }, {nz}},
      {"gelu", [](const V& v) { return gr::gelu(v[0]); }, {any}},
      {"hardswish", [](const V& v) { return gr::hardswish(v[0]); }, {away_from(any, {-3.0, 3.0})}},
      {"softplus", [](const V& v) { return gr::softplus(v[0]); }, {any}},
      {"softplus beta 2 threshold 3", [](const V& v) { return gr::softplus(v[0], 2, 3); },
       {away_from(any, {1.5})}},
      {"softplus above threshold", [](const V& v) { return gr::softplus(v[0]); }, {uniform({5}, 22, 21, 30)}},
      {"chain gelu(tanh(x)) * sigmoid(x)", [](const V& v) { return gr::gelu(gr::tanh(v[0])) * gr::sigmoid(v[0]); },
       {any}},
  };
  gradcheck::check_all(cases);
}

TEST_CASE("strided inputs") {
  TD base = gradcheck::uniform({3, 5}, 23, -4, 4);
  TD v = transposed_view(base);
  TD c = v.contiguous();
  CHECK(gr::gelu(v).to_vector() == gr::gelu(c).to_vector());
  CHECK(gr::hardswish(v).to_vector() == gr::hardswish(c).to_vector());
  CHECK(gr::relu(v).to_vector() == gr::relu(c).to_vector());
}
