#pragma once
// CREStereo's feature encoder (fnet, docs/CRESTEREO.md "Feature encoder"): a RAFT basic encoder with non-affine
// instance norm. ResidualBlock always projects its shortcut (1×1 conv + norm, even at equal shapes); BasicEncoder
// runs the stem (7×7 stride 2), layer1, layer2 (stride 2), layer3 and a 1×1 head without norm or activation, so the
// output is feature_channels × ceil(H/4) × ceil(W/4). State_dict names as the PyTorch port: conv1, layer1.0.conv1,
// ..., layerK.i.downsample.0 (the shortcut conv; .1 is its parameterless norm), conv2.
#include <memory>

#include "../nn/activation.hpp"
#include "../nn/container.hpp"
#include "../nn/conv.hpp"
#include "../nn/init.hpp"
#include "../nn/normalization.hpp"
#include "../ops/activation.hpp"
#include "../ops/arithmetic.hpp"

namespace gatedrccb {
namespace models {

template <class T>
class ResidualBlock : public nn::Module<T> {
 public:
  ResidualBlock(int64_t in_planes, int64_t planes, int64_t stride, Generator& gen = default_generator())
      : nn::Module<T>("ResidualBlock") {
    conv1 = this->register_module("conv1", std::make_shared<nn::Conv2d<T>>(in_planes, planes, 3, stride, 1, 1, 1,
                                                                          true, gen));
    conv2 = this->register_module("conv2", std::make_shared<nn::Conv2d<T>>(planes, planes, 3, 1, 1, 1, 1, true, gen));
    shortcut = std::make_shared<nn::Conv2d<T>>(in_planes, planes, 1, stride, 0, 1, 1, true, gen);
    downsample = this->register_module(
        "downsample", std::make_shared<nn::Sequential<T>>(std::initializer_list<nn::ModulePtr<T>>{
                          shortcut, std::make_shared<nn::InstanceNorm2d<T>>(planes)}));
  }
  Tensor<T> forward(const Tensor<T>& x) override {
    Tensor<T> y = relu(instance_norm(conv1->forward(x)));
    y = relu(instance_norm(conv2->forward(y)));
    return relu(downsample->forward(x) + y);
  }

  std::shared_ptr<nn::Conv2d<T>> conv1, conv2, shortcut;
  std::shared_ptr<nn::Sequential<T>> downsample;
};

template <class T>
class BasicEncoder : public nn::Module<T> {
 public:
  // in_channels: 3 for CREStereo's images; the Gated-RCCB network's gated branch feeds its gated slices.
  BasicEncoder(int64_t stem, const std::vector<int64_t>& layers, int64_t out_channels,
               Generator& gen = default_generator(), int64_t in_channels = 3)
      : nn::Module<T>("BasicEncoder"), in_channels(in_channels) {
    check(in_channels > 0 && stem > 0 && out_channels > 0 && layers.size() == 3, "BasicEncoder", "in_channels=",
          in_channels, ", stem=", stem, ", out_channels=", out_channels, " must be positive and layers (",
          layers.size(), " widths) must have 3 entries");
    conv1 = this->register_module("conv1",
                                  std::make_shared<nn::Conv2d<T>>(in_channels, stem, 7, 2, 3, 1, 1, true, gen));
    int64_t in = stem;
    const int64_t strides[3] = {1, 2, 1};
    for (int l = 0; l < 3; ++l) {
      auto layer = std::make_shared<nn::Sequential<T>>();
      layer->push_back(std::make_shared<ResidualBlock<T>>(in, layers[size_t(l)], strides[l], gen));
      layer->push_back(std::make_shared<ResidualBlock<T>>(layers[size_t(l)], layers[size_t(l)], 1, gen));
      in = layers[size_t(l)];
      this->register_module("layer" + std::to_string(l + 1), layer);
      stages[l] = layer;
    }
    conv2 = this->register_module("conv2", std::make_shared<nn::Conv2d<T>>(in, out_channels, 1, 1, 0, 1, 1, true, gen));
    // Training from scratch: Kaiming-normal (fan_out, ReLU gain) for every conv weight, biases as PyTorch's default.
    for (auto& m : this->named_modules())
      if (auto c = std::dynamic_pointer_cast<nn::Conv2d<T>>(m.second)) nn::init::kaiming_normal_(c->weight, 0, true, gen);
  }
  // x: N×in_channels×H×W (already normalised to [−1, 1]) -> N×out×ceil(H/4)×ceil(W/4).
  Tensor<T> forward(const Tensor<T>& x) override {
    if (x.dim() != 4 || x.size(1) != in_channels)
      fail("BasicEncoder", "input ", x.shape(), " must be N×", in_channels, "×H×W");
    Tensor<T> y = relu(instance_norm(conv1->forward(x)));
    for (auto& s : stages) y = s->forward(y);
    return conv2->forward(y);
  }

  int64_t in_channels;
  std::shared_ptr<nn::Conv2d<T>> conv1, conv2;
  std::shared_ptr<nn::Sequential<T>> stages[3];
};

}  // namespace models
}  // namespace gatedrccb
