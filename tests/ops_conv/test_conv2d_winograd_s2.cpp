// conv2d's 3×3 stride-2 Winograd paths (kernels/winograd_s2.hpp; AVX-512 builds): the forward and the input
// gradient kernels against the definitions in double over ragged tile grids (odd sizes, rows of fewer than one
// group, every padding parity both ways, one output row or column, channel counts off the 8-row panels, batches,
// several blocks); that the op runs them where the dispatch says so (bitwise the kernel) and the direct paths
// elsewhere and with the knob off (bitwise those); bitwise equal results for 1 and 2 threads.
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

namespace d = gatedrccb::detail;
namespace k = gatedrccb::kernels;

// fp32 against double: every output sums C·9 products (its transforms only add); the tolerance grows with √C.
double grow(int64_t c) { return std::max(1.0, std::sqrt(double(c) / 32.0)); }

}  // namespace

TEST_CASE("conv2d Winograd stride 2: the forward kernel agrees with the definition on ragged tile grids") {
  // Groups of 16 tiles = 32 output columns, patches of 65 input columns (the 65th from one more masked load).
  const std::vector<WinoCase> cs = {
      {"5x7 input, one short group", {1, 16, 5, 7}, {16, 16, 3, 3}, true, {1, 1}},
      {"19x67, batch 2, C_out 21", {2, 33, 19, 67}, {21, 33, 3, 3}, true, {1, 1}},
      {"pad 0, 64 columns (a group's last patch column past the row)", {1, 34, 12, 64}, {18, 34, 3, 3}, false, {0, 0}},
      {"pad 0, 65 columns (the 65th read)", {1, 32, 9, 65}, {16, 32, 3, 3}, true, {0, 0}},
      {"pad 2", {1, 32, 6, 33}, {16, 32, 3, 3}, true, {2, 2}},
      {"pad (1, 0)", {1, 16, 7, 35}, {17, 16, 3, 3}, true, {1, 0}},
      {"pad (0, 2)", {1, 18, 8, 20}, {16, 18, 3, 3}, false, {0, 2}},
      {"one output row", {1, 32, 3, 70}, {16, 32, 3, 3}, true, {0, 1}},
      {"one output column", {1, 16, 9, 2}, {16, 16, 3, 3}, true, {1, 1}},
      {"few channels", {1, 3, 6, 20}, {5, 3, 3, 3}, true, {1, 1}},
      {"several blocks and channel chunks", {1, 32, 40, 140}, {40, 32, 3, 3}, true, {1, 1}},
      {"C 300", {1, 300, 6, 18}, {16, 300, 3, 3}, true, {1, 1}},
  };
  uint64_t seed = 5100;
  for (const auto& c : cs) {
    const std::string case_name = c.name;
    CAPTURE(case_name);
    TD xd = gradcheck::uniform(c.x, seed++), wd = gradcheck::uniform(c.w, seed++);
    TD bd = c.bias ? gradcheck::uniform({c.w[0]}, seed++) : TD();
    const TD ref = naive_conv(xd, wd, bd, Opt{2, c.padding, 1, 1});
    TF x = to_float(xd), w = to_float(wd), b = to_float(bd);
    const k::ConvSpec s = d::conv_spec(x, w, b, 2, c.padding, 1, 1, d::ConvPath::Auto);
    REQUIRE(k::WinogradS2K3x3::applies(s.g));
    REQUIRE(k::winograd_kernel_applies(s));
    TF y = TF::empty(ref.shape());
    k::conv_forward_winograd_avx512(s, x.data(), w.data(), b.defined() ? b.data() : nullptr, y.data());
    check_close(y.to_vector(), ref.to_vector(), 1e-5 * grow(c.w[1]));
  }
}

