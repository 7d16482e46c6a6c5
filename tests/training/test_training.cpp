// End-to-end training: a small conv net with BatchNorm and MS-CAM channel attention, trained with Adam to regress a
// shifted copy of a random image, must fall below 10 % of its initial loss within a few hundred steps, and give the
// same final loss bit for bit on a rerun and with 1 or 2 threads.
#include <doctest/doctest.h>

#include <cstring>
#include <memory>
#include <vector>

#include <gatedrccb/core.hpp>
#include <gatedrccb/nn/channel_attention.hpp>
#include <gatedrccb/nn/conv.hpp>
#include <gatedrccb/nn/normalization.hpp>
#include <gatedrccb/ops/activation.hpp>
#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/ops/reduce.hpp>
#include <gatedrccb/optim/adam.hpp>

using gatedrccb::Tensor;
namespace nn = gatedrccb::nn;
namespace optim = gatedrccb::optim;

namespace {

// x (N×3×H×W) -> conv3×3 3→C -> BatchNorm -> ReLU -> h ⊙ MS-CAM(h) -> conv3×3 C→3.
struct ShiftNet : nn::Module<float> {
  std::shared_ptr<nn::Conv2d<float>> conv1, conv2;
  std::shared_ptr<nn::BatchNorm2d<float>> bn1;
  std::shared_ptr<nn::MSCAM<float>> att;
  ShiftNet(int64_t c, gatedrccb::Generator& gen) : nn::Module<float>("ShiftNet") {
    conv1 = register_module("conv1", std::make_shared<nn::Conv2d<float>>(3, c, 3, 1, 1, 1, 1, true, gen));
    bn1 = register_module("bn1", std::make_shared<nn::BatchNorm2d<float>>(c));
    att = register_module("att", std::make_shared<nn::MSCAM<float>>(c, 4, nn::AttentionNorm::Batch, gen));
    conv2 = register_module("conv2", std::make_shared<nn::Conv2d<float>>(c, 3, 3, 1, 1, 1, 1, true, gen));
  }
  Tensor<float> forward(const Tensor<float>& x) override {
    auto h = gatedrccb::relu(bn1->forward(conv1->forward(x)));
    return conv2->forward(h * att->forward(h));
  }
};

// The target: the image shifted by (dy, dx) = (1, 2) pixels, zeros where nothing shifts in (written by hand).
Tensor<float> shifted(const Tensor<float>& x) {
  const auto& s = x.shape();
  const int64_t N = s[0], C = s[1], H = s[2], W = s[3];
  auto v = x.to_vector();
  std::vector<float> out(v.size(), 0.0f);
  for (int64_t n = 0; n < N; ++n)
    for (int64_t c = 0; c < C; ++c)
      for (int64_t y = 1; y < H; ++y)
        for (int64_t xx = 2; xx < W; ++xx)
          out[size_t(((n * C + c) * H + y) * W + xx)] = v[size_t(((n * C + c) * H + y - 1) * W + xx - 2)];
  return Tensor<float>::from_vector(s, out);
}

struct Run {
  float first_loss = 0, final_loss = 0;
  int below_tenth = -1;  // the first step whose loss is below 10 % of the first
  std::vector<float> weights;  // conv2.weight after training
};

Run train(int threads, int steps) {
  gatedrccb::set_num_threads(threads);
  gatedrccb::Generator gen(2024);
  auto net = std::make_shared<ShiftNet>(16, gen);
  const auto x = Tensor<float>::randn({4, 3, 32, 32}, gen);
  const auto target = shifted(x);
  optim::Adam<float> opt(net->parameters(), optim::AdamOptions(1e-2));
  Run r;
  for (int s = 0; s < steps; ++s) {
    opt.zero_grad();
    auto d = net->forward(x) - target;
    auto loss = gatedrccb::mean(d * d);
    loss.backward();
    opt.step();
    if (s == 0) r.first_loss = loss.item();
    r.final_loss = loss.item();
    if (r.below_tenth < 0 && r.final_loss < 0.1f * r.first_loss) r.below_tenth = s;
  }
  r.weights = net->conv2->weight.to_vector();
  gatedrccb::set_num_threads(2);
  return r;
}

}  // namespace

TEST_CASE("a conv net with BatchNorm and MS-CAM learns a shift with Adam, deterministically for 1 and 2 threads") {
  const int steps = 80;
  const int64_t multi_before = gatedrccb::detail::multi_block_calls().load();
  const Run a = train(2, steps);
  const bool split = gatedrccb::detail::multi_block_calls().load() > multi_before;
  MESSAGE("initial loss " << a.first_loss << ", below 10 % at step " << a.below_tenth << ", after " << steps
                          << " steps " << a.final_loss);
  CHECK(a.final_loss < 0.1f * a.first_loss);
  const Run b = train(2, steps);  // rerun
  CHECK(std::memcmp(&a.final_loss, &b.final_loss, sizeof(float)) == 0);
  CHECK(a.weights == b.weights);
  const Run c = train(1, steps);  // one thread
  CHECK(std::memcmp(&a.final_loss, &c.final_loss, sizeof(float)) == 0);
  CHECK(a.weights == c.weights);
  // The 2-thread run really split work into several blocks (otherwise the comparison would prove nothing).
  if (gatedrccb::has_openmp()) CHECK(split);
}
