#pragma once
// Normalisation layers with PyTorch's constructors, names and initialisation (weight ones, bias zeros,
// running_mean zeros, running_var ones, num_batches_tracked 0):
//   BatchNorm2d(num_features, eps = 1e-5, momentum = 0.1, affine = true, track_running_stats = true)
//   InstanceNorm2d(num_features, eps = 1e-5, momentum = 0.1, affine = false)  (no running stats)
//   LayerNorm(normalized_shape, eps = 1e-5, elementwise_affine = true)
//   GroupNorm(num_groups, num_channels, eps = 1e-5, affine = true)
// num_batches_tracked is a 0-dim tensor of T (PyTorch stores int64); it counts training forwards.
#include "../ops/arithmetic.hpp"
#include "../ops/norm.hpp"
#include "../ops/shape_ops.hpp"
#include "module.hpp"

namespace gatedrccb {
namespace nn {

template <class T>
class BatchNorm2d : public Module<T> {
 public:
  explicit BatchNorm2d(int64_t num_features, double eps = 1e-5, double momentum = 0.1, bool affine = true,
                       bool track_running_stats = true)
      : Module<T>("BatchNorm2d"), num_features(num_features), eps(eps), momentum(momentum) {
    check(num_features > 0, "BatchNorm2d", "num_features must be positive, got ", num_features);
    if (affine) {
      weight = this->register_parameter("weight", Tensor<T>::ones({num_features}));
      bias = this->register_parameter("bias", Tensor<T>::zeros({num_features}));
    }
    if (track_running_stats) {
      running_mean = this->register_buffer("running_mean", Tensor<T>::zeros({num_features}));
      running_var = this->register_buffer("running_var", Tensor<T>::ones({num_features}));
      num_batches_tracked = this->register_buffer("num_batches_tracked", Tensor<T>::zeros({}));
    }
  }
  Tensor<T> forward(const Tensor<T>& x) override {
    if (x.dim() != 4) fail("BatchNorm2d", "expected 4D input (got ", x.dim(), "D input of shape ", x.shape(), ")");
    // As PyTorch: batch statistics in training, and in eval too when no running stats are tracked.
    const bool use_batch_stats = this->is_training() || !running_mean.defined();
    Tensor<T> y = batch_norm(x, running_mean, running_var, weight, bias, use_batch_stats, T(momentum), T(eps));
    if (this->is_training() && num_batches_tracked.defined()) {
      num_batches_tracked.data()[0] += T(1);
      num_batches_tracked.bump_version();
    }
    return y;
  }

  int64_t num_features;
  double eps, momentum;
  Tensor<T> weight, bias, running_mean, running_var, num_batches_tracked;
};

template <class T>
class InstanceNorm2d : public Module<T> {
 public:
  explicit InstanceNorm2d(int64_t num_features, double eps = 1e-5, double momentum = 0.1, bool affine = false)
      : Module<T>("InstanceNorm2d"), num_features(num_features), eps(eps), momentum(momentum) {
    check(num_features > 0, "InstanceNorm2d", "num_features must be positive, got ", num_features);
    if (affine) {
      weight = this->register_parameter("weight", Tensor<T>::ones({num_features}));
      bias = this->register_parameter("bias", Tensor<T>::zeros({num_features}));
    }
  }
  Tensor<T> forward(const Tensor<T>& x) override {
    if (x.dim() != 4)
      fail("InstanceNorm2d", "expected 4D input (got ", x.dim(), "D input of shape ", x.shape(), ")");
    if (x.size(1) != num_features)
      fail("InstanceNorm2d", "input ", x.shape(), " has ", x.size(1), " channels, expected ", num_features);
    Tensor<T> y = instance_norm(x, T(eps));
    if (!weight.defined()) return y;
    return y * reshape(weight, {1, num_features, 1, 1}) + reshape(bias, {1, num_features, 1, 1});
  }

  int64_t num_features;
  double eps, momentum;
  Tensor<T> weight, bias;
};

template <class T>
class LayerNorm : public Module<T> {
 public:
  explicit LayerNorm(Shape normalized_shape, double eps = 1e-5, bool elementwise_affine = true)
      : Module<T>("LayerNorm"), normalized_shape(std::move(normalized_shape)), eps(eps) {
    if (elementwise_affine) {
      weight = this->register_parameter("weight", Tensor<T>::ones(this->normalized_shape));
      bias = this->register_parameter("bias", Tensor<T>::zeros(this->normalized_shape));
    }
  }
  Tensor<T> forward(const Tensor<T>& x) override { return layer_norm(x, normalized_shape, weight, bias, T(eps)); }

  Shape normalized_shape;
  double eps;
  Tensor<T> weight, bias;
};

template <class T>
class GroupNorm : public Module<T> {
 public:
  GroupNorm(int64_t num_groups, int64_t num_channels, double eps = 1e-5, bool affine = true)
      : Module<T>("GroupNorm"), num_groups(num_groups), num_channels(num_channels), eps(eps) {
    check(num_groups > 0 && num_channels % num_groups == 0, "GroupNorm", "num_channels=", num_channels,
          " must be divisible by num_groups=", num_groups);
    if (affine) {
      weight = this->register_parameter("weight", Tensor<T>::ones({num_channels}));
      bias = this->register_parameter("bias", Tensor<T>::zeros({num_channels}));
    }
  }
  Tensor<T> forward(const Tensor<T>& x) override { return group_norm(x, num_groups, weight, bias, T(eps)); }

  int64_t num_groups, num_channels;
  double eps;
  Tensor<T> weight, bias;
};

}  // namespace nn
}  // namespace gatedrccb
