// The MPViT backbone and the neck (models/mpvit.hpp, models/mpvit_neck.hpp).
// Fixtures (fixtures/make_fixtures.py, run with PyTorch on the public youngwanLEE/MPViT mpvit.py, unmodified):
//   mpvit_tiny_state_dict.txt: the real state_dict() of mpvit_tiny() (with its 1000-class head), BatchNorm buffers
//     included, names and shapes in PyTorch's order;
//   mpvit_parity.txt: a narrow MPViT (5 input channels, widths 16/24/32/40, layers 1/1/2/1, paths 2/3/3/3, 10
//     classes) in float64 with formula weights and BatchNorm momentum 1: training-mode stage outputs and logits on x,
//     then eval-mode last stage and logits on a second input x2 (running statistics from the training forward).
// Construction-only checks (parameter counts, names, init) use float; everything that runs a forward uses double.
#include <doctest/doctest.h>

#include <chrono>
#include <cmath>
#include <fstream>
#include <map>
#include <memory>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <gatedrccb/core.hpp>
#include <gatedrccb/models/mpvit.hpp>
#include <gatedrccb/models/mpvit_neck.hpp>
#include <gatedrccb/ops/reduce.hpp>

#include "gradcheck.hpp"

namespace gr = gatedrccb;
namespace nn = gatedrccb::nn;
using namespace gatedrccb::models;
using TD = gr::Tensor<double>;
using TF = gr::Tensor<float>;

namespace {

std::string fixture_path(const std::string& name) {
  return std::string(GATEDRCCB_TESTS_DIR) + "/models_mpvit/fixtures/" + name;
}

std::string shape_text(const gr::Shape& s) {
  std::ostringstream o;
  o << "(";
  for (size_t i = 0; i < s.size(); ++i) o << (i ? ", " : "") << s[i];
  o << ")";
  return o.str();
}

template <class T>
int64_t count(const nn::Module<T>& m) {
  int64_t n = 0;
  for (auto& p : m.parameters()) n += p.numel();
  return n;
}

bool ends_with(const std::string& s, const std::string& tail) {
  return s.size() >= tail.size() && s.compare(s.size() - tail.size(), tail.size(), tail) == 0;
}

// make_fixtures.py's parameter formula, over named_parameters (each shared tensor once).
void set_formula_weights(nn::Module<double>& m) {
  int64_t p = 0;
  for (auto& kv : m.named_parameters()) {
    double* d = kv.second.data();
    const bool norm_w = kv.first.find("norm") != std::string::npos && ends_with(kv.first, ".weight");
    for (int64_t e = 0; e < kv.second.numel(); ++e) {
      const double u = double(((37 * e + 101 * p) % 29) - 14) / 128.0;
      d[e] = norm_w ? 1.0 + u : u;
    }
    kv.second.bump_version();
    ++p;
  }
}

TD formula_input(const gr::Shape& s, int64_t a, int64_t mod, double div) {
  int64_t n = 1;
  for (auto v : s) n *= v;
  std::vector<double> v(static_cast<size_t>(n));
  for (int64_t e = 0; e < n; ++e) v[size_t(e)] = double(((a * e) % mod) - mod / 2) / div;
  return TD::from_vector(s, v);
}

// "# name shape" blocks of a fixture file.
std::map<std::string, std::vector<double>> fixture_blocks(const std::string& name) {
  std::ifstream f(fixture_path(name));
  REQUIRE_MESSAGE(f.good(), "fixture " << name << " missing");
  std::map<std::string, std::vector<double>> out;
  std::string cur;
  for (std::string line; std::getline(f, line);) {
    if (line.empty()) continue;
    if (line[0] == '#') {
      std::istringstream is(line.substr(1));
      std::string block, shape;
      if (is >> block >> shape && shape.find('x') != std::string::npos) cur = block;
      continue;
    }
    REQUIRE(!cur.empty());
    out[cur].push_back(std::stod(line));
  }
  return out;
}

double std_of(const std::vector<float>& v) {
  double m = 0, s = 0;
  for (float x : v) m += x;
  m /= double(v.size());
  for (float x : v) s += (x - m) * (x - m);
  return std::sqrt(s / double(v.size()));
}

MPViTConfig narrow_config() {
  MPViTConfig c;
  c.name = "narrow";
  c.embed_dims = {16, 24, 32, 40};
  c.num_layers = {1, 1, 2, 1};
  c.num_paths = {2, 3, 3, 3};
  c.mlp_ratio = 2;
  c.in_channels = 5;
  return c;
}

// Parameters outside the classifier head.
int64_t backbone_count(const MPViT<float>& m) {
  int64_t n = 0;
  for (auto& kv : m.named_parameters())
    if (kv.first.rfind("cls_head.", 0) != 0) n += kv.second.numel();
  return n;
}
// Constructs (with the head) and reports the time: the 22.9 M parameters of mpvit_small take about 2 s at -O1,
// most of it nn::init's inverse-CDF truncated normal and the layers' default draws it overwrites.
std::unique_ptr<MPViT<float>> timed_build(MPViTConfig cfg, gr::Generator& gen) {
  cfg.classifier = true;
  const auto t0 = std::chrono::steady_clock::now();
  auto m = std::make_unique<MPViT<float>>(cfg, gen);
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  MESSAGE(std::string(cfg.name) << " with its head: constructed and initialised in " << secs << " s");
  return m;
}
}  // namespace

