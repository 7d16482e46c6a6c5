// Checks sized to the effects they must see (tests/README.md, "Tolerances"): clip_grad_norm_ at total norms
// where PyTorch's 1e-6 matters (1e-6..1e-4), the p-norm for p other than 1, 2 and inf, a NaN in a later parameter
// of the inf norm; Adam's bias corrections and eps, AdamW's lr·wd, SGD's dampening and nesterov with decay, all by
// hand over two steps with constants chosen so each term moves the result by far more than the tolerance; the
// schedulers' boundary epochs with relative tolerances (a bare Approx is absolute for values below 1).
#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <vector>

#include <gatedrccb/core.hpp>
#include <gatedrccb/optim/adam.hpp>
#include <gatedrccb/optim/adamw.hpp>
#include <gatedrccb/optim/clip_grad.hpp>
#include <gatedrccb/optim/lr_scheduler.hpp>
#include <gatedrccb/optim/sgd.hpp>

#include "close.hpp"
#include "gradcheck.hpp"

using gatedrccb::Tensor;
namespace optim = gatedrccb::optim;

namespace {

template <class T>
Tensor<T> with_grad(const std::vector<T>& v, const std::vector<T>& g) {
  auto p = Tensor<T>::from_vector({int64_t(v.size())}, v);
  p.requires_grad_();
  p.set_grad(Tensor<T>::from_vector({int64_t(g.size())}, g));
  return p;
}

}  // namespace

TEST_CASE("clip_grad_norm_ at small total norms: coef = max_norm / (total + 1e-6) exactly as PyTorch") {
  // Norms 1e-6..1e-4: there the 1e-6 changes the factor by 50 %..1 %, far above the 1e-12 tolerance (double).
  for (double scale : {1e-7, 1e-6, 1e-5}) {
    CAPTURE(scale);
    auto a = with_grad<double>({0, 0}, {3 * scale, -4 * scale});
    auto b = with_grad<double>({0}, {12 * scale});
    const double total = 13 * scale, max_norm = 0.5 * total;
    CHECK_CLOSE(optim::clip_grad_norm_<double>({a, b}, max_norm), total, 1e-14);
    const double k = max_norm / (total + 1e-6);
    CHECK_CLOSE(a.grad().to_vector()[0], 3 * scale * k, 1e-14);
    CHECK_CLOSE(a.grad().to_vector()[1], -4 * scale * k, 1e-14);
    CHECK_CLOSE(b.grad().to_vector()[0], 12 * scale * k, 1e-14);
  }
  // total below max_norm but total + 1e-6 above it: PyTorch still scales (by 0.75 here).
  auto c = with_grad<double>({0}, {1e-6});
  CHECK_CLOSE(optim::clip_grad_norm_<double>({c}, 1.5e-6), 1e-6, 1e-14);
  CHECK_CLOSE(c.grad().item(), 1e-6 * 0.75, 1e-14);
  // float gradients: the norm is summed in double; the factor is rounded to float once (rtol 2^-23 per rounding).
  auto f = with_grad<float>({0, 0}, {3e-6f, 4e-6f});
  const double ft = std::sqrt(double(3e-6f) * double(3e-6f) + double(4e-6f) * double(4e-6f));
  CHECK_CLOSE(optim::clip_grad_norm_<float>({f}, 1e-6), ft, 1e-12);
  CHECK_CLOSE(f.grad().to_vector()[1], double(4e-6f) * (1e-6 / (ft + 1e-6)), 3e-7);
}

