// Module weights through safetensors: round trip, strict checking with one error listing every problem, a file laid
// out as torch's ecosystem writes it (I64 num_batches_tracked, sorted names, {"format": "pt"}).
#include <doctest/doctest.h>

#include <limits>
#include <memory>

#include <gatedrccb/core.hpp>
#include <gatedrccb/nn/module.hpp>
#include <gatedrccb/nn/state_dict.hpp>
#include <gatedrccb/optim/adam.hpp>
#include <gatedrccb/optim/sgd.hpp>
#include <gatedrccb/optim/state_file.hpp>

#include "gradcheck.hpp"
#include "io_test_util.hpp"

using gatedrccb::Shape;
using gatedrccb::Tensor;
namespace io = gatedrccb::io;
namespace nn = gatedrccb::nn;
using namespace iotest;

namespace {

struct Inner : nn::Module<float> {
  Tensor<float> weight, running_mean, num_batches_tracked;
  explicit Inner(gatedrccb::Generator& g) : nn::Module<float>("Inner") {
    weight = register_parameter("weight", Tensor<float>::randn({2, 3}, g));
    running_mean = register_buffer("running_mean", Tensor<float>::randn({3}, g));
    num_batches_tracked = register_buffer("num_batches_tracked", Tensor<float>::scalar(0));
  }
};

struct Net : nn::Module<float> {
  Tensor<float> bias;
  std::shared_ptr<Inner> inner;
  explicit Net(uint64_t seed) : nn::Module<float>("Net") {
    gatedrccb::Generator g(seed);
    bias = register_parameter("bias", Tensor<float>::randn({3}, g));
    inner = register_module("0", std::make_shared<Inner>(g));
  }
};

}  // namespace

TEST_CASE("state dict round trip copies into the module's own tensors") {
  auto a = std::make_shared<Net>(1);
  auto b = std::make_shared<Net>(2);
  const Tensor<float> held = b->inner->weight;  // the handle a layer keeps
  CHECK(held.to_vector() != a->inner->weight.to_vector());
  io::save_state_dict(a, tmp_path("net.safetensors"));
  auto r = io::load_state_dict(b, tmp_path("net.safetensors"));
  CHECK(r.missing_keys.empty());
  CHECK(r.unexpected_keys.empty());
  CHECK(held.to_vector() == a->inner->weight.to_vector());
  CHECK(b->bias.to_vector() == a->bias.to_vector());
  CHECK(b->inner->running_mean.to_vector() == a->inner->running_mean.to_vector());
  CHECK(b->bias.requires_grad());
  // The file holds PyTorch's names, in state_dict order, and safetensors.torch's metadata.
  auto f = io::read_safetensors<float>(tmp_path("net.safetensors"));
  REQUIRE(f.tensors.size() == 4);
  CHECK(f.tensors[0].first == "bias");
  CHECK(f.tensors[1].first == "0.weight");
  CHECK(f.tensors[2].first == "0.running_mean");
  CHECK(f.tensors[3].first == "0.num_batches_tracked");
  CHECK(f.metadata == io::Metadata{{"format", "pt"}});
}

TEST_CASE("strict loading: one error lists the missing, unexpected and mis-shaped keys; nothing is copied") {
  auto net = std::make_shared<Net>(1);
  const auto before = net->bias.to_vector();
  io::TensorMap<float> m = {{"0.weight", Tensor<float>::zeros({3, 2})},
                            {"0.running_mean", Tensor<float>::zeros({3})},
                            {"0.num_batches_tracked", Tensor<float>::scalar(5)},
                            {"extra.weight", Tensor<float>::zeros({1})}};
  io::save_safetensors(tmp_path("bad_sd.safetensors"), m);
  CHECK_GR_ERROR(io::load_state_dict(net, tmp_path("bad_sd.safetensors")), "load_state_dict:", "bad_sd.safetensors",
                 "Error(s) in loading state_dict for Net", "Missing key(s) in state_dict: \"bias\"",
                 "Unexpected key(s) in state_dict: \"extra.weight\"",
                 "size mismatch for 0.weight: copying a param with shape [3,2] from checkpoint, the shape in current "
                 "model is [2,3]");
  CHECK(net->inner->num_batches_tracked.item() == 0);  // the good keys were not copied either
  CHECK(net->bias.to_vector() == before);
  // Not strict: missing and unexpected keys are reported, a mis-shaped key still throws.
  CHECK_GR_ERROR(io::load_state_dict(net, tmp_path("bad_sd.safetensors"), false), "load_state_dict:", "size mismatch",
                 "0.weight");
  m[0].second = Tensor<float>::ones({2, 3});
  io::save_safetensors(tmp_path("bad_sd.safetensors"), m);
  auto r = io::load_state_dict(net, tmp_path("bad_sd.safetensors"), false);
  CHECK(r.missing_keys == std::vector<std::string>{"bias"});
  CHECK(r.unexpected_keys == std::vector<std::string>{"extra.weight"});
  CHECK(net->inner->weight.to_vector() == std::vector<float>(6, 1.0f));
  CHECK(net->inner->num_batches_tracked.item() == 5);
  CHECK(net->bias.to_vector() == before);
  // Weights that are not finite are refused.
  m[0].second = Tensor<float>::full({2, 3}, std::numeric_limits<float>::infinity());
  io::save_safetensors(tmp_path("inf.safetensors"), m);
  CHECK_GR_ERROR(io::load_state_dict(net, tmp_path("inf.safetensors"), false), "load_safetensors:", "'0.weight'",
                 "not finite");
}