TEST_CASE("MPViT: parameter counts of xsmall and small (with and without the head), cpu, in_channels") {
  gr::Generator gen(1);
  struct C {
    MPViTConfig cfg;
    int64_t backbone, with_head;
  };
  for (const C& c : {C{MPViTConfig::xsmall(), 10316448, 10573448}, C{MPViTConfig::small(), 22603400, 22892400}}) {
    CAPTURE(c.cfg.name);
    const auto m = timed_build(c.cfg, gen);
    CHECK(count(*m) == c.with_head);
    CHECK(backbone_count(*m) == c.backbone);
  }
  // This project's CPU variant: 499,232 parameters, no head unless asked for.
  MPViT<float> cpu(MPViTConfig::cpu());
  CHECK_FALSE(bool(cpu.cls_head));
  CHECK(cpu.named_children().size() == 3);
  CHECK(count(cpu) == 499232);
  CHECK(cpu.out_channels() == std::array<int64_t, 4>{48, 64, 96, 96});
  MPViTConfig cpu3 = MPViTConfig::cpu();
  cpu3.num_paths = {2, 3, 3, 3};
  CHECK(count(MPViT<float>(cpu3)) == 704784);
  // in_channels only widens the first stem conv: 2 more input channels, 2·16·9 more weights.
  MPViTConfig gated = MPViTConfig::cpu();
  gated.in_channels = 5;
  MPViT<float> g(gated);
  CHECK(count(g) == 499232 + 2 * 16 * 9);
  CHECK(g.stem->at<Conv2dBN<float>>(0)->conv->weight.shape() == gr::Shape{16, 5, 3, 3});
}

