// conv2d's fp32 Winograd paths (kernels/winograd.hpp; AVX-512 builds), F(2×2, 3×3) and F(4, 5) for 5×1 and 1×5: the
// F(4, 5) matrices exact in double; the kernels against the definition in double over tile grids with ragged
// edges (odd output sizes, rows of fewer than one group, masked borders, paddings 0 to 2 and rectangular, one
// output row or column), channel counts off the 8-row panels, batches; that the op runs them, forward and input
// gradient, where the dispatch says so (and not elsewhere); the knob; bitwise equal results for 1 and 2 threads;
// the same for the F(2×2, 3×3) weight gradient.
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

namespace d = gatedrccb::detail;
namespace k = gatedrccb::kernels;

TEST_CASE("conv2d Winograd: the F(4, 5) matrices compute the 5-tap correlation exactly (in double)") {
  using S = k::WinogradF4K5x1;
  const TD dv = gradcheck::uniform({8}, 3), gv = gradcheck::uniform({5}, 4);
  const auto dd = dv.to_vector(), gg = gv.to_vector();
  double m[8];
  for (int x = 0; x < 8; ++x) {
    double u = 0, v = 0;
    for (int t = 0; t < 5; ++t) u += S::G[x][t] * gg[size_t(t)];
    for (int i = 0; i < 8; ++i) v += double(S::BT[x][i]) * dd[size_t(i)];
    m[x] = u * v;
  }
  for (int j = 0; j < 4; ++j) {
    double y = 0, ref = 0;
    for (int x = 0; x < 8; ++x) y += double(S::AT[j][x]) * m[x];
    for (int t = 0; t < 5; ++t) ref += gg[size_t(t)] * dd[size_t(j + t)];
    CHECK_CLOSE_ABS(y, ref, 1e-12, 1e-12);
  }
}

TEST_CASE("conv2d Winograd: the kernels agree with the definition on ragged tile grids") {
  const std::vector<WinoCase> cs = {
      // 3×3, F(2×2, 3×3): one group of 4 tiles (a 5×7 output, odd both ways), every load masked at a border.
      {"3x3 5x7, one short group", {1, 16, 5, 7}, {16, 16, 3, 3}, true, {1, 1}},
      {"3x3 9x37, batch 2, C_out 21", {2, 33, 9, 37}, {21, 33, 3, 3}, true, {1, 1}},
      {"3x3 pad 0, 19 tiles per row", {1, 34, 12, 40}, {18, 34, 3, 3}, false, {0, 0}},
      {"3x3 pad 2", {1, 32, 6, 33}, {16, 32, 3, 3}, true, {2, 2}},
      {"3x3 pad (1, 0)", {1, 16, 7, 35}, {17, 16, 3, 3}, true, {1, 0}},
      {"3x3 pad (0, 2)", {1, 18, 8, 20}, {16, 18, 3, 3}, false, {0, 2}},
      {"3x3 one output row", {1, 32, 3, 40}, {16, 32, 3, 3}, true, {0, 1}},
      {"3x3 one output column", {1, 16, 9, 1}, {16, 16, 3, 3}, true, {1, 1}},
      {"3x3 few channels", {1, 3, 6, 20}, {5, 3, 3, 3}, true, {1, 1}},
      // Several blocks and panels, the last panel short; C > 256 (one long K run per GEMM).
      {"3x3 20x70, several blocks", {1, 32, 20, 70}, {40, 32, 3, 3}, true, {1, 1}},
      {"3x3 C 300", {1, 300, 6, 18}, {16, 300, 3, 3}, true, {1, 1}},
      // 5×1, F(4, 5): tiles of 4 rows (19 = 4·4 + 3), rows reaching 2 into the padding, a group of 13 columns.
      {"5x1 19x45", {1, 40, 19, 45}, {20, 40, 5, 1}, true, {2, 0}},
      {"5x1 pad (1, 2), batch 2", {2, 33, 10, 18}, {17, 33, 5, 1}, false, {1, 2}},
      {"5x1 pad 0, one tile row short", {1, 32, 7, 16}, {32, 32, 5, 1}, true, {0, 0}},
      {"5x1 one output row", {1, 16, 5, 30}, {16, 16, 5, 1}, true, {0, 0}},
      {"5x1 3 rows, pad 2, width 1", {1, 16, 3, 1}, {24, 16, 5, 1}, true, {2, 0}},
      {"5x1 many blocks, C 260", {1, 260, 24, 50}, {40, 260, 5, 1}, true, {2, 0}},
      // 1×5, F(4, 5) along the rows: groups of 64 output columns (73 = 64 + 9), 8 masked loads per row.
      {"1x5 19x75 pad (1, 1)", {1, 40, 19, 75}, {36, 40, 1, 5}, true, {1, 1}},
      {"1x5 width 5 pad (0, 2)", {1, 16, 3, 5}, {16, 16, 1, 5}, true, {0, 2}},
      {"1x5 pad 0, batch 2", {2, 33, 4, 70}, {17, 33, 1, 5}, false, {0, 0}},
      {"1x5 many blocks, C 260", {1, 260, 30, 128}, {40, 260, 1, 5}, true, {0, 2}},
  };
  uint64_t seed = 900;
  for (const auto& c : cs) {
    const std::string case_name = c.name;
    CAPTURE(case_name);
    TD xd = gradcheck::uniform(c.x, seed++), wd = gradcheck::uniform(c.w, seed++);
    TD bd = c.bias ? gradcheck::uniform({c.w[0]}, seed++) : TD();
    const TD ref = naive_conv(xd, wd, bd, Opt{1, c.padding, 1, 1});
    TF x = to_float(xd), w = to_float(wd), b = to_float(bd);
    const k::ConvSpec s = d::conv_spec(x, w, b, 1, c.padding, 1, 1, d::ConvPath::Auto);
    REQUIRE(k::winograd_kernel_applies(s));
    TF y = TF::empty(ref.shape());
    k::conv_forward_winograd_avx512(s, x.data(), w.data(), b.defined() ? b.data() : nullptr, y.data());
    // fp32 against double; each output sums C products per ξ (plus the transforms' few terms). F(4, 5)'s
    // transforms (coefficients up to 21/4 and 8) cost it about 4× the direct kernel's rounding error.
    const double grow = std::max(1.0, std::sqrt(double(c.w[1]) / 32.0)) * (c.w[2] * c.w[3] == 5 ? 4.0 : 1.0);
    check_close(y.to_vector(), ref.to_vector(), 1e-5 * grow);
  }
}

