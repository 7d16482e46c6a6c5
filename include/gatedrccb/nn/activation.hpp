#pragma once
// Parameter-free layers: ReLU, GELU (erf form), Hardswish, Sigmoid, Identity, and the stochastic ones Dropout and
// DropPath (active only in training mode; they draw from the Generator given at construction, by default the
// library's default generator, which must outlive the module).
#include "../ops/activation.hpp"
#include "../ops/dropout.hpp"
#include "module.hpp"

namespace gatedrccb {
namespace nn {

template <class T>
class ReLU : public Module<T> {
 public:
  ReLU() : Module<T>("ReLU") {}
  Tensor<T> forward(const Tensor<T>& x) override { return relu(x); }
};

template <class T>
class GELU : public Module<T> {
 public:
  GELU() : Module<T>("GELU") {}
  Tensor<T> forward(const Tensor<T>& x) override { return gelu(x); }
};

template <class T>
class Hardswish : public Module<T> {
 public:
  Hardswish() : Module<T>("Hardswish") {}
  Tensor<T> forward(const Tensor<T>& x) override { return hardswish(x); }
};

template <class T>
class Sigmoid : public Module<T> {
 public:
  Sigmoid() : Module<T>("Sigmoid") {}
  Tensor<T> forward(const Tensor<T>& x) override { return sigmoid(x); }
};

template <class T>
class Identity : public Module<T> {
 public:
  Identity() : Module<T>("Identity") {}
  Tensor<T> forward(const Tensor<T>& x) override { return x; }
};

template <class T>
class Dropout : public Module<T> {
 public:
  explicit Dropout(double p = 0.5, Generator& gen = default_generator()) : Module<T>("Dropout"), p(p), gen_(&gen) {
    check(p >= 0 && p <= 1, "Dropout", "probability has to be between 0 and 1, but got ", p);
  }
  Tensor<T> forward(const Tensor<T>& x) override { return dropout(x, T(p), this->is_training(), *gen_); }
  double p;

 private:
  Generator* gen_;
};

// Stochastic depth (timm's DropPath): drops whole samples of a residual branch.
template <class T>
class DropPath : public Module<T> {
 public:
  explicit DropPath(double p = 0, Generator& gen = default_generator()) : Module<T>("DropPath"), p(p), gen_(&gen) {
    check(p >= 0 && p <= 1, "DropPath", "probability has to be between 0 and 1, but got ", p);
  }
  Tensor<T> forward(const Tensor<T>& x) override { return drop_path(x, T(p), this->is_training(), *gen_); }
  double p;

 private:
  Generator* gen_;
};

}  // namespace nn
}  // namespace gatedrccb
