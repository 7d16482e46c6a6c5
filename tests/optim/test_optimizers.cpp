// SGD, Adam, AdamW against hand-computed values and against reference recurrences written out here in double
// from PyTorch's documented formulas (not by the code under test); options, state_dict, errors.
#include <doctest/doctest.h>

#include <cmath>
#include <functional>
#include <vector>

#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/optim/adam.hpp>
#include <gatedrccb/optim/adamw.hpp>
#include <gatedrccb/optim/sgd.hpp>

#include "gradcheck.hpp"

using gatedrccb::Tensor;
namespace optim = gatedrccb::optim;

namespace {

template <class T>
Tensor<T> param(const std::vector<T>& v) {
  auto p = Tensor<T>::from_vector({int64_t(v.size())}, v);
  p.requires_grad_();
  return p;
}

// The gradient fed at step s (1-based) for element i: varied in sign and size so every term matters.
double grad_at(int s, size_t i, double p) { return 0.7 * p + 0.3 * std::sin(1.3 * s + 0.9 * double(i)) - 0.05 * s; }

template <class T>
void set_grads(Tensor<T>& p, int s) {
  auto v = p.to_vector();
  std::vector<T> g(v.size());
  for (size_t i = 0; i < v.size(); ++i) g[i] = T(grad_at(s, i, double(v[i])));
  p.set_grad(Tensor<T>::from_vector(p.shape(), g));
}

struct SgdRef {  // torch.optim.SGD, written out
  double lr, mu, damp, wd;
  bool nesterov;
  std::vector<double> p, b;
  bool first = true;
  void step(int s) {
    for (size_t i = 0; i < p.size(); ++i) {
      double d = grad_at(s, i, p[i]) + wd * p[i];
      if (mu != 0) {
        b[i] = first ? d : mu * b[i] + (1 - damp) * d;
        d = nesterov ? d + mu * b[i] : b[i];
      }
      p[i] -= lr * d;
    }
    first = false;
  }
};

struct AdamRef {  // torch.optim.Adam / AdamW, written out
  double lr, b1, b2, eps, wd;
  bool amsgrad, decoupled;
  std::vector<double> p, m, v, vmax;
  int t = 0;
  void step(int s) {
    ++t;
    for (size_t i = 0; i < p.size(); ++i) {
      double g = grad_at(s, i, p[i]);
      if (decoupled)
        p[i] *= 1 - lr * wd;
      else
        g += wd * p[i];
      m[i] = b1 * m[i] + (1 - b1) * g;
      v[i] = b2 * v[i] + (1 - b2) * g * g;
      vmax[i] = std::max(vmax[i], v[i]);
      const double vv = amsgrad ? vmax[i] : v[i];
      const double mhat = m[i] / (1 - std::pow(b1, t)), vhat = vv / (1 - std::pow(b2, t));
      p[i] -= lr * mhat / (std::sqrt(vhat) + eps);  // eps is added to the bias-corrected sqrt(v)
    }
  }
};

const std::vector<double> p0 = {1.5, -0.25, 0.0, 3.0, -2.0};

template <class T>
void check_close(const Tensor<T>& p, const std::vector<double>& ref, double rtol, double atol) {
  auto v = p.to_vector();
  REQUIRE(v.size() == ref.size());
  for (size_t i = 0; i < v.size(); ++i) CHECK_CLOSE_ABS(double(v[i]), ref[i], rtol, atol);
}

template <class T>
std::vector<T> cast(const std::vector<double>& v) {
  return std::vector<T>(v.begin(), v.end());
}

}  // namespace

TEST_CASE("SGD: plain steps by hand") {
  auto p = param<double>({1.0, -2.0});
  optim::SGD<double> opt({p}, optim::SGDOptions(0.1));
  p.set_grad(Tensor<double>::from_vector({2}, {2.0, -1.0}));
  opt.step();  // p - 0.1 g
  CHECK(p.to_vector() == std::vector<double>{0.8, -1.9});
  p.set_grad(Tensor<double>::from_vector({2}, {0.5, 0.0}));
  opt.step();
  CHECK_CLOSE(p.to_vector()[0], 0.75, 1e-15);
  CHECK_CLOSE(p.to_vector()[1], -1.9, 1e-15);
}

