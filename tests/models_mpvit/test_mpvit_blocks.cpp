// MPViT's encoder parts (models/mpvit_blocks.hpp) and nn::init::trunc_normal_.
// Fixtures (fixtures/make_fixtures.py, run with PyTorch on the public youngwanLEE/MPViT mpvit.py, unmodified):
//   encoder_state_dict.txt: the real state_dict() of MHCAEncoder(64, 2 layers, 8 heads, mlp_ratio 4), names and
//     shapes in PyTorch's order, every alias of the shared CPE/CRPE included;
//   encoder_parity.txt: the output of MHCAEncoder(16, 2 layers, 8 heads, mlp_ratio 2) in float64 with formula
//     weights (the same formula below), on a formula input.
// Everything with modules runs in double (one instantiation keeps the TU's compile time down).
#include <doctest/doctest.h>

#include <cmath>
#include <fstream>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <gatedrccb/core.hpp>
#include <gatedrccb/models/mpvit_blocks.hpp>
#include <gatedrccb/nn/init.hpp>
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

std::vector<std::string> fixture_lines(const std::string& name) {
  std::ifstream f(fixture_path(name));
  REQUIRE_MESSAGE(f.good(), "fixture " << name << " missing");
  std::vector<std::string> out;
  for (std::string line; std::getline(f, line);)
    if (!line.empty() && line[0] != '#') out.push_back(line);
  return out;
}

std::string shape_text(const gr::Shape& s) {
  std::ostringstream o;
  o << "(";
  for (size_t i = 0; i < s.size(); ++i) o << (i ? ", " : "") << s[i];
  o << ")";
  return o.str();
}

// make_fixtures.py's formula, over named_parameters (each shared tensor once).
template <class M>
void set_formula_weights(M& m) {
  int64_t p = 0;
  for (auto& kv : m.named_parameters()) {
    double* d = kv.second.data();
    const bool norm_w = kv.first.find("norm") != std::string::npos &&
                        kv.first.size() >= 7 && kv.first.compare(kv.first.size() - 7, 7, ".weight") == 0;
    for (int64_t e = 0; e < kv.second.numel(); ++e) {
      const double u = double(((37 * e + 101 * p) % 29) - 14) / 128.0;
      d[e] = norm_w ? 1.0 + u : u;
    }
    kv.second.bump_version();
    ++p;
  }
}

TD formula_input(const gr::Shape& s) {
  int64_t n = 1;
  for (auto v : s) n *= v;
  std::vector<double> v(static_cast<size_t>(n));
  for (int64_t e = 0; e < n; ++e) v[size_t(e)] = double(((53 * e) % 31) - 15) / 16.0;
  return TD::from_vector(s, v);
}

double mean_of(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return s / double(v.size());
}
double std_of(const std::vector<double>& v) {
  const double m = mean_of(v);
  double s = 0;
  for (double x : v) s += (x - m) * (x - m);
  return std::sqrt(s / double(v.size()));
}

// Mean and std of N(mean, std²) truncated to [a, b].
std::pair<double, double> truncated_moments(double mean, double sd, double a, double b) {
  auto phi = [](double x) { return std::exp(-x * x / 2) / std::sqrt(2 * 3.14159265358979323846); };
  auto Phi = [](double x) { return 0.5 * std::erfc(-x / std::sqrt(2.0)); };
  const double al = (a - mean) / sd, be = (b - mean) / sd, Z = Phi(be) - Phi(al);
  const double m = mean + sd * (phi(al) - phi(be)) / Z;
  const double var = sd * sd * (1 + (al * phi(al) - be * phi(be)) / Z - std::pow((phi(al) - phi(be)) / Z, 2));
  return {m, std::sqrt(var)};
}

}  // namespace