TEST_CASE("MPViT: mpvit_tiny's parameter counts, state_dict names and shapes (buffers included) as the public "
          "model's; init") {
  gr::Generator gen(3);
  const auto model = timed_build(MPViTConfig::tiny(), gen);
  MPViT<float>& m = *model;
  CHECK(count(m) == 5843736);
  CHECK(backbone_count(m) == 5626736);
  std::ifstream f(fixture_path("mpvit_tiny_state_dict.txt"));
  REQUIRE_MESSAGE(f.good(), "fixture mpvit_tiny_state_dict.txt missing");
  std::vector<std::string> want;
  for (std::string line; std::getline(f, line);)
    if (!line.empty() && line[0] != '#') want.push_back(line);
  const auto sd = m.state_dict();
  REQUIRE(want.size() == 873);
  REQUIRE(sd.size() == want.size());
  for (size_t i = 0; i < sd.size(); ++i) CHECK(sd[i].first + " " + shape_text(sd[i].second.shape()) == want[i]);

  // parameters(): each tensor once (the shared CPE/CRPE of the 11 encoders under their encoder-level names).
  const auto named = m.named_parameters();
  std::set<const void*> ids;
  for (auto& kv : named) ids.insert(kv.second.impl().get());
  CHECK(ids.size() == named.size());
  for (auto& kv : named) CHECK(kv.first.find("MHCA_layers.0.cpe") == std::string::npos);
  // 3 buffers per BatchNorm: 2 stem + 11 patch-embedding units + 4·(3 InvRes + 1 aggregate) = 29 BatchNorms.
  CHECK(m.named_buffers().size() == 3 * 29);

  // Init (docs/MPVIT.md): convs of Conv2d_BN / DWConv2d_BN N(0, 2/(k·k·out)); ResBlock's by fan_out / groups;
  // Linear trunc_normal std 0.02 with zero bias; BatchNorm and LayerNorm weight 1, bias 0.
  auto param = [&](const std::string& n) {
    for (auto& kv : sd)
      if (kv.first == n) return kv.second;
    FAIL("no state_dict entry " << n);
    return TF();
  };
  struct Want {
    std::string name;
    double std;
  };
  const std::string embed = "patch_embed_stages.2.patch_embeds.1.patch_conv.";
  for (const Want& w : {Want{"stem.0.conv.weight", std::sqrt(2.0 / (9 * 32))},
                        Want{"stem.1.conv.weight", std::sqrt(2.0 / (9 * 64))},
                        Want{embed + "dwconv.weight", std::sqrt(2.0 / (9 * 176))},
                        Want{embed + "pwconv.weight", std::sqrt(2.0 / 176)},
                        Want{"mhca_stages.2.InvRes.conv1.conv.weight", std::sqrt(2.0 / 176)},
                        Want{"mhca_stages.2.InvRes.dwconv.weight", std::sqrt(2.0 / 9)},
                        Want{"mhca_stages.2.InvRes.conv2.conv.weight", std::sqrt(2.0 / 176)},
                        Want{"mhca_stages.2.aggregate.conv.weight", std::sqrt(2.0 / 216)},
                        Want{"mhca_stages.1.mhca_blks.0.MHCA_layers.1.mlp.fc1.weight", 0.02},
                        Want{"cls_head.cls.weight", 0.02}}) {
    CAPTURE(w.name);
    const auto v = param(w.name).to_vector();
    // >= 864 draws each: the sample std's relative standard error 1/sqrt(2n) is <= 2.4 %.
    CHECK(std::abs(std_of(v) / w.std - 1) < 0.07);
  }
  for (const char* zero : {"cls_head.cls.bias", "stem.0.bn.bias", "mhca_stages.3.InvRes.norm.bias",
                           "mhca_stages.3.aggregate.bn.running_mean",
                           "mhca_stages.0.mhca_blks.1.MHCA_layers.0.norm1.bias"})
    for (float x : param(zero).to_vector()) REQUIRE(x == 0.0f);
  for (const char* one : {"stem.1.bn.weight", "mhca_stages.1.InvRes.conv2.bn.weight",
                          "mhca_stages.3.aggregate.bn.running_var", "mhca_stages.2.mhca_blks.2.MHCA_layers.3.norm2.weight"})
    for (float x : param(one).to_vector()) REQUIRE(x == 1.0f);
}

