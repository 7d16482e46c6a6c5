#pragma once
// nn::Conv2d(in, out, kernel_size, stride = 1, padding = 0, dilation = 1, groups = 1, bias = true): PyTorch's
// constructor, names (weight out×(in/groups)×kh×kw, bias out) and default initialisation.
#include "../ops/conv2d.hpp"
#include "init.hpp"
#include "module.hpp"

namespace gatedrccb {
namespace nn {

template <class T>
class Conv2d : public Module<T> {
 public:
  Conv2d(int64_t in_channels, int64_t out_channels, Int2 kernel_size, Int2 stride = 1, Int2 padding = 0,
         Int2 dilation = 1, int64_t groups = 1, bool bias = true, Generator& gen = default_generator())
      : Module<T>("Conv2d"),
        in_channels(in_channels),
        out_channels(out_channels),
        kernel_size(kernel_size),
        stride(stride),
        padding(padding),
        dilation(dilation),
        groups(groups) {
    check(groups > 0, "Conv2d", "groups must be positive, got ", groups);
    check(in_channels > 0 && in_channels % groups == 0, "Conv2d", "in_channels=", in_channels,
          " must be positive and divisible by groups=", groups);
    check(out_channels > 0 && out_channels % groups == 0, "Conv2d", "out_channels=", out_channels,
          " must be positive and divisible by groups=", groups);
    check(kernel_size.h > 0 && kernel_size.w > 0, "Conv2d", "kernel_size must be positive, got (", kernel_size.h,
          ",", kernel_size.w, ")");
    Tensor<T> w = Tensor<T>::empty({out_channels, in_channels / groups, kernel_size.h, kernel_size.w});
    Tensor<T> b = bias ? Tensor<T>::empty({out_channels}) : Tensor<T>();
    init::reset_conv_linear(w, b, gen);
    weight = this->register_parameter("weight", w);
    this->bias = this->register_parameter("bias", b);
  }
  Tensor<T> forward(const Tensor<T>& x) override {
    return conv2d(x, weight, bias, stride, padding, dilation, groups);
  }

  int64_t in_channels, out_channels;
  Int2 kernel_size, stride, padding, dilation;
  int64_t groups;
  Tensor<T> weight, bias;
};

}  // namespace nn
}  // namespace gatedrccb