TEST_CASE("trunc_normal_: values in [a, b] with the truncated normal's mean and std (inverse CDF)") {
  struct C {
    double mean, sd, a, b;
  };
  // Default bounds (std of the truncated standard normal 0.8796, un-truncated 1), an asymmetric window, and
  // MPViT's std 0.02 with the absolute default bounds ±2 (which truncate nothing).
  for (const C c : {C{0, 1, -2, 2}, C{0.5, 2, -1, 3}, C{0, 0.02, -2, 2}}) {
    CAPTURE(c.mean);
    CAPTURE(c.sd);
    gr::Generator gen(7);
    TF w = TF::empty({400, 500});
    nn::init::trunc_normal_(w, c.mean, c.sd, c.a, c.b, gen);
    std::vector<double> v(w.data(), w.data() + w.numel());
    double lo = 1e300, hi = -1e300;
    for (double x : v) lo = std::min(lo, x), hi = std::max(hi, x);
    CHECK(lo >= c.a);
    CHECK(hi <= c.b);
    const auto want = truncated_moments(c.mean, c.sd, c.a, c.b);
    // 200,000 draws: standard errors ~0.2% of std; 1% tolerances fail a wrong std or an un-truncated draw.
    CHECK(std::abs(mean_of(v) - want.first) <= 0.01 * want.second);
    CHECK(std::abs(std_of(v) - want.second) <= 0.01 * want.second);
    if (c.sd == 1) CHECK(std_of(v) < 0.9);  // truncation took effect
  }
  gr::Generator g1(3), g2(3);
  TF x = TF::empty({1000}), y = TF::empty({1000});
  nn::init::trunc_normal_(x, 0, 1, -2, 2, g1);
  nn::init::trunc_normal_(y, 0, 1, -2, 2, g2);
  CHECK(x.to_vector() == y.to_vector());
  CHECK_GR_ERROR(nn::init::trunc_normal_(x, 0, 1, 2, -2, g1), "trunc_normal_", "a=2", "b=-2");
  CHECK_GR_ERROR(nn::init::trunc_normal_(x, 0, 0, -2, 2, g1), "trunc_normal_", "std=0");
}

TEST_CASE("MHCAEncoder: state_dict names and shapes are the public module's (every alias), shared tensors once") {
  gr::Generator gen(1);
  MHCAEncoder<double> enc(64, 2, 8, 4, {0.0, 0.0}, ConvRelPosEnc<double>::default_windows(), gen);
  const auto want = fixture_lines("encoder_state_dict.txt");
  const auto sd = enc.state_dict();
  REQUIRE(want.size() == 60);
  REQUIRE(sd.size() == want.size());
  for (size_t i = 0; i < sd.size(); ++i) CHECK(sd[i].first + " " + shape_text(sd[i].second.shape()) == want[i]);

  // parameters(): 32 tensors, no duplicates, 102,592 values (docs/MPVIT.md's per-encoder formula:
  // 10C + 248d + L·(4C² + 4C + 2rC² + rC + C + 4C) at C = 64, d = 8, r = 4, L = 2).
  const auto params = enc.parameters();
  std::set<const void*> ids;
  int64_t total = 0;
  for (auto& p : params) ids.insert(p.impl().get()), total += p.numel();
  CHECK(params.size() == 32);
  CHECK(ids.size() == params.size());
  CHECK(total == 102592);
  int64_t crpe_count = 0;
  for (auto& p : enc.crpe->parameters()) crpe_count += p.numel();
  CHECK(crpe_count == 248 * 8);
  CHECK(enc.named_buffers().empty());

  // Every alias is the same tensor as the encoder-level one.
  auto find = [&](const std::string& n) {
    for (auto& kv : sd)
      if (kv.first == n) return kv.second;
    FAIL("no state_dict entry " << n);
    return TD();
  };
  for (const char* suffix : {"proj.weight", "proj.bias"}) {
    const auto base = find(std::string("cpe.") + suffix);
    for (int l = 0; l < 2; ++l)
      CHECK(find("MHCA_layers." + std::to_string(l) + ".cpe." + suffix).impl() == base.impl());
  }
  for (int i = 0; i < 3; ++i)
    for (const char* wb : {".weight", ".bias"}) {
      const std::string s = "conv_list." + std::to_string(i) + wb;
      const auto base = find("crpe." + s);
      for (int l = 0; l < 2; ++l) {
        CHECK(find("MHCA_layers." + std::to_string(l) + ".crpe." + s).impl() == base.impl());
        CHECK(find("MHCA_layers." + std::to_string(l) + ".factoratt_crpe.crpe." + s).impl() == base.impl());
      }
    }
  // MPViT._init_weights: Linear weights truncated normal std 0.02, biases 0; LayerNorm 1 / 0.
  for (auto& kv : enc.named_parameters()) {
    CAPTURE(kv.first);
    const auto v = kv.second.to_vector();
    const bool linear = kv.first.find("qkv") != std::string::npos || kv.first.find("factoratt_crpe.proj") !=
                        std::string::npos || kv.first.find("mlp.") != std::string::npos;
    const bool is_weight = kv.first.compare(kv.first.size() - 7, 7, ".weight") == 0;
    if (linear && is_weight) {
      CHECK(std::abs(std_of(v) - 0.02) < 0.002);
    } else if (linear || kv.first.find("norm") != std::string::npos) {
      const double want_v = (kv.first.find("norm") != std::string::npos && is_weight) ? 1.0 : 0.0;
      for (double x : v) REQUIRE(x == want_v);
    }
  }
}

