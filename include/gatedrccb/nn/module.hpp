#pragma once
// nn::Module<T>: the base of every layer (docs/API.md, "Modules"). A module owns named parameters, named buffers and
// named submodules, each list in registration order, and yields them under PyTorch's dotted state_dict names
// ("0.weight", "layer1.0.bn1.running_mean"), so a PyTorch state_dict maps onto a module name for name.
//
// Tensors are handles: the Tensor a layer keeps as a member (weight, bias, running_mean, ...) and the one in the
// module's list share one TensorImpl, so requires_grad, grad and the data are the same object. Whoever loads
// weights must therefore copy values INTO the registered tensors (same shape), never replace the handles.
//
// Sharing: one submodule (or tensor) may be registered under several names (MPViT shares its convolutional position
// encodings so). As in PyTorch, named_parameters() / parameters() / named_buffers() / named_modules() list each
// shared object once, under the first name met, so an optimizer steps a shared parameter once and clip_grad_norm_
// counts its gradient once; state_dict() keeps every alias (PyTorch checkpoints hold every name), and
// load_state_dict accepts a file holding any one of a tensor's aliases (nn/state_dict.hpp).
//
// Modules are held by std::shared_ptr and are not copyable. forward(x) is virtual for the one-input layers (so
// Sequential can chain them); layers with other signatures (AFF's forward(x, y)) add their own overloads.
#include <memory>
#include <string>
#include <unordered_set>
#include <utility>
#include <vector>

#include "../core/named_tensors.hpp"
#include "../core/tensor.hpp"

namespace gatedrccb {
namespace nn {

using gatedrccb::NamedTensors;

template <class T>
class Module : public std::enable_shared_from_this<Module<T>> {
 public:
  using value_type = T;

  Module() = default;
  explicit Module(std::string type_name) : type_name_(std::move(type_name)) {}
  virtual ~Module() = default;
  Module(const Module&) = delete;
  Module& operator=(const Module&) = delete;

  // ---- registration ---------------------------------------------------------------------------------------
  // Registers a parameter (requires_grad is switched on) and returns the same handle. An undefined tensor
  // registers an absent parameter (PyTorch's register_parameter(name, None), e.g. bias=false): it keeps the
  // name reserved but appears in no list.
  // Returns the handle by value (a copy shares the tensor): keep it as the layer's member.
  Tensor<T> register_parameter(const std::string& name, Tensor<T> t, bool requires_grad = true) {
    check_new_name(name, "register_parameter");
    if (t.defined()) {
      if (!t.is_leaf()) t = t.detach();  // a parameter is a leaf of every graph
      t.requires_grad_(requires_grad);
    }
    params_.emplace_back(name, t);
    return t;
  }
  // A buffer: state that is saved with the module but not trained (running_mean, num_batches_tracked, ...).
  Tensor<T> register_buffer(const std::string& name, Tensor<T> t) {
    check_new_name(name, "register_buffer");
    buffers_.emplace_back(name, t);
    return t;
  }
  template <class M>
  std::shared_ptr<M> register_module(const std::string& name, std::shared_ptr<M> m) {
    static_assert(std::is_base_of_v<Module<T>, M>, "register_module: M must derive from nn::Module<T>");
    check_new_name(name, "register_module");
    if (!m) fail("register_module", "module '", name, "' is null");
    children_.emplace_back(name, std::static_pointer_cast<Module<T>>(m));
    return m;
  }

