#pragma once
// Sequential and ModuleList: submodules named "0", "1", ... as in PyTorch, so their parameters appear as
// "0.weight", "1.running_mean", ... in state_dict order.
#include <initializer_list>
#include <memory>
#include <string>
#include <vector>

#include "module.hpp"

namespace gatedrccb {
namespace nn {

template <class T>
using ModulePtr = std::shared_ptr<Module<T>>;

template <class T>
class ModuleList : public Module<T> {
 public:
  ModuleList() : Module<T>("ModuleList") {}
  explicit ModuleList(const std::vector<ModulePtr<T>>& modules) : Module<T>("ModuleList") {
    for (auto& m : modules) push_back(m);
  }
  template <class M>
  std::shared_ptr<M> push_back(std::shared_ptr<M> m) {
    items_.push_back(m);
    return this->register_module(std::to_string(items_.size() - 1), std::move(m));
  }
  size_t size() const { return items_.size(); }
  bool empty() const { return items_.empty(); }
  const ModulePtr<T>& operator[](size_t i) const {
    if (i >= items_.size()) fail("ModuleList", "index ", i, " is out of range for a list of ", items_.size());
    return items_[i];
  }
  // The i-th module as its concrete type (throws when it is another type).
  template <class M>
  std::shared_ptr<M> at(size_t i) const {
    auto p = std::dynamic_pointer_cast<M>((*this)[i]);
    if (!p) fail("ModuleList", "module ", i, " (", (*this)[i]->type_name(), ") is not of the requested type");
    return p;
  }
  typename std::vector<ModulePtr<T>>::const_iterator begin() const { return items_.begin(); }
  typename std::vector<ModulePtr<T>>::const_iterator end() const { return items_.end(); }

 protected:
  explicit ModuleList(const char* type) : Module<T>(type) {}
  std::vector<ModulePtr<T>> items_;
};

// Applies its modules in order; each must take and return one tensor.
template <class T>
class Sequential : public ModuleList<T> {
 public:
  Sequential() : ModuleList<T>("Sequential") {}
  Sequential(const std::vector<ModulePtr<T>>& modules) : ModuleList<T>("Sequential") {  // NOLINT: as PyTorch
    for (auto& m : modules) this->push_back(m);
  }
  Sequential(std::initializer_list<ModulePtr<T>> modules) : ModuleList<T>("Sequential") {
    for (auto& m : modules) this->push_back(m);
  }
  Tensor<T> forward(const Tensor<T>& x) override {
    Tensor<T> y = x;
    for (auto& m : this->items_) y = m->forward(y);
    return y;
  }
};

}  // namespace nn
}  // namespace gatedrccb