TEST_CASE("clip_grad_norm_: inf, 1 and 3-norms at small norms; a NaN in a later parameter of the inf norm") {
  const double inf = std::numeric_limits<double>::infinity();
  auto a = with_grad<double>({0, 0}, {-3e-6, 1e-6});
  auto b = with_grad<double>({0}, {2e-6});
  CHECK(optim::clip_grad_norm_<double>({a, b}, 1e-6, inf) == 3e-6);
  CHECK_CLOSE(a.grad().to_vector()[0], -3e-6 * 0.25, 1e-14);  // 1e-6 / (3e-6 + 1e-6)
  CHECK_CLOSE(b.grad().item(), 2e-6 * 0.25, 1e-14);

  a.set_grad(Tensor<double>::from_vector({2}, {-1e-6, 1e-6}));
  b.set_grad(Tensor<double>::from_vector({1}, {1e-6}));
  CHECK_CLOSE(optim::clip_grad_norm_<double>({a, b}, 1e-6, 1.0), 3e-6, 1e-14);
  CHECK_CLOSE(b.grad().item(), 1e-6 * 0.25, 1e-14);

  // p = 3: (1 + 8 + 27 + 64)^(1/3) · 1e-5 = 100^(1/3) · 1e-5
  a.set_grad(Tensor<double>::from_vector({2}, {1e-5, -2e-5}));
  b.set_grad(Tensor<double>::from_vector({1}, {3e-5}));
  auto c = with_grad<double>({0}, {-4e-5});
  const double t3 = std::cbrt(100.0) * 1e-5;
  CHECK_CLOSE(optim::clip_grad_norm_<double>({a, b, c}, 1e-5, 3.0), t3, 1e-13);
  CHECK_CLOSE(c.grad().item(), -4e-5 * 1e-5 / (t3 + 1e-6), 1e-13);

  // torch's max over the per-parameter maxima is NaN when any gradient has a NaN, also in a later parameter.
  a.set_grad(Tensor<double>::from_vector({2}, {1, 2}));
  b.set_grad(Tensor<double>::from_vector({1}, {std::nan("")}));
  CHECK(std::isnan(optim::clip_grad_norm_<double>({a, b}, 1.0, inf)));
  CHECK(std::isnan(a.grad().to_vector()[0]));
}

TEST_CASE("Adam by hand over two steps: both bias corrections and eps where they matter") {
  // lr 0.1, β = (0.5, 0.75), eps 0.25, g = 1 then 3; p0 = 1.
  // t=1: m = 0.5, v = 0.25; m̂ = 1, sqrt(v)/sqrt(1−0.75) = 1; p = 1 − 0.1·0.5/0.5/(1 + 0.25) = 0.92
  // t=2: m = 0.25 + 1.5 = 1.75, v = 0.1875 + 2.25 = 2.4375; bc1 = 0.75, bc2 = 1 − 0.5625 = 0.4375
  //      denom = sqrt(2.4375)/sqrt(0.4375) + 0.25; p = 0.92 − 0.1/0.75·1.75/denom
  auto p = with_grad<double>({1.0}, {1.0});
  optim::Adam<double> opt({p}, optim::AdamOptions(0.1).betas({0.5, 0.75}).eps(0.25));
  opt.step();
  CHECK_CLOSE(p.item(), 0.92, 1e-15);
  p.set_grad(Tensor<double>::from_vector({1}, {3.0}));
  opt.step();
  const double denom = std::sqrt(2.4375) / std::sqrt(0.4375) + 0.25;
  CHECK_CLOSE(p.item(), 0.92 - 0.1 / 0.75 * 1.75 / denom, 1e-15);
  auto st = opt.state_dict();
  CHECK(st.tensor("state.0.exp_avg")->item() == 1.75);
  CHECK(st.tensor("state.0.exp_avg_sq")->item() == 2.4375);
}

