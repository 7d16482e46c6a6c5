#pragma once
// nn::Linear(in_features, out_features, bias = true): y = x Wᵀ + b; weight out×in, bias out (PyTorch's names and
// initialisation).
#include "../ops/matmul.hpp"
#include "init.hpp"
#include "module.hpp"

namespace gatedrccb {
namespace nn {

template <class T>
class Linear : public Module<T> {
 public:
  Linear(int64_t in_features, int64_t out_features, bool bias = true, Generator& gen = default_generator())
      : Module<T>("Linear"), in_features(in_features), out_features(out_features) {
    check(in_features >= 0 && out_features >= 0, "Linear", "sizes must be non-negative, got in_features=",
          in_features, ", out_features=", out_features);
    Tensor<T> w = Tensor<T>::empty({out_features, in_features});
    Tensor<T> b = bias ? Tensor<T>::empty({out_features}) : Tensor<T>();
    init::reset_conv_linear(w, b, gen);
    weight = this->register_parameter("weight", w);
    this->bias = this->register_parameter("bias", b);
  }
  Tensor<T> forward(const Tensor<T>& x) override { return linear(x, weight, bias); }

  int64_t in_features, out_features;
  Tensor<T> weight, bias;
};

}  // namespace nn
}  // namespace gatedrccb
