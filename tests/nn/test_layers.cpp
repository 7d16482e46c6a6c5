// nn layers: PyTorch's parameter names and state_dict order, default initialisation, forwards against the
// functional ops, BatchNorm2d's running stats and num_batches_tracked, train/eval, containers, gradients.
#include <doctest/doctest.h>

#include <cmath>

#include <gatedrccb/nn/activation.hpp>
#include <gatedrccb/nn/container.hpp>
#include <gatedrccb/nn/conv.hpp>
#include <gatedrccb/nn/init.hpp>
#include <gatedrccb/nn/linear.hpp>
#include <gatedrccb/nn/normalization.hpp>
#include <gatedrccb/nn/pooling.hpp>

#include "gradcheck.hpp"
#include "module_gradcheck.hpp"

using gatedrccb::Generator;
using gatedrccb::Tensor;
using TD = Tensor<double>;
using TF = Tensor<float>;
namespace nn = gatedrccb::nn;

namespace {
template <class T>
std::vector<std::string> names(const nn::NamedTensors<T>& v) {
  std::vector<std::string> r;
  for (auto& p : v) r.push_back(p.first);
  return r;
}
}  // namespace

TEST_CASE("Sequential(Conv2d, BatchNorm2d) has PyTorch's state_dict names in order") {
  Generator g(1);
  nn::Sequential<float> seq({std::make_shared<nn::Conv2d<float>>(3, 8, 3, 1, 1, 1, 1, true, g),
                             std::make_shared<nn::BatchNorm2d<float>>(8), std::make_shared<nn::ReLU<float>>()});
  CHECK(names(seq.state_dict()) == std::vector<std::string>{"0.weight", "0.bias", "1.weight", "1.bias",
                                                             "1.running_mean", "1.running_var",
                                                             "1.num_batches_tracked"});
  CHECK(names(seq.named_parameters()) == std::vector<std::string>{"0.weight", "0.bias", "1.weight", "1.bias"});
  CHECK(names(seq.named_buffers()) ==
        std::vector<std::string>{"1.running_mean", "1.running_var", "1.num_batches_tracked"});
  auto sd = seq.state_dict();
  CHECK(sd[0].second.shape() == gatedrccb::Shape{8, 3, 3, 3});
  CHECK(sd[6].second.shape() == gatedrccb::Shape{});
  // nested containers get nested names; bias=false leaves no bias entry
  nn::ModuleList<float> list;
  list.push_back(std::make_shared<nn::Linear<float>>(4, 2, false, g));
  list.push_back(std::make_shared<nn::Sequential<float>>(
      std::vector<nn::ModulePtr<float>>{std::make_shared<nn::LayerNorm<float>>(gatedrccb::Shape{2})}));
  CHECK(names(list.state_dict()) == std::vector<std::string>{"0.weight", "1.0.weight", "1.0.bias"});
  CHECK(list.size() == 2);
  CHECK(list.at<nn::Linear<float>>(0)->out_features == 2);
  CHECK_GR_ERROR(list.at<nn::Conv2d<float>>(0), "ModuleList:", "Linear");
  CHECK_GR_ERROR(list[5], "ModuleList:", "5");
}

TEST_CASE("layer parameter names and shapes as torch.nn") {
  Generator g(2);
  CHECK(names(nn::Conv2d<float>(4, 6, {1, 5}, 1, {0, 2}, 1, 2, false, g).state_dict()) ==
        std::vector<std::string>{"weight"});
  CHECK(nn::Conv2d<float>(4, 6, {1, 5}, 1, {0, 2}, 1, 2, true, g).weight.shape() == gatedrccb::Shape{6, 2, 1, 5});
  CHECK(names(nn::GroupNorm<float>(2, 4).state_dict()) == std::vector<std::string>{"weight", "bias"});
  CHECK(names(nn::InstanceNorm2d<float>(4).state_dict()).empty());
  CHECK(names(nn::InstanceNorm2d<float>(4, 1e-5, 0.1, true).state_dict()) == std::vector<std::string>{"weight", "bias"});
  CHECK(names(nn::BatchNorm2d<float>(4, 1e-5, 0.1, false, true).state_dict()) ==
        std::vector<std::string>{"running_mean", "running_var", "num_batches_tracked"});
  CHECK(names(nn::BatchNorm2d<float>(4, 1e-5, 0.1, true, false).state_dict()) == std::vector<std::string>{"weight", "bias"});
  nn::LayerNorm<float> ln({3, 4});
  CHECK(ln.weight.shape() == gatedrccb::Shape{3, 4});
  CHECK(nn::LayerNorm<float>({5}).normalized_shape == gatedrccb::Shape{5});
  nn::Linear<float> lin(5, 3, true, g);
  CHECK(lin.weight.shape() == gatedrccb::Shape{3, 5});
  CHECK(lin.bias.shape() == gatedrccb::Shape{3});
  CHECK(lin.weight.requires_grad());
  CHECK_GR_ERROR(nn::Conv2d<float>(3, 4, 3, 1, 0, 1, 2), "Conv2d:", "in_channels=3", "groups=2");
  CHECK_GR_ERROR(nn::GroupNorm<float>(3, 4), "GroupNorm:", "num_groups=3");
}

