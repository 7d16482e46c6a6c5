// batch_norm, instance_norm, layer_norm, group_norm: hand-computed forwards, PyTorch's running-stat update over
// several steps, the single-value error, gradients in double across options, thread determinism.
#include <doctest/doctest.h>

#include <cmath>

#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/ops/norm.hpp>

#include "gradcheck.hpp"

using gatedrccb::Shape;
using gatedrccb::Tensor;
using TD = Tensor<double>;
using TF = Tensor<float>;
using gradcheck::uniform;

namespace {
void check_close(const std::vector<double>& a, const std::vector<double>& b, double tol = 1e-12) {
  REQUIRE(a.size() == b.size());
  for (size_t i = 0; i < a.size(); ++i) CHECK_MESSAGE(std::abs(a[i] - b[i]) <= tol, i << ": " << a[i] << " vs " << b[i]);
}
// Straightforward double reference: normalise each group given by a function idx -> group over all elements.
}  // namespace

TEST_CASE("batch_norm training: batch statistics, affine, hand-computed") {
  // N=2, C=1, L=2: values 1,2,3,4 -> mean 2.5, biased var 1.25.
  auto x = TD::from_vector({2, 1, 2}, {1, 2, 3, 4});
  auto w = TD::from_vector({1}, {2}), b = TD::from_vector({1}, {1});
  auto y = gatedrccb::batch_norm(x, TD(), TD(), w, b, true, 0.1, 0.0);
  const double s = 1 / std::sqrt(1.25);
  check_close(y.to_vector(), {1 - 3 * s, 1 - s, 1 + s, 1 + 3 * s});
}

TEST_CASE("batch_norm running statistics after several steps match PyTorch's update (unbiased variance)") {
  auto rm = TD::zeros({1}), rv = TD::ones({1});
  // step 1: mean 2.5, unbiased var 5/3 -> rm 0.25, rv 0.9 + 1/6 = 16/15
  gatedrccb::batch_norm(TD::from_vector({2, 1, 2}, {1, 2, 3, 4}), rm, rv, TD(), TD(), true, 0.1, 1e-5);
  CHECK_CLOSE(rm.item(), 0.25, 1e-14);
  CHECK_CLOSE(rv.item(), 16.0 / 15, 1e-14);
  // step 2: mean 1, unbiased var 4/3 -> rm 0.325, rv 14.4/15 + 2/15 = 16.4/15
  gatedrccb::batch_norm(TD::from_vector({2, 1, 2}, {0, 0, 2, 2}), rm, rv, TD(), TD(), true, 0.1, 1e-5);
  CHECK_CLOSE(rm.item(), 0.325, 1e-14);
  CHECK_CLOSE(rv.item(), 16.4 / 15, 1e-14);
  // step 3: constant 5, var 0, momentum 0.5 -> rm 0.1625 + 2.5 = 2.6625, rv 8.2/15
  gatedrccb::batch_norm(TD::from_vector({2, 1, 2}, {5, 5, 5, 5}), rm, rv, TD(), TD(), true, 0.5, 1e-5);
  CHECK_CLOSE(rm.item(), 2.6625, 1e-14);
  CHECK_CLOSE(rv.item(), 8.2 / 15, 1e-14);
  // eval leaves them alone
  gatedrccb::batch_norm(TD::from_vector({2, 1, 2}, {9, 9, 9, 7}), rm, rv, TD(), TD(), false);
  CHECK_CLOSE(rm.item(), 2.6625, 1e-14);
}

TEST_CASE("batch_norm running stats per channel in float, 4-D input") {
  // C=2, N=1, 2x2 planes: channel 0 = 0,1,2,3 (mean 1.5, unbiased var 5/3); channel 1 = 4 x 10 (var 0)
  auto x = TF::from_vector({1, 2, 2, 2}, {0, 1, 2, 3, 10, 10, 10, 10});
  auto rm = TF::from_vector({2}, {1, 1}), rv = TF::from_vector({2}, {2, 2});
  gatedrccb::batch_norm(x, rm, rv, TF(), TF(), true, 0.2f, 1e-5f);
  CHECK_CLOSE(rm.to_vector()[0], 0.8 * 1 + 0.2 * 1.5, 1e-6);
  CHECK_CLOSE(rm.to_vector()[1], 0.8 * 1 + 0.2 * 10, 1e-6);
  CHECK_CLOSE(rv.to_vector()[0], 0.8 * 2 + 0.2 * 5.0 / 3, 1e-6);
  CHECK_CLOSE(rv.to_vector()[1], 1.6, 1e-6);
}