TEST_CASE("SGD: momentum by hand (first step copies the gradient into the buffer)") {
  auto p = param<double>({1.0});
  optim::SGD<double> opt({p}, optim::SGDOptions(0.1).momentum(0.9).dampening(0.5));
  p.set_grad(Tensor<double>::from_vector({1}, {1.0}));
  opt.step();  // b = 1 (no dampening on the first step), p = 1 - 0.1 = 0.9
  CHECK_CLOSE(p.item(), 0.9, 1e-14);
  opt.step();  // b = 0.9*1 + 0.5*1 = 1.4, p = 0.9 - 0.14 = 0.76
  CHECK_CLOSE(p.item(), 0.76, 1e-14);
  opt.step();  // b = 0.9*1.4 + 0.5 = 1.76, p = 0.76 - 0.176 = 0.584
  CHECK_CLOSE(p.item(), 0.584, 1e-14);
  auto st = opt.state_dict();
  REQUIRE(st.tensor("state.0.momentum_buffer"));
  CHECK_CLOSE(st.tensor("state.0.momentum_buffer")->item(), 1.76, 1e-14);
}

TEST_CASE("SGD: nesterov by hand") {
  auto p = param<double>({1.0});
  optim::SGD<double> opt({p}, optim::SGDOptions(0.1).momentum(0.5).nesterov(true));
  p.set_grad(Tensor<double>::from_vector({1}, {2.0}));
  opt.step();  // b = 2, d = 2 + 0.5*2 = 3, p = 0.7
  CHECK_CLOSE(p.item(), 0.7, 1e-14);
  opt.step();  // b = 0.5*2 + 2 = 3, d = 2 + 1.5 = 3.5, p = 0.35
  CHECK_CLOSE(p.item(), 0.35, 1e-14);
}

TEST_CASE("SGD: every option over several steps against the written-out recurrence") {
  struct Case {
    double mu, damp, wd;
    bool nest;
  };
  for (Case c : {Case{0, 0, 0, false}, Case{0, 0, 0.1, false}, Case{0.9, 0, 0, false}, Case{0.9, 0.3, 0.05, false},
                 Case{0.8, 0, 0.02, true}}) {
    CAPTURE(c.mu);
    CAPTURE(c.damp);
    CAPTURE(c.wd);
    CAPTURE(c.nest);
    SgdRef ref{0.05, c.mu, c.damp, c.wd, c.nest, p0, std::vector<double>(p0.size(), 0.0)};
    auto pd = param<double>(p0);
    auto pf = param<float>(cast<float>(p0));
    auto opts = optim::SGDOptions(0.05).momentum(c.mu).dampening(c.damp).weight_decay(c.wd).nesterov(c.nest);
    optim::SGD<double> od({pd}, opts);
    optim::SGD<float> of({pf}, opts);
    for (int s = 1; s <= 6; ++s) {
      set_grads(pd, s);
      set_grads(pf, s);
      od.step();
      of.step();
      ref.step(s);
    }
    check_close(pd, ref.p, 1e-13, 1e-15);
    check_close(pf, ref.p, 2e-5, 2e-7);  // atol: a float ulp at the parameters' scale (~2), for an element near 0
  }
}

TEST_CASE("Adam: the first step moves every element by lr in the gradient's direction") {
  // m̂ = g and v̂ = g², so the update is lr·g/(|g| + eps).
  auto p = param<double>({1.0, -1.0, 0.5});
  optim::Adam<double> opt({p}, optim::AdamOptions(0.01));
  p.set_grad(Tensor<double>::from_vector({3}, {4.0, -0.001, 1e-12}));
  opt.step();
  auto v = p.to_vector();
  CHECK_CLOSE(v[0], 1.0 - 0.01 * 4.0 / (4.0 + 1e-8), 1e-14);
  CHECK_CLOSE(v[1], -1.0 + 0.01 * 0.001 / (0.001 + 1e-8), 1e-14);
  CHECK_CLOSE(v[2], 0.5 - 0.01 * 1e-12 / (1e-12 + 1e-8), 1e-14);
  CHECK(opt.step_count(0) == 1);
}

