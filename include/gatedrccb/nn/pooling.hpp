#pragma once
// Pooling layers over ops/pool.hpp: AdaptiveAvgPool2d(output_size), AvgPool2d(kernel, stride = kernel, padding),
// MaxPool2d(kernel, stride = kernel, padding). No parameters.
#include "../ops/pool.hpp"
#include "module.hpp"

namespace gatedrccb {
namespace nn {

template <class T>
class AdaptiveAvgPool2d : public Module<T> {
 public:
  explicit AdaptiveAvgPool2d(Int2 output_size) : Module<T>("AdaptiveAvgPool2d"), output_size(output_size) {}
  Tensor<T> forward(const Tensor<T>& x) override { return adaptive_avg_pool2d(x, output_size); }
  Int2 output_size;
};

template <class T>
class AvgPool2d : public Module<T> {
 public:
  explicit AvgPool2d(Int2 kernel_size) : AvgPool2d(kernel_size, kernel_size) {}
  AvgPool2d(Int2 kernel_size, Int2 stride, Int2 padding = 0)
      : Module<T>("AvgPool2d"), kernel_size(kernel_size), stride(stride), padding(padding) {}
  Tensor<T> forward(const Tensor<T>& x) override { return avg_pool2d(x, kernel_size, stride, padding); }
  Int2 kernel_size, stride, padding;
};

template <class T>
class MaxPool2d : public Module<T> {
 public:
  explicit MaxPool2d(Int2 kernel_size) : MaxPool2d(kernel_size, kernel_size) {}
  MaxPool2d(Int2 kernel_size, Int2 stride, Int2 padding = 0)
      : Module<T>("MaxPool2d"), kernel_size(kernel_size), stride(stride), padding(padding) {}
  Tensor<T> forward(const Tensor<T>& x) override { return max_pool2d(x, kernel_size, stride, padding); }
  Int2 kernel_size, stride, padding;
};

}  // namespace nn
}  // namespace gatedrccb
