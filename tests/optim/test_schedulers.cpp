// StepLR, LambdaLR and OneCycleLR learning-rate (and momentum) sequences against PyTorch's formulas written out
// here; clip_grad_norm_ on hand-computed norms.
#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <vector>

#include <gatedrccb/core.hpp>
#include <gatedrccb/optim/adam.hpp>
#include <gatedrccb/optim/clip_grad.hpp>
#include <gatedrccb/optim/lr_scheduler.hpp>
#include <gatedrccb/optim/sgd.hpp>

#include "gradcheck.hpp"

using gatedrccb::Tensor;
namespace optim = gatedrccb::optim;

namespace {
Tensor<float> leaf(const std::vector<float>& v) {
  auto p = Tensor<float>::from_vector({int64_t(v.size())}, v);
  p.requires_grad_();
  return p;
}
}  // namespace

TEST_CASE("StepLR: lr·γ every step_size steps, starting at construction with epoch 0") {
  auto p = leaf({1});
  optim::SGD<float> opt({p}, optim::SGDOptions(1.0));
  optim::StepLR sched(opt, 3, 0.5);
  const std::vector<double> expect = {1, 1, 1, 0.5, 0.5, 0.5, 0.25, 0.25, 0.25, 0.125};
  for (size_t e = 0; e < expect.size(); ++e) {
    CHECK(sched.last_epoch() == int64_t(e));
    CHECK(opt.options().lr() == expect[e]);
    CHECK(sched.get_last_lr() == expect[e]);
    opt.step();
    sched.step();
  }
  CHECK_GR_ERROR(optim::StepLR(opt, 0), "StepLR:", "step_size");
}

TEST_CASE("LambdaLR: base_lr·λ(epoch)") {
  auto p = leaf({1});
  optim::Adam<float> opt({p}, optim::AdamOptions(0.2));
  optim::LambdaLR sched(opt, [](int64_t e) { return 1.0 / double(1 + e); });
  for (int e = 0; e < 6; ++e) {
    CHECK(opt.options().lr() == doctest::Approx(0.2 / (1 + e)).epsilon(1e-15));
    sched.step();
  }
}

namespace {
// torch.optim.lr_scheduler.OneCycleLR (two phases, cos), written out from its definition.
struct OneCycleRef {
  double max_lr, pct, div, fdiv, base_m, max_m;
  int64_t total;
  static double cosine(double a, double b, double t) { return b + (a - b) / 2.0 * (std::cos(M_PI * t) + 1); }
  std::pair<double, double> at(int64_t s) const {
    const double init = max_lr / div, minlr = init / fdiv;
    const double e1 = pct * double(total) - 1, e2 = double(total) - 1;
    if (double(s) <= e1) return {cosine(init, max_lr, s / e1), cosine(max_m, base_m, s / e1)};
    const double t = (double(s) - e1) / (e2 - e1);
    return {cosine(max_lr, minlr, t), cosine(base_m, max_m, t)};
  }
};
}  // namespace

TEST_CASE("OneCycleLR with SGD: lr and momentum over the whole cycle, PyTorch's defaults") {
  auto p = leaf({1});
  optim::SGD<float> opt({p}, optim::SGDOptions(0.123).momentum(0.5));
  const int64_t total = 20;
  optim::OneCycleLR sched(opt, 0.1, total);
  OneCycleRef ref{0.1, 0.3, 25, 1e4, 0.85, 0.95, total};
  // Anchors by hand: start at max_lr/25 with momentum 0.95; the peak at step 0.3·20−1 = 5; the floor at step 19.
  CHECK(opt.options().lr() == doctest::Approx(0.004).epsilon(1e-14));
  CHECK(opt.options().momentum() == doctest::Approx(0.95).epsilon(1e-14));
  for (int64_t s = 0; s < total; ++s) {
    CAPTURE(s);
    auto [lr, m] = ref.at(s);
    CHECK(opt.options().lr() == doctest::Approx(lr).epsilon(1e-13));
    CHECK(opt.options().momentum() == doctest::Approx(m).epsilon(1e-13));
    if (s == 5) {
      CHECK(lr == doctest::Approx(0.1).epsilon(1e-14));
      CHECK(m == doctest::Approx(0.85).epsilon(1e-14));
    }
    if (s == 19) CHECK(opt.options().lr() == doctest::Approx(0.004 / 1e4).epsilon(1e-12));
    sched.step();
  }
  CHECK_GR_ERROR(sched.step(), "OneCycleLR:", "tried to step 22 times", "total steps is 20");  // epoch 20 was allowed, 21 is not
}