  // ---- queries --------------------------------------------------------------------------------------------
  // PyTorch's named_parameters(): this module's own parameters first, then each child's (recursively), in
  // registration order, with dotted names. Absent (undefined) parameters are skipped, and a tensor registered
  // under several names (a shared submodule) appears once, under its first name.
  NamedTensors<T> named_parameters(bool recurse = true) const {
    NamedTensors<T> out;
    Seen seen;
    collect(out, "", recurse, /*params=*/true, /*buffers=*/false, &seen);
    return out;
  }
  NamedTensors<T> named_buffers(bool recurse = true) const {
    NamedTensors<T> out;
    Seen seen;
    collect(out, "", recurse, false, true, &seen);
    return out;
  }
  // PyTorch's state_dict() order: per module its parameters, then its buffers, then its children. Every alias of a
  // shared tensor is listed (each name maps to the same tensor).
  NamedTensors<T> state_dict() const {
    NamedTensors<T> out;
    collect(out, "", true, true, true, nullptr);
    return out;
  }
  std::vector<Tensor<T>> parameters(bool recurse = true) const {
    std::vector<Tensor<T>> out;
    for (auto& p : named_parameters(recurse)) out.push_back(p.second);
    return out;
  }
  std::vector<Tensor<T>> buffers(bool recurse = true) const {
    std::vector<Tensor<T>> out;
    for (auto& p : named_buffers(recurse)) out.push_back(p.second);
    return out;
  }
  std::vector<std::pair<std::string, std::shared_ptr<Module<T>>>> named_children() const { return children_; }
  std::vector<std::shared_ptr<Module<T>>> children() const {
    std::vector<std::shared_ptr<Module<T>>> out;
    for (auto& c : children_) out.push_back(c.second);
    return out;
  }
  // Every submodule below this one, depth first in registration order, with dotted names (this module excluded);
  // a module registered under several names appears once, under its first name (its subtree likewise).
  std::vector<std::pair<std::string, std::shared_ptr<Module<T>>>> named_modules() const {
    std::vector<std::pair<std::string, std::shared_ptr<Module<T>>>> out;
    std::unordered_set<const Module<T>*> seen{this};
    collect_modules(out, "", seen);
    return out;
  }
  // The named parameter, buffer or submodule of this module itself (not recursive); throws when absent.
  Tensor<T> parameter(const std::string& name) const { return find(params_, name, "parameter"); }
  Tensor<T> buffer(const std::string& name) const { return find(buffers_, name, "buffer"); }
  std::shared_ptr<Module<T>> child(const std::string& name) const {
    for (auto& c : children_)
      if (c.first == name) return c.second;
    fail("Module::child", type_name_, " has no submodule '", name, "'");
  }

  // ---- modes ----------------------------------------------------------------------------------------------
  // Sets training mode on this module and every submodule (BatchNorm, dropout and drop_path read it).
  virtual void train(bool on = true) {
    training_ = on;
    for (auto& c : children_) c.second->train(on);
  }
  void eval() { train(false); }
  bool is_training() const { return training_; }

  // Clears (undefines) the gradient of every parameter, as PyTorch's zero_grad(set_to_none=True).
  void zero_grad() {
    for (auto& p : named_parameters()) p.second.set_grad(Tensor<T>());
  }

  const std::string& type_name() const { return type_name_; }

  // ---- forward --------------------------------------------------------------------------------------------
  // The one-tensor forward; layers with other signatures leave this one throwing.
  virtual Tensor<T> forward(const Tensor<T>& x) {
    (void)x;
    fail("Module::forward", type_name_, " does not take a single tensor");
  }
  Tensor<T> operator()(const Tensor<T>& x) { return forward(x); }

 protected:
  void set_type_name(std::string n) { type_name_ = std::move(n); }

 private:
  void check_new_name(const std::string& name, const char* op) const {
    if (name.empty() || name.find('.') != std::string::npos)
      fail(op, "name '", name, "' must be non-empty and contain no '.'");
    auto taken = [&](const auto& list) {
      for (auto& e : list)
        if (e.first == name) return true;
      return false;
    };
    if (taken(params_) || taken(buffers_) || taken(children_))
      fail(op, type_name_, " already has a member named '", name, "'");
  }
  static Tensor<T> find(const NamedTensors<T>& list, const std::string& name, const char* what) {
    for (auto& e : list)
      if (e.first == name) return e.second;
    fail("Module", "no ", what, " named '", name, "'");
  }
  // Tensors already listed, by identity (the handle's impl: aliases share it); null: keep every alias.
  using Seen = std::unordered_set<const TensorImpl<T>*>;
  void collect(NamedTensors<T>& out, const std::string& prefix, bool recurse, bool params, bool bufs,
               Seen* seen) const {
    auto add = [&](const std::pair<std::string, Tensor<T>>& e) {
      if (!e.second.defined()) return;
      if (seen && !seen->insert(e.second.impl().get()).second) return;
      out.emplace_back(prefix + e.first, e.second);
    };
    if (params)
      for (auto& p : params_) add(p);
    if (bufs)
      for (auto& b : buffers_) add(b);
    if (!recurse) return;
    for (auto& c : children_) c.second->collect(out, prefix + c.first + ".", true, params, bufs, seen);
  }
  void collect_modules(std::vector<std::pair<std::string, std::shared_ptr<Module<T>>>>& out,
                       const std::string& prefix, std::unordered_set<const Module<T>*>& seen) const {
    for (auto& c : children_) {
      if (!seen.insert(c.second.get()).second) continue;
      out.emplace_back(prefix + c.first, c.second);
      c.second->collect_modules(out, prefix + c.first + ".", seen);
    }
  }

  std::string type_name_ = "Module";
  bool training_ = true;
  NamedTensors<T> params_, buffers_;
  std::vector<std::pair<std::string, std::shared_ptr<Module<T>>>> children_;
};

}  // namespace nn
}  // namespace gatedrccb
