// MS-CAM, AFF, iAFF (docs/MPVIT.md part B): open-aff's state_dict names, parameter count, hand-computed
// gates, the gate against a composition of functional ops, the doubled form, iAFF's separate second global
// branch, the norm choices (batch needs N > 1 in training), gradients for inputs and parameters.
#include <doctest/doctest.h>

#include <cmath>

#include <gatedrccb/nn/channel_attention.hpp>
#include <gatedrccb/ops/activation.hpp>
#include <gatedrccb/ops/conv2d.hpp>
#include <gatedrccb/ops/norm.hpp>
#include <gatedrccb/ops/pool.hpp>

#include "gradcheck.hpp"
#include "module_gradcheck.hpp"

using gatedrccb::Generator;
using gatedrccb::Tensor;
using TD = Tensor<double>;
using TF = Tensor<float>;
namespace nn = gatedrccb::nn;
using nn::AttentionNorm;

namespace {
std::vector<std::string> names(const nn::NamedTensors<double>& v) {
  std::vector<std::string> r;
  for (auto& p : v) r.push_back(p.first);
  return r;
}
int64_t count(const nn::NamedTensors<double>& v) {
  int64_t n = 0;
  for (auto& p : v) n += p.second.numel();
  return n;
}
void zero_all(nn::Module<double>& m) {
  for (auto& p : m.named_parameters()) std::fill_n(p.second.data(), p.second.numel(), 0.0);
}
// One branch composed from functional ops: conv · bn · relu · conv · bn (eval-mode batch norm from the buffers).
TD branch_by_hand(nn::Sequential<double>& s, const TD& x, size_t first) {
  auto c1 = s.at<nn::Conv2d<double>>(first), c2 = s.at<nn::Conv2d<double>>(first + 3);
  auto b1 = s.at<nn::BatchNorm2d<double>>(first + 1), b2 = s.at<nn::BatchNorm2d<double>>(first + 4);
  TD h = gatedrccb::conv2d(x, c1->weight, c1->bias);
  h = gatedrccb::batch_norm(h, b1->running_mean, b1->running_var, b1->weight, b1->bias, false);
  h = gatedrccb::relu(h);
  h = gatedrccb::conv2d(h, c2->weight, c2->bias);
  return gatedrccb::batch_norm(h, b2->running_mean, b2->running_var, b2->weight, b2->bias, false);
}
}  // namespace

TEST_CASE("MSCAM and AFF carry open-aff's names; iAFF adds local_att2/global_att2; parameter count") {
  Generator g(1);
  nn::MSCAM<double> m(8, 4, AttentionNorm::Batch, g);
  const std::vector<std::string> local = {
      "local_att.0.weight",       "local_att.0.bias",         "local_att.1.weight",       "local_att.1.bias",
      "local_att.1.running_mean", "local_att.1.running_var",  "local_att.1.num_batches_tracked",
      "local_att.3.weight",       "local_att.3.bias",         "local_att.4.weight",       "local_att.4.bias",
      "local_att.4.running_mean", "local_att.4.running_var",  "local_att.4.num_batches_tracked"};
  auto sd = names(m.state_dict());
  REQUIRE(sd.size() == 28);
  CHECK(std::vector<std::string>(sd.begin(), sd.begin() + 14) == local);
  CHECK(sd[14] == "global_att.1.weight");
  CHECK(sd[16] == "global_att.2.weight");
  CHECK(sd[21] == "global_att.4.weight");
  CHECK(sd[27] == "global_att.5.num_batches_tracked");
  // per branch: conv weights 2·C·C', conv biases C' + C, BN affine 2·C' + 2·C  (C = 8, C' = 2): 32 + 10 + 20
  CHECK(count(m.named_parameters()) == 2 * (2 * 8 * 2 + 3 * 2 + 3 * 8));
  nn::AFF<double> aff(8, 4, AttentionNorm::Batch, false, g);
  CHECK(names(aff.state_dict()) == sd);
  nn::iAFF<double> iaff(8, 4, AttentionNorm::Group, g);
  auto in = names(iaff.named_parameters());
  CHECK(in.front() == "local_att.0.weight");
  CHECK(std::find(in.begin(), in.end(), "local_att2.4.bias") != in.end());
  CHECK(std::find(in.begin(), in.end(), "global_att2.5.weight") != in.end());
  CHECK(count(iaff.named_parameters()) == 4 * (2 * 8 * 2 + 3 * 2 + 3 * 8));
  CHECK(iaff.named_buffers().empty());  // group norm keeps no running stats
  nn::MSCAM<double> none(8, 4, AttentionNorm::None, g);
  CHECK(names(none.named_parameters()) ==
        std::vector<std::string>{"local_att.0.weight", "local_att.0.bias", "local_att.3.weight", "local_att.3.bias",
                                 "global_att.1.weight", "global_att.1.bias", "global_att.4.weight", "global_att.4.bias"});
  CHECK(nn::MSCAM<double>(7, 3).inter_channels == 2);  // floor(7 / 3)
  CHECK_GR_ERROR(nn::MSCAM<double>(3, 4), "MSCAM:", "channels=3", "r=4");
}