TEST_CASE("MPViT: drop-path rates rise linearly over all blocks (torch.linspace in float32), sliced per stage") {
  MPViTConfig cfg = MPViTConfig::small();
  cfg.drop_path_rate = 0.1;
  const auto r = cfg.drop_path_rates();
  // torch.linspace(0, 0.1, 13) as printed by PyTorch.
  const std::vector<double> torch13 = {0.0, 0.008333333767950535, 0.01666666753590107, 0.02500000223517418,
                                       0.03333333507180214, 0.0416666679084301, 0.04999999701976776,
                                       0.05833333358168602, 0.06666666269302368, 0.07500000298023224,
                                       0.0833333358168602, 0.09166666865348816, 0.10000000149011612};
  REQUIRE(r.size() == 4);
  CHECK(r[0] == std::vector<double>(torch13.begin(), torch13.begin() + 1));
  CHECK(r[1] == std::vector<double>(torch13.begin() + 1, torch13.begin() + 4));
  CHECK(r[2] == std::vector<double>(torch13.begin() + 4, torch13.begin() + 10));
  CHECK(r[3] == std::vector<double>(torch13.begin() + 10, torch13.end()));
  // The blocks get them: cpu has 5 blocks, torch.linspace(0, 0.2, 5).
  MPViTConfig c = MPViTConfig::cpu();
  c.drop_path_rate = 0.2;
  MPViT<float> m(c);
  std::vector<double> got;
  for (auto& stage : m.stages)
    for (auto& b : stage->encoders[1]->blocks) got.push_back(b->drop_path->p);
  CHECK(got == std::vector<double>{0.0, 0.05000000074505806, 0.10000000149011612, 0.15000000596046448,
                                   0.20000000298023224});
}

TEST_CASE("MPViT agrees with the public PyTorch model (float64, formula weights, training then eval mode)") {
  MPViTConfig cfg = narrow_config();
  cfg.classifier = true;
  cfg.num_classes = 10;
  MPViT<double> m(cfg);
  set_formula_weights(m);
  for (auto& kv : m.named_modules())
    if (auto bn = std::dynamic_pointer_cast<nn::BatchNorm2d<double>>(kv.second)) bn->momentum = 1.0;
  const auto want = fixture_blocks("mpvit_parity.txt");
  REQUIRE(want.size() == 7);
  auto compare = [&](const TD& got, const std::string& block, const gr::Shape& shape) {
    CAPTURE(block);
    REQUIRE(got.shape() == shape);
    const auto& w = want.at(block);
    const auto g = got.to_vector();
    REQUIRE(g.size() == w.size());
    double worst = 0, scale = 0;
    for (size_t i = 0; i < g.size(); ++i) {
      worst = std::max(worst, std::abs(g[i] - w[i]));
      scale = std::max(scale, std::abs(w[i]));
    }
    MESSAGE(block << ": max |C++ - PyTorch| = " << worst << " (max |output| " << scale << ")");
    CHECK(scale > 0.05);
    CHECK(worst <= 1e-12 * std::max(1.0, scale));
  };
  const TD x = formula_input({1, 5, 37, 45}, 53, 31, 16.0);
  const TD x2 = formula_input({1, 5, 37, 45}, 41, 23, 12.0);
  gr::NoGradGuard ng;
  m.train();
  const auto train = m.forward_features(x);
  REQUIRE(train.size() == 4);
  compare(train[0], "train_stage0", {1, 24, 10, 12});
  compare(train[1], "train_stage1", {1, 32, 5, 6});
  compare(train[2], "train_stage2", {1, 40, 3, 3});
  compare(train[3], "train_stage3", {1, 40, 2, 2});
  compare(m.cls_head->forward(train[3]), "train_logits", {1, 10});
  m.eval();
  const auto ev = m.forward_features(x2);
  compare(ev[3], "eval_stage3", {1, 40, 2, 2});
  compare(m.forward(x2), "eval_logits", {1, 10});
}

TEST_CASE("MPViT: stage output shapes at odd and tiny sizes are ceil(H / 2^k) x ceil(W / 2^k)") {
  MPViT<double> m(narrow_config());
  m.eval();
  gr::NoGradGuard ng;
  struct S {
    int64_t n, h, w;
  };
  for (const S& s : {S{1, 37, 45}, S{2, 33, 17}, S{1, 1, 1}, S{1, 5, 70}}) {
    CAPTURE(s.h);
    CAPTURE(s.w);
    const auto out = m.forward_features(TD::zeros({s.n, 5, s.h, s.w}));
    REQUIRE(out.size() == 4);
    for (int k = 0; k < 4; ++k) {
      const int64_t f = int64_t(4) << k;
      CHECK(out[size_t(k)].shape() ==
            gr::Shape{s.n, m.out_channels()[size_t(k)], (s.h + f - 1) / f, (s.w + f - 1) / f});
    }
  }
}

