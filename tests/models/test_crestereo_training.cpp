// CREStereo as a training target: one L1 sequence-loss backward gives every parameter a finite, non-zero gradient;
// the forward and the gradients are bitwise identical for 1 and 2 threads; weights round-trip through a file and a
// file of another model or configuration is refused with a message that says so.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>

#include <unistd.h>

#include <gatedrccb/core/parallel.hpp>
#include <gatedrccb/losses/sequence_loss.hpp>
#include <gatedrccb/models/crestereo.hpp>
#include <gatedrccb/models/crestereo_infer.hpp>
#include <gatedrccb/models/crestereo_weights.hpp>
#include <gatedrccb/nn/linear.hpp>

#include "../../examples/gatedrccb/infer_run.hpp"
#include "gradcheck.hpp"

namespace gr = gatedrccb;
using TF = gr::Tensor<float>;
using gr::models::CREStereo;
using gr::models::CREStereoConfig;

namespace {

struct Run {
  std::vector<TF> preds;
  gr::NamedTensors<float> grads;
};

Run train_step(int threads) {
  const int before = gr::get_num_threads();
  gr::set_num_threads(threads);
  gr::Generator gen(11);
  CREStereo<float> m(CREStereoConfig::cpu_small(), gen);
  const TF l = TF::rand({1, 3, 32, 48}, gen) * 255.f;
  const TF r = TF::rand({1, 3, 32, 48}, gen) * 255.f;
  const TF disp = TF::rand({1, 1, 32, 48}, gen) * 8.f;
  Run out;
  out.preds = m.forward(l, r, 2);
  TF loss = gr::losses::sequence_loss(out.preds, disp);
  loss.backward();
  for (auto& p : m.named_parameters()) out.grads.emplace_back(p.first, p.second.grad());
  gr::set_num_threads(before);
  return out;
}

bool same_bits(const TF& a, const TF& b) {
  return a.shape() == b.shape() && std::memcmp(a.data(), b.data(), size_t(a.numel()) * sizeof(float)) == 0;
}

}  // namespace

TEST_CASE("CREStereo: one sequence-loss backward reaches every parameter; 1 and 2 threads give the same bits") {
  const Run a = train_step(1);
  REQUIRE(a.preds.size() == 4);
  REQUIRE(a.grads.size() == 94);
  for (auto& g : a.grads) {
    INFO(g.first);
    REQUIRE(g.second.defined());
    double s = 0;
    bool finite = true;
    for (int64_t i = 0; i < g.second.numel(); ++i) {
      finite = finite && std::isfinite(g.second.data()[i]);
      s += std::abs(double(g.second.data()[i]));
    }
    CHECK(finite);
    CHECK(s > 0);
  }
  const Run b = train_step(2);
  for (size_t i = 0; i < a.preds.size(); ++i) CHECK(same_bits(a.preds[i], b.preds[i]));
  for (size_t i = 0; i < a.grads.size(); ++i) {
    INFO(a.grads[i].first);
    CHECK(same_bits(a.grads[i].second, b.grads[i].second));
  }
}

TEST_CASE("crestereo_infer: one and two passes, eval without a graph, the training flag restored") {
  gr::Generator gen(3);
  CREStereo<float> m(CREStereoConfig::cpu_small(), gen);
  const TF l = TF::rand({1, 3, 64, 96}, gen) * 255.f, r = TF::rand({1, 3, 64, 96}, gen) * 255.f;
  const TF one = gr::models::crestereo_infer(m, l, r, 2, 1);
  CHECK(one.shape() == gr::Shape{1, 2, 64, 96});
  CHECK_FALSE(one.requires_grad());
  CHECK(m.is_training());
  // Two passes = the half-size pass, then the full-size 1/4 level from its output, by hand.
  const TF two = gr::models::crestereo_infer(m, l, r, 2, 2);
  m.eval();
  gr::NoGradGuard ng;
  const gr::Int2 half{32, 48};
  const TF coarse = m.forward(gr::interpolate(l, half, gr::InterpMode::Bilinear, true),
                              gr::interpolate(r, half, gr::InterpMode::Bilinear, true), 2)[0];
  CHECK(same_bits(two, m.forward(l, r, 2, coarse)[0]));
  CHECK_GR_ERROR(gr::models::crestereo_infer(m, l, r, 2, 3), "crestereo_infer", "passes must be 1 or 2");
  CHECK_GR_ERROR(gr::models::crestereo_infer(m, TF::zeros({1, 3, 36, 48}), TF::zeros({1, 3, 36, 48}), 2, 2),
                 "crestereo_infer", "[1,3,36,48]", "multiples of 8");
}