TEST_CASE("hand-computed gates and blends: zero weights give 1/2; a local bias of ln 3 gives 3/4") {
  Generator g(2);
  auto x = TD::randn({1, 4, 3, 2}, g), y = TD::randn({1, 4, 3, 2}, g);
  auto xv = x.to_vector(), yv = y.to_vector();
  nn::AFF<double> aff(4, 2, AttentionNorm::None, false, g);
  zero_all(aff);
  auto z = aff(x, y).to_vector();
  // atol 1e-15: a blend of O(1) inputs can cancel to near 0, its rounding error stays at the inputs' scale.
  for (size_t i = 0; i < z.size(); ++i) CHECK_CLOSE_ABS(z[i], 0.5 * xv[i] + 0.5 * yv[i], 1e-14, 1e-15);
  nn::AFF<double> aff2(4, 2, AttentionNorm::None, true, g);
  zero_all(aff2);
  auto z2 = aff2(x, y).to_vector();
  for (size_t i = 0; i < z2.size(); ++i) CHECK_CLOSE_ABS(z2[i], xv[i] + yv[i], 1e-14, 1e-15);
  // local_att.3 is the last conv; its bias ln 3 makes L = ln 3 everywhere, g = 0 -> gate 3/4
  aff.local_att->at<nn::Conv2d<double>>(3)->bias.data()[2] = std::log(3.0);
  auto z3 = aff(x, y).to_vector();
  for (size_t i = 0; i < z3.size(); ++i) {
    const bool ch2 = (i / 6) == 2;
    const double a = ch2 ? 0.75 : 0.5;
    CHECK_CLOSE_ABS(z3[i], a * xv[i] + (1 - a) * yv[i], 1e-14, 1e-15);
  }
  nn::iAFF<double> ia(4, 2, AttentionNorm::None, g);
  zero_all(ia);
  auto z4 = ia(x, y).to_vector();
  for (size_t i = 0; i < z4.size(); ++i) CHECK_CLOSE_ABS(z4[i], 0.5 * xv[i] + 0.5 * yv[i], 1e-14, 1e-15);
}

TEST_CASE("the MSCAM gate equals sigmoid(L(x) + g(x)) composed from functional ops (eval-mode batch norm)") {
  Generator g(3);
  nn::MSCAM<double> m(6, 2, AttentionNorm::Batch, g);
  // non-trivial running stats and affine so every piece of batch norm matters
  for (auto& b : m.named_buffers()) {
    if (b.first.find("running_mean") != std::string::npos) gatedrccb::nn::init::uniform_(b.second, -0.5, 0.5, g);
    if (b.first.find("running_var") != std::string::npos) gatedrccb::nn::init::uniform_(b.second, 0.5, 2.0, g);
  }
  for (auto& p : m.named_parameters())
    if (p.first.find(".1.") != std::string::npos || p.first.find(".4.") != std::string::npos ||
        p.first.find(".2.") != std::string::npos || p.first.find(".5.") != std::string::npos)
      gatedrccb::nn::init::uniform_(p.second, 0.5, 1.5, g);
  m.eval();
  auto x = TD::randn({2, 6, 4, 3}, g);
  TD local = branch_by_hand(*m.local_att, x, 0);
  TD global = branch_by_hand(*m.global_att, gatedrccb::adaptive_avg_pool2d(x, 1), 1);
  TD want = gatedrccb::sigmoid(local + global);
  auto got = m(x);
  CHECK(got.shape() == x.shape());
  auto a = got.to_vector(), b = want.to_vector();
  for (size_t i = 0; i < a.size(); ++i) {
    CHECK_CLOSE(a[i], b[i], 1e-13);
    CHECK(a[i] > 0.0);
    CHECK(a[i] < 1.0);
  }
}