TEST_CASE("amsgrad uses the running maximum of v once v falls") {
  // β2 = 0.5: v = 0.5·16 = 8 after g = 4, then 0.5·8 + 0.5·0 = 4 after g = 0; v̂ keeps 8.
  // t=2 (β1 = 0, eps 0, lr 1): m = 0, so the parameter stays; t=3 with g = 2: m = 2, v = 0.5·4 + 0.5·4 = 4,
  // v̂ = 8: p -= 1·2 / (sqrt(8)/sqrt(1 − 0.125)) (bias corrections 1 − 0^3 = 1 and 1 − 0.5^3 = 0.875).
  auto p = with_grad<double>({0.0}, {4.0});
  optim::Adam<double> opt({p}, optim::AdamOptions(1.0).betas({0.0, 0.5}).eps(0).amsgrad(true));
  opt.step();  // p = −4 / (sqrt(8)/sqrt(0.5)) = −1
  CHECK_CLOSE(p.item(), -1.0, 1e-15);
  p.set_grad(Tensor<double>::from_vector({1}, {0.0}));
  opt.step();
  CHECK_CLOSE(p.item(), -1.0, 1e-15);
  p.set_grad(Tensor<double>::from_vector({1}, {2.0}));
  opt.step();
  CHECK_CLOSE(p.item(), -1.0 - 2.0 / (std::sqrt(8.0) / std::sqrt(0.875)), 1e-15);
  CHECK(opt.state_dict().tensor("state.0.max_exp_avg_sq")->item() == 8.0);
}

TEST_CASE("AdamW shrinks by lr·wd before the step; Adam adds wd·p to the gradient") {
  // One step, β = (0.5, 0.75), eps 0: the Adam step is lr·sign(g) exactly; lr 0.1, wd 0.5, p0 = 2, g = 1.
  auto p = with_grad<double>({2.0}, {1.0});
  optim::AdamW<double> w({p}, optim::AdamWOptions(0.1).betas({0.5, 0.75}).eps(0).weight_decay(0.5));
  w.step();
  CHECK_CLOSE(p.item(), 2.0 * (1 - 0.05) - 0.1, 1e-15);
  // Coupled: g' = 1 + 0.5·2 = 2; the first step is still lr·sign(g') but the second one sees the decay in m, v.
  auto q = with_grad<double>({2.0}, {-3.0});
  optim::Adam<double> a({q}, optim::AdamOptions(0.1).betas({0.5, 0.75}).eps(0).weight_decay(0.5));
  a.step();  // g' = −3 + 1 = −2: q = 2.1
  CHECK_CLOSE(q.item(), 2.1, 1e-15);
  q.set_grad(Tensor<double>::from_vector({1}, {-3.0}));
  a.step();  // g' = −3 + 1.05 = −1.95; m = −0.5 − 0.975 = −1.475; v = 0.75 + 0.25·3.8025 = 1.700625
  const double m = -1.475, v = 1.700625;
  CHECK_CLOSE(q.item(), 2.1 - 0.1 / 0.75 * m / (std::sqrt(v) / std::sqrt(0.4375)), 1e-14);
}

TEST_CASE("SGD by hand: dampening is skipped on the first step only; nesterov uses the decayed gradient") {
  // lr 1, μ 0.5, dampening 0.5, wd 0: g = 2, 2: b = 2 then 0.5·2 + 0.5·2 = 2; p = 0 − 2 − 2 = −4.
  auto p = with_grad<double>({0.0}, {2.0});
  optim::SGD<double> s({p}, optim::SGDOptions(1.0).momentum(0.5).dampening(0.5));
  s.step();
  CHECK(p.item() == -2.0);
  s.step();
  CHECK(p.item() == -4.0);
  // nesterov with wd 0.5, μ 0.5, lr 1, p0 = 2, g = 1: d = 1 + 1 = 2, b = 2, d = 2 + 0.5·2 = 3, p = −1.
  auto q = with_grad<double>({2.0}, {1.0});
  optim::SGD<double> n({q}, optim::SGDOptions(1.0).momentum(0.5).weight_decay(0.5).nesterov(true));
  n.step();
  CHECK(q.item() == -1.0);
  n.step();  // d = 1 − 0.5 = 0.5, b = 0.5·2 + 0.5 = 1.5, d = 0.5 + 0.75 = 1.25, q = −2.25
  CHECK(q.item() == -2.25);
}