TEST_CASE("batch_norm eval normalises with the running statistics") {
  auto x = TD::from_vector({3, 1}, {1, 3, 5});
  auto rm = TD::from_vector({1}, {1}), rv = TD::from_vector({1}, {3});
  auto y = gatedrccb::batch_norm(x, rm, rv, TD::from_vector({1}, {3}), TD::from_vector({1}, {-1}), false, 0.1, 1.0);
  check_close(y.to_vector(), {-1, 2, 5});
  // N = 1, 1x1 maps are fine in eval mode
  auto y1 = gatedrccb::batch_norm(TD::from_vector({1, 1, 1, 1}, {5}), rm, rv, TD(), TD(), false, 0.1, 1.0);
  check_close(y1.to_vector(), {2});
}

TEST_CASE("batch_norm: one value per channel in training throws as PyTorch does; bad shapes throw") {
  auto rm = TF::zeros({3}), rv = TF::ones({3});
  CHECK_GR_ERROR(gatedrccb::batch_norm(TF::ones({1, 3, 1, 1}), rm, rv, TF(), TF(), true), "batch_norm:",
                 "more than 1 value per channel when training", "[1,3,1,1]");
  CHECK_GR_ERROR(gatedrccb::batch_norm(TF::ones({1, 3}), rm, rv, TF(), TF(), true), "batch_norm:", "[1,3]");
  CHECK(rm.to_vector() == std::vector<float>{0, 0, 0});  // nothing was updated
  CHECK_GR_ERROR(gatedrccb::batch_norm(TF::ones({2, 4, 2}), rm, rv), "batch_norm:", "running_mean", "[3]", "[2,4,2]");
  CHECK_GR_ERROR(gatedrccb::batch_norm(TF::ones({2, 3}), rm, rv, TF::ones({2})), "batch_norm:", "weight", "[2]");
  CHECK_GR_ERROR(gatedrccb::batch_norm(TF::ones({3}), rm, rv), "batch_norm:", "[3]");
  CHECK_GR_ERROR(gatedrccb::batch_norm(TF::ones({2, 3}), TF(), TF()), "batch_norm:", "evaluation mode");
  // two values per channel are enough (N=2 at 1x1; N=1 with 2 pixels)
  CHECK(gatedrccb::batch_norm(TF::ones({2, 3, 1, 1}), rm, rv, TF(), TF(), true).numel() == 6);
  CHECK(gatedrccb::batch_norm(TF::ones({1, 3, 1, 2}), TF(), TF(), TF(), TF(), true).numel() == 6);
}

TEST_CASE("instance_norm, layer_norm, group_norm forwards on hand-computed cases") {
  // instance: plane [1,3] -> -1/sqrt(1+eps), +1/sqrt(1+eps); plane [2,2,2,2] -> 0
  auto yi = gatedrccb::instance_norm(TD::from_vector({1, 2, 2}, {1, 3, 5, 5}), 1e-12);
  check_close(yi.to_vector(), {-1, 1, 0, 0}, 1e-9);
  // layer_norm over the last dim: [1,2,3] -> mean 2, var 2/3
  const double s = 1 / std::sqrt(2.0 / 3);
  auto yl = gatedrccb::layer_norm(TD::from_vector({2, 3}, {1, 2, 3, 3, 2, 1}), {3}, TD::from_vector({3}, {1, 2, 3}),
                                  TD::from_vector({3}, {0, 0, 1}), 0.0);
  check_close(yl.to_vector(), {-s, 0, 1 + 3 * s, s, 0, 1 - 3 * s});
  // layer_norm over 2 dims: the whole 2x2 block [0,0,2,2] -> mean 1, var 1
  auto yl2 = gatedrccb::layer_norm(TD::from_vector({1, 2, 2}, {0, 0, 2, 2}), {2, 2}, TD(), TD(), 0.0);
  check_close(yl2.to_vector(), {-1, -1, 1, 1});
  // group_norm, C = 4, G = 2: group 0 = channels {0,1} with values 0 and 2 (mean 1, var 1); group 1 all 7
  auto yg = gatedrccb::group_norm(TD::from_vector({1, 4, 1}, {0, 2, 7, 7}), 2, TD::from_vector({4}, {1, 2, 3, 4}),
                                  TD::from_vector({4}, {0, 0, 0, 1}), 1e-12);
  check_close(yg.to_vector(), {-1, 2, 0, 1}, 1e-9);
  // group_norm with one element per group: var 0 -> output = bias
  auto y1 = gatedrccb::group_norm(TD::from_vector({1, 2}, {3, 4}), 2, TD(), TD::from_vector({2}, {5, 6}));
  check_close(y1.to_vector(), {5, 6});
}

