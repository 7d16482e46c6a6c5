// CREStereo's module tree: state_dict names and shapes against the PyTorch port's (fixtures/crestereo_state_dict.txt,
// written by scripts/crestereo_fixtures.py from the port), the parameter counts, the config's and the forward's
// argument errors, the positional-encoding table, and what training and eval mode return.
#include <doctest/doctest.h>

#include <cmath>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <gatedrccb/models/crestereo.hpp>

#include "gradcheck.hpp"

namespace gr = gatedrccb;
using TF = gr::Tensor<float>;
using gr::models::CREStereo;
using gr::models::CREStereoConfig;

namespace {

std::string shape_text(const gr::Shape& s) {
  std::string t = "(";
  for (size_t i = 0; i < s.size(); ++i) t += (i ? ", " : "") + std::to_string(s[i]);
  return t + ")";
}

int64_t count(const gr::nn::Module<float>& m) {
  int64_t n = 0;
  for (auto& p : m.parameters()) n += p.numel();
  return n;
}

}  // namespace

TEST_CASE("CREStereo: state_dict names and shapes are the PyTorch port's, 5,432,948 parameters") {
  CREStereo<float> model;
  std::ifstream f(std::string(GATEDRCCB_TESTS_DIR) + "/models/fixtures/crestereo_state_dict.txt");
  REQUIRE_MESSAGE(f.good(), "fixture crestereo_state_dict.txt missing");
  std::vector<std::string> want;
  for (std::string line; std::getline(f, line);)
    if (!line.empty() && line[0] != '#') want.push_back(line);
  const auto sd = model.state_dict();
  REQUIRE(want.size() == 94);
  REQUIRE(sd.size() == want.size());
  for (size_t i = 0; i < sd.size(); ++i) CHECK(sd[i].first + " " + shape_text(sd[i].second.shape()) == want[i]);
  CHECK(count(model) == 5432948);
  // No buffers: every norm of the network is parameterless (instance norm) or a LayerNorm with weight and bias.
  CHECK(model.named_buffers().empty());
  CHECK(model.parameters().size() == 94);
}

TEST_CASE("CREStereo: the CPU variant halves the widths (1,397,652 parameters)") {
  CREStereo<float> small(CREStereoConfig::cpu_small());
  CHECK(count(small) == 1397652);
  CHECK(small.fnet->conv2->weight.shape() == gr::Shape{128, 64, 1, 1});
  CHECK(small.update_block->gru->convz1->weight.shape() == gr::Shape{64, 192, 1, 5});
  CHECK(small.update_block->encoder->conv->weight.shape() == gr::Shape{62, 128, 3, 3});
  CHECK(small.self_att_fn->layer->heads == 4);
}

TEST_CASE("CREStereoConfig::validate names the inconsistent knob") {
  auto bad = [](auto edit, const char* frag) {
    CREStereoConfig c;
    edit(c);
    CHECK_GR_ERROR(CREStereo<float>(c), "CREStereoConfig", frag);
  };
  bad([](CREStereoConfig& c) { c.groups = 3; }, "groups=3");
  bad([](CREStereoConfig& c) { c.attention_heads = 7; }, "attention_heads=7");
  bad([](CREStereoConfig& c) { c.search_schedule = {{1, 9, 1}, {3, 5, 1}}; }, "same candidate count");
  bad([](CREStereoConfig& c) { c.search_schedule = {{2, 4, 1}}; }, "odd positive sides");
  bad([](CREStereoConfig& c) { c.search_schedule.clear(); }, "search_schedule is empty");
  bad([](CREStereoConfig& c) { c.layer_channels = {64, 96}; }, "layer_channels needs 3");
  bad([](CREStereoConfig& c) { c.feature_channels = 254; }, "must be even");
  bad([](CREStereoConfig& c) { c.coarse_divisor = 0; }, "coarse_divisor");
  bad([](CREStereoConfig& c) { c.offset_range = 0; }, "offset_range");
}