TEST_CASE("MHCAEncoder agrees with the public PyTorch module (float64, formula weights)") {
  MHCAEncoder<double> enc(16, 2, 8, 2);
  set_formula_weights(enc);
  enc.eval();
  const TD x = formula_input({1, 16, 3, 4});
  const TD y = enc.forward(x);
  REQUIRE(y.shape() == gr::Shape{1, 16, 3, 4});
  const auto want = fixture_lines("encoder_parity.txt");
  REQUIRE(want.size() == 192);
  const auto got = y.to_vector();
  double worst = 0, scale = 0;
  for (size_t i = 0; i < got.size(); ++i) {
    const double w = std::stod(want[i]);
    worst = std::max(worst, std::abs(got[i] - w));
    scale = std::max(scale, std::abs(w));
  }
  MESSAGE("max |C++ - PyTorch| = " << worst << " (max |output| " << scale << ")");
  CHECK(scale > 0.1);
  CHECK(worst <= 1e-12);
  // The token entry point gives the same map.
  const TD tokens = gr::transpose(gr::reshape(x, {1, 16, 12}), 1, 2);
  CHECK(enc.forward(tokens, gr::Int2{3, 4}).to_vector() == got);
}

TEST_CASE("FactorAttnConvRelPosEnc: hand-computed forward (1 head, d = 2, 2 tokens; the scale on the factor only)") {
  // qkv = [I; I; I] (q = k = v = x), no bias; CRPE a 3×3 depthwise identity (centre tap 1, bias 0), so
  // CRPE = q ⊙ v; proj = I. x0 = (1, 0), x1 = (0, 2) on a 1×2 map. softmax(k) over the tokens per channel:
  // channel 0 (1, 0) -> (e, 1)/(e+1); channel 1 (0, 2) -> (1, e²)/(1+e²). G = softmax(k)ᵀ·v:
  // G = [[e/(e+1), 2/(e+1)], [1/(1+e²), 2e²/(1+e²)]]; q·G: token 0 (e/(e+1), 2/(e+1)), token 1
  // (2/(1+e²), 4e²/(1+e²)); output = q·G/√2 + q ⊙ v with q ⊙ v = (1, 0) and (0, 4).
  auto crpe = std::make_shared<ConvRelPosEnc<double>>(2, 1, ConvRelPosEnc<double>::Windows{{3, 1}});
  FactorAttnConvRelPosEnc<double> att(2, 1, false, crpe);
  {
    gr::NoGradGuard ng;
    auto& w = att.qkv->weight;
    std::vector<double> qkv_w = {1, 0, 0, 1, 1, 0, 0, 1, 1, 0, 0, 1};
    std::copy(qkv_w.begin(), qkv_w.end(), w.data());
    auto& cw = crpe->convs[0]->weight;
    std::fill_n(cw.data(), cw.numel(), 0.0);
    cw.data()[4] = cw.data()[9 + 4] = 1;
    nn::init::zeros_(crpe->convs[0]->bias);
    std::vector<double> eye = {1, 0, 0, 1};
    std::copy(eye.begin(), eye.end(), att.proj->weight.data());
    nn::init::zeros_(att.proj->bias);
  }
  CHECK_FALSE(att.qkv->bias.defined());
  const TD x = TD::from_vector({1, 2, 2}, {1, 0, 0, 2});
  const auto y = att.forward(x, gr::Int2{1, 2}).to_vector();
  const double e = std::exp(1.0), e2 = std::exp(2.0), s = 1 / std::sqrt(2.0);
  const std::vector<double> want = {s * e / (e + 1) + 1, s * 2 / (e + 1), s * 2 / (1 + e2), s * 4 * e2 / (1 + e2) + 4};
  REQUIRE(y.size() == 4);
  for (size_t i = 0; i < 4; ++i) CHECK(std::abs(y[i] - want[i]) <= 1e-14);
  // The static factor term alone.
  const TD q = TD::from_vector({1, 1, 2, 2}, {1, 0, 0, 2});
  const auto f = FactorAttnConvRelPosEnc<double>::factor_attention(q, q, q, s).to_vector();
  CHECK(std::abs(f[0] - s * e / (e + 1)) <= 1e-15);
  CHECK(std::abs(f[3] - s * 4 * e2 / (1 + e2)) <= 1e-15);
}