TEST_CASE("norm argument errors name the op and the shapes") {
  CHECK_GR_ERROR(gatedrccb::group_norm(TF::ones({1, 6, 2, 2}), 4), "group_norm:", "[1,6,2,2]", "num_groups=4");
  CHECK_GR_ERROR(gatedrccb::group_norm(TF::ones({1, 6, 2, 2}), 3, TF::ones({3})), "group_norm:", "weight", "[3]");
  CHECK_GR_ERROR(gatedrccb::layer_norm(TF::ones({2, 3, 4}), {3}), "layer_norm:", "[3]", "[2,3,4]");
  CHECK_GR_ERROR(gatedrccb::layer_norm(TF::ones({2, 3, 4}), {3, 4}, TF::ones({4})), "layer_norm:", "weight", "[4]",
                 "[3,4]");
  CHECK_GR_ERROR(gatedrccb::instance_norm(TF::ones({2, 3, 1, 1})), "instance_norm:", "[2,3,1,1]");
  CHECK_GR_ERROR(gatedrccb::instance_norm(TF::ones({2, 3})), "instance_norm:", "[2,3]");
}

TEST_CASE("norms accept non-contiguous inputs") {
  auto base = uniform({3, 2, 4}, 7);
  auto v = TD::make_view(base, {2, 3, 4}, {4, 8, 1}, 0);  // dims 0 and 1 swapped
  REQUIRE_FALSE(v.is_contiguous());
  auto c = v.contiguous();
  check_close(gatedrccb::batch_norm(v, TD(), TD(), TD(), TD(), true).to_vector(),
              gatedrccb::batch_norm(c, TD(), TD(), TD(), TD(), true).to_vector());
  check_close(gatedrccb::group_norm(v, 3).to_vector(), gatedrccb::group_norm(c, 3).to_vector());
  check_close(gatedrccb::layer_norm(v, {4}).to_vector(), gatedrccb::layer_norm(c, {4}).to_vector());
}

TEST_CASE("large planes: chunked statistics agree with a plain double reference, in float") {
  // S = 3 * 8192 + 5 forces several segments per channel and a short last one.
  const int64_t S = 3 * 8192 + 5;
  gatedrccb::Generator gen(3);
  auto x = TF::rand({2, 2, S}, gen) * 4.0f + 100.0f;  // an offset that would hurt a naive sum of squares
  auto y = gatedrccb::batch_norm(x, TF(), TF(), TF(), TF(), true, 0.1f, 0.0f).to_vector();
  auto xv = x.to_vector();
  for (int64_t c = 0; c < 2; ++c) {
    double s = 0, q = 0;
    for (int64_t n = 0; n < 2; ++n)
      for (int64_t i = 0; i < S; ++i) s += xv[size_t((n * 2 + c) * S + i)];
    const double mean = s / double(2 * S);
    for (int64_t n = 0; n < 2; ++n)
      for (int64_t i = 0; i < S; ++i) q += std::pow(xv[size_t((n * 2 + c) * S + i)] - mean, 2);
    const double rstd = 1 / std::sqrt(q / double(2 * S));
    for (int64_t i : {int64_t(0), S - 1, int64_t(8192), S / 2}) {
      const size_t at = size_t((1 * 2 + c) * S + i);
      CHECK_CLOSE_ABS(y[at], (xv[at] - mean) * rstd, 1e-4, 1e-4);
    }
  }
}

TEST_CASE("norm results and gradients are bitwise identical for 1 and 2 threads") {
  const int saved = gatedrccb::get_num_threads();
  gatedrccb::Generator gen(11);
  auto x = TF::randn({2, 4, 96, 96}, gen);
  auto w = TF::randn({4}, gen), b = TF::randn({4}, gen);
  auto lw = TF::randn({96, 96}, gen);
  auto run = [&](int threads) {
    gatedrccb::set_num_threads(threads);
    std::vector<std::vector<float>> r;
    for (int which = 0; which < 3; ++which) {
      auto xi = x.detach().clone().requires_grad_();
      auto wi = w.detach().clone().requires_grad_();
      auto li = lw.detach().clone().requires_grad_();
      TF y = which == 0   ? gatedrccb::batch_norm(xi, TF(), TF(), wi, b, true)
             : which == 1 ? gatedrccb::group_norm(xi, 2, wi, b)
                          : gatedrccb::layer_norm(xi, {96, 96}, li, TF());
      y.backward(y.detach() * y.detach());
      r.push_back(y.to_vector());
      r.push_back(xi.grad().to_vector());
      r.push_back(which == 2 ? li.grad().to_vector() : wi.grad().to_vector());
    }
    return r;
  };
  auto a = run(1);
  auto c = run(2);
  gatedrccb::set_num_threads(saved);
  REQUIRE(a.size() == c.size());
  for (size_t i = 0; i < a.size(); ++i) CHECK(a[i] == c[i]);
}