TEST_CASE("conv2d Winograd: the op runs it where the dispatch says so, forward and input gradient") {
  struct OpCase {
    WinoCase c;
    bool expect;
  };
  const std::vector<OpCase> cs = {
      {{"3x3 32->40, 20x64", {1, 32, 20, 64}, {40, 32, 3, 3}, true, {1, 1}}, true},
      {{"3x3 48->32 pad 0, batch 2", {2, 48, 18, 34}, {32, 48, 3, 3}, false, {0, 0}}, true},
      {{"5x1 64->32 pad (2,0)", {1, 64, 19, 45}, {32, 64, 5, 1}, true, {2, 0}}, true},
      {{"5x1 32->48 pad (1,0)", {2, 32, 13, 32}, {48, 32, 5, 1}, false, {1, 0}}, true},
      {{"1x5 64->32 pad (0,2)", {1, 64, 10, 128}, {32, 64, 1, 5}, true, {0, 2}}, true},
      // Not taken: too few output channels; too much tile padding (a 19×45 output computed as 20×64).
      {{"3x3 32->16", {1, 32, 20, 64}, {16, 32, 3, 3}, true, {1, 1}}, false},
      {{"3x3 32->32 at 19x45", {1, 32, 19, 45}, {32, 32, 3, 3}, true, {1, 1}}, false},
  };
  uint64_t seed = 1900;
  for (const auto& oc : cs) {
    const WinoCase& c = oc.c;
    const std::string case_name = c.name;
    CAPTURE(case_name);
    TD xd = gradcheck::uniform(c.x, seed++), wd = gradcheck::uniform(c.w, seed++);
    TD bd = c.bias ? gradcheck::uniform({c.w[0]}, seed++) : TD();
    TF x = to_float(xd).requires_grad_(), w = to_float(wd), b = to_float(bd);
    const k::ConvSpec s = d::conv_spec(x, w, b, 1, c.padding, 1, 1, d::ConvPath::Auto);
    REQUIRE(k::winograd_forward_ok(s) == oc.expect);
    TF y = gatedrccb::conv2d(x, w, b, 1, c.padding);
    // Which kernel ran: bitwise the Winograd kernel, or bitwise the implicit GEMM.
    TF yk = TF::empty(y.shape());
    if (oc.expect)
      k::conv_forward_winograd_avx512(s, x.data(), w.data(), b.defined() ? b.data() : nullptr, yk.data());
    else
      k::conv_forward_implicit_avx512(s, x.data(), w.data(), b.defined() ? b.data() : nullptr, yk.data());
    CHECK(y.to_vector() == yk.to_vector());
    const double grow = c.w[2] * c.w[3] == 5 ? 4.0 : 1.0;
    check_close(y.to_vector(), naive_conv(xd, wd, bd, Opt{1, c.padding, 1, 1}).to_vector(), 1e-5 * grow);
    // Input gradient: a stride-1 conv of gY with the flipped kernel (padding k-1-p), Winograd again where it
    // applies (C and C_out >= 32 both ways here).
    const TD gyd = gradcheck::uniform(y.shape(), seed++);
    y.backward(to_float(gyd));
    TD xr = xd.detach().requires_grad_();
    gatedrccb::conv2d(xr, wd, TD(), 1, c.padding).backward(gyd);
    check_close(x.grad().to_vector(), xr.grad().to_vector(), 1e-5 * grow);
  }
}

