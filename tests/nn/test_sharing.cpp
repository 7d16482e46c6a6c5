// Shared submodules (one module registered under two names, as MPViT shares its position encodings): listed once by
// parameters(), every alias kept by state_dict(), a checkpoint with one alias loads; and the in-place writers of
// nn/ (init::*_, load_state_dict, batch norm's running statistics) bump versions, so a backward through values
// they overwrote throws naming the op.
#include <doctest/doctest.h>

#include <filesystem>
#include <memory>
#include <string>

#include <unistd.h>

#include <gatedrccb/core.hpp>
#include <gatedrccb/nn/conv.hpp>
#include <gatedrccb/nn/init.hpp>
#include <gatedrccb/nn/linear.hpp>
#include <gatedrccb/nn/module.hpp>
#include <gatedrccb/nn/normalization.hpp>
#include <gatedrccb/nn/state_dict.hpp>
#include <gatedrccb/ops/reduce.hpp>

#include "gradcheck.hpp"

namespace gr = gatedrccb;
namespace nn = gatedrccb::nn;
namespace io = gatedrccb::io;
using gr::Tensor;
using TD = Tensor<double>;

namespace {

std::string tmp_path(const std::string& name) {
  static const std::string d = [] {
    auto p = std::filesystem::temp_directory_path() / ("gatedrccb_nn_sharing_" + std::to_string(::getpid()));
    std::filesystem::create_directories(p);
    return p.string();
  }();
  return d + "/" + name;
}

// `enc` registered under two names; `head` its own. forward: head(enc(enc(x))).
struct SharedNet : nn::Module<double> {
  std::shared_ptr<nn::Linear<double>> enc, head;
  explicit SharedNet(uint64_t seed) : nn::Module<double>("SharedNet") {
    gr::Generator g(seed);
    enc = std::make_shared<nn::Linear<double>>(3, 3, true, g);
    register_module("cpe1", enc);
    register_module("cpe2", enc);
    head = register_module("head", std::make_shared<nn::Linear<double>>(3, 2, true, g));
  }
  TD forward(const TD& x) override { return head->forward(enc->forward(enc->forward(x))); }
};

std::vector<std::string> names(const nn::NamedTensors<double>& v) {
  std::vector<std::string> r;
  for (auto& p : v) r.push_back(p.first);
  return r;
}

TD leaf(const gr::Shape& s, uint64_t seed) { return gradcheck::uniform(s, seed).requires_grad_(); }

}  // namespace

TEST_CASE("a shared submodule: parameters() once under the first name, state_dict() every alias") {
  SharedNet net(1);
  CHECK(names(net.named_parameters()) ==
        std::vector<std::string>{"cpe1.weight", "cpe1.bias", "head.weight", "head.bias"});
  CHECK(net.parameters().size() == 4);
  CHECK(net.parameters()[0].impl() == net.enc->weight.impl());
  CHECK(names(net.state_dict()) == std::vector<std::string>{"cpe1.weight", "cpe1.bias", "cpe2.weight", "cpe2.bias",
                                                            "head.weight", "head.bias"});
  auto sd = net.state_dict();
  CHECK(sd[0].second.impl() == sd[2].second.impl());  // the aliases are one tensor
  auto mods = net.named_modules();
  REQUIRE(mods.size() == 2);
  CHECK(mods[0].first == "cpe1");
  CHECK(mods[1].first == "head");
  // One parameter registered twice in one module is listed once too.
  nn::Module<double> m("M");
  TD w = m.register_parameter("w", TD::ones({2}));
  m.register_parameter("w_alias", w);
  CHECK(names(m.named_parameters()) == std::vector<std::string>{"w"});
  CHECK(names(m.state_dict()) == std::vector<std::string>{"w", "w_alias"});
  // zero_grad reaches the shared tensor through its one entry.
  w.set_grad(TD::ones({2}));
  m.zero_grad();
  CHECK_FALSE(w.grad().defined());
}

TEST_CASE("state dict with aliases: the file holds both names; one alias alone loads strictly") {
  SharedNet a(1), b(2);
  REQUIRE(a.enc->weight.to_vector() != b.enc->weight.to_vector());
  io::save_state_dict(a, tmp_path("shared.safetensors"));
  auto file = io::load_safetensors<double>(tmp_path("shared.safetensors"));
  CHECK(names(file) == names(a.state_dict()));
  auto r = io::load_state_dict(b, tmp_path("shared.safetensors"));
  CHECK(r.missing_keys.empty());
  CHECK(b.enc->weight.to_vector() == a.enc->weight.to_vector());
  CHECK(b.head->bias.to_vector() == a.head->bias.to_vector());

  // Only the second alias of the shared tensors (as a checkpoint of a model that names it once).
  SharedNet c(3);
  io::TensorMap<double> one;
  for (auto& kv : file)
    if (kv.first.rfind("cpe1.", 0) != 0) one.push_back(kv);
  io::save_safetensors(tmp_path("one_alias.safetensors"), one);
  auto r1 = io::load_state_dict(c, tmp_path("one_alias.safetensors"), /*strict=*/true);
  CHECK(r1.missing_keys.empty());
  CHECK(r1.unexpected_keys.empty());
  CHECK(c.enc->weight.to_vector() == a.enc->weight.to_vector());
  CHECK(c.enc->bias.to_vector() == a.enc->bias.to_vector());

  // Neither alias: both names are missing.
  io::TensorMap<double> none;
  for (auto& kv : file)
    if (kv.first.rfind("cpe", 0) != 0) none.push_back(kv);
  SharedNet d(4);
  const auto before = d.enc->weight.to_vector();
  CHECK_GR_ERROR(io::load_state_dict(d, none, true, "none"), "load_state_dict", "Missing key(s) in state_dict",
                 "\"cpe1.weight\", \"cpe1.bias\", \"cpe2.weight\", \"cpe2.bias\"");
  auto rn = io::load_state_dict(d, none, false, "none");
  CHECK(rn.missing_keys.size() == 4);
  CHECK(d.enc->weight.to_vector() == before);

  // Both aliases with different values: an error, nothing copied.
  io::TensorMap<double> clash = file;
  clash[2].second = clash[2].second.clone() + 1.0;  // cpe2.weight
  CHECK_GR_ERROR(io::load_state_dict(d, clash, true, "clash"), "load_state_dict", "\"cpe1.weight\" and \"cpe2.weight\"",
                 "name one shared tensor but hold different values");
  CHECK(d.enc->weight.to_vector() == before);
}