TEST_CASE("default initialisation: kaiming_uniform(a=sqrt 5) weights and 1/sqrt(fan_in) biases") {
  Generator g(3);
  // fan_in = 16/2 * 3 * 3 = 72 -> bound 1/sqrt(72)
  nn::Conv2d<float> conv(16, 64, 3, 1, 1, 1, 2, true, g);
  const double bound = 1 / std::sqrt(72.0);
  auto w = conv.weight.to_vector();
  double mx = 0, mean = 0;
  for (float v : w) {
    mx = std::max(mx, std::abs(double(v)));
    mean += v;
  }
  mean /= double(w.size());
  CHECK(mx <= bound);
  CHECK(mx > 0.98 * bound);  // 4608 uniform draws reach close to the bound
  CHECK(std::abs(mean) < 0.05 * bound);
  for (float v : conv.bias.to_vector()) CHECK(std::abs(double(v)) <= bound);
  // Linear: fan_in = in_features
  nn::Linear<double> lin(25, 40, true, g);
  double lmx = 0;
  for (double v : lin.weight.to_vector()) lmx = std::max(lmx, std::abs(v));
  CHECK(lmx <= 0.2);
  CHECK(lmx > 0.19);
  // same seed, same weights; the default generator when none is passed
  Generator a(9), b(9);
  CHECK(nn::Linear<float>(3, 3, true, a).weight.to_vector() == nn::Linear<float>(3, 3, true, b).weight.to_vector());
  gatedrccb::manual_seed(5);
  auto w1 = nn::Conv2d<float>(2, 2, 3).weight.to_vector();
  gatedrccb::manual_seed(5);
  auto w2 = nn::Conv2d<float>(2, 2, 3).weight.to_vector();
  CHECK(w1 == w2);
  // norms: ones and zeros, running_var ones
  nn::BatchNorm2d<float> bn(3);
  CHECK(bn.weight.to_vector() == std::vector<float>{1, 1, 1});
  CHECK(bn.bias.to_vector() == std::vector<float>{0, 0, 0});
  CHECK(bn.running_var.to_vector() == std::vector<float>{1, 1, 1});
  CHECK(bn.num_batches_tracked.item() == 0.0f);
  // xavier_uniform bound sqrt(6 / (fan_in + fan_out))
  TF x = TF::empty({30, 20});
  nn::init::xavier_uniform_(x, 1.0, g);
  double xm = 0;
  for (float v : x.to_vector()) xm = std::max(xm, std::abs(double(v)));
  CHECK(xm <= std::sqrt(6.0 / 50));
  CHECK(xm > 0.95 * std::sqrt(6.0 / 50));
}

TEST_CASE("BatchNorm2d: running stats and num_batches_tracked in training, running stats in eval") {
  nn::BatchNorm2d<double> bn(1, 1e-5, 0.1);
  auto x = TD::from_vector({2, 1, 1, 2}, {1, 2, 3, 4});
  bn.forward(x);
  bn.forward(TD::from_vector({2, 1, 1, 2}, {0, 0, 2, 2}));
  CHECK(bn.num_batches_tracked.item() == 2.0);
  CHECK_CLOSE(bn.running_mean.item(), 0.325, 1e-14);  // 0.9 * 0.25 + 0.1 * 1
  CHECK_CLOSE(bn.running_var.item(), 16.4 / 15, 1e-14);
  bn.eval();
  auto y = bn.forward(TD::from_vector({1, 1, 1, 1}, {0.325 + std::sqrt(16.4 / 15 + 1e-5)}));
  CHECK_CLOSE(y.item(), 1.0, 1e-12);
  CHECK(bn.num_batches_tracked.item() == 2.0);
  bn.train();
  CHECK_GR_ERROR(bn.forward(TD::ones({1, 1, 1, 1})), "batch_norm:", "more than 1 value per channel");
  CHECK(bn.num_batches_tracked.item() == 2.0);
  CHECK_GR_ERROR(bn.forward(TD::ones({2, 1, 2})), "BatchNorm2d:", "4D", "[2,1,2]");
  // without running stats eval normalises with the batch
  nn::BatchNorm2d<double> nb(1, 0.0, 0.1, false, false);
  nb.eval();
  auto z = nb.forward(TD::from_vector({1, 1, 1, 2}, {1, 3}));
  CHECK_CLOSE(z.to_vector()[0], -1.0, 1e-14);
}

