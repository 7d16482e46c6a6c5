// nn::Module: registration, dotted names in PyTorch's state_dict order, train/eval propagation, errors.
#include <doctest/doctest.h>

#include <gatedrccb/nn/module.hpp>

#include "gradcheck.hpp"

using gatedrccb::Tensor;
namespace nn = gatedrccb::nn;

namespace {
struct Leaf : nn::Module<float> {
  Tensor<float> w, b, stat;
  explicit Leaf(bool with_bias) : nn::Module<float>("Leaf") {
    w = register_parameter("weight", Tensor<float>::ones({2}));
    b = register_parameter("bias", with_bias ? Tensor<float>::zeros({2}) : Tensor<float>());
    stat = register_buffer("running", Tensor<float>::zeros({2}));
  }
  Tensor<float> forward(const Tensor<float>& x) override { return x; }
};
struct Outer : nn::Module<float> {
  std::shared_ptr<Leaf> a, c;
  Tensor<float> scale;
  Outer() : nn::Module<float>("Outer") {
    scale = register_parameter("scale", Tensor<float>::ones({1}));
    a = register_module("a", std::make_shared<Leaf>(true));
    c = register_module("c", std::make_shared<Leaf>(false));
  }
};
std::vector<std::string> names(const nn::NamedTensors<float>& v) {
  std::vector<std::string> r;
  for (auto& p : v) r.push_back(p.first);
  return r;
}
}  // namespace

TEST_CASE("named_parameters / named_buffers / state_dict follow PyTorch's order and names") {
  auto m = std::make_shared<Outer>();
  CHECK(names(m->named_parameters()) == std::vector<std::string>{"scale", "a.weight", "a.bias", "c.weight"});
  CHECK(names(m->named_buffers()) == std::vector<std::string>{"a.running", "c.running"});
  CHECK(names(m->state_dict()) ==
        std::vector<std::string>{"scale", "a.weight", "a.bias", "a.running", "c.weight", "c.running"});
  CHECK(names(m->named_parameters(false)) == std::vector<std::string>{"scale"});
  CHECK(m->parameters().size() == 4);
  auto mods = m->named_modules();
  REQUIRE(mods.size() == 2);
  CHECK(mods[0].first == "a");
  CHECK(mods[1].first == "c");
}

TEST_CASE("registered tensors are the members: same data, parameters require grad, buffers do not") {
  auto m = std::make_shared<Outer>();
  auto p = m->named_parameters();
  CHECK(p[1].second.shares_storage(m->a->w));
  CHECK(p[1].second.impl() == m->a->w.impl());
  CHECK(m->a->w.requires_grad());
  CHECK_FALSE(m->a->stat.requires_grad());
  m->a->w.data()[0] = 7;
  CHECK(m->parameter("scale").item() == 1.0f);
  CHECK(m->child("a")->parameter("weight").data()[0] == 7.0f);
}

TEST_CASE("train/eval reach every submodule") {
  auto m = std::make_shared<Outer>();
  CHECK(m->is_training());
  m->eval();
  CHECK_FALSE(m->is_training());
  CHECK_FALSE(m->a->is_training());
  CHECK_FALSE(m->c->is_training());
  m->train();
  CHECK(m->c->is_training());
  m->train(false);
  CHECK_FALSE(m->a->is_training());
}

TEST_CASE("zero_grad clears gradients; forward and operator() agree") {
  auto m = std::make_shared<Leaf>(true);
  m->w.set_grad(Tensor<float>::ones({2}));
  m->zero_grad();
  CHECK_FALSE(m->w.grad().defined());
  auto x = Tensor<float>::from_vector({2}, {1, 2});
  CHECK((*m)(x).to_vector() == x.to_vector());
}

TEST_CASE("registration errors name the module and the member") {
  auto m = std::make_shared<Leaf>(true);
  CHECK_GR_ERROR(m->register_parameter("weight", Tensor<float>::ones({1})), "register_parameter:", "Leaf", "weight");
  CHECK_GR_ERROR(m->register_buffer("a.b", Tensor<float>::ones({1})), "register_buffer:", "a.b");
  CHECK_GR_ERROR(m->register_module("x", std::shared_ptr<Leaf>()), "register_module:", "null");
  CHECK_GR_ERROR(m->parameter("nope"), "Module:", "nope");
  nn::Module<float> base;
  CHECK_GR_ERROR(base.forward(Tensor<float>::ones({1})), "Module::forward:");
}