TEST_CASE("conv2d Winograd: the knob switches to the direct kernel, which agrees to rounding") {
  TF x = to_float(gradcheck::uniform({1, 32, 12, 64}, 31)), w = to_float(gradcheck::uniform({32, 32, 3, 3}, 32));
  TF b = to_float(gradcheck::uniform({32}, 33));
  REQUIRE(k::winograd_forward_ok(d::conv_spec(x, w, b, 1, 1, 1, 1, d::ConvPath::Auto)));
  const TF yw = gatedrccb::conv2d(x, w, b, 1, 1);
  k::conv_winograd_enabled() = false;
  const TF yd = gatedrccb::conv2d(x, w, b, 1, 1);
  k::conv_winograd_enabled() = true;
  const auto a = yw.to_vector(), e = yd.to_vector();
  bool differ = false;
  for (size_t i = 0; i < a.size(); ++i) {
    REQUIRE_CLOSE_ABS(a[i], e[i], 1e-5, 1e-5);
    differ = differ || a[i] != e[i];
  }
  CHECK(differ);  // two different summation orders: the knob really changed the kernel
}

TEST_CASE("conv2d Winograd: bitwise identical for 1 and 2 threads over several blocks") {
  for (const Int2 k : {Int2(3, 3), Int2(5, 1), Int2(1, 5)}) {
    CAPTURE(k.h);
    CAPTURE(k.w);
    const gatedrccb::Shape xs{2, 32, 40, 64}, ws{48, 32, k.h, k.w};
    const Int2 pad((k.h - 1) / 2, (k.w - 1) / 2);
    TF x0 = to_float(gradcheck::uniform(xs, 41)), w0 = to_float(gradcheck::uniform(ws, 42));
    TF b0 = to_float(gradcheck::uniform({48}, 43));
    const k::ConvSpec s = d::conv_spec(x0, w0, b0, 1, pad, 1, 1, d::ConvPath::Auto);
    REQUIRE(k::winograd_forward_ok(s));
    REQUIRE(k::winograd_grid(s.g).blocks >= 2);
    std::vector<float> res[2][2];
    const int before = gatedrccb::get_num_threads();
    for (int t = 0; t < 2; ++t) {
      gatedrccb::set_num_threads(t + 1);
      TF x = x0.detach().requires_grad_();
      TF y = gatedrccb::conv2d(x, w0, b0, 1, pad);
      y.backward(to_float(gradcheck::uniform(y.shape(), 44)));
      res[t][0] = y.to_vector(), res[t][1] = x.grad().to_vector();
    }
    gatedrccb::set_num_threads(before);
    CHECK(res[0][0] == res[1][0]);
    CHECK(res[0][1] == res[1][1]);
  }
}

