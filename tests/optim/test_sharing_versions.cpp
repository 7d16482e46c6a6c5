// Optimizers and clipping with a shared submodule (listed once by parameters(), so stepped and counted once), and
// optimizer steps as in-place writers: a backward through a graph recorded before the step throws naming the op.
#include <doctest/doctest.h>

#include <cmath>
#include <functional>
#include <memory>
#include <vector>

#include <gatedrccb/core.hpp>
#include <gatedrccb/nn/linear.hpp>
#include <gatedrccb/nn/module.hpp>
#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/ops/reduce.hpp>
#include <gatedrccb/optim/adam.hpp>
#include <gatedrccb/optim/adamw.hpp>
#include <gatedrccb/optim/clip_grad.hpp>
#include <gatedrccb/optim/sgd.hpp>

#include "gradcheck.hpp"

namespace gr = gatedrccb;
namespace nn = gatedrccb::nn;
namespace optim = gatedrccb::optim;
using TD = gr::Tensor<double>;

namespace {

// `enc` applied twice, then `head`; registered under two names when `shared`, once otherwise. Same seed: same
// values either way.
struct Net : nn::Module<double> {
  std::shared_ptr<nn::Linear<double>> enc, head;
  Net(uint64_t seed, bool shared) : nn::Module<double>("Net") {
    gr::Generator g(seed);
    enc = register_module("cpe1", std::make_shared<nn::Linear<double>>(3, 3, true, g));
    if (shared) register_module("cpe2", enc);
    head = register_module("head", std::make_shared<nn::Linear<double>>(3, 2, true, g));
  }
  TD forward(const TD& x) override { return head->forward(enc->forward(enc->forward(x))); }
};

TD loss_of(Net& net, uint64_t seed) {
  TD x = gradcheck::uniform({4, 3}, seed);
  TD y = net.forward(x);
  return gr::sum(y * y);
}

std::vector<double> flat(const std::vector<TD>& ps) {
  std::vector<double> v;
  for (auto& p : ps)
    for (double e : p.to_vector()) v.push_back(e);
  return v;
}

}  // namespace

TEST_CASE("AdamW and SGD step a shared parameter once: the shared module trains as the unshared one") {
  using Make = std::function<std::unique_ptr<optim::Optimizer<double>>(std::vector<TD>)>;
  const std::vector<std::pair<const char*, Make>> makers = {
      {"AdamW", [](std::vector<TD> p) { return std::make_unique<optim::AdamW<double>>(p, optim::AdamWOptions(0.1)); }},
      {"SGD", [](std::vector<TD> p) {
         return std::make_unique<optim::SGD<double>>(p, optim::SGDOptions(0.1).momentum(0.9));
       }},
  };
  for (auto& mk : makers) {
    CAPTURE(mk.first);
    Net shared(1, true), plain(1, false), twice(1, true);
    REQUIRE(shared.parameters().size() == plain.parameters().size());
    REQUIRE(flat(shared.parameters()) == flat(plain.parameters()));
    // Every alias, as a parameter list without de-duplication would hold them: the shared tensors step twice.
    std::vector<TD> aliases;
    for (auto& kv : twice.state_dict()) aliases.push_back(kv.second);
    auto os = mk.second(shared.parameters());
    auto op = mk.second(plain.parameters());
    auto ot = mk.second(aliases);
    for (int step = 0; step < 3; ++step) {
      os->zero_grad();
      op->zero_grad();
      ot->zero_grad();
      loss_of(shared, 10 + uint64_t(step)).backward();
      loss_of(plain, 10 + uint64_t(step)).backward();
      loss_of(twice, 10 + uint64_t(step)).backward();
      os->step();
      op->step();
      ot->step();
    }
    CHECK(flat(shared.parameters()) == flat(plain.parameters()));
    CHECK(flat(twice.parameters()) != flat(plain.parameters()));  // so the comparison above can fail
  }
}

TEST_CASE("clip_grad_norm_ counts a shared parameter's gradient once") {
  Net shared(2, true);
  loss_of(shared, 3).backward();
  double sq = 0;
  for (auto& kv : shared.state_dict())  // every alias: the shared gradients twice
    for (double g : kv.second.grad().to_vector()) sq += g * g;
  double once = 0;
  for (auto& p : shared.parameters())
    for (double g : p.grad().to_vector()) once += g * g;
  REQUIRE(sq > once);
  const double total = optim::clip_grad_norm_(shared.parameters(), 1e9);
  CHECK_CLOSE(total, std::sqrt(once), 1e-14);
}

TEST_CASE("an optimizer step between forward and backward: backward throws naming the op that saved the weight") {
  using Make = std::function<std::unique_ptr<optim::Optimizer<double>>(std::vector<TD>)>;
  const std::vector<std::pair<const char*, Make>> makers = {
      {"SGD", [](std::vector<TD> p) { return std::make_unique<optim::SGD<double>>(p, optim::SGDOptions(0.1)); }},
      {"Adam", [](std::vector<TD> p) { return std::make_unique<optim::Adam<double>>(p, optim::AdamOptions(0.1)); }},
      {"AdamW", [](std::vector<TD> p) { return std::make_unique<optim::AdamW<double>>(p, optim::AdamWOptions(0.1)); }},
  };
  for (auto& mk : makers) {
    CAPTURE(mk.first);
    Net net(4, false);
    auto opt = mk.second(net.parameters());
    loss_of(net, 5).backward();  // gradients for the step
    const int64_t v0 = net.head->weight.version();
    TD pending = loss_of(net, 6);  // a graph that saved the current weights
    opt->step();
    CHECK(net.head->weight.version() == v0 + 1);
    const std::string versions =
        "is at version " + std::to_string(v0 + 1) + "; expected version " + std::to_string(v0);  // init bumped too
    CHECK_GR_ERROR(pending.backward(), "backward", "modified by an inplace operation", "saved by 'linear'", versions);
    // The usual order (forward, backward, step) works, step after step.
    for (int s = 0; s < 2; ++s) {
      opt->zero_grad();
      loss_of(net, 7).backward();
      opt->step();
    }
    CHECK(net.head->weight.version() == v0 + 3);
  }
}

TEST_CASE("clip_grad_norm_ and zero_grad write gradients in place and bump their versions") {
  TD p = TD::ones({3}).requires_grad_();
  p.set_grad(TD::full({3}, 2.0));
  TD g = p.grad();
  optim::clip_grad_norm_(std::vector<TD>{p}, 1.0);
  CHECK(g.version() == 1);
  optim::SGD<double> sgd({p}, optim::SGDOptions(0.1));
  sgd.zero_grad();
  CHECK(g.version() == 2);
  CHECK(p.grad().to_vector() == std::vector<double>{0, 0, 0});
}