TEST_CASE("Adam and AdamW: every option over several steps against the written-out recurrence") {
  struct Case {
    double wd;
    bool ams, decoupled;
  };
  for (Case c : {Case{0, false, false}, Case{0.1, false, false}, Case{0.0, true, false}, Case{0.05, true, false},
                 Case{0.01, false, true}, Case{0.2, true, true}}) {
    CAPTURE(c.wd);
    CAPTURE(c.ams);
    CAPTURE(c.decoupled);
    const double lr = 0.02, b1 = 0.8, b2 = 0.99, eps = 1e-3;
    const std::vector<double> z(p0.size(), 0.0);
    AdamRef ref{lr, b1, b2, eps, c.wd, c.ams, c.decoupled, p0, z, z, z};
    auto pd = param<double>(p0);
    auto pf = param<float>(cast<float>(p0));
    std::unique_ptr<optim::Optimizer<double>> od;
    std::unique_ptr<optim::Optimizer<float>> of;
    if (c.decoupled) {
      auto o = optim::AdamWOptions(lr).betas({b1, b2}).eps(eps).weight_decay(c.wd).amsgrad(c.ams);
      od = std::make_unique<optim::AdamW<double>>(std::vector<Tensor<double>>{pd}, o);
      of = std::make_unique<optim::AdamW<float>>(std::vector<Tensor<float>>{pf}, o);
    } else {
      auto o = optim::AdamOptions(lr).betas({b1, b2}).eps(eps).weight_decay(c.wd).amsgrad(c.ams);
      od = std::make_unique<optim::Adam<double>>(std::vector<Tensor<double>>{pd}, o);
      of = std::make_unique<optim::Adam<float>>(std::vector<Tensor<float>>{pf}, o);
    }
    for (int s = 1; s <= 8; ++s) {
      set_grads(pd, s);
      set_grads(pf, s);
      od->step();
      of->step();
      ref.step(s);
    }
    check_close(pd, ref.p, 1e-12, 1e-15);
    check_close(pf, ref.p, 2e-5, 2e-7);
  }
}

TEST_CASE("AdamW defaults: weight decay 1e-2 decoupled from the gradient") {
  optim::AdamWOptions o;
  CHECK(o.weight_decay() == 1e-2);
  CHECK(o.lr() == 1e-3);
  CHECK(std::get<0>(o.betas()) == 0.9);
  CHECK(std::get<1>(o.betas()) == 0.999);
  CHECK(o.eps() == 1e-8);
  CHECK(optim::AdamOptions().weight_decay() == 0);
  // A zero gradient leaves Adam's parameter alone but AdamW still shrinks it by (1 - lr·wd).
  auto p = param<double>({2.0});
  optim::AdamW<double> opt({p}, optim::AdamWOptions(0.1));
  p.set_grad(Tensor<double>::zeros({1}));
  opt.step();
  CHECK_CLOSE(p.item(), 2.0 * (1 - 0.1 * 1e-2), 1e-15);
}

TEST_CASE("optimizers skip parameters without a gradient; zero_grad") {
  auto a = param<float>({1, 2});
  auto b = param<float>({3});
  optim::Adam<float> opt({a, b}, optim::AdamOptions(0.1));
  a.set_grad(Tensor<float>::ones({2}));
  opt.step();
  CHECK(b.item() == 3.0f);
  CHECK(opt.step_count(1) == 0);
  CHECK(opt.step_count(0) == 1);
  opt.zero_grad();
  CHECK(a.grad().to_vector() == std::vector<float>{0, 0});
  CHECK(!b.grad().defined());
  opt.zero_grad(true);
  CHECK(!a.grad().defined());
}

TEST_CASE("optimizers learn through autograd: minimise sum((p - 3)^2)") {
  auto p = param<double>({0.0, 10.0});
  optim::SGD<double> opt({p}, optim::SGDOptions(0.1).momentum(0.5));
  for (int i = 0; i < 100; ++i) {
    opt.zero_grad();
    auto d = p - 3.0;
    auto loss = d * d;
    loss.backward(Tensor<double>::ones({2}));
    opt.step();
  }
  // The error shrinks by |λ| = √0.5 per step (λ² − 1.3λ + 0.5 = 0): after 100 steps it is below 1e-14.
  CHECK_CLOSE(p.to_vector()[0], 3.0, 1e-12);
  CHECK_CLOSE(p.to_vector()[1], 3.0, 1e-12);
}