TEST_CASE("OneCycleLR cycles Adam's beta1; linear annealing; three phases") {
  auto p = leaf({1});
  optim::Adam<float> opt({p}, optim::AdamOptions(1.0).betas({0.5, 0.99}));
  optim::OneCycleLR sched(opt, 1.0, 10, 0.5, optim::AnnealStrategy::Linear, true, 0.8, 0.9, 10.0, 100.0);
  // phase 1: steps 0..4 (end 0.5·10−1 = 4), lr 0.1 -> 1 linearly; phase 2: 4..9, lr 1 -> 0.001.
  CHECK(opt.options().lr() == doctest::Approx(0.1));
  CHECK(std::get<0>(opt.options().betas()) == doctest::Approx(0.9));
  CHECK(std::get<1>(opt.options().betas()) == 0.99);
  sched.step();
  CHECK(opt.options().lr() == doctest::Approx(0.1 + 0.9 / 4));
  CHECK(std::get<0>(opt.options().betas()) == doctest::Approx(0.9 - 0.1 / 4));
  for (int i = 0; i < 6; ++i) sched.step();  // step 7: pct (7-4)/5 = 0.6
  CHECK(opt.options().lr() == doctest::Approx(1 + (0.001 - 1) * 0.6));
  CHECK(std::get<0>(opt.options().betas()) == doctest::Approx(0.8 + 0.1 * 0.6));

  optim::SGD<float> sgd({p}, optim::SGDOptions(1.0));
  optim::OneCycleLR three(sgd, 1.0, 10, 0.3, optim::AnnealStrategy::Linear, false, 0.85, 0.95, 25, 1e4, true);
  // phases end at 2, 4 and 9: 0.04 -> 1 -> 0.04 -> 4e-6; momentum untouched (cycle_momentum false).
  std::vector<double> lrs;
  for (int s = 0; s < 10; ++s) {
    lrs.push_back(sgd.options().lr());
    three.step();
  }
  CHECK(lrs[0] == doctest::Approx(0.04));
  CHECK(lrs[1] == doctest::Approx(0.52));
  CHECK(lrs[2] == doctest::Approx(1.0));
  CHECK(lrs[3] == doctest::Approx(0.52));
  CHECK(lrs[4] == doctest::Approx(0.04));
  CHECK(lrs[9] == doctest::Approx(4e-6));
  CHECK(sgd.options().momentum() == 0);
}

TEST_CASE("clip_grad_norm_: total norm over all parameters, scaled by max_norm/(total+1e-6)") {
  auto a = leaf({0, 0});
  auto b = leaf({0});
  auto c = leaf({5});  // no gradient: skipped
  a.set_grad(Tensor<float>::from_vector({2}, {3, 4}));
  b.set_grad(Tensor<float>::from_vector({1}, {-12}));
  const double total = optim::clip_grad_norm_<float>({a, b, c}, 6.5);
  CHECK(total == doctest::Approx(13.0).epsilon(1e-12));
  const double k = 6.5 / (13.0 + 1e-6);
  CHECK(a.grad().to_vector()[0] == doctest::Approx(3 * k).epsilon(1e-6));
  CHECK(a.grad().to_vector()[1] == doctest::Approx(4 * k).epsilon(1e-6));
  CHECK(b.grad().to_vector()[0] == doctest::Approx(-12 * k).epsilon(1e-6));
  CHECK(!c.grad().defined());
  // Below the limit: unchanged (up to the factor 1).
  CHECK(optim::clip_grad_norm_<float>({a, b}, 100.0) == doctest::Approx(6.5).epsilon(1e-6));
  CHECK(a.grad().to_vector()[0] == doctest::Approx(3 * k).epsilon(1e-6));
  // Infinity norm and the 1-norm.
  a.set_grad(Tensor<float>::from_vector({2}, {3, -4}));
  b.set_grad(Tensor<float>::from_vector({1}, {2}));
  CHECK(optim::clip_grad_norm_<float>({a, b}, 1.0, std::numeric_limits<double>::infinity()) == 4.0);
  CHECK(a.grad().to_vector()[1] == doctest::Approx(-4.0 / (4.0 + 1e-6)).epsilon(1e-6));
  a.set_grad(Tensor<float>::from_vector({2}, {3, -4}));
  b.set_grad(Tensor<float>::from_vector({1}, {2}));
  CHECK(optim::clip_grad_norm_<float>({a, b}, 100.0, 1.0) == doctest::Approx(9.0));
  // Non-finite norms: NaN propagates, or throws on request.
  a.set_grad(Tensor<float>::from_vector({2}, {std::numeric_limits<float>::quiet_NaN(), 1}));
  CHECK_GR_ERROR(optim::clip_grad_norm_<float>({a}, 1.0, 2.0, true), "clip_grad_norm_:", "non-finite");
  CHECK(std::isnan(optim::clip_grad_norm_<float>({a}, 1.0)));
  CHECK(std::isnan(a.grad().to_vector()[1]));
}
