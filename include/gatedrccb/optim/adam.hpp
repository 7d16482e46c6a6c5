#pragma once
// optim::Adam (and the shared kernel of optim::AdamW, adamw.hpp) with torch.optim.Adam's update (PyTorch 1.13,
// single-tensor path). Per parameter p with gradient g, at step t (counted per parameter from 1):
//   g = g + wd·p                           (Adam's L2 weight decay; AdamW instead first does p = p·(1 − lr·wd))
//   m = β1·m + (1 − β1)·g                  exp_avg
//   v = β2·v + (1 − β2)·g·g                exp_avg_sq
//   v̂ = max(v̂, v)                         (amsgrad; max_exp_avg_sq, used in place of v below)
//   denom = sqrt(v) / sqrt(1 − β2^t) + eps
//   p = p − (lr / (1 − β1^t)) · m / denom
// The bias corrections and step size are computed in double (as PyTorch does in Python) and rounded to T; the
// elementwise arithmetic is in T in PyTorch's order, with a fused multiply-add exactly where ATen's compiled CPU
// kernels have one (`add(a, b, alpha)` and `addcmul`'s final add; not `addcdiv`). Measured: bitwise equal to
// torch 1.13 (Debian build, AVX2 kernels) for Adam, Adam+L2+amsgrad and AdamW over 6 steps of 4096 floats, and
// the same for SGD (plain, momentum+dampening+decay, nesterov).
#include <cmath>
#include <cstdint>
#include <tuple>
#include <vector>

#include "optimizer.hpp"

namespace gatedrccb::optim {

using AdamBetas = std::tuple<double, double>;  // (β1, β2); `.betas({0.9, 0.999})` works

// The options of Adam and AdamW (AdamWOptions, adamw.hpp, differs only in weight_decay's default).
struct AdamOptions {
  explicit AdamOptions(double lr = 1e-3) : lr_(lr) {}
  GATEDRCCB_OPTIM_ARG(double, lr);
  GATEDRCCB_OPTIM_ARG(AdamBetas, betas) = std::make_tuple(0.9, 0.999);
  GATEDRCCB_OPTIM_ARG(double, eps) = 1e-8;
  GATEDRCCB_OPTIM_ARG(double, weight_decay) = 0;
  GATEDRCCB_OPTIM_ARG(bool, amsgrad) = false;

 protected:
  AdamOptions(double lr, double weight_decay) : lr_(lr), weight_decay_(weight_decay) {}
};

namespace detail {

template <class T, bool Decoupled>
class AdamBase : public Optimizer<T> {
 public:
  AdamBase(std::vector<Tensor<T>> params, AdamOptions options, const char* name)
      : Optimizer<T>(std::move(params), name),
        opt_(options),
        steps_(this->params_.size(), 0),
        m_(this->params_.size()),
        v_(this->params_.size()),
        vmax_(this->params_.size()) {
    const auto b1 = std::get<0>(opt_.betas()), b2 = std::get<1>(opt_.betas());
    check(opt_.lr() >= 0, name, "invalid learning rate ", opt_.lr());
    check(opt_.eps() >= 0, name, "invalid epsilon value ", opt_.eps());
    check(b1 >= 0 && b1 < 1, name, "invalid beta parameter at index 0: ", b1);
    check(b2 >= 0 && b2 < 1, name, "invalid beta parameter at index 1: ", b2);
    check(opt_.weight_decay() >= 0, name, "invalid weight_decay value ", opt_.weight_decay());
  }

  AdamOptions& options() { return opt_; }
  const AdamOptions& options() const { return opt_; }

  void step() override {
    NoGradGuard ng;
    const double b1d = std::get<0>(opt_.betas()), b2d = std::get<1>(opt_.betas());
    const T b1 = T(b1d), b2 = T(b2d), c1 = T(1.0 - b1d), c2 = T(1.0 - b2d), eps = T(opt_.eps());
    const bool use_wd = opt_.weight_decay() != 0, ams = opt_.amsgrad();
    const T wd = T(opt_.weight_decay()), shrink = T(1.0 - opt_.lr() * opt_.weight_decay());
    for (size_t k = 0; k < this->params_.size(); ++k) {
      Tensor<T>& p = this->params_[k];
      const Tensor<T> gt = p.grad();
      if (!gt.defined()) continue;
      if (!m_[k].defined()) {  // lazy state, as PyTorch's `if len(state) == 0`
        m_[k] = Tensor<T>::zeros(p.shape());
        v_[k] = Tensor<T>::zeros(p.shape());
        if (ams) vmax_[k] = Tensor<T>::zeros(p.shape());
      }
      if (ams && !vmax_[k].defined()) vmax_[k] = Tensor<T>::zeros(p.shape());
      const int64_t t = ++steps_[k];
      const double bc1 = 1.0 - std::pow(b1d, double(t));
      const double bc2_sqrt = std::sqrt(1.0 - std::pow(b2d, double(t)));
      const T neg_step = T(-(opt_.lr() / bc1)), bc2s = T(bc2_sqrt);
      T* pd = p.data();
      const T* g = gt.data();
      T* m = m_[k].data();
      T* v = v_[k].data();
      T* vm = ams ? vmax_[k].data() : nullptr;
      parallel_for(0, p.numel(), 8192, [&](int64_t i0, int64_t i1) {
        for (int64_t i = i0; i < i1; ++i) {
          T gi = g[i];
          if (use_wd) {
            if constexpr (Decoupled)
              pd[i] = pd[i] * shrink;
            else
              gi = std::fma(pd[i], wd, gi);
          }
          m[i] = std::fma(gi, c1, m[i] * b1);
          v[i] = std::fma(c2 * gi, gi, v[i] * b2);
          T vv = v[i];
          if (ams) {
            vm[i] = std::max(vm[i], vv);
            vv = vm[i];
          }
          const T denom = std::sqrt(vv) / bc2s + eps;
          const T upd = neg_step * m[i] / denom;
          pd[i] = pd[i] + upd;
        }
      });
      p.bump_version();
    }
  }

