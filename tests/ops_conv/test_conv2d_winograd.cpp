// conv2d's fp32 Winograd F(2×2, 3×3) path (ops/conv2d_winograd.hpp; AVX-512 builds): forward and input gradient
// against the definition in double over tile grids with ragged edges (odd output sizes, rows of fewer than 16 tiles,
// masked borders, paddings 0 to 2 and rectangular), channel counts off the 8-row panels, batches; that the op runs
// it where it applies; and bitwise equal results for 1 and 2 threads over several blocks.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <string>

#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/conv2d.hpp>

#include "conv_reference.hpp"
#include "gradcheck.hpp"

using gatedrccb::Int2;
using TD = gatedrccb::Tensor<double>;
using TF = gatedrccb::Tensor<float>;

#if GATEDRCCB_CONV_AVX512

namespace {

TF to_float(const TD& t) {
  if (!t.defined()) return TF();
  auto v = t.to_vector();
  return TF::from_vector(t.shape(), std::vector<float>(v.begin(), v.end()));
}

struct WinoCase {
  const char* name;
  gatedrccb::Shape x, w;
  bool bias;
  Int2 padding;
};

std::vector<WinoCase> wino_cases() {
  return {
      // One tile row group of 4 tiles (a 5×7 output: odd both ways), every load masked at a border.
      {"5x7, one short group", {1, 16, 5, 7}, {16, 16, 3, 3}, true, {1, 1}},
      // Odd sizes, two images, C_out off the 8-row panels (the filter transform's zero rows).
      {"9x37, batch 2, C_out 21", {2, 33, 9, 37}, {21, 33, 3, 3}, true, {1, 1}},
      // Padding 0: 10×38 outputs, 19 tiles per row = a full group and one of 3 tiles.
      {"pad 0, 19 tiles per row", {1, 34, 12, 40}, {18, 34, 3, 3}, false, {0, 0}},
      // Padding 2: the patches reach two rows and columns into the padding.
      {"pad 2", {1, 32, 6, 33}, {16, 32, 3, 3}, true, {2, 2}},
      {"pad (1, 0)", {1, 16, 7, 35}, {17, 16, 3, 3}, true, {1, 0}},
      {"pad (0, 2)", {1, 18, 8, 20}, {16, 18, 3, 3}, false, {0, 2}},
      // One output row (the tile's second row dropped), one output column.
      {"one output row", {1, 32, 3, 40}, {16, 32, 3, 3}, true, {0, 1}},
      {"one output column", {1, 16, 9, 1}, {16, 16, 3, 3}, true, {1, 1}},
      // Many groups: several blocks and panels, the last panel short; C > 256 (one long K run per GEMM).
      {"20x70, several blocks", {1, 32, 20, 70}, {40, 32, 3, 3}, true, {1, 1}},
      {"C 300", {1, 300, 6, 18}, {16, 300, 3, 3}, true, {1, 1}},
  };
}

}  // namespace