TEST_CASE("state_dict round trip continues bit for bit") {
  auto run = [](auto& opt, Tensor<float>& p, int from, int to) {
    for (int s = from; s <= to; ++s) {
      set_grads(p, s);
      opt.step();
    }
  };
  {
    auto p = param<float>(cast<float>(p0));
    optim::Adam<float> a({p}, optim::AdamOptions(0.01).amsgrad(true).weight_decay(0.1));
    run(a, p, 1, 3);
    auto st = a.state_dict();
    auto q = Tensor<float>::from_vector(p.shape(), p.to_vector());
    q.requires_grad_();
    optim::Adam<float> b({q}, optim::AdamOptions(0.5));
    b.load_state_dict(st);
    CHECK(b.options().lr() == 0.01);
    CHECK(b.options().amsgrad());
    CHECK(b.step_count(0) == 3);
    run(a, p, 4, 6);
    run(b, q, 4, 6);
    CHECK(p.to_vector() == q.to_vector());
    // the saved state is a copy
    CHECK(st.tensor("state.0.exp_avg")->to_vector() != a.state_dict().tensor("state.0.exp_avg")->to_vector());
  }
  {
    auto p = param<float>(cast<float>(p0));
    optim::SGD<float> a({p}, optim::SGDOptions(0.01).momentum(0.9));
    run(a, p, 1, 2);
    auto q = Tensor<float>::from_vector(p.shape(), p.to_vector());
    q.requires_grad_();
    optim::SGD<float> b({q}, optim::SGDOptions(0.01));
    b.load_state_dict(a.state_dict());
    run(a, p, 3, 5);
    run(b, q, 3, 5);
    CHECK(p.to_vector() == q.to_vector());
  }
}

TEST_CASE("load_state_dict rejects a mismatched state") {
  auto p = param<float>({1, 2, 3});
  optim::Adam<float> a({p});
  optim::OptimizerState<float> st;
  st.scalars = {{"state.0.step", 2}};
  st.tensors = {{"state.0.exp_avg", Tensor<float>::zeros({2})}, {"state.0.exp_avg_sq", Tensor<float>::zeros({3})}};
  CHECK_GR_ERROR(a.load_state_dict(st), "Adam:", "state.0.exp_avg", "[2]", "[3]");
  st.tensors[0].second = Tensor<float>::zeros({3});
  st.tensors.push_back({"state.1.exp_avg", Tensor<float>::zeros({3})});
  CHECK_GR_ERROR(a.load_state_dict(st), "Adam:", "unexpected tensor 'state.1.exp_avg'");
  st.tensors.pop_back();
  st.scalars.push_back({"momentum", 0.9});
  CHECK_GR_ERROR(a.load_state_dict(st), "Adam:", "unexpected scalar 'momentum'");
  st.scalars = {{"state.0.step", 0.5}};
  CHECK_GR_ERROR(a.load_state_dict(st), "Adam:", "step");
  CHECK(a.step_count(0) == 0);  // a failed load changes nothing
}

TEST_CASE("optimizer arguments are validated") {
  auto p = param<float>({1});
  CHECK_GR_ERROR(optim::SGD<float>({p}, optim::SGDOptions(-1)), "SGD:", "learning rate");
  CHECK_GR_ERROR(optim::SGD<float>({p}, optim::SGDOptions(0.1).nesterov(true)), "SGD:", "nesterov");
  CHECK_GR_ERROR(optim::SGD<float>({p}, optim::SGDOptions(0.1).momentum(0.9).dampening(0.1).nesterov(true)), "SGD:",
                 "nesterov");
  CHECK_GR_ERROR(optim::Adam<float>({p}, optim::AdamOptions(0.1).betas({1.0, 0.9})), "Adam:", "beta", "index 0");
  CHECK_GR_ERROR(optim::Adam<float>({p}, optim::AdamOptions(0.1).eps(-1)), "Adam:", "epsilon");
  CHECK_GR_ERROR(optim::AdamW<float>({}, optim::AdamWOptions()), "AdamW:", "empty parameter list");
  auto q = Tensor<float>::ones({2});
  CHECK_GR_ERROR(optim::Adam<float>({q}), "Adam:", "does not require grad", "[2]");
  auto r = p * 2.0f;
  CHECK_GR_ERROR(optim::Adam<float>({r}), "Adam:", "non-leaf");
}
