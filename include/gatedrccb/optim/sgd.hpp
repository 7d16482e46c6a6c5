#pragma once
// optim::SGD: stochastic gradient descent with momentum, dampening, Nesterov momentum and L2 weight decay, with
// torch.optim.SGD's update (PyTorch 1.13, single-tensor path), per element of every parameter p with gradient g:
//   d = g + wd·p                                   (weight_decay != 0)
//   b = d on the first step, else b = μ·b + (1 − dampening)·d     (momentum μ != 0)
//   d = d + μ·b (nesterov) or d = b
//   p = p − lr·d
// The arithmetic is done in T with the scalars rounded to T, in PyTorch's order; ATen's vectorised `add(a, b,
// alpha)` is a fused multiply-add, so std::fma is used where it fuses.
#include <cmath>
#include <vector>

#include "optimizer.hpp"

namespace gatedrccb::optim {

struct SGDOptions {
  explicit SGDOptions(double lr) : lr_(lr) {}
  GATEDRCCB_OPTIM_ARG(double, lr);
  GATEDRCCB_OPTIM_ARG(double, momentum) = 0;
  GATEDRCCB_OPTIM_ARG(double, dampening) = 0;
  GATEDRCCB_OPTIM_ARG(double, weight_decay) = 0;
  GATEDRCCB_OPTIM_ARG(bool, nesterov) = false;
};

template <class T>
class SGD : public Optimizer<T> {
 public:
  SGD(std::vector<Tensor<T>> params, SGDOptions options)
      : Optimizer<T>(std::move(params), "SGD"), opt_(options), buf_(this->params_.size()) {
    check(opt_.lr() >= 0, "SGD", "invalid learning rate ", opt_.lr());
    check(opt_.momentum() >= 0, "SGD", "invalid momentum value ", opt_.momentum());
    check(opt_.weight_decay() >= 0, "SGD", "invalid weight_decay value ", opt_.weight_decay());
    check(!opt_.nesterov() || (opt_.momentum() > 0 && opt_.dampening() == 0), "SGD",
          "nesterov momentum requires a momentum and zero dampening");
  }

  SGDOptions& options() { return opt_; }
  const SGDOptions& options() const { return opt_; }

  void step() override {
    NoGradGuard ng;
    const T wd = T(opt_.weight_decay()), mu = T(opt_.momentum()), keep = T(1.0 - opt_.dampening());
    const T neg_lr = T(-opt_.lr());
    const bool use_wd = opt_.weight_decay() != 0, use_mu = opt_.momentum() != 0, nesterov = opt_.nesterov();
    for (size_t k = 0; k < this->params_.size(); ++k) {
      Tensor<T>& p = this->params_[k];
      const Tensor<T> gt = p.grad();
      if (!gt.defined()) continue;
      T* pd = p.data();
      const T* g = gt.data();
      const bool first = use_mu && !buf_[k].defined();
      if (first) buf_[k] = Tensor<T>::empty(p.shape());
      T* b = use_mu ? buf_[k].data() : nullptr;
      parallel_for(0, p.numel(), 16384, [&](int64_t i0, int64_t i1) {
        for (int64_t i = i0; i < i1; ++i) {
          T d = g[i];
          if (use_wd) d = std::fma(pd[i], wd, d);
          if (use_mu) {
            b[i] = first ? d : std::fma(d, keep, b[i] * mu);
            d = nesterov ? std::fma(b[i], mu, d) : b[i];
          }
          pd[i] = std::fma(d, neg_lr, pd[i]);
        }
      });
      p.bump_version();
    }
  }

  double lr() const override { return opt_.lr(); }
  void set_lr(double lr) override { opt_.lr(lr); }
  double cycled_momentum() const override { return opt_.momentum(); }
  void set_cycled_momentum(double m) override { opt_.momentum(m); }

  OptimizerState<T> state_dict() const override {
    OptimizerState<T> st;
    st.scalars = {{"lr", opt_.lr()},
                  {"momentum", opt_.momentum()},
                  {"dampening", opt_.dampening()},
                  {"weight_decay", opt_.weight_decay()},
                  {"nesterov", opt_.nesterov() ? 1.0 : 0.0}};
    for (size_t i = 0; i < buf_.size(); ++i)
      if (buf_[i].defined()) st.tensors.push_back({"state." + std::to_string(i) + ".momentum_buffer", this->copy_of(buf_[i])});
    return st;
  }

  // Restores the hyper-parameters present in `state` and the momentum buffers (a parameter without one starts
  // afresh, as in PyTorch).
  void load_state_dict(const OptimizerState<T>& state) override {
    this->check_known_keys(state, {"lr", "momentum", "dampening", "weight_decay", "nesterov"},
                           {"state.*.momentum_buffer"});
    std::vector<Tensor<T>> bufs(this->params_.size());
    for (size_t i = 0; i < bufs.size(); ++i)
      if (state.tensor("state." + std::to_string(i) + ".momentum_buffer"))
        bufs[i] = this->loaded_tensor(state, i, "momentum_buffer");
    opt_.lr(state.scalar("lr", opt_.lr()));
    opt_.momentum(state.scalar("momentum", opt_.momentum()));
    opt_.dampening(state.scalar("dampening", opt_.dampening()));
    opt_.weight_decay(state.scalar("weight_decay", opt_.weight_decay()));
    opt_.nesterov(state.scalar("nesterov", opt_.nesterov() ? 1.0 : 0.0) != 0);
    buf_ = std::move(bufs);
  }

 private:
  SGDOptions opt_;
  std::vector<Tensor<T>> buf_;  // momentum buffers, undefined until a parameter's first step with momentum
};

}  // namespace gatedrccb::optim