TEST_CASE("conv2d Winograd stride 2: the input-gradient kernel agrees with the definition, every padding parity") {
  // gX tiles of 4×4, groups of 16 tiles = 64 gX columns; the tile's phase is the padding's parity, per axis.
  const std::vector<WinoCase> cs = {
      {"16x64, pad 1", {1, 32, 16, 64}, {40, 32, 3, 3}, false, {1, 1}},
      {"pad 0", {1, 32, 17, 70}, {24, 32, 3, 3}, false, {0, 0}},
      {"pad 2", {1, 16, 9, 37}, {16, 16, 3, 3}, false, {2, 2}},
      {"pad 3", {1, 16, 11, 21}, {16, 16, 3, 3}, false, {3, 3}},
      {"pad (1, 0), batch 2", {2, 21, 13, 67}, {33, 21, 3, 3}, false, {1, 0}},
      {"pad (0, 1)", {1, 17, 10, 66}, {16, 17, 3, 3}, false, {0, 1}},
      {"pad (2, 1)", {1, 16, 6, 130}, {20, 16, 3, 3}, false, {2, 1}},
      {"one gY row and column", {1, 16, 3, 3}, {16, 16, 3, 3}, false, {0, 0}},
      {"width 1, pad 1", {1, 16, 7, 1}, {16, 16, 3, 3}, false, {1, 1}},
      {"several blocks, C_out 300", {1, 40, 44, 96}, {300, 40, 3, 3}, false, {1, 1}},
  };
  uint64_t seed = 6100;
  for (const auto& c : cs) {
    const std::string case_name = c.name;
    CAPTURE(case_name);
    const Opt o{2, c.padding, 1, 1};
    TD xd = gradcheck::uniform(c.x, seed++), wd = gradcheck::uniform(c.w, seed++);
    const TD gyd = gradcheck::uniform(naive_conv(xd, wd, TD(), o).shape(), seed++);
    TF x = to_float(xd), w = to_float(wd), gy = to_float(gyd);
    const k::ConvSpec s = d::conv_spec(x, w, TF(), 2, c.padding, 1, 1, d::ConvPath::Auto);
    TF gx = TF::empty(x.shape());
    k::conv_backward_input_winograd_avx512(s, gy.data(), w.data(), gx.data());
    check_close(gx.to_vector(), naive_input_grad(gyd, wd, c.x, o), 1e-5 * grow(c.w[0]));
  }
}