TEST_CASE("conv2d Winograd: the weight gradient agrees with the definition, and the op runs it where it applies") {
  // The kernel directly on ragged grids (odd sizes, paddings 0-2 and rectangular, a batch summed over, channel
  // counts off the 16-lane vectors, several blocks); then through the op where the dispatch takes it.
  const std::vector<WinoCase> cs = {
      {"5x7, one short group", {1, 16, 5, 7}, {16, 16, 3, 3}, false, {1, 1}},
      {"9x37, batch 2, C_out 21", {2, 33, 9, 37}, {21, 33, 3, 3}, false, {1, 1}},
      {"pad 0, 19 tiles per row", {1, 34, 12, 40}, {18, 34, 3, 3}, false, {0, 0}},
      {"pad 2", {1, 20, 6, 33}, {40, 20, 3, 3}, false, {2, 2}},
      {"pad (1, 0), one output column", {1, 16, 9, 3}, {17, 16, 3, 3}, false, {1, 0}},
      {"several blocks, C 300", {1, 300, 30, 100}, {16, 300, 3, 3}, false, {1, 1}},
  };
  uint64_t seed = 3100;
  for (const auto& c : cs) {
    const std::string case_name = c.name;
    CAPTURE(case_name);
    const Opt o{1, c.padding, 1, 1};
    TD xd = gradcheck::uniform(c.x, seed++), wd = gradcheck::uniform(c.w, seed++);
    const TD gyd = gradcheck::uniform(naive_conv(xd, wd, TD(), o).shape(), seed++);
    const auto ref = naive_weight_grad(xd, gyd, c.w, o);
    TF x = to_float(xd), w = to_float(wd), gy = to_float(gyd);
    const k::ConvSpec s = d::conv_spec(x, w, TF(), 1, c.padding, 1, 1, d::ConvPath::Auto);
    REQUIRE(k::WinogradF2x2K3x3::applies(s.g));
    TF gw = TF::empty(w.shape());
    k::conv_backward_weight_winograd_avx512(s, gy.data(), x.data(), gw.data());
    // Each weight sums N·Ho·Wo products: the tolerance grows with the square root of that.
    const double grow = std::max(1.0, std::sqrt(double(gyd.numel() / c.w[0]) / 256.0));
    check_close(gw.to_vector(), ref, 1e-5 * grow);
  }
  // Through the op: taken with >= 96 channels each way (bitwise the kernel), not with fewer.
  for (const int64_t ch : {96, 64}) {
    CAPTURE(ch);
    const gatedrccb::Shape xs{2, ch, 14, 64}, ws{ch + 8, ch, 3, 3};
    TD xd = gradcheck::uniform(xs, seed++), wd = gradcheck::uniform(ws, seed++);
    TF x = to_float(xd), w = to_float(wd).requires_grad_();
    const k::ConvSpec s = d::conv_spec(x, w, TF(), 1, 1, 1, 1, d::ConvPath::Auto);
    REQUIRE(k::winograd_weight_ok(s) == (ch == 96));
    TF y = gatedrccb::conv2d(x, w, TF(), 1, 1);
    const TD gyd = gradcheck::uniform(y.shape(), seed++);
    y.backward(to_float(gyd));
    TF gk = TF::empty(w.shape());
    TF gy = to_float(gyd);
    if (ch == 96)
      k::conv_backward_weight_winograd_avx512(s, gy.data(), x.data(), gk.data());
    else
      k::conv_backward_weight_outer_avx512(s, gy.data(), x.data(), gk.data());
    CHECK(w.grad().to_vector() == gk.to_vector());
    const double grow = std::sqrt(double(gyd.numel() / ws[0]) / 256.0);
    check_close(w.grad().to_vector(), naive_weight_grad(xd, gyd, ws, Opt{1, 1, 1, 1}), 1e-5 * grow);
  }
}

TEST_CASE("conv2d Winograd: the weight gradient is bitwise identical for 1 and 2 threads, two images") {
  const gatedrccb::Shape xs{2, 100, 30, 64}, ws{112, 100, 3, 3};
  TF x = to_float(gradcheck::uniform(xs, 51)), w0 = to_float(gradcheck::uniform(ws, 52));
  const k::ConvSpec s = d::conv_spec(x, w0, TF(), 1, 1, 1, 1, d::ConvPath::Auto);
  REQUIRE(k::winograd_weight_ok(s));
  const TF gy = to_float(gradcheck::uniform({2, 112, 30, 64}, 53));
  std::vector<float> res[2];
  const int before = gatedrccb::get_num_threads();
  for (int t = 0; t < 2; ++t) {
    gatedrccb::set_num_threads(t + 1);
    TF w = w0.detach().requires_grad_();
    gatedrccb::conv2d(x, w, TF(), 1, 1).backward(gy);
    res[t] = w.grad().to_vector();
  }
  gatedrccb::set_num_threads(before);
  CHECK(res[0] == res[1]);
}

#else
TEST_CASE("conv2d Winograd: not compiled in (no AVX-512)") { MESSAGE("the Winograd kernels need AVX-512; skipped"); }
#endif
