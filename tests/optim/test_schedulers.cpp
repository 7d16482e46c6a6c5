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
    CHECK_CLOSE(opt.options().lr(), 0.2 / (1 + e), 1e-15);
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
  CHECK_CLOSE(opt.options().lr(), 0.004, 1e-14);
  CHECK_CLOSE(opt.options().momentum(), 0.95, 1e-14);
  for (int64_t s = 0; s < total; ++s) {
    CAPTURE(s);
    auto [lr, m] = ref.at(s);
    CHECK_CLOSE(opt.options().lr(), lr, 1e-13);
    CHECK_CLOSE(opt.options().momentum(), m, 1e-13);
    if (s == 5) {
      CHECK_CLOSE(lr, 0.1, 1e-14);
      CHECK_CLOSE(m, 0.85, 1e-14);
    }
    if (s == 19) CHECK_CLOSE(opt.options().lr(), 0.004 / 1e4, 1e-12);
    sched.step();
  }
  CHECK_GR_ERROR(sched.step(), "OneCycleLR:", "tried to step 22 times", "total steps is 20");  // epoch 20 was allowed, 21 is not
}

TEST_CASE("OneCycleLR cycles Adam's beta1; linear annealing; three phases") {
  auto p = leaf({1});
  optim::Adam<float> opt({p}, optim::AdamOptions(1.0).betas({0.5, 0.99}));
  optim::OneCycleLR sched(opt, 1.0, 10, 0.5, optim::AnnealStrategy::Linear, true, 0.8, 0.9, 10.0, 100.0);
  // phase 1: steps 0..4 (end 0.5·10−1 = 4), lr 0.1 -> 1 linearly; phase 2: 4..9, lr 1 -> 0.001.
  CHECK_CLOSE(opt.options().lr(), 0.1, 1e-14);
  CHECK_CLOSE(std::get<0>(opt.options().betas()), 0.9, 1e-14);
  CHECK(std::get<1>(opt.options().betas()) == 0.99);
  sched.step();
  CHECK_CLOSE(opt.options().lr(), 0.1 + 0.9 / 4, 1e-14);
  CHECK_CLOSE(std::get<0>(opt.options().betas()), 0.9 - 0.1 / 4, 1e-14);
  for (int i = 0; i < 6; ++i) sched.step();  // step 7: pct (7-4)/5 = 0.6
  CHECK_CLOSE(opt.options().lr(), 1 + (0.001 - 1) * 0.6, 1e-14);
  CHECK_CLOSE(std::get<0>(opt.options().betas()), 0.8 + 0.1 * 0.6, 1e-14);

  optim::SGD<float> sgd({p}, optim::SGDOptions(1.0));
  optim::OneCycleLR three(sgd, 1.0, 10, 0.3, optim::AnnealStrategy::Linear, false, 0.85, 0.95, 25, 1e4, true);
  // phases end at 2, 4 and 9: 0.04 -> 1 -> 0.04 -> 4e-6; momentum untouched (cycle_momentum false).
  std::vector<double> lrs;
  for (int s = 0; s < 10; ++s) {
    lrs.push_back(sgd.options().lr());
    three.step();
  }
  CHECK_CLOSE(lrs[0], 0.04, 1e-14);
  CHECK_CLOSE(lrs[1], 0.52, 1e-14);
  CHECK_CLOSE(lrs[2], 1.0, 1e-14);
  CHECK_CLOSE(lrs[3], 0.52, 1e-14);
  CHECK_CLOSE(lrs[4], 0.04, 1e-14);
  CHECK_CLOSE(lrs[9], 4e-6, 1e-11);  // (end − start)·pct + start cancels at pct 1: ulp(0.04) / 4e-6 ≈ 2e-12
  CHECK(sgd.options().momentum() == 0);
}

TEST_CASE("clip_grad_norm_: total norm over all parameters, scaled by max_norm/(total+1e-6)") {
  auto a = leaf({0, 0});
  auto b = leaf({0});
  auto c = leaf({5});  // no gradient: skipped
  a.set_grad(Tensor<float>::from_vector({2}, {3, 4}));
  b.set_grad(Tensor<float>::from_vector({1}, {-12}));
  const double total = optim::clip_grad_norm_<float>({a, b, c}, 6.5);
  CHECK_CLOSE(total, 13.0, 1e-15);
  const double k = 6.5 / (13.0 + 1e-6);
  // 1.2e-7 = 2·2⁻²⁴: two float roundings (the factor cast to float, the product). The 1e-6 in the factor is a
  // 7.7e-8 effect at norm 13, below float precision; the ∞-norm case below (norm 4: 2.5e-7) is where it shows.
  CHECK_CLOSE(a.grad().to_vector()[0], 3 * k, 1.2e-7);
  CHECK_CLOSE(a.grad().to_vector()[1], 4 * k, 1.2e-7);
  CHECK_CLOSE(b.grad().to_vector()[0], -12 * k, 1.2e-7);
  CHECK(!c.grad().defined());
  // Below the limit: unchanged (up to the factor 1).
  CHECK_CLOSE(optim::clip_grad_norm_<float>({a, b}, 100.0), 13 * k, 1.2e-7);
  CHECK_CLOSE(a.grad().to_vector()[0], 3 * k, 1.2e-7);
  // Infinity norm and the 1-norm.
  a.set_grad(Tensor<float>::from_vector({2}, {3, -4}));
  b.set_grad(Tensor<float>::from_vector({1}, {2}));
  CHECK(optim::clip_grad_norm_<float>({a, b}, 1.0, std::numeric_limits<double>::infinity()) == 4.0);
  CHECK_CLOSE(a.grad().to_vector()[1], -4.0 / (4.0 + 1e-6), 1.2e-7);
  a.set_grad(Tensor<float>::from_vector({2}, {3, -4}));
  b.set_grad(Tensor<float>::from_vector({1}, {2}));
  CHECK_CLOSE(optim::clip_grad_norm_<float>({a, b}, 100.0, 1.0), 9.0, 1e-15);
  // Non-finite norms: NaN propagates, or throws on request.
  a.set_grad(Tensor<float>::from_vector({2}, {std::numeric_limits<float>::quiet_NaN(), 1}));
  CHECK_GR_ERROR(optim::clip_grad_norm_<float>({a}, 1.0, 2.0, true), "clip_grad_norm_:", "non-finite");
  CHECK(std::isnan(optim::clip_grad_norm_<float>({a}, 1.0)));
  CHECK(std::isnan(a.grad().to_vector()[1]));
}