TEST_CASE("gradients: batch_norm training and eval, affine or not, 2-D to 4-D, sizes 1") {
  std::vector<gradcheck::Case> cases;
  const Shape shapes[] = {{3, 2}, {2, 3, 4}, {2, 2, 2, 3}, {1, 2, 3, 1}, {2, 1, 1, 1}};
  int seed = 1;
  for (const auto& sh : shapes) {
    const int64_t C = sh[1];
    auto x = uniform(sh, seed++);
    auto w = uniform({C}, seed++, 0.5, 1.5), b = uniform({C}, seed++);
    auto rm = uniform({C}, seed++), rv = uniform({C}, seed++, 0.5, 2);
    const std::string n = gatedrccb::shape_str(sh);
    cases.push_back({"bn train affine " + n,
                     [](const std::vector<TD>& a) { return gatedrccb::batch_norm(a[0], TD(), TD(), a[1], a[2], true); },
                     {x, w, b}});
    cases.push_back({"bn train plain " + n,
                     [](const std::vector<TD>& a) { return gatedrccb::batch_norm(a[0], TD(), TD(), TD(), TD(), true); },
                     {x}});
    cases.push_back({"bn eval affine " + n,
                     [rm, rv](const std::vector<TD>& a) { return gatedrccb::batch_norm(a[0], rm, rv, a[1], a[2], false); },
                     {x, w, b}});
    cases.push_back({"bn eval plain " + n,
                     [rm, rv](const std::vector<TD>& a) { return gatedrccb::batch_norm(a[0], rm, rv); }, {x}});
    cases.push_back({"bn train weight only " + n,
                     [](const std::vector<TD>& a) { return gatedrccb::batch_norm(a[0], TD(), TD(), a[1], TD(), true); },
                     {x, w}});
  }
  gradcheck::check_all(cases);
}

TEST_CASE("gradients: batch_norm training with running stats that it updates on every call") {
  // The running stats change between the finite-difference evaluations; the output must not depend on them.
  auto rm = TD::zeros({2}), rv = TD::ones({2});
  gradcheck::check_all({{"bn train with running stats",
                         [rm, rv](const std::vector<TD>& a) { return gatedrccb::batch_norm(a[0], rm, rv, a[1], a[2], true); },
                         {uniform({2, 2, 3}, 40), uniform({2}, 41), uniform({2}, 42)}}});
}

TEST_CASE("gradients: instance_norm, layer_norm over 1 and 2 dims, group_norm across group counts") {
  std::vector<gradcheck::Case> cases;
  cases.push_back({"instance 2x3x2x2", [](const std::vector<TD>& a) { return gatedrccb::instance_norm(a[0]); },
                   {uniform({2, 3, 2, 2}, 50)}});
  cases.push_back({"instance 1x1x3", [](const std::vector<TD>& a) { return gatedrccb::instance_norm(a[0]); },
                   {uniform({1, 1, 3}, 51)}});
  cases.push_back({"layer 1 dim affine",
                   [](const std::vector<TD>& a) { return gatedrccb::layer_norm(a[0], {4}, a[1], a[2]); },
                   {uniform({2, 3, 4}, 52), uniform({4}, 53), uniform({4}, 54)}});
  cases.push_back({"layer 2 dims affine",
                   [](const std::vector<TD>& a) { return gatedrccb::layer_norm(a[0], {3, 4}, a[1], a[2]); },
                   {uniform({2, 3, 4}, 55), uniform({3, 4}, 56), uniform({3, 4}, 57)}});
  cases.push_back({"layer 2 dims plain", [](const std::vector<TD>& a) { return gatedrccb::layer_norm(a[0], {2, 3}); },
                   {uniform({2, 3}, 58)}});
  cases.push_back({"layer size 1", [](const std::vector<TD>& a) { return gatedrccb::layer_norm(a[0], {1}, a[1], a[2]); },
                   {uniform({3, 1}, 59), uniform({1}, 60), uniform({1}, 61)}});
  cases.push_back({"layer bias only",
                   [](const std::vector<TD>& a) { return gatedrccb::layer_norm(a[0], {5}, TD(), a[1]); },
                   {uniform({2, 5}, 62), uniform({5}, 63)}});
  for (int64_t G : {1, 2, 4}) {
    cases.push_back({"group G=" + std::to_string(G) + " affine",
                     [G](const std::vector<TD>& a) { return gatedrccb::group_norm(a[0], G, a[1], a[2]); },
                     {uniform({2, 4, 2, 3}, 70 + G), uniform({4}, 80 + G), uniform({4}, 90 + G)}});
    cases.push_back({"group G=" + std::to_string(G) + " plain",
                     [G](const std::vector<TD>& a) { return gatedrccb::group_norm(a[0], G); },
                     {uniform({1, 4, 3}, 100 + G)}});
  }
  cases.push_back({"group 1x1 maps", [](const std::vector<TD>& a) { return gatedrccb::group_norm(a[0], 2, a[1], a[2]); },
                   {uniform({1, 4, 1, 1}, 110), uniform({4}, 111), uniform({4}, 112)}});
  gradcheck::check_all(cases);
}