TEST_CASE("MPViTNeck: D channels at the stride-4 size, names, gradients (double)") {
  gr::Generator gen(4);
  MPViTNeck<double> neck({8, 8, 16, 16}, 8, gen);
  std::vector<std::string> names;
  for (auto& kv : neck.state_dict()) names.push_back(kv.first + " " + shape_text(kv.second.shape()));
  CHECK(names == std::vector<std::string>{"lateral.0.weight (8, 8, 1, 1)", "lateral.0.bias (8)",
                                          "lateral.1.weight (8, 8, 1, 1)", "lateral.1.bias (8)",
                                          "lateral.2.weight (8, 16, 1, 1)", "lateral.2.bias (8)",
                                          "lateral.3.weight (8, 16, 1, 1)", "lateral.3.bias (8)",
                                          "fuse.weight (8, 8, 3, 3)", "fuse.bias (8)"});
  CHECK(MPViTNeck<double>({96, 176, 216, 216}).out_channels == 256);
  CHECK(count(MPViTNeck<double>({96, 176, 216, 216})) == (96 + 176 + 216 + 216) * 256 + 4 * 256 + 256 * 256 * 9 + 256);

  // The sum of the laterals, each resampled to feature 0's size, then the 3×3 conv: the same as composing the ops.
  const std::vector<TD> feats = {TD::randn({2, 8, 5, 6}, gen), TD::randn({2, 8, 3, 3}, gen),
                                 TD::randn({2, 16, 2, 2}, gen), TD::randn({2, 16, 1, 1}, gen)};
  const TD y = neck.forward(feats);
  CHECK(y.shape() == gr::Shape{2, 8, 5, 6});
  {
    gr::NoGradGuard ng;
    TD sum = neck.laterals[0]->forward(feats[0]);
    for (size_t i = 1; i < 4; ++i)
      sum = sum + gr::interpolate(neck.laterals[i]->forward(feats[i]), gr::Int2{5, 6}, gr::InterpMode::Bilinear, false);
    CHECK(gradcheck::max_abs_diff(y, neck.fuse->forward(sum)) <= 1e-14);
  }
  gradcheck::check_all({{"MPViTNeck",
                         [&](const std::vector<TD>& in) { return neck.forward(in); },
                         {TD::randn({1, 8, 5, 6}, gen), TD::randn({1, 8, 3, 3}, gen), TD::randn({1, 16, 2, 2}, gen),
                          TD::randn({1, 16, 1, 1}, gen)}}});
}

TEST_CASE("MPViTFeatures: image -> D x ceil(H/4) x ceil(W/4), backbone. and neck. names; training backward reaches "
          "every parameter") {
  MPViTConfig cfg = narrow_config();
  cfg.classifier = true;  // dropped: the features model has no head
  gr::Generator gen(6);
  MPViTFeatures<double> feat(cfg, 16, gen);
  CHECK_FALSE(bool(feat.backbone->cls_head));
  CHECK(feat.out_channels() == 16);
  CHECK(count(feat) == count(*feat.backbone) + count(*feat.neck));
  for (auto& kv : feat.state_dict())
    CHECK((kv.first.rfind("backbone.", 0) == 0 || kv.first.rfind("neck.", 0) == 0));
  CHECK(feat.state_dict()[0].first == "backbone.stem.0.conv.weight");
  CHECK(feat.state_dict().back().first == "neck.fuse.bias");

  feat.train();
  TD x = TD::randn({2, 5, 33, 41}, gen);
  x.requires_grad_(true);
  const TD y = feat.forward(x);
  CHECK(y.shape() == gr::Shape{2, 16, 9, 11});
  gr::sum(y * y).backward();
  REQUIRE(x.grad().defined());
  for (auto& kv : feat.named_parameters()) {
    CAPTURE(kv.first);
    REQUIRE(kv.second.grad().defined());
    double s = 0;
    for (double g : kv.second.grad().to_vector()) {
      REQUIRE(std::isfinite(g));
      s += std::abs(g);
    }
    CHECK(s > 0);
  }
}