  double lr() const override { return opt_.lr(); }
  void set_lr(double lr) override { opt_.lr(lr); }
  double cycled_momentum() const override { return std::get<0>(opt_.betas()); }
  void set_cycled_momentum(double m) override { opt_.betas(std::make_tuple(m, std::get<1>(opt_.betas()))); }

  OptimizerState<T> state_dict() const override {
    OptimizerState<T> st;
    st.scalars = {{"lr", opt_.lr()},
                  {"beta1", std::get<0>(opt_.betas())},
                  {"beta2", std::get<1>(opt_.betas())},
                  {"eps", opt_.eps()},
                  {"weight_decay", opt_.weight_decay()},
                  {"amsgrad", opt_.amsgrad() ? 1.0 : 0.0}};
    for (size_t i = 0; i < m_.size(); ++i) {
      if (!m_[i].defined()) continue;
      const std::string pre = "state." + std::to_string(i) + ".";
      st.scalars.push_back({pre + "step", double(steps_[i])});
      st.tensors.push_back({pre + "exp_avg", this->copy_of(m_[i])});
      st.tensors.push_back({pre + "exp_avg_sq", this->copy_of(v_[i])});
      if (vmax_[i].defined()) st.tensors.push_back({pre + "max_exp_avg_sq", this->copy_of(vmax_[i])});
    }
    return st;
  }

  // Restores the hyper-parameters present in `state` and each parameter's step, exp_avg and exp_avg_sq (all three
  // or none; a parameter without state starts afresh, as in PyTorch).
  void load_state_dict(const OptimizerState<T>& st) override {
    this->check_known_keys(st, {"lr", "beta1", "beta2", "eps", "weight_decay", "amsgrad", "state.*.step"},
                           {"state.*.exp_avg", "state.*.exp_avg_sq", "state.*.max_exp_avg_sq"});
    const size_t n = this->params_.size();
    std::vector<int64_t> steps(n, 0);
    std::vector<Tensor<T>> m(n), v(n), vm(n);
    for (size_t i = 0; i < n; ++i) {
      const std::string pre = "state." + std::to_string(i) + ".";
      const double s = st.scalar(pre + "step", -1);
      if (s < 0 && !st.tensor(pre + "exp_avg")) continue;
      if (!(s >= 1 && s <= 9.0e15 && s == std::floor(s)))
        fail(this->name_, "load_state_dict: '", pre, "step' is missing or not a positive integer (", s, ")");
      steps[i] = int64_t(s);
      m[i] = this->loaded_tensor(st, i, "exp_avg");
      v[i] = this->loaded_tensor(st, i, "exp_avg_sq");
      if (st.tensor(pre + "max_exp_avg_sq")) vm[i] = this->loaded_tensor(st, i, "max_exp_avg_sq");
    }
    AdamOptions o = opt_;
    o.lr(st.scalar("lr", o.lr()));
    o.betas(std::make_tuple(st.scalar("beta1", std::get<0>(o.betas())), st.scalar("beta2", std::get<1>(o.betas()))));
    o.eps(st.scalar("eps", o.eps()));
    o.weight_decay(st.scalar("weight_decay", o.weight_decay()));
    o.amsgrad(st.scalar("amsgrad", o.amsgrad() ? 1.0 : 0.0) != 0);
    opt_ = o;
    steps_ = std::move(steps);
    m_ = std::move(m);
    v_ = std::move(v);
    vmax_ = std::move(vm);
  }

  // Steps taken by parameter i (0 before its first update).
  int64_t step_count(size_t i) const { return steps_.at(i); }

 private:
  AdamOptions opt_;
  std::vector<int64_t> steps_;
  std::vector<Tensor<T>> m_, v_, vmax_;  // exp_avg, exp_avg_sq, max_exp_avg_sq
};

}  // namespace detail

template <class T>
class Adam : public detail::AdamBase<T, false> {
 public:
  Adam(std::vector<Tensor<T>> params, AdamOptions options = AdamOptions())
      : detail::AdamBase<T, false>(std::move(params), options, "Adam") {}
};

}  // namespace gatedrccb::optim
