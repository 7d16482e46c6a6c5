#pragma once
// optim::Optimizer<T>: the base of SGD, Adam and AdamW (one parameter group, as most of this project's code uses).
//
// Parameters are leaf tensors with requires_grad; step() updates param.data() in place under NoGradGuard and skips
// parameters whose grad() is undefined (as PyTorch skips `p.grad is None`). Every update is elementwise, so its
// result does not depend on the thread count. Each updated parameter's version is bumped, so a backward through a
// graph recorded before the step (which saved the old values) throws instead of mixing old and new weights.
//
// state_dict(): an OptimizerState<T>, a plain struct of
//   - scalars: (name, double) pairs: the hyper-parameters ("lr", "momentum", "beta1", ...) and per-parameter step
//     counts "state.<i>.step" (i = the parameter's index in the list the optimizer was built with);
//   - tensors: (name, Tensor<T>) pairs, PyTorch's per-parameter state names: "state.<i>.momentum_buffer" (SGD),
//     "state.<i>.exp_avg", "state.<i>.exp_avg_sq", "state.<i>.max_exp_avg_sq" (Adam/AdamW with amsgrad).
// Both are copies (clones), so a saved state does not change when the optimizer steps on. The tensor list is an
// ordered name->tensor map of the same type as io::load_safetensors returns, so it can be written with
// io::save_safetensors; the scalars fit a safetensors "__metadata__" block as text.
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "../core/autograd.hpp"
#include "../core/error.hpp"
#include "../core/named_tensors.hpp"
#include "../core/tensor.hpp"

namespace gatedrccb::optim {

using gatedrccb::NamedTensors;

template <class T>
struct OptimizerState {
  std::vector<std::pair<std::string, double>> scalars;
  NamedTensors<T> tensors;

  // The value of a scalar, or `fallback` when it is absent.
  double scalar(const std::string& name, double fallback) const {
    for (auto& kv : scalars)
      if (kv.first == name) return kv.second;
    return fallback;
  }
  const Tensor<T>* tensor(const std::string& name) const {
    for (auto& kv : tensors)
      if (kv.first == name) return &kv.second;
    return nullptr;
  }
};

// Options' setters in the PyTorch C++ frontend's style (TORCH_ARG): `name(v)` sets and returns *this, `name()` reads.
#define GATEDRCCB_OPTIM_ARG(type, name)               \
 public:                                              \
  auto name(const type& v)->decltype(*this) {         \
    name##_ = v;                                      \
    return *this;                                     \
  }                                                   \
  const type& name() const noexcept { return name##_; } \
  type& name() noexcept { return name##_; }           \
                                                      \
 private:                                             \
  type name##_

// What a learning-rate scheduler needs from an optimizer, independent of T.
class OptimizerBase {
 public:
  virtual ~OptimizerBase() = default;
  virtual void step() = 0;
  // The learning rate of the (single) parameter group; schedulers read and write it.
  virtual double lr() const = 0;
  virtual void set_lr(double lr) = 0;
  // The momentum-like hyper-parameter OneCycleLR cycles: SGD's momentum, Adam's beta1 (PyTorch's choice).
  virtual double cycled_momentum() const = 0;
  virtual void set_cycled_momentum(double m) = 0;
};

template <class T>
class Optimizer : public OptimizerBase {
 public:
  Optimizer(std::vector<Tensor<T>> params, const char* name) : params_(std::move(params)), name_(name) {
    check(!params_.empty(), name_, "optimizer got an empty parameter list");
    for (size_t i = 0; i < params_.size(); ++i) {
      const auto& p = params_[i];
      check(p.defined(), name_, "parameter ", i, " is an undefined tensor");
      check(p.is_leaf(), name_, "can't optimize a non-leaf tensor (parameter ", i, ", shape ", p.shape(), ")");
      check(p.requires_grad(), name_, "parameter ", i, " (shape ", p.shape(), ") does not require grad");
      check(p.is_contiguous(), name_, "parameter ", i, " (shape ", p.shape(), ") is a non-contiguous view");
    }
  }
  Optimizer(const Optimizer&) = delete;
  Optimizer& operator=(const Optimizer&) = delete;

  // PyTorch 1.13's default: fill existing gradients with zeros; set_to_none drops them instead.
  void zero_grad(bool set_to_none = false) {
    for (auto& p : params_) {
      if (!p.grad().defined()) continue;
      if (set_to_none)
        p.set_grad(Tensor<T>());
      else
        p.zero_grad();
    }
  }

  const std::vector<Tensor<T>>& parameters() const { return params_; }
  const char* name() const { return name_; }

  virtual OptimizerState<T> state_dict() const = 0;
  virtual void load_state_dict(const OptimizerState<T>& state) = 0;

 protected:
  // Checks a loaded state tensor against its parameter and returns a private copy of it.
  Tensor<T> loaded_tensor(const OptimizerState<T>& st, size_t i, const char* what) const {
    const std::string key = "state." + std::to_string(i) + "." + what;
    const Tensor<T>* t = st.tensor(key);
    if (!t) fail(name_, "load_state_dict: missing tensor '", key, "'");
    if (!t->defined() || t->shape() != params_[i].shape())
      fail(name_, "load_state_dict: '", key, "' has shape ", t->defined() ? t->shape() : Shape{}, " but parameter ", i,
           " has shape ", params_[i].shape());
    NoGradGuard ng;
    return autograd::contiguous_copy(t->detach());
  }
  // Every key of the state must be one this optimizer knows (a state from another optimizer or model fails loudly).
  void check_known_keys(const OptimizerState<T>& st, const std::vector<std::string>& scalar_names,
                        const std::vector<std::string>& tensor_names) const {
    auto known = [&](const std::string& key, const std::vector<std::string>& names) {
      for (auto& n : names)
        if (key == n) return true;
      if (key.rfind("state.", 0) == 0) {
        const size_t dot = key.find('.', 6);
        if (dot == std::string::npos || dot == 6) return false;
        const std::string idx = key.substr(6, dot - 6);
        if (idx.find_first_not_of("0123456789") != std::string::npos || idx.size() > 9) return false;
        if (size_t(std::stoul(idx)) >= params_.size()) return false;
        const std::string rest = key.substr(dot + 1);
        for (auto& n : names)
          if (n == "state.*." + rest) return true;
      }
      return false;
    };
    for (auto& kv : st.scalars)
      if (!known(kv.first, scalar_names)) fail(name_, "load_state_dict: unexpected scalar '", kv.first, "'");
    for (auto& kv : st.tensors)
      if (!known(kv.first, tensor_names)) fail(name_, "load_state_dict: unexpected tensor '", kv.first, "'");
  }
  static Tensor<T> copy_of(const Tensor<T>& t) {
    NoGradGuard ng;
    return autograd::contiguous_copy(t);
  }

  std::vector<Tensor<T>> params_;
  const char* name_;
};

}  // namespace gatedrccb::optim