TEST_CASE("init::*_ and load_state_dict bump the version: a backward through the old weights throws") {
  gr::Generator g(5);
  nn::Linear<double> lin(4, 3, true, g);
  TD x = leaf({2, 4}, 6);
  auto run = [&] { return gr::sum(lin.forward(x)); };
  struct Writer {
    const char* name;
    std::function<void()> write;
  };
  io::TensorMap<double> sd = lin.state_dict();
  for (auto& kv : sd) kv.second = kv.second.detach().clone();
  const std::vector<Writer> writers = {
      {"normal_", [&] { nn::init::normal_(lin.weight, 0, 1, g); }},
      {"uniform_", [&] { nn::init::uniform_(lin.weight, -1, 1, g); }},
      {"constant_", [&] { nn::init::constant_(lin.weight, 0.5); }},
      {"zeros_", [&] { nn::init::zeros_(lin.weight); }},
      {"ones_", [&] { nn::init::ones_(lin.weight); }},
      {"kaiming_uniform_", [&] { nn::init::kaiming_uniform_(lin.weight, 0, g); }},
      {"xavier_uniform_", [&] { nn::init::xavier_uniform_(lin.weight, 1, g); }},
      {"load_state_dict", [&] { io::load_state_dict(lin, sd); }},
  };
  for (auto& w : writers) {
    CAPTURE(w.name);
    const int64_t v0 = lin.weight.version();
    TD loss = run();
    w.write();
    CHECK(lin.weight.version() == v0 + 1);
    CHECK_GR_ERROR(loss.backward(), "backward", "modified by an inplace operation", "saved by 'linear'", "[3,4]");
    // Written before the forward pass: backward works.
    w.write();
    TD ok = run();
    x.set_grad(TD());
    ok.backward();
    CHECK(x.grad().defined());
  }
}

TEST_CASE("conv2d and the norms check the tensors they saved") {
  gr::Generator g(7);
  {
    nn::Conv2d<double> conv(2, 3, 3, 1, 1, 1, 1, true, g);
    TD x = leaf({1, 2, 4, 4}, 8);
    TD loss = gr::sum(conv.forward(x));
    nn::init::normal_(conv.weight, 0, 1, g);
    CHECK_GR_ERROR(loss.backward(), "saved by 'conv2d'", "[3,2,3,3]");
    TD loss2 = gr::sum(conv.forward(x));
    TD xd = x.detach();
    nn::init::zeros_(xd);  // the input, through another handle of its storage
    CHECK_GR_ERROR(loss2.backward(), "saved by 'conv2d'", "[1,2,4,4]");
  }
  struct Norm {
    const char* name;
    std::function<TD(const TD&)> f;
  };
  const TD w = TD::ones({2}), b = TD::zeros({2});
  const std::vector<Norm> norms = {
      {"batch_norm", [&](const TD& x) { return gr::batch_norm(x, TD(), TD(), w, b, true); }},
      {"instance_norm", [&](const TD& x) { return gr::instance_norm(x); }},
      {"layer_norm", [&](const TD& x) { return gr::layer_norm(x, {4}, TD::ones({4}), TD()); }},
      {"group_norm", [&](const TD& x) { return gr::group_norm(x, 1, w, b); }},
  };
  for (auto& n : norms) {
    CAPTURE(n.name);
    TD x = leaf({2, 2, 2, 4}, 9);
    TD y = n.f(x);
    TD loss = gr::sum(y * y);
    TD xd = x.detach();
    nn::init::constant_(xd, 0.25);
    CHECK_GR_ERROR(loss.backward(), "backward", std::string("saved by '") + n.name + "'");
  }
}

TEST_CASE("batch norm: the running statistics' updates bump their versions; a shared BatchNorm2d trains") {
  nn::BatchNorm2d<double> bn(2);
  TD x = leaf({2, 2, 3, 3}, 10);
  const int64_t vm = bn.running_mean.version(), vv = bn.running_var.version(), vn = bn.num_batches_tracked.version();
  TD y1 = bn.forward(x);
  CHECK(bn.running_mean.version() == vm + 1);
  CHECK(bn.running_var.version() == vv + 1);
  CHECK(bn.num_batches_tracked.version() == vn + 1);
  // Used twice before one backward (a module shared under two names): the second forward rewrites the running
  // statistics, which no training-mode backward reads, so backward works.
  TD y2 = bn.forward(y1 * 2.0);
  gr::sum(y2 * y2).backward();
  CHECK(x.grad().defined());
  bn.eval();
  TD y3 = bn.forward(x);
  CHECK(y3.defined());
  CHECK(bn.running_mean.version() == vm + 2);  // eval reads them and writes nothing
}