TEST_CASE("load_crestereo_weights: round trip, and files of another model or configuration are refused") {
  const std::string dir = "/tmp/gatedrccb_test_crestereo_" + std::to_string(::getpid());
  std::string cmd = "mkdir -p " + dir;
  REQUIRE(std::system(cmd.c_str()) == 0);
  gr::Generator g1(1), g2(2);
  CREStereo<float> a(CREStereoConfig::cpu_small(), g1), b(CREStereoConfig::cpu_small(), g2);
  gr::io::save_state_dict(a, dir + "/small.safetensors");
  gr::models::load_crestereo_weights(b, dir + "/small.safetensors");
  auto sa = a.state_dict(), sb = b.state_dict();
  for (size_t i = 0; i < sa.size(); ++i) CHECK(same_bits(sa[i].second, sb[i].second));

  CREStereo<float> full;
  CHECK_GR_ERROR(gr::models::load_crestereo_weights(full, dir + "/small.safetensors"), "load_crestereo_weights",
                 "small.safetensors", "another configuration", "fnet.conv2.weight is [128,64,1,1]");
  gr::nn::Linear<float> other(4, 3);
  gr::io::save_state_dict(other, dir + "/linear.safetensors");
  CHECK_GR_ERROR(gr::models::load_crestereo_weights(b, dir + "/linear.safetensors"), "load_crestereo_weights",
                 "linear.safetensors", "not a CREStereo state_dict", "'weight'");
  // Most names present but one missing: the strict load lists it.
  auto partial = a.state_dict();
  partial.pop_back();
  gr::io::save_safetensors(dir + "/partial.safetensors", partial);
  CHECK_GR_ERROR(gr::models::load_crestereo_weights(b, dir + "/partial.safetensors"), "partial.safetensors",
                 "conv_offset_8.bias");
  cmd = "rm -rf " + dir;
  CHECK(std::system(cmd.c_str()) == 0);
}

TEST_CASE("infer's network step: odd sizes are padded to a multiple of 8 and cropped back, --size resizes") {
  gr::Generator gen(9);
  CREStereo<float> m(CREStereoConfig::cpu_small(), gen);
  namespace inf = gatedrccb_cli::infer;
  const TF l = TF::rand({3, 37, 53}, gen) * 255.f, r = TF::rand({3, 37, 53}, gen) * 255.f;
  std::string how;
  const TF d = inf::disparity_at_input_size(m, l, r, 2, 2, inf::EvalSize{}, &how);
  CHECK(d.shape() == gr::Shape{37, 53});
  CHECK(how == "padded to 40x56");
  // The same as running the padded pair by hand and cropping its channel 0.
  const TF ref = gr::models::crestereo_infer(m, inf::pad_to_multiple(gr::unsqueeze(l, 0)),
                                             inf::pad_to_multiple(gr::unsqueeze(r, 0)), 2, 2);
  CHECK(same_bits(d, gr::reshape(inf::crop_top_left(gr::narrow(ref, 1, 0, 1), 37, 53), {37, 53})));
  const TF e = inf::disparity_at_input_size(m, l, r, 2, 1, inf::parse_size("32x48"), &how);
  CHECK(e.shape() == gr::Shape{37, 53});
  CHECK(how == "resized to 32x48");
  CHECK_GR_ERROR(inf::disparity_at_input_size(m, l, TF::zeros({3, 37, 52}), 2, 1, inf::EvalSize{}), "infer",
                 "[3,37,53]", "[3,37,52]");
}