TEST_CASE("conv2d Winograd stride 2: the op runs it where the dispatch says so, forward and input gradient") {
  struct OpCase {
    WinoCase c;
    bool fwd, bin;
  };
  const std::vector<OpCase> cs = {
      {{"64->96 at 64x64", {1, 64, 64, 64}, {96, 64, 3, 3}, true, {1, 1}}, true, true},
      {{"32->40 pad 0, batch 2", {2, 32, 48, 128}, {40, 32, 3, 3}, false, {0, 0}}, true, true},
      // Padding 0, 66 columns: output rows of 32 (whole groups), gX rows of 66 computed as 128: the forward only.
      {{"32->32 pad 0 at 66x66", {1, 32, 66, 66}, {32, 32, 3, 3}, true, {0, 0}}, true, false},
      // A 16×32 output (fewer than 1024 per plane): the input gradient only.
      {{"32->32 at 32x64", {1, 32, 32, 64}, {32, 32, 3, 3}, true, {1, 1}}, false, true},
      // Padding 2, 64 columns: gX rows of 64, output rows of 33 computed as 64: the input gradient only.
      {{"32->32 pad 2 at 16x64", {1, 32, 16, 64}, {32, 32, 3, 3}, true, {2, 2}}, false, true},
      // Too few channels: neither.
      {{"16->32", {1, 16, 32, 64}, {32, 16, 3, 3}, true, {1, 1}}, false, false},
      {{"32->16", {1, 32, 32, 64}, {16, 32, 3, 3}, true, {1, 1}}, false, false},
  };
  uint64_t seed = 7100;
  for (const auto& oc : cs) {
    const WinoCase& c = oc.c;
    const std::string case_name = c.name;
    CAPTURE(case_name);
    TD xd = gradcheck::uniform(c.x, seed++), wd = gradcheck::uniform(c.w, seed++);
    TD bd = c.bias ? gradcheck::uniform({c.w[0]}, seed++) : TD();
    TF w = to_float(wd), b = to_float(bd);
    const float* bp = b.defined() ? b.data() : nullptr;
    const k::ConvSpec s = d::conv_spec(to_float(xd), w, b, 2, c.padding, 1, 1, d::ConvPath::Auto);
    REQUIRE(k::winograd_forward_ok(s) == oc.fwd);
    REQUIRE(k::winograd_backward_input_ok(s) == oc.bin);
    const TD gyd = gradcheck::uniform(naive_conv(xd, wd, bd, Opt{2, c.padding, 1, 1}).shape(), seed++);
    const TF gy = to_float(gyd);
    for (const bool on : {true, false}) {
      CAPTURE(on);
      k::conv_winograd_enabled() = on;
      TF x = to_float(xd).requires_grad_();
      TF y = gatedrccb::conv2d(x, w, b, 2, c.padding);
      y.backward(gy);
      k::conv_winograd_enabled() = true;
      // Which kernels ran: bitwise the Winograd kernels, or bitwise the implicit GEMM and the strided gradient.
      TF yk = TF::empty(y.shape()), gk = TF::empty(x.shape());
      if (on && oc.fwd)
        k::conv_forward_winograd_avx512(s, x.data(), w.data(), bp, yk.data());
      else
        k::conv_forward_implicit_avx512(s, x.data(), w.data(), bp, yk.data());
      if (on && oc.bin)
        k::conv_backward_input_winograd_avx512(s, gy.data(), w.data(), gk.data());
      else if (s.Cg >= 32)
        REQUIRE(k::conv_backward_input_phased_avx512(s, gy.data(), w.data(), gk.data()));
      else  // (fewer than 32 input channels: W_gᵀ · gY and col2im)
        k::conv_backward_input_avx512(s, gy.data(), w.data(), gk.data());
      CHECK(y.to_vector() == yk.to_vector());
      CHECK(x.grad().to_vector() == gk.to_vector());
      check_close(y.to_vector(), naive_conv(xd, wd, bd, Opt{2, c.padding, 1, 1}).to_vector(), 1e-5 * grow(c.w[1]));
      check_close(x.grad().to_vector(), naive_input_grad(gyd, wd, c.x, Opt{2, c.padding, 1, 1}), 1e-5 * grow(c.w[0]));
    }
  }
}

TEST_CASE("conv2d Winograd stride 2: bitwise identical for 1 and 2 threads over several blocks") {
  const gatedrccb::Shape xs{2, 32, 80, 128}, ws{48, 32, 3, 3};
  TF x0 = to_float(gradcheck::uniform(xs, 81)), w = to_float(gradcheck::uniform(ws, 82));
  TF b = to_float(gradcheck::uniform({48}, 83));
  const k::ConvSpec s = d::conv_spec(x0, w, b, 2, 1, 1, 1, d::ConvPath::Auto);
  REQUIRE(k::winograd_forward_ok(s));
  REQUIRE(k::winograd_backward_input_ok(s));
  REQUIRE(k::winograd_grid(s.g).blocks >= 2);
  const TF gy = to_float(gradcheck::uniform({2, 48, 40, 64}, 84));
  std::vector<float> res[2][2];
  const int before = gatedrccb::get_num_threads();
  for (int t = 0; t < 2; ++t) {
    gatedrccb::set_num_threads(t + 1);
    TF x = x0.detach().requires_grad_();
    TF y = gatedrccb::conv2d(x, w, b, 2, 1);
    y.backward(gy);
    res[t][0] = y.to_vector(), res[t][1] = x.grad().to_vector();
  }
  gatedrccb::set_num_threads(before);
  CHECK(res[0][0] == res[1][0]);
  CHECK(res[0][1] == res[1][1]);
}

#else
TEST_CASE("conv2d Winograd stride 2: not compiled in (no AVX-512)") {
  MESSAGE("the Winograd kernels need AVX-512; skipped");
}
#endif