TEST_CASE("a file laid out as safetensors.torch.save_file writes it loads as is") {
  // torch's ecosystem: names sorted, num_batches_tracked as an I64 0-dim tensor, {"format":"pt"}, the header
  // padded with spaces to a multiple of 8. Values: bias = [1, 2, 3], weight = 0..5, running_mean = [-1, 0, 1].
  std::string data;
  for (float v : {1, 2, 3}) data += f32(v);
  const size_t rm = data.size();
  for (float v : {-1, 0, 1}) data += f32(v);
  const size_t w = data.size();
  for (int v = 0; v < 6; ++v) data += f32(float(v));
  const size_t nbt = data.size();
  data += le(int64_t(17));
  std::string json = "{\"__metadata__\":{\"format\":\"pt\"},"
                     "\"0.num_batches_tracked\":{\"dtype\":\"I64\",\"shape\":[],\"data_offsets\":[" +
                     std::to_string(nbt) + "," + std::to_string(nbt + 8) +
                     "]},"
                     "\"0.running_mean\":{\"dtype\":\"F32\",\"shape\":[3],\"data_offsets\":[" +
                     std::to_string(rm) + "," + std::to_string(w) +
                     "]},"
                     "\"0.weight\":{\"dtype\":\"F32\",\"shape\":[2,3],\"data_offsets\":[" +
                     std::to_string(w) + "," + std::to_string(nbt) +
                     "]},"
                     "\"bias\":{\"dtype\":\"F32\",\"shape\":[3],\"data_offsets\":[0," + std::to_string(rm) + "]}}";
  json.append((8 - json.size() % 8) % 8, ' ');
  write_bytes(tmp_path("torch.safetensors"), safetensors(json, data));
  auto net = std::make_shared<Net>(1);
  io::load_state_dict(net, tmp_path("torch.safetensors"));
  CHECK(net->bias.to_vector() == std::vector<float>{1, 2, 3});
  CHECK(net->inner->weight.to_vector() == std::vector<float>{0, 1, 2, 3, 4, 5});
  CHECK(net->inner->running_mean.to_vector() == std::vector<float>{-1, 0, 1});
  CHECK(net->inner->num_batches_tracked.item() == 17);
}

TEST_CASE("optimizer state through a file: training resumes bit for bit") {
  namespace optim = gatedrccb::optim;
  auto make = [](uint64_t seed) {
    gatedrccb::Generator g(seed);
    std::vector<Tensor<float>> ps = {Tensor<float>::randn({3, 2}, g), Tensor<float>::randn({4}, g)};
    for (auto& p : ps) p.requires_grad_();
    return ps;
  };
  auto grads = [](std::vector<Tensor<float>>& ps, int s) {
    for (auto& p : ps) {
      auto v = p.to_vector();
      for (size_t i = 0; i < v.size(); ++i) v[i] = 0.5f * v[i] + 0.1f * float(s) - 0.03f * float(i);
      p.set_grad(Tensor<float>::from_vector(p.shape(), v));
    }
  };
  auto a = make(5);
  optim::Adam<float> oa(a, optim::AdamOptions(3e-3).betas({0.85, 0.995}).weight_decay(1e-4).amsgrad(true));
  for (int s = 0; s < 3; ++s) {
    grads(a, s);
    oa.step();
  }
  io::save_optimizer_state(oa, tmp_path("adam.safetensors"));
  auto b = make(6);
  for (size_t k = 0; k < a.size(); ++k) std::copy(a[k].data(), a[k].data() + a[k].numel(), b[k].data());
  optim::Adam<float> ob(b);
  io::load_optimizer_state(ob, tmp_path("adam.safetensors"));
  CHECK(ob.options().lr() == 3e-3);  // exact: 17 digits round-trip
  CHECK(std::get<0>(ob.options().betas()) == 0.85);
  CHECK(ob.step_count(1) == 3);
  for (int s = 3; s < 6; ++s) {
    grads(a, s);
    grads(b, s);
    oa.step();
    ob.step();
  }
  for (size_t k = 0; k < a.size(); ++k) CHECK(a[k].to_vector() == b[k].to_vector());

  optim::SGD<float> sgd(b, optim::SGDOptions(0.1));
  CHECK_GR_ERROR(io::load_optimizer_state(sgd, tmp_path("adam.safetensors")), "load_optimizer_state:",
                 "adam.safetensors", "state of a Adam optimizer, not SGD");
  io::save_safetensors<float>(tmp_path("notopt.safetensors"), {{"x", Tensor<float>::ones({1})}});
  CHECK_GR_ERROR(io::load_optimizer_state(ob, tmp_path("notopt.safetensors")), "load_optimizer_state:",
                 "not an optimizer state");
  io::save_safetensors<float>(tmp_path("badscalar.safetensors"), {},
                              {{"format", "gatedrccb-optimizer"}, {"optimizer", "Adam"}, {"scalar.lr", "0.1x"}});
  CHECK_GR_ERROR(io::load_optimizer_state(ob, tmp_path("badscalar.safetensors")), "load_optimizer_state:",
                 "scalar 'lr' is not a finite number");
  // A state whose tensors do not fit the parameters: the optimizer's own check, with the file named.
  optim::Adam<float> other({b[1]});
  CHECK_GR_ERROR(io::load_optimizer_state(other, tmp_path("adam.safetensors")), "load_optimizer_state:",
                 "adam.safetensors", "Adam:");
}