TEST_CASE("conv2d Winograd: forward and input gradient agree with the definition") {
  namespace d = gatedrccb::detail;
  uint64_t seed = 900;
  for (const auto& c : wino_cases()) {
    const std::string case_name = c.name;
    CAPTURE(case_name);
    TD xd = gradcheck::uniform(c.x, seed++), wd = gradcheck::uniform(c.w, seed++);
    TD bd = c.bias ? gradcheck::uniform({c.w[0]}, seed++) : TD();
    const Opt o{1, c.padding, 1, 1};
    const TD ref = naive_conv(xd, wd, bd, o);
    TF x = to_float(xd).requires_grad_(), w = to_float(wd), b = to_float(bd);
    const d::ConvSpec s = d::conv_spec(x, w, b, 1, c.padding, 1, 1, d::ConvPath::Auto);
    REQUIRE(d::winograd_forward_ok(s));
    TF y = gatedrccb::conv2d(x, w, b, 1, c.padding);
    // The op ran the Winograd kernel: bitwise the kernel called directly.
    TF yk = TF::empty(y.shape());
    d::conv_forward_winograd_avx512(s, x.data(), w.data(), b.defined() ? b.data() : nullptr, yk.data());
    CHECK(y.to_vector() == yk.to_vector());
    // fp32 against double: each output sums C products in one lane (plus the transforms' few adds).
    const double grow = std::max(1.0, std::sqrt(double(c.w[1]) / 32.0));
    const std::vector<float> yv = y.to_vector();
    const std::vector<double> rv = ref.to_vector();
    for (size_t i = 0; i < rv.size(); ++i) REQUIRE(yv[i] == doctest::Approx(rv[i]).epsilon(1e-5 * grow));
    // Input gradient: with C >= 32 a 3×3 stride-1 conv of gY with the flipped kernel, through Winograd again (its
    // padding 2 - p: 2, 1 or 0); with fewer input channels the col2im path.
    const TD gyd = gradcheck::uniform(y.shape(), seed++);
    y.backward(to_float(gyd));
    TD xr = xd.detach().requires_grad_();
    gatedrccb::conv2d(xr, wd, TD(), 1, c.padding).backward(gyd);
    const std::vector<float> gx = x.grad().to_vector();
    const std::vector<double> gr = xr.grad().to_vector();
    const double ggrow = std::max(1.0, std::sqrt(double(c.w[0]) / 32.0));
    for (size_t i = 0; i < gr.size(); ++i) REQUIRE(gx[i] == doctest::Approx(gr[i]).epsilon(1e-5 * ggrow));
  }
}

TEST_CASE("conv2d Winograd: the knob switches to the direct kernel, which agrees to rounding") {
  namespace d = gatedrccb::detail;
  TF x = to_float(gradcheck::uniform({1, 24, 11, 29}, 31)), w = to_float(gradcheck::uniform({24, 24, 3, 3}, 32));
  TF b = to_float(gradcheck::uniform({24}, 33));
  const TF yw = gatedrccb::conv2d(x, w, b, 1, 1);
  d::conv_winograd_enabled() = false;
  const TF yd = gatedrccb::conv2d(x, w, b, 1, 1);
  d::conv_winograd_enabled() = true;
  const auto a = yw.to_vector(), e = yd.to_vector();
  bool differ = false;
  for (size_t i = 0; i < a.size(); ++i) {
    REQUIRE(a[i] == doctest::Approx(e[i]).epsilon(1e-5));
    differ = differ || a[i] != e[i];
  }
  CHECK(differ);  // two different summation orders: the knob really changed the kernel
}

TEST_CASE("conv2d Winograd: bitwise identical for 1 and 2 threads over several blocks") {
  namespace d = gatedrccb::detail;
  const gatedrccb::Shape xs{2, 32, 40, 50}, ws{48, 32, 3, 3};
  TF x0 = to_float(gradcheck::uniform(xs, 41)), w0 = to_float(gradcheck::uniform(ws, 42));
  TF b0 = to_float(gradcheck::uniform({48}, 43));
  const d::ConvSpec s = d::conv_spec(x0, w0, b0, 1, 1, 1, 1, d::ConvPath::Auto);
  REQUIRE(d::winograd_forward_ok(s));
  REQUIRE(d::winograd_grid(s.g).blocks >= 2);
  std::vector<float> res[2][2];
  const int before = gatedrccb::get_num_threads();
  for (int t = 0; t < 2; ++t) {
    gatedrccb::set_num_threads(t + 1);
    TF x = x0.detach().requires_grad_();
    TF y = gatedrccb::conv2d(x, w0, b0, 1, 1);
    y.backward(to_float(gradcheck::uniform(y.shape(), 44)));
    res[t][0] = y.to_vector(), res[t][1] = x.grad().to_vector();
  }
  gatedrccb::set_num_threads(before);
  CHECK(res[0][0] == res[1][0]);
  CHECK(res[0][1] == res[1][1]);
}

#else
TEST_CASE("conv2d Winograd: not compiled in (no AVX-512)") { MESSAGE("Winograd path needs AVX-512; skipped"); }
#endif