TEST_CASE("schedulers at their boundary epochs, relative tolerances") {
  auto p = with_grad<float>({1}, {0});
  optim::SGD<float> sgd({p}, optim::SGDOptions(1.0));
  // Three-phase linear OneCycleLR over 10 steps, pct 0.3: phases end at 2, 4 and 9; initial 1/25 = 0.04,
  // min 0.04/1e4 = 4e-6. Every epoch by hand (phase 3: 0.04 + (4e-6 − 0.04)·(s − 4)/5).
  optim::OneCycleLR three(sgd, 1.0, 10, 0.3, optim::AnnealStrategy::Linear, false, 0.85, 0.95, 25, 1e4, true);
  const double want[10] = {0.04, 0.52, 1.0, 0.52, 0.04, 0.04 - 0.039996 * 0.2, 0.04 - 0.039996 * 0.4,
                           0.04 - 0.039996 * 0.6, 0.04 - 0.039996 * 0.8, 4e-6};
  for (int s = 0; s < 10; ++s) {
    CAPTURE(s);
    CHECK_CLOSE(sgd.options().lr(), want[s], 1e-10);  // the last: 4e-6 from 0.04 + (4e-6 − 0.04), ~1e-12 rel
    three.step();                                     // the tenth step reaches epoch 10 = total_steps: allowed
  }
  CHECK_GR_ERROR(three.step(), "OneCycleLR:", "total steps is 10");  // epoch 11 is not
}

TEST_CASE("multi-block updates (more elements than one parallel block) equal the one-element reference") {
  // Adam's blocks are 8192 elements, SGD's 16384, the clip's scaling 65536: 70000 elements reach several blocks
  // of each (a block split happens whatever the thread count). Each element must get exactly the update a
  // one-element parameter with the same value and gradient gets (the update is elementwise): bitwise.
  const int64_t n = 70000;
  std::vector<float> v(static_cast<size_t>(n)), g1 = v, g2 = v;
  for (int64_t i = 0; i < n; ++i) {
    v[size_t(i)] = float(std::sin(0.001 * double(i)));
    g1[size_t(i)] = float(std::cos(0.0013 * double(i)) + 0.1);
    g2[size_t(i)] = float(0.5 * std::sin(0.0007 * double(i)) - 0.2);
  }
  const std::vector<int64_t> probe = {0, 1, 8191, 8192, 16383, 16384, 24576, 32767, 40000, 65535, 65536, n - 1};
  auto a = with_grad<float>(v, g1), s = with_grad<float>(v, g1);
  optim::Adam<float> adam({a}, optim::AdamOptions(0.01).weight_decay(0.1));
  optim::SGD<float> sgd({s}, optim::SGDOptions(0.1).momentum(0.9).weight_decay(0.01));
  adam.step();
  sgd.step();
  a.set_grad(Tensor<float>::from_vector({n}, g2));
  s.set_grad(Tensor<float>::from_vector({n}, g2));
  adam.step();
  sgd.step();
  for (int64_t i : probe) {
    CAPTURE(i);
    auto ra = with_grad<float>({v[size_t(i)]}, {g1[size_t(i)]}), rs = with_grad<float>({v[size_t(i)]}, {g1[size_t(i)]});
    optim::Adam<float> adam1({ra}, optim::AdamOptions(0.01).weight_decay(0.1));
    optim::SGD<float> sgd1({rs}, optim::SGDOptions(0.1).momentum(0.9).weight_decay(0.01));
    adam1.step();
    sgd1.step();
    ra.set_grad(Tensor<float>::from_vector({1}, {g2[size_t(i)]}));
    rs.set_grad(Tensor<float>::from_vector({1}, {g2[size_t(i)]}));
    adam1.step();
    sgd1.step();
    CHECK(a.data()[i] == ra.item());
    CHECK(s.data()[i] == rs.item());
  }
  // The clip multiplies every element by the same factor, one block or several.
  const double total = optim::clip_grad_norm_<float>({a}, 1.0);
  double ss = 0;
  for (float x : g2) ss += double(x) * double(x);
  CHECK_CLOSE(total, std::sqrt(ss), 1e-12);
  const float c = float(1.0 / (std::sqrt(ss) + 1e-6));
  const auto gv = a.grad().to_vector();
  int64_t bad = 0;
  for (int64_t i = 0; i < n; ++i) bad += gv[size_t(i)] != g2[size_t(i)] * c;
  CHECK(bad == 0);
}