TEST_CASE("norm choice: batch norm throws at batch size 1 in training, group norm and none work") {
  Generator g(4);
  auto x1 = TF::randn({1, 8, 4, 4}, g);
  nn::MSCAM<float> bn(8, 4, AttentionNorm::Batch, g);
  CHECK_GR_ERROR(bn(x1), "batch_norm:", "more than 1 value per channel", "[1,2,1,1]");
  bn.eval();
  CHECK(bn(x1).shape() == x1.shape());
  nn::MSCAM<float> gn(8, 4, AttentionNorm::Group, g), none(8, 4, AttentionNorm::None, g);
  CHECK(gn(x1).shape() == x1.shape());
  CHECK(none(x1).shape() == x1.shape());
  // group counts: at least 4 channels per group
  CHECK(nn::aff_detail::attention_norm_groups(64) == 16);
  CHECK(nn::aff_detail::attention_norm_groups(256) == 32);
  CHECK(nn::aff_detail::attention_norm_groups(2) == 1);
  CHECK(nn::aff_detail::attention_norm_groups(12) == 3);
  nn::AFF<float> aff(8, 4, AttentionNorm::Group, false, g);
  CHECK_GR_ERROR(aff(x1, TF::randn({1, 8, 4, 3}, g)), "AFF:", "[1,8,4,4]", "[1,8,4,3]");
  CHECK_GR_ERROR(aff(TF::randn({1, 4, 2, 2}, g), TF::randn({1, 4, 2, 2}, g)), "AFF:", "[1,4,2,2]");
  CHECK_GR_ERROR(aff.forward(x1), "AFF:", "two inputs");
  CHECK_GR_ERROR(bn(TF::randn({1, 4, 2, 2}, g)), "MSCAM:", "[1,4,2,2]");
}

TEST_CASE("iAFF's second stage uses its own global branch (global_att2), and every branch gets a gradient") {
  Generator g(5);
  nn::iAFF<double> ia(4, 2, AttentionNorm::None, g);
  auto x = TD::randn({1, 4, 3, 3}, g), y = TD::randn({1, 4, 3, 3}, g);
  auto before = ia(x, y).to_vector();
  ia.global_att2->at<nn::Conv2d<double>>(4)->bias.data()[0] += 1.0;
  CHECK(ia(x, y).to_vector() != before);
  ia(x, y).backward(TD::ones({1, 4, 3, 3}));
  for (auto& p : ia.named_parameters()) {
    REQUIRE_MESSAGE(p.second.grad().defined(), p.first);
    double s = 0;
    for (double v : p.second.grad().to_vector()) s += std::abs(v);
    CHECK_MESSAGE(s > 0, p.first);
  }
}

TEST_CASE("gradients of MSCAM, AFF (both forms) and iAFF: inputs and every parameter") {
  Generator g(6);
  auto x = gradcheck::uniform({2, 4, 2, 3}, 10), y = gradcheck::uniform({2, 4, 2, 3}, 11);
  auto x1 = gradcheck::uniform({1, 4, 3, 2}, 12), y1 = gradcheck::uniform({1, 4, 3, 2}, 13);
  auto m = std::make_shared<nn::MSCAM<double>>(4, 2, AttentionNorm::Batch, g);
  auto a = std::make_shared<nn::AFF<double>>(4, 2, AttentionNorm::Batch, false, g);
  auto ad = std::make_shared<nn::AFF<double>>(4, 2, AttentionNorm::None, true, g);
  auto ag = std::make_shared<nn::AFF<double>>(8, 4, AttentionNorm::Group, false, g);
  auto ia = std::make_shared<nn::iAFF<double>>(4, 2, AttentionNorm::None, g);
  auto xg = gradcheck::uniform({1, 8, 2, 2}, 14), yg = gradcheck::uniform({1, 8, 2, 2}, 15);
  gradcheck::check_all({
      {"MSCAM batch", [m](const std::vector<TD>& v) { return m->forward(v[0]); }, {x}},
      {"AFF batch", [a](const std::vector<TD>& v) { return a->forward(v[0], v[1]); }, {x, y}},
      {"AFF doubled none N=1", [ad](const std::vector<TD>& v) { return ad->forward(v[0], v[1]); }, {x1, y1}},
      {"AFF group N=1", [ag](const std::vector<TD>& v) { return ag->forward(v[0], v[1]); }, {xg, yg}},
      {"iAFF none N=1", [ia](const std::vector<TD>& v) { return ia->forward(v[0], v[1]); }, {x1, y1}},
  });
  CHECK(module_gradcheck::check_parameters(*m, [&] { return m->forward(x); }));
  CHECK(module_gradcheck::check_parameters(*a, [&] { return a->forward(x, y); }));
  CHECK(module_gradcheck::check_parameters(*ad, [&] { return ad->forward(x1, y1); }));
  CHECK(module_gradcheck::check_parameters(*ag, [&] { return ag->forward(xg, yg); }));
  CHECK(module_gradcheck::check_parameters(*ia, [&] { return ia->forward(x1, y1); }));
  a->eval();
  CHECK(module_gradcheck::check_parameters(*a, [&] { return a->forward(x1, y1); }));
}