TEST_CASE("layers compute what their functional op computes") {
  Generator g(4);
  auto x = TD::randn({2, 4, 5, 5}, g);
  nn::Conv2d<double> conv(4, 6, 3, 2, 1, 1, 2, true, g);
  CHECK(conv(x).to_vector() == gatedrccb::conv2d(x, conv.weight, conv.bias, 2, 1, 1, 2).to_vector());
  nn::GroupNorm<double> gn(2, 4);
  CHECK(gn(x).to_vector() == gatedrccb::group_norm(x, 2, gn.weight, gn.bias).to_vector());
  nn::LayerNorm<double> ln({5, 5});
  CHECK(ln(x).to_vector() == gatedrccb::layer_norm(x, {5, 5}, ln.weight, ln.bias).to_vector());
  nn::InstanceNorm2d<double> in(4);
  CHECK(in(x).to_vector() == gatedrccb::instance_norm(x).to_vector());
  nn::Linear<double> lin(5, 3, true, g);
  CHECK(lin(x).shape() == gatedrccb::Shape{2, 4, 5, 3});
  CHECK(nn::ReLU<double>()(x).to_vector() == gatedrccb::relu(x).to_vector());
  CHECK(nn::GELU<double>()(x).to_vector() == gatedrccb::gelu(x).to_vector());
  CHECK(nn::Hardswish<double>()(x).to_vector() == gatedrccb::hardswish(x).to_vector());
  CHECK(nn::AdaptiveAvgPool2d<double>(1)(x).shape() == gatedrccb::Shape{2, 4, 1, 1});
  // Dropout / DropPath follow train/eval
  nn::Dropout<double> dp(0.5, g);
  dp.eval();
  CHECK(dp(x).impl() == x.impl());
  dp.train();
  CHECK(dp(x).to_vector() != x.to_vector());
  nn::DropPath<double> dpp(0.5, g);
  dpp.eval();
  CHECK(dpp(x).impl() == x.impl());
}

TEST_CASE("gradients through layers: inputs and every parameter, in double") {
  Generator g(5);
  auto seq = std::make_shared<nn::Sequential<double>>(std::vector<nn::ModulePtr<double>>{
      std::make_shared<nn::Conv2d<double>>(2, 3, 3, 1, 1, 1, 1, true, g), std::make_shared<nn::BatchNorm2d<double>>(3),
      std::make_shared<nn::GELU<double>>(), std::make_shared<nn::Conv2d<double>>(3, 4, gatedrccb::Int2{1, 3}, 1, gatedrccb::Int2{0, 1}, 1, 1, true, g),
      std::make_shared<nn::GroupNorm<double>>(2, 4), std::make_shared<nn::Hardswish<double>>()});
  auto x = gradcheck::uniform({2, 2, 3, 3}, 6);
  gradcheck::check_all({{"sequential input", [seq](const std::vector<TD>& a) { return seq->forward(a[0]); }, {x}}});
  CHECK(module_gradcheck::check_parameters(*seq, [&] { return seq->forward(x); }));
  seq->eval();
  CHECK(module_gradcheck::check_parameters(*seq, [&] { return seq->forward(x); }));
  nn::LayerNorm<double> ln({2, 3});
  nn::Linear<double> lin(3, 2, true, g);
  auto x2 = gradcheck::uniform({4, 2, 3}, 7);
  CHECK(module_gradcheck::check_parameters(ln, [&] { return ln.forward(x2); }));
  CHECK(module_gradcheck::check_parameters(lin, [&] { return lin.forward(x2); }));
  nn::InstanceNorm2d<double> ina(2, 1e-5, 0.1, true);
  ina.weight.data()[0] = 1.5;
  ina.bias.data()[1] = -0.5;
  CHECK(module_gradcheck::check_parameters(ina, [&] { return ina.forward(x); }));
}