TEST_CASE("gradients w.r.t. the input: FactorAttnConvRelPosEnc, MHCABlock, MHCAEncoder (dim 16, 8 heads, 3×4)") {
  gr::Generator gen(11);
  auto cpe = std::make_shared<ConvPosEnc<double>>(16, 3, gen);
  auto crpe = std::make_shared<ConvRelPosEnc<double>>(2, 8, ConvRelPosEnc<double>::default_windows(), gen);
  auto att = std::make_shared<FactorAttnConvRelPosEnc<double>>(16, 8, true, crpe, gen);
  auto block = std::make_shared<MHCABlock<double>>(16, 8, 2, 0.0, cpe, crpe, gen);
  auto enc = std::make_shared<MHCAEncoder<double>>(16, 2, 8, 2, std::vector<double>{},
                                                   ConvRelPosEnc<double>::default_windows(), gen);
  // Larger weights than the 0.02 init so every path carries a gradient well above the tolerance.
  for (auto& p : enc->parameters()) nn::init::normal_(p, 0.0, 0.3, gen);
  const gr::Int2 size{3, 4};
  gradcheck::check_all({
      {"FactorAttnConvRelPosEnc", [&](const std::vector<TD>& in) { return att->forward(in[0], size); },
       {TD::randn({2, 12, 16}, gen)}},
      {"MHCABlock", [&](const std::vector<TD>& in) { return block->forward(in[0], size); },
       {TD::randn({2, 12, 16}, gen)}},
      {"MHCAEncoder (map in, map out)", [&](const std::vector<TD>& in) { return enc->forward(in[0]); },
       {TD::randn({1, 16, 3, 4}, gen)}},
  });
}

TEST_CASE("the shared CPE / CRPE are stepped once: one parameter, gradients of every block summed into it") {
  gr::Generator gen(5);
  MHCAEncoder<double> enc(16, 2, 8, 2, {}, ConvRelPosEnc<double>::default_windows(), gen);
  const auto named = enc.named_parameters();
  std::set<const void*> ids;
  for (auto& kv : named) ids.insert(kv.second.impl().get());
  CHECK(ids.size() == named.size());
  CHECK(named[0].first == "cpe.proj.weight");
  CHECK(named[2].first == "crpe.conv_list.0.weight");
  for (auto& kv : named) CHECK(kv.first.find(".cpe.") == std::string::npos);
  for (auto& kv : named) CHECK(kv.first.find("crpe.crpe") == std::string::npos);
  // A plain SGD step over parameters() moves the shared weight by exactly lr·grad (once).
  const TD x = TD::randn({1, 16, 3, 4}, gen);
  gr::sum(enc.forward(x)).backward();
  TD w = enc.cpe->proj->weight;
  const auto before = w.to_vector(), g = w.grad().to_vector();
  {
    gr::NoGradGuard ng;
    for (auto& p : enc.parameters()) {
      double* d = p.data();
      const auto gp = p.grad().to_vector();
      for (int64_t i = 0; i < p.numel(); ++i) d[i] -= 0.1 * gp[size_t(i)];
      p.bump_version();
    }
  }
  const auto after = w.to_vector();
  for (size_t i = 0; i < after.size(); ++i) REQUIRE(after[i] == before[i] - 0.1 * g[i]);
  // Every block holds the encoder's objects.
  CHECK(enc.blocks[1]->cpe.get() == enc.cpe.get());
  CHECK(enc.blocks[0]->factoratt_crpe->crpe.get() == enc.crpe.get());
}