TEST_CASE("MPViT, MPViTNeck, MPViTConfig: bad arguments throw naming the op and the shapes or values") {
  MPViT<double> m(narrow_config());
  CHECK_GR_ERROR(m.forward_features(TD::zeros({1, 3, 32, 32})), "MPViT", "narrow", "N×5×H×W", "[1,3,32,32]");
  CHECK_GR_ERROR(m.forward_features(TD::zeros({5, 32, 32})), "MPViT", "[5,32,32]");
  CHECK_GR_ERROR(m.forward_features(TD::zeros({1, 5, 0, 32})), "MPViT", "[1,5,0,32]");
  CHECK_GR_ERROR(m.forward(TD::zeros({1, 5, 32, 32})), "MPViT::forward", "classifier", "forward_features",
                 "[1,5,32,32]");
  // Training mode on a batch of 1 with a 1×1 stage-4 map: BatchNorm's own error.
  m.train();
  CHECK_GR_ERROR(m.forward_features(TD::zeros({1, 5, 16, 16})), "batch_norm", "more than 1 value per channel");

  MPViTNeck<double> neck({8, 8, 16, 16}, 8);
  const std::vector<TD> good = {TD::zeros({1, 8, 4, 4}), TD::zeros({1, 8, 2, 2}), TD::zeros({1, 16, 1, 1}),
                                TD::zeros({1, 16, 1, 1})};
  CHECK_GR_ERROR(neck.forward(std::vector<TD>(good.begin(), good.begin() + 3)), "MPViTNeck", "4 stage outputs",
                 "got 3");
  auto bad = good;
  bad[2] = TD::zeros({1, 8, 1, 1});
  CHECK_GR_ERROR(neck.forward(bad), "MPViTNeck", "feature 2", "B×16×H×W", "[1,8,1,1]");
  bad = good;
  bad[1] = TD::zeros({2, 8, 2, 2});
  CHECK_GR_ERROR(neck.forward(bad), "MPViTNeck", "feature 1", "batch of feature 0 (1)", "[2,8,2,2]");
  CHECK_GR_ERROR(neck.forward(TD::zeros({1, 8, 4, 4})), "Module::forward", "MPViTNeck");
  CHECK_GR_ERROR((MPViTNeck<double>({8, 0, 16, 16}, 8)), "MPViTNeck", "in_channels[1]=0");

  auto bad_cfg = [](auto edit, std::initializer_list<std::string> frags) {
    MPViTConfig c = MPViTConfig::cpu();
    edit(c);
    try {
      MPViT<float> model(c);
      FAIL("no error for a bad config");
    } catch (const gr::Error& e) {
      const std::string msg = e.what();
      CHECK(msg.rfind("MPViTConfig: mpvit_cpu", 0) == 0);
      for (auto& f : frags) CHECK_MESSAGE(msg.find(f) != std::string::npos, msg << " lacks " << f);
    }
  };
  bad_cfg([](MPViTConfig& c) { c.embed_dims[2] = 60; }, {"embed_dims[2]=60", "num_heads=8"});
  bad_cfg([](MPViTConfig& c) { c.num_layers[3] = 0; }, {"num_layers[3]=0"});
  bad_cfg([](MPViTConfig& c) { c.num_paths[0] = 0; }, {"num_paths[0]=0"});
  bad_cfg([](MPViTConfig& c) { c.mlp_ratio = 0; }, {"mlp_ratio", "0"});
  bad_cfg([](MPViTConfig& c) { c.num_heads = 4; }, {"split 8 heads", "num_heads=4"});
  bad_cfg([](MPViTConfig& c) { c.crpe_windows = {{3, 4}, {4, 4}}; }, {"window 4"});
  bad_cfg([](MPViTConfig& c) { c.drop_path_rate = 1.0; }, {"drop_path_rate", "1"});
  bad_cfg([](MPViTConfig& c) { c.in_channels = 0; }, {"in_channels", "0"});
  bad_cfg([](MPViTConfig& c) { c.classifier = true, c.num_classes = 0; }, {"num_classes", "0"});
}
