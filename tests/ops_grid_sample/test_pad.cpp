// pad: every mode against hand-computed planes, negative (cropping) constant pads, gradients, bad arguments.
#include <doctest/doctest.h>

#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/ops/pad.hpp>

#include "gradcheck.hpp"

using gatedrccb::PadMode;
using gatedrccb::Tensor;

namespace {
// 1×1×2×3 plane [[1 2 3] [4 5 6]]
Tensor<double> plane() { return Tensor<double>::from_vector({1, 1, 2, 3}, {1, 2, 3, 4, 5, 6}); }
}  // namespace

TEST_CASE("pad constant writes the value and keeps the interior") {
  auto y = gatedrccb::pad(plane(), {1, 0, 0, 1}, PadMode::Constant, 9.0);
  CHECK(y.shape() == gatedrccb::Shape{1, 1, 3, 4});
  CHECK(y.to_vector() == std::vector<double>{9, 1, 2, 3, 9, 4, 5, 6, 9, 9, 9, 9});
  // Default value 0, two pads = last dim only.
  auto z = gatedrccb::pad(Tensor<double>::from_vector({2, 2}, {1, 2, 3, 4}), {0, 2});
  CHECK(z.to_vector() == std::vector<double>{1, 2, 0, 0, 3, 4, 0, 0});
}

TEST_CASE("pad constant with negative pads crops as PyTorch") {
  auto y = gatedrccb::pad(plane(), {-1, 1, 0, -1});
  CHECK(y.shape() == gatedrccb::Shape{1, 1, 1, 3});
  CHECK(y.to_vector() == std::vector<double>{2, 3, 0});
}

TEST_CASE("pad replicate repeats the edges") {
  auto y = gatedrccb::pad(plane(), {2, 1, 1, 0}, PadMode::Replicate);
  CHECK(y.shape() == gatedrccb::Shape{1, 1, 3, 6});
  CHECK(y.to_vector() == std::vector<double>{1, 1, 1, 2, 3, 3, 1, 1, 1, 2, 3, 3, 4, 4, 4, 5, 6, 6});
}

TEST_CASE("pad reflect mirrors without repeating the edge") {
  auto y = gatedrccb::pad(plane(), {2, 2, 1, 1}, PadMode::Reflect);
  CHECK(y.shape() == gatedrccb::Shape{1, 1, 4, 7});
  // rows: reflect of [r0 r1] by 1 -> r1 r0 r1 r0; cols [a b c] by 2 -> c b a b c b a
  CHECK(y.to_vector() == std::vector<double>{6, 5, 4, 5, 6, 5, 4, 3, 2, 1, 2, 3, 2, 1,
                                             6, 5, 4, 5, 6, 5, 4, 3, 2, 1, 2, 3, 2, 1});
}

TEST_CASE("pad works on non-contiguous input and float") {
  auto x = Tensor<float>::from_vector({2, 2}, {1, 2, 3, 4});
  auto xt = Tensor<float>::make_view(x, {2, 2}, {1, 2}, 0);  // transpose view [[1 3] [2 4]]
  auto y = gatedrccb::pad(xt, {1, 0}, PadMode::Replicate);
  CHECK(y.to_vector() == std::vector<float>{1, 1, 3, 2, 2, 4});
}

TEST_CASE("pad gradients, every mode") {
  using gradcheck::Case;
  auto x = gradcheck::uniform({2, 1, 3, 4}, 11);
  std::vector<Case> cases;
  for (auto m : {PadMode::Constant, PadMode::Replicate, PadMode::Reflect}) {
    cases.push_back({"pad 2,3,2,1", [m](auto& in) { return gatedrccb::pad(in[0], {2, 3, 2, 1}, m, 0.5); }, {x}});
    cases.push_back({"pad 0,1,0,0", [m](auto& in) { return gatedrccb::pad(in[0], {0, 1, 0, 0}, m); }, {x}});
  }
  cases.push_back({"pad crop", [](auto& in) { return gatedrccb::pad(in[0], {-1, 2, 1, -2}); }, {x}});
  gradcheck::check_all(cases);
}

TEST_CASE("pad rejects bad arguments") {
  auto x = Tensor<double>::zeros({1, 1, 2, 3});
  CHECK_GR_ERROR(gatedrccb::pad(x, {3, 0, 0, 0}, PadMode::Reflect), "pad:", "reflect", "[1,1,2,3]");
  CHECK_GR_ERROR(gatedrccb::pad(x, {0, 0, 2, 0}, PadMode::Reflect), "pad:", "[0,0,2,0]");
  CHECK_GR_ERROR(gatedrccb::pad(x, {-1, 0, 0, 0}, PadMode::Replicate), "pad:", "replicate", "non-negative");
  CHECK_GR_ERROR(gatedrccb::pad(x, {1, 1, 1}), "pad:", "2 or 4 pads", "[1,1,2,3]");
  CHECK_GR_ERROR(gatedrccb::pad(x, {-2, -2, 0, 0}), "pad:", "crop", "[1,1,2,3]");
}