TEST_CASE("argument errors name the module and the shapes") {
  gr::Generator gen(2);
  auto cpe = std::make_shared<ConvPosEnc<double>>(16, 3, gen);
  auto crpe = std::make_shared<ConvRelPosEnc<double>>(2, 8, ConvRelPosEnc<double>::default_windows(), gen);
  MHCABlock<double> block(16, 8, 2, 0.0, cpe, crpe, gen);
  const TD x11 = TD::zeros({1, 11, 16});
  CHECK_GR_ERROR(block.forward(x11, gr::Int2{3, 4}), "MHCABlock", "[1,11,16]", "3x4", "12");
  CHECK_GR_ERROR(cpe->forward(x11, gr::Int2{3, 4}), "ConvPosEnc", "[1,11,16]", "3x4");
  CHECK_GR_ERROR(block.forward(TD::zeros({1, 12, 8}), gr::Int2{3, 4}), "MHCABlock", "[1,12,8]", "16");
  CHECK_GR_ERROR(crpe->forward(TD::zeros({1, 8, 11, 2}), TD::zeros({1, 8, 11, 2}), gr::Int2{3, 4}), "ConvRelPosEnc",
                 "[1,8,11,2]", "3x4");
  CHECK_GR_ERROR(crpe->forward(TD::zeros({1, 4, 12, 2}), TD::zeros({1, 4, 12, 2}), gr::Int2{3, 4}), "ConvRelPosEnc",
                 "[1,4,12,2]");
  CHECK_GR_ERROR((FactorAttnConvRelPosEnc<double>(18, 8, true, crpe, gen)), "FactorAttnConvRelPosEnc", "dim=18",
                 "heads=8");
  CHECK_GR_ERROR((FactorAttnConvRelPosEnc<double>(32, 8, true, crpe, gen)), "FactorAttnConvRelPosEnc", "dim=32",
                 "8 of 4");
  CHECK_GR_ERROR((MHCAEncoder<double>(20, 1, 8)), "MHCAEncoder", "dim=20", "heads=8");
  CHECK_GR_ERROR((ConvRelPosEnc<double>(2, 8, {{3, 2}, {5, 3}})), "ConvRelPosEnc", "{{3,2}, {5,3}}", "split 5 heads",
                 "heads=8");
  CHECK_GR_ERROR((ConvRelPosEnc<double>(2, 2, {{4, 2}})), "ConvRelPosEnc", "window 4");
  CHECK_GR_ERROR((MHCAEncoder<double>(16, 2, 8, 2, {0.1})), "MHCAEncoder", "drop_path_list has 1", "num_layers=2");
  CHECK_GR_ERROR((MHCABlock<double>(16, 8, 2, 0.0, cpe, nullptr, gen)), "MHCABlock", "ConvRelPosEnc");
  MHCAEncoder<double> enc(16, 1, 8, 2);
  CHECK_GR_ERROR(enc.forward(TD::zeros({1, 8, 3, 4})), "MHCAEncoder", "[1,8,3,4]");
}

TEST_CASE("1 and 2 threads give the same bits (forward and input gradient, training mode)") {
  auto run = [](int threads) {
    gr::set_num_threads(threads);
    gr::Generator gen(9);
    MHCAEncoder<double> enc(64, 2, 8, 4, {0.0, 0.0}, ConvRelPosEnc<double>::default_windows(), gen);
    TD x = TD::randn({2, 64, 8, 12}, gen);
    x.requires_grad_(true);
    TD y = enc.forward(x);
    gr::sum(y * y).backward();
    return std::make_pair(y.to_vector(), x.grad().to_vector());
  };
  const int saved = gr::get_num_threads();
  const auto one = run(1), two = run(2);
  gr::set_num_threads(saved);
  CHECK(one.first == two.first);
  CHECK(one.second == two.second);
}