TEST_CASE("CREStereo::forward: bad arguments throw naming the op and the shapes") {
  CREStereo<float> m(CREStereoConfig::cpu_small());
  m.eval();
  const TF a = TF::zeros({1, 3, 32, 48});
  CHECK_GR_ERROR(m.forward(TF::zeros({1, 3, 30, 48}), TF::zeros({1, 3, 30, 48})), "CREStereo::forward",
                 "[1,3,30,48]", "multiples of 4");
  CHECK_GR_ERROR(m.forward(a, TF::zeros({1, 3, 32, 44})), "CREStereo::forward", "[1,3,32,44]", "left's shape");
  CHECK_GR_ERROR(m.forward(TF::zeros({1, 1, 32, 48}), TF::zeros({1, 1, 32, 48})), "CREStereo::forward", "N×3×H×W");
  CHECK_GR_ERROR(m.forward(a, a, 0), "CREStereo::forward", "iters must be at least 1");
  CHECK_GR_ERROR(m.forward(a, a, 2, TF::zeros({1, 1, 16, 24})), "CREStereo::forward", "flow_init [1,1,16,24]");
  CHECK_GR_ERROR(m.forward(TF::zeros({1, 3, 12, 48}), TF::zeros({1, 3, 12, 48})), "CREStereo::forward",
                 "at least 16");
}

TEST_CASE("position_encoding_sine: LoFTR's original table (w_k = exp(-2k), positions from 1)") {
  const TF pe = gr::models::position_encoding_sine<float>(16, 3, 5);
  auto at = [&](int64_t c, int64_t y, int64_t x) { return pe.data()[(c * 3 + y) * 5 + x]; };
  // k = 0: w = 1; (x, y) = (1, 1) at the top-left pixel.
  CHECK(at(0, 0, 0) == doctest::Approx(std::sin(1.0)).epsilon(1e-6));
  CHECK(at(1, 0, 0) == doctest::Approx(std::cos(1.0)).epsilon(1e-6));
  CHECK(at(2, 2, 4) == doctest::Approx(std::sin(3.0)).epsilon(1e-6));  // sin(y·1), y = 3
  CHECK(at(3, 2, 4) == doctest::Approx(std::cos(3.0)).epsilon(1e-6));
  // k = 1: w = e^-2 (not LoFTR's corrected 10000^(-2k/C)); channel 4 = sin(x·w), 7 = cos(y·w).
  CHECK(at(4, 1, 3) == doctest::Approx(std::sin(4.0 * std::exp(-2.0))).epsilon(1e-6));
  CHECK(at(7, 1, 3) == doctest::Approx(std::cos(2.0 * std::exp(-2.0))).epsilon(1e-6));
  // k = 3: w = e^-6.
  CHECK(at(13, 0, 4) == doctest::Approx(std::cos(5.0 * std::exp(-6.0))).epsilon(1e-6));
  CHECK_GR_ERROR(gr::models::position_encoding_sine<float>(6, 2, 2), "position_encoding_sine", "channels=6");
}

TEST_CASE("CREStereo: training mode returns every level's predictions, eval mode the last one without a graph") {
  gr::Generator gen(7);
  CREStereo<float> m(CREStereoConfig::cpu_small(), gen);
  const TF l = TF::rand({2, 3, 48, 64}, gen) * 255.f, r = TF::rand({2, 3, 48, 64}, gen) * 255.f;
  auto preds = m.forward(l, r, 3);  // 1/16: 1, 1/8: 1, 1/4: 3
  REQUIRE(preds.size() == size_t(m.num_predictions(3)));
  REQUIRE(preds.size() == 5);
  for (auto& p : preds) {
    CHECK(p.shape() == gr::Shape{2, 2, 48, 64});
    CHECK(p.requires_grad());
  }
  m.eval();
  auto out = m.forward(l, r, 3);
  REQUIRE(out.size() == 1);
  CHECK(out[0].shape() == gr::Shape{2, 2, 48, 64});
  CHECK_FALSE(out[0].requires_grad());
  // Eval computes the mask head only where an output needs it; the last prediction is the training one's.
  CHECK(gradcheck::max_abs_diff(gradcheck::cast<double>(out[0]), gradcheck::cast<double>(preds.back().detach())) ==
        0.0);
  // With flow_init only the 1/4 level runs: iters predictions in training mode.
  m.train();
  auto refine = m.forward(l, r, 2, out[0]);
  CHECK(refine.size() == 2);
  CHECK(refine.size() == size_t(m.num_predictions(2, true)));
  // A size that is a multiple of 4 but not of 16: the coarse predictions are smaller than the input (the 1/16 map is
  // floor(h4 / 4)), the 1/4 ones full size.
  auto odd = m.forward(TF::rand({1, 3, 52, 68}, gen) * 255.f, TF::rand({1, 3, 52, 68}, gen) * 255.f, 2);
  REQUIRE(odd.size() == 4);
  CHECK(odd[0].shape() == gr::Shape{1, 2, 48, 64});
  CHECK(odd[1].shape() == gr::Shape{1, 2, 48, 64});
  CHECK(odd[3].shape() == gr::Shape{1, 2, 52, 68});
}
