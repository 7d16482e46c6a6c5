// conv2d: hand-computed forward cases, a naive 7-loop reference across options, gradients in double for every
// option (stride, padding, dilation, groups incl. depthwise, rectangular kernels, bias or not, sizes 1), the
// pointwise and depthwise fast paths against the general im2col path, errors, and thread-count determinism.
// GCC 12 at -O1/-O2 with AVX-512 flags Eigen's float GEMM (its _mm512_undefined_ps idiom, inlined from
// avx512fintrin.h into Eigen's ptranspose) as "used uninitialized": a false positive inside system headers, which
// this file instantiates through conv2d's portable float path.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wuninitialized"
#endif
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <string>

#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/conv2d.hpp>

#include "conv_reference.hpp"
#include "gradcheck.hpp"

using gatedrccb::Int2;
using gatedrccb::Tensor;
using TD = Tensor<double>;
using TF = Tensor<float>;

namespace {

struct ConvCase {
  const char* name;
  gatedrccb::Shape x, w;
  bool bias;
  Opt o;
};

// Small shapes covering every option; names say what each exercises.
std::vector<ConvCase> cases() {
  return {
      {"3x3 plain", {1, 2, 5, 6}, {3, 2, 3, 3}, true, {}},
      {"3x3 pad 1 no bias", {2, 2, 4, 5}, {3, 2, 3, 3}, false, {1, 1, 1, 1}},
      {"stride 2 pad 1", {1, 3, 7, 6}, {2, 3, 3, 3}, true, {2, 1, 1, 1}},
      {"stride (2,1) pad (0,2)", {1, 2, 6, 5}, {2, 2, 3, 3}, true, {{2, 1}, {0, 2}, 1, 1}},
      {"dilation 2 pad 2", {1, 2, 6, 7}, {2, 2, 3, 3}, true, {1, 2, 2, 1}},
      {"dilation (1,2) stride (1,2)", {1, 1, 5, 9}, {2, 1, 2, 3}, false, {{1, 2}, {1, 1}, {1, 2}, 1}},
      {"groups 2", {1, 4, 5, 5}, {6, 2, 3, 3}, true, {1, 1, 1, 2}},
      {"depthwise 3x3", {2, 3, 5, 6}, {3, 1, 3, 3}, true, {1, 1, 1, 3}},
      {"depthwise stride 2 dilation 2", {1, 3, 7, 8}, {3, 1, 3, 3}, false, {2, 2, 2, 3}},
      {"depthwise multiplier 2", {1, 2, 5, 5}, {4, 1, 3, 3}, true, {1, 1, 1, 2}},
      {"1x5 pad (0,2)", {1, 3, 3, 7}, {2, 3, 1, 5}, true, {1, {0, 2}, 1, 1}},
      {"5x1 pad (2,0)", {1, 3, 7, 3}, {2, 3, 5, 1}, true, {1, {2, 0}, 1, 1}},
      {"7x7 stride 2 pad 3 (stem)", {1, 2, 9, 10}, {2, 2, 7, 7}, true, {2, 3, 1, 1}},
      {"1x1 pointwise", {2, 3, 3, 4}, {5, 3, 1, 1}, true, {}},
      {"1x1 pointwise groups 3", {1, 6, 3, 3}, {3, 2, 1, 1}, false, {1, 0, 1, 3}},
      {"1x1 stride 2", {1, 3, 5, 5}, {2, 3, 1, 1}, true, {2, 0, 1, 1}},
      {"1x1 pad 1", {1, 2, 3, 3}, {2, 2, 1, 1}, true, {1, 1, 1, 1}},
      {"size-1 input, kernel 1", {1, 1, 1, 1}, {1, 1, 1, 1}, true, {}},
      {"size-1 input, 3x3 pad 1", {1, 2, 1, 1}, {2, 2, 3, 3}, true, {1, 1, 1, 1}},
      {"kernel = input", {1, 2, 3, 4}, {3, 2, 3, 4}, true, {}},
  };
}

}  // namespace

TEST_CASE("conv2d: 3x3 box filter on a known image") {
  // 1 2 3 / 4 5 6 / 7 8 9 with a 3×3 box of ones, padding 1: each output is the sum of its in-image neighbours.
  TF x = TF::from_vector({1, 1, 3, 3}, {1, 2, 3, 4, 5, 6, 7, 8, 9});
  TF w = TF::ones({1, 1, 3, 3});
  TF y = gatedrccb::conv2d(x, w, {}, 1, 1);
  CHECK(y.shape() == gatedrccb::Shape{1, 1, 3, 3});
  CHECK(y.to_vector() == std::vector<float>{12, 21, 16, 27, 45, 33, 24, 39, 28});
  // Stride 2 keeps the corners; a bias of 0.5 adds to each.
  TF b = TF::from_vector({1}, {0.5f});
  TF y2 = gatedrccb::conv2d(x, w, b, 2, 1);
  CHECK(y2.shape() == gatedrccb::Shape{1, 1, 2, 2});
  CHECK(y2.to_vector() == std::vector<float>{12.5f, 16.5f, 24.5f, 28.5f});
  // No padding: the single full window.
  CHECK(gatedrccb::conv2d(x, w).to_vector() == std::vector<float>{45});
  // 1×3 horizontal difference [-1 0 1], padding (0,1): right minus left neighbour.
  TF d = TF::from_vector({1, 1, 1, 3}, {-1, 0, 1});
  CHECK(gatedrccb::conv2d(x, d, {}, 1, Int2(0, 1)).to_vector() == std::vector<float>{2, 2, -2, 5, 2, -5, 8, 2, -8});
}

TEST_CASE("conv2d: forward matches the naive definition for every option") {
  uint64_t seed = 1;
  for (const auto& c : cases()) {
    const std::string case_name = c.name;
    CAPTURE(case_name);
    TD x = gradcheck::uniform(c.x, seed++), w = gradcheck::uniform(c.w, seed++);
    TD b = c.bias ? gradcheck::uniform({c.w[0]}, seed++) : TD();
    TD ref = naive_conv(x, w, b, c.o);
    for (auto path : {gatedrccb::detail::ConvPath::Auto, gatedrccb::detail::ConvPath::General}) {
      TD y = gatedrccb::detail::conv2d_impl(x, w, b, c.o.stride, c.o.padding, c.o.dilation, c.o.groups, path);
      REQUIRE(y.shape() == ref.shape());
      auto yv = y.to_vector(), rv = ref.to_vector();
      REQUIRE_ALL_CLOSE(yv, rv, 1e-12, 1e-12);
    }
  }
}

TEST_CASE("conv2d: gradients for input, weight and bias across options") {
  std::vector<gradcheck::Case> cs;
  uint64_t seed = 100;
  for (const auto& c : cases()) {
    Opt o = c.o;
    TD x = gradcheck::uniform(c.x, seed++), w = gradcheck::uniform(c.w, seed++);
    TD b = c.bias ? gradcheck::uniform({c.w[0]}, seed++) : TD();
    cs.push_back({c.name,
                  [o](const std::vector<TD>& v) {
                    return gatedrccb::conv2d(v[0], v[1], v[2], o.stride, o.padding, o.dilation, o.groups);
                  },
                  {x, w, b}});
  }
  gradcheck::check_all(cs);
}

TEST_CASE("conv2d: only the input, or only the weight, requires grad") {
  TD x = gradcheck::uniform({1, 2, 4, 4}, 7), w = gradcheck::uniform({2, 2, 3, 3}, 8);
  gradcheck::check_all({{"input only", [](const std::vector<TD>& v) { return gatedrccb::conv2d(v[0], v[1], {}, 1, 1); },
                         {x, w}, {true, false}},
                        {"weight only", [](const std::vector<TD>& v) { return gatedrccb::conv2d(v[0], v[1], {}, 2, 1); },
                         {x, w}, {false, true}}});
}

TEST_CASE("conv2d: pointwise and depthwise fast paths agree with the general path, forward and backward") {
  using gatedrccb::detail::ConvPath;
  struct FP {
    const char* name;
    gatedrccb::Shape x, w;
    Opt o;
  };
  // Sizes big enough for several tiles and several weight-gradient blocks.
  const std::vector<FP> fps = {{"pointwise 36->64", {2, 36, 20, 33}, {64, 36, 1, 1}, {}},
                               {"pointwise groups 2", {1, 8, 17, 40}, {6, 4, 1, 1}, {1, 0, 1, 2}},
                               {"depthwise 3x3", {2, 16, 19, 37}, {16, 1, 3, 3}, {1, 1, 1, 16}},
                               {"depthwise 3x3 stride 2", {1, 8, 19, 37}, {8, 1, 3, 3}, {2, 1, 1, 8}},
                               {"depthwise 5x5 x2 multiplier", {1, 4, 12, 13}, {8, 1, 5, 5}, {1, 2, 1, 4}},
                               // fp32 AVX-512 depthwise: 64-column chunks plus ragged 16-column tails, padding 0
                               // and 2, rectangular kernels, width below one vector
                               {"depthwise 3x3 wide", {2, 3, 9, 150}, {3, 1, 3, 3}, {1, 1, 1, 3}},
                               {"depthwise 3x3 no padding", {1, 4, 8, 70}, {4, 1, 3, 3}, {1, 0, 1, 4}},
                               {"depthwise 3x3 pad 2 x3 multiplier", {1, 2, 7, 20}, {6, 1, 3, 3}, {1, 2, 1, 2}},
                               {"depthwise 1x7 pad (0,3)", {1, 3, 5, 67}, {3, 1, 1, 7}, {1, {0, 3}, 1, 3}},
                               {"depthwise 5x1 narrow", {1, 3, 9, 5}, {3, 1, 5, 1}, {1, {2, 0}, 1, 3}}};
  for (const auto& f : fps) {
    const std::string case_name = f.name;
    CAPTURE(case_name);
    std::vector<TF> gx, gw, gb, ys;
    for (auto path : {ConvPath::Auto, ConvPath::General}) {
      auto xd = gradcheck::uniform(f.x, 1).to_vector();
      auto wd = gradcheck::uniform(f.w, 2).to_vector();
      auto bd = gradcheck::uniform({f.w[0]}, 3).to_vector();
      TF X = TF::from_vector(f.x, std::vector<float>(xd.begin(), xd.end())).requires_grad_();
      TF W = TF::from_vector(f.w, std::vector<float>(wd.begin(), wd.end())).requires_grad_();
      TF B = TF::from_vector({f.w[0]}, std::vector<float>(bd.begin(), bd.end())).requires_grad_();
      TF y = gatedrccb::detail::conv2d_impl(X, W, B, f.o.stride, f.o.padding, f.o.dilation, f.o.groups, path);
      auto cd = gradcheck::uniform(y.shape(), 4).to_vector();
      y.backward(TF::from_vector(y.shape(), std::vector<float>(cd.begin(), cd.end())));
      ys.push_back(y.detach());
      gx.push_back(X.grad());
      gw.push_back(W.grad());
      gb.push_back(B.grad());
    }
    auto close = [](const TF& a, const TF& b, double tol) {
      auto av = a.to_vector(), bv = b.to_vector();
      REQUIRE(av.size() == bv.size());
      double worst = 0;
      for (size_t i = 0; i < av.size(); ++i) worst = std::max(worst, double(std::abs(av[i] - bv[i])) / (1 + std::abs(bv[i])));
      CHECK(worst < tol);
    };
    close(ys[0], ys[1], 1e-5);
    close(gx[0], gx[1], 1e-5);
    close(gw[0], gw[1], 1e-4);
    close(gb[0], gb[1], 1e-4);
  }
}

TEST_CASE("conv2d: results are bitwise identical for 1 and 2 threads") {
  const int saved = gatedrccb::get_num_threads();
  struct S {
    gatedrccb::Shape x, w;
    Opt o;
  };
  const std::vector<S> ss = {{{2, 8, 30, 41}, {16, 8, 3, 3}, {1, 1, 1, 1}},
                             {{1, 16, 40, 70}, {32, 16, 1, 1}, {}},
                             {{2, 16, 21, 33}, {16, 1, 3, 3}, {1, 1, 1, 16}},
                             {{1, 3, 64, 80}, {8, 3, 7, 7}, {2, 3, 1, 1}}};
  for (const auto& s : ss) {
    std::vector<std::vector<float>> res[2];
    for (int nt : {1, 2}) {
      gatedrccb::set_num_threads(nt);
      gatedrccb::Generator g(9);
      TF x = TF::randn(s.x, g).requires_grad_(), w = TF::randn(s.w, g).requires_grad_();
      TF b = TF::randn({s.w[0]}, g).requires_grad_();
      TF y = gatedrccb::conv2d(x, w, b, s.o.stride, s.o.padding, s.o.dilation, s.o.groups);
      y.backward(TF::randn(y.shape(), g));
      res[nt - 1] = {y.to_vector(), x.grad().to_vector(), w.grad().to_vector(), b.grad().to_vector()};
    }
    for (size_t k = 0; k < 4; ++k) CHECK(res[0][k] == res[1][k]);
  }
  gatedrccb::set_num_threads(saved);
}

TEST_CASE("conv2d: bad arguments throw with the op name and shapes") {
  TF x = TF::zeros({1, 3, 32, 32});
  CHECK_GR_ERROR(gatedrccb::conv2d(x, TF::zeros({8, 4, 3, 3})), "conv2d:", "input [1,3,32,32] has 3 channels",
                 "weight [8,4,3,3] expects 4 (groups=1)");
  CHECK_GR_ERROR(gatedrccb::conv2d(x, TF::zeros({8, 1, 3, 3}), {}, 1, 0, 1, 2), "conv2d:", "[8,1,3,3]", "expects 2",
                 "groups=2");
  CHECK_GR_ERROR(gatedrccb::conv2d(x, TF::zeros({7, 1, 3, 3}), {}, 1, 0, 1, 3), "conv2d:", "[7,1,3,3]",
                 "not divisible by groups=3");
  CHECK_GR_ERROR(gatedrccb::conv2d(TF::zeros({3, 32, 32}), TF::zeros({8, 3, 3, 3})), "conv2d:", "[3,32,32]", "4-d");
  CHECK_GR_ERROR(gatedrccb::conv2d(x, TF::zeros({8, 3, 3})), "conv2d:", "[8,3,3]");
  CHECK_GR_ERROR(gatedrccb::conv2d(x, TF::zeros({8, 3, 3, 3}), TF::zeros({7})), "conv2d:", "bias [7]", "[8]");
  CHECK_GR_ERROR(gatedrccb::conv2d(x, TF::zeros({8, 3, 3, 3}), {}, 0), "conv2d:", "stride", "[1,3,32,32]");
  CHECK_GR_ERROR(gatedrccb::conv2d(x, TF::zeros({8, 3, 3, 3}), {}, 1, -1), "conv2d:", "padding");
  CHECK_GR_ERROR(gatedrccb::conv2d(x, TF::zeros({8, 3, 3, 3}), {}, 1, 0, 0), "conv2d:", "dilation");
  CHECK_GR_ERROR(gatedrccb::conv2d(x, TF::zeros({8, 3, 3, 3}), {}, 1, 0, 1, 0), "conv2d:", "groups");
  CHECK_GR_ERROR(gatedrccb::conv2d(TF::zeros({1, 3, 2, 2}), TF::zeros({8, 3, 3, 3})), "conv2d:", "[1,3,2,2]",
                 "smaller than the dilated kernel");
}

TEST_CASE("conv2d: the fp32 SIMD kernels agree with the portable path and the definition") {
  // Where the AVX-512 kernels are compiled in, float conv2d runs them; the knob switches back to the Eigen path.
  // Shapes with ragged row panels (C_out not a multiple of 8), ragged column panels, several K chunks (K > 256).
  std::vector<ConvCase> cs = cases();
  cs.push_back({"K > 256, ragged", {2, 30, 9, 37}, {13, 30, 3, 3}, true, {1, 1, 1, 1}});
  cs.push_back({"K > 256, groups 2", {1, 64, 7, 40}, {18, 32, 3, 3}, true, {1, 1, 1, 2}});
  cs.push_back({"pointwise wide", {1, 40, 5, 70}, {20, 40, 1, 1}, true, {}});
  // Output rows of >= 16 columns: the forward's vectorised panel im2col (runs wrapping to the next output row,
  // borders as lane masks, dilation, row stride 2, rectangular kernels, a row of exactly 16).
  // Stride 1 with padded rows of >= 16 runs the implicit GEMM (B read from a zero-padded input copy), in K chunks
  // of 512·kw taps: three chunks for 3×3 with K = 4140, two for 5×1 with K = 550.
  cs.push_back({"implicit GEMM 3x3 K = 4140", {1, 460, 4, 18}, {9, 460, 3, 3}, true, {1, 1, 1, 1}});
  // Several weight-gradient tiles per image (one partial sum per block), two such images.
  cs.push_back({"implicit weight gradient, 8 tiles per image", {2, 2, 100, 100}, {3, 2, 3, 3}, true, {1, 1, 1, 1}});
  cs.push_back({"implicit GEMM 5x1 K = 550", {1, 110, 6, 17}, {4, 110, 5, 1}, true, {1, {2, 0}, 1, 1}});
  // Strided: the implicit GEMM over the phase (space-to-depth) copy of the padded input.
  cs.push_back({"implicit GEMM stride 2 dilation 2, odd width", {1, 3, 13, 41}, {4, 3, 3, 3}, true, {2, 2, 2, 1}});
  cs.push_back({"implicit GEMM 5x5 stride 3 pad 1", {1, 2, 10, 53}, {5, 2, 5, 5}, true, {3, 1, 1, 1}});
  cs.push_back({"implicit GEMM stride (1,2) pad (0,3) 7x7", {1, 2, 9, 40}, {3, 2, 7, 7}, false, {{1, 2}, {0, 3}, 1, 1}});
  cs.push_back({"implicit GEMM 7x7 stride 2 pad 3 (stem)", {1, 3, 21, 45}, {10, 3, 7, 7}, true, {2, 3, 1, 1}});
  // Input gradients as forward convolutions (>= 32 input channels per group): stride 1 with groups; strided by
  // output phases (dilation 1): even and odd sizes, kernel = stride, 4×4 stride 2 with groups.
  cs.push_back({"implicit input gradient groups 2", {1, 64, 6, 20}, {8, 32, 3, 3}, true, {1, 1, 1, 2}});
  cs.push_back({"phased input gradient 3x3 s2 even", {1, 32, 12, 34}, {5, 32, 3, 3}, true, {2, 1, 1, 1}});
  cs.push_back({"phased input gradient 3x3 s2 odd", {2, 32, 11, 35}, {3, 32, 3, 3}, false, {2, 1, 1, 1}});
  cs.push_back({"phased input gradient 2x2 s2 p0", {1, 32, 8, 40}, {4, 32, 2, 2}, true, {2, 0, 1, 1}});
  cs.push_back({"phased input gradient 4x4 s2 p1 groups 2", {1, 64, 9, 38}, {6, 32, 4, 4}, true, {2, 1, 1, 2}});
  // Pointwise input gradient in (image, group, channel chunk, tile) blocks written straight into gX: two tiles of
  // 2048 positions (one short), chunks of 64 + 1 channels, two groups, two images.
  cs.push_back({"pointwise input gradient, tiles x chunks", {2, 130, 40, 70}, {24, 65, 1, 1}, false, {1, 0, 1, 2}});
  // Column phases interleaved into whole gX rows: two at a time with vectors (stride 2 above), three by the
  // generic loop, one (row stride only).
  cs.push_back({"phased input gradient 3x3 s3 p1", {1, 32, 10, 50}, {4, 32, 3, 3}, true, {3, 1, 1, 1}});
  cs.push_back({"phased input gradient 3x3 s(2,1) p1", {1, 32, 9, 36}, {3, 32, 3, 3}, true, {{2, 1}, 1, 1, 1}});
  cs.push_back({"phased input gradient 3x3 s2, width 67", {1, 32, 5, 67}, {3, 32, 3, 3}, true, {2, 1, 1, 1}});
  cs.push_back({"implicit GEMM rows of 12, padded 16", {1, 3, 6, 12}, {4, 3, 5, 5}, true, {1, 2, 1, 1}});
  cs.push_back({"implicit GEMM rows of 11, padded 17", {1, 2, 6, 11}, {3, 2, 7, 7}, false, {1, 3, 1, 1}});
  cs.push_back({"panel im2col 3x3 width 37", {1, 5, 6, 37}, {9, 5, 3, 3}, true, {1, 1, 1, 1}});
  cs.push_back({"panel im2col dilation 2 pad 2", {1, 3, 9, 29}, {4, 3, 3, 3}, true, {1, 2, 2, 1}});
  cs.push_back({"panel im2col stride (2,1) pad (1,0)", {1, 3, 11, 24}, {5, 3, 3, 3}, false, {{2, 1}, {1, 0}, 1, 1}});
  cs.push_back({"panel im2col 1x5 width 16", {1, 6, 4, 16}, {3, 6, 1, 5}, true, {1, {0, 2}, 1, 1}});
  cs.push_back({"panel im2col 5x1 width 19", {1, 6, 8, 19}, {3, 6, 5, 1}, true, {1, {2, 0}, 1, 1}});
  cs.push_back({"panel im2col 7x7 pad 3", {1, 2, 9, 23}, {8, 2, 7, 7}, true, {1, 3, 1, 1}});
  cs.push_back({"depthwise 3x3 wide", {2, 5, 6, 133}, {5, 1, 3, 3}, true, {1, 1, 1, 5}});
  cs.push_back({"depthwise 3x3 x2 multiplier, width 70", {1, 3, 7, 70}, {6, 1, 3, 3}, false, {1, 1, 1, 3}});
  cs.push_back({"stem 3x3 3->32 stride 2", {1, 3, 18, 70}, {32, 3, 3, 3}, true, {2, 1, 1, 1}});
  uint64_t seed = 500;
  for (const auto& c : cs) {
    const std::string case_name = c.name;
    CAPTURE(case_name);
    TD xd = gradcheck::uniform(c.x, seed++), wd = gradcheck::uniform(c.w, seed++);
    TD bd = c.bias ? gradcheck::uniform({c.w[0]}, seed++) : TD();
    TD ref = naive_conv(xd, wd, bd, c.o);
    std::vector<std::vector<float>> res[2];
    for (int simd = 0; simd < 2; ++simd) {
      gatedrccb::kernels::conv_avx512_enabled() = simd == 1;
      TF x = to_float(xd).requires_grad_(), w = to_float(wd).requires_grad_();
      TF b = c.bias ? to_float(bd).requires_grad_() : TF();
      TF y = gatedrccb::conv2d(x, w, b, c.o.stride, c.o.padding, c.o.dilation, c.o.groups);
      y.backward(to_float(gradcheck::uniform(y.shape(), 77)));
      res[simd] = {y.to_vector(), x.grad().to_vector(), w.grad().to_vector()};
    }
    gatedrccb::kernels::conv_avx512_enabled() = true;
    auto rv = ref.to_vector();
    // fp32 rounding grows like the square root of the sum's length: the tolerance too, past K = 256. atol = rtol:
    // the outputs' O(1) scale (see check_close in conv_reference.hpp).
    const double K = double(c.w[1] * c.w[2] * c.w[3]), grow = std::max(1.0, std::sqrt(K / 256.0));
    for (int simd = 0; simd < 2; ++simd) REQUIRE_ALL_CLOSE(res[simd][0], rv, 1e-5 * grow, 1e-5 * grow);
    for (size_t k = 1; k < 3; ++k) {
      REQUIRE_ALL_CLOSE(res[1][k], res[0][k], 1e-4, 1e-4);
    }
  }
}

TEST_CASE("conv2d: weight gradient right after a larger batch (no stale partial sums)") {
  // The weight gradient keeps partial sums in a buffer reused across calls: the portable path one per block of
  // (image, tile) items (10 items make 5 blocks of 2: an earlier version still summed 8, three of them left over from
  // the previous call, a batch of 8 with the same weight shape); the AVX-512 path one per position part (16 here).
  // Widths 7 and 17: output rows below and above one vector.
  for (int simd = 1; simd >= 0; --simd)
    for (int64_t W : {7, 17}) {
    CAPTURE(simd);
    CAPTURE(W);
    gatedrccb::kernels::conv_avx512_enabled() = simd == 1;
    gatedrccb::Generator g(21);
    for (int64_t N : {8, 10}) {
      TF x = TF::randn({N, 5, 6, W}, g), w = TF::randn({4, 5, 3, 3}, g).requires_grad_();
      TF y = gatedrccb::conv2d(x, w, {}, 1, 1);
      TF gy = TF::randn(y.shape(), g);
      y.backward(gy);
      auto ref = naive_weight_grad(to_double(x), to_double(gy), {4, 5, 3, 3}, {1, 1, 1, 1});
      auto got = w.grad().to_vector();
      REQUIRE_ALL_CLOSE(got, ref, 1e-4, 1e-4);
    }
  }
  gatedrccb::kernels::conv_avx512_enabled() = true;
}

TEST_CASE("conv2d: the fp32 weight gradient's blockings agree with the definition, for 1 and 2 threads") {
  // The AVX-512 weight gradient splits C_out/groups into blocks of 1-4 vectors (zero lanes past C_out/groups), the
  // taps into chunks of 6, 8 or 12, the output rows into tiles, and when there are few (chunk, block) items the
  // tiles into position parts summed in order; pointwise convolutions with fewer input than output channels swap
  // the roles of x and gY. Each shape below takes a different combination; a small tile knob forces one output row
  // per tile (many tiles, several parts).
  struct S {
    const char* name;
    gatedrccb::Shape x, w;
    Opt o;
  };
  const std::vector<S> ss = {
      {"C_out 96: two blocks of 3 vectors, 36 taps in chunks of 8", {1, 4, 9, 20}, {96, 4, 3, 3}, {1, 1, 1, 1}},
      {"C_out 80: blocks of 3 and 2, stride 2, batch 2", {2, 3, 11, 21}, {80, 3, 3, 3}, {2, 1, 1, 1}},
      {"C_out 200: blocks 4,3,3,3, 1x5", {1, 5, 4, 18}, {200, 5, 1, 5}, {1, {0, 2}, 1, 1}},
      {"C_out 20: 12 zero lanes, 7x7 stride 2", {1, 3, 15, 23}, {20, 3, 7, 7}, {2, 3, 1, 1}},
      {"C_out 7, dilation 2, width 12", {1, 2, 9, 12}, {7, 2, 3, 3}, {1, 2, 2, 1}},
      {"narrow: width 5", {2, 3, 6, 5}, {16, 3, 3, 3}, {1, 1, 1, 1}},
      {"pointwise 8 -> 40 (swapped)", {2, 8, 6, 21}, {40, 8, 1, 1}, {}},
      {"pointwise 40 -> 24", {1, 40, 5, 19}, {24, 40, 1, 1}, {}},
      {"groups 2, C_out/groups 17", {1, 6, 7, 9}, {34, 3, 3, 3}, {1, 1, 1, 2}},
      {"pointwise groups 2 (swapped)", {1, 4, 5, 6}, {10, 2, 1, 1}, {1, 0, 1, 2}},
  };
  const int saved = gatedrccb::get_num_threads();
  uint64_t seed = 900;
  for (const auto& c : ss) {
    const std::string name = c.name;
    CAPTURE(name);
    TD xd = gradcheck::uniform(c.x, seed++), wd = gradcheck::uniform(c.w, seed++);
    const TD yd = naive_conv(xd, wd, TD(), c.o);
    const TD gyd = gradcheck::uniform(yd.shape(), seed++);
    const auto ref = naive_weight_grad(xd, gyd, c.w, c.o);
    for (int64_t tile : {0, 1, 300}) {
      CAPTURE(tile);
      gatedrccb::kernels::conv_wg_tile_floats() = tile;
      std::vector<float> got[2];
      for (int nt : {1, 2}) {
        gatedrccb::set_num_threads(nt);
        TF w = to_float(wd).requires_grad_();
        TF y = gatedrccb::conv2d(to_float(xd), w, {}, c.o.stride, c.o.padding, c.o.dilation, c.o.groups);
        y.backward(to_float(gyd));
        got[nt - 1] = w.grad().to_vector();
      }
      REQUIRE_ALL_CLOSE(got[0], ref, 1e-5, 1e-5);
      CHECK(got[0] == got[1]);
    }
  }
  gatedrccb::kernels::conv_wg_tile_floats() = 0;
  gatedrccb::set_num_threads(saved);
}

TEST_CASE("conv2d: the implicit forward's per-block local copy gives the whole-image copy's results, bitwise") {
  // Small inputs copy only the phase rows each block reads (halo included) into a per-thread buffer; the kernel
  // reads the same values, so every output must be bitwise the same as through the image's copy. Several blocks
  // (tile knob), strides, dilation, groups, a batch, rows in the padding, and the definition as the anchor.
  const std::vector<ConvCase> cs = {
      {"stem 3x3 s2", {1, 3, 40, 70}, {32, 3, 3, 3}, true, {2, 1, 1, 1}},
      {"stem 7x7 s2 pad 3", {1, 3, 41, 45}, {10, 3, 7, 7}, true, {2, 3, 1, 1}},
      {"7x7 s1 2 channels, batch 2", {2, 2, 30, 40}, {9, 2, 7, 7}, false, {1, 3, 1, 1}},
      {"s(1,2) pad (0,3)", {1, 2, 29, 40}, {3, 2, 7, 7}, false, {{1, 2}, {0, 3}, 1, 1}},
      {"groups 2 s2 dilation 2", {1, 4, 33, 41}, {6, 2, 3, 3}, true, {2, 2, 2, 2}},
  };
  namespace d = gatedrccb::detail;
  namespace k = gatedrccb::kernels;
  uint64_t seed = 2100;
  const int64_t saved_tile = k::conv_tile_target();
  for (const auto& c : cs) {
    const std::string name = c.name;
    CAPTURE(name);
    TD xd = gradcheck::uniform(c.x, seed++), wd = gradcheck::uniform(c.w, seed++);
    TD bd = c.bias ? gradcheck::uniform({c.w[0]}, seed++) : TD();
    const auto ref = naive_conv(xd, wd, bd, c.o).to_vector();
    for (int64_t tile : {0, 3000}) {  // default tiles, and tiles of a few output rows (several blocks per image)
      CAPTURE(tile);
      k::conv_tile_target() = tile;
      std::vector<float> got[2];
      for (int local = 0; local < 2; ++local) {
        k::conv_local_copy_floats() = local ? int64_t(1) << 40 : -1;
        const TF y = gatedrccb::conv2d(to_float(xd), to_float(wd), to_float(bd), c.o.stride, c.o.padding,
                                       c.o.dilation, c.o.groups);
        got[local] = y.to_vector();
      }
      CHECK(got[0] == got[1]);
      REQUIRE_ALL_CLOSE(got[1], ref, 1e-5, 1e-5);
    }
  }
  k::conv_local_copy_floats() = 0;
  k::conv_tile_target() = saved_tile;
}

#if GATEDRCCB_CONV_AVX512
TEST_CASE("conv2d: the pointwise forward reads x in place, bitwise the phase copy's results") {
  // Only the last panel reads a copy (its lanes run past the last position, past the tensor for the last image and
  // group). Against the same kernel over the phase copy (spec marked not pointwise): a batch, groups, positions
  // that do and do not fill the last panel, several tiles; the definition as the anchor.
  const std::vector<ConvCase> cs = {
      {"36->64, batch 2, 660 positions", {2, 36, 20, 33}, {64, 36, 1, 1}, true, {}},
      {"groups 2, 680 positions", {1, 8, 17, 40}, {6, 4, 1, 1}, false, {1, 0, 1, 2}},
      {"768 positions (whole panels), batch 3", {3, 16, 16, 48}, {24, 16, 1, 1}, true, {}},
      {"one row of 17", {1, 20, 1, 17}, {9, 20, 1, 1}, true, {}},
  };
  namespace d = gatedrccb::detail;
  namespace k = gatedrccb::kernels;
  uint64_t seed = 2300;
  const int64_t saved_tile = k::conv_tile_target();
  k::conv_local_copy_floats() = -1;  // never the per-block copy: the whole-image copy or x in place
  for (const auto& c : cs) {
    const std::string name = c.name;
    CAPTURE(name);
    TD xd = gradcheck::uniform(c.x, seed++), wd = gradcheck::uniform(c.w, seed++);
    TD bd = c.bias ? gradcheck::uniform({c.w[0]}, seed++) : TD();
    const auto ref = naive_conv(xd, wd, bd, c.o).to_vector();
    const TF x = to_float(xd), w = to_float(wd), b = to_float(bd);
    for (int64_t tile : {0, 300}) {
      CAPTURE(tile);
      k::conv_tile_target() = tile;
      k::ConvSpec s = d::conv_spec(x, w, b, 1, 0, 1, c.o.groups, d::ConvPath::Auto);
      REQUIRE(s.pointwise);
      REQUIRE(k::implicit_forward_ok(s));
      std::vector<float> got[2];
      for (int inplace = 0; inplace < 2; ++inplace) {
        s.pointwise = inplace == 1;
        TF y = TF::empty(naive_conv(xd, wd, bd, c.o).shape());
        k::conv_forward_implicit_avx512(s, x.data(), w.data(), b.defined() ? b.data() : nullptr, y.data());
        got[inplace] = y.to_vector();
      }
      CHECK(got[0] == got[1]);
      REQUIRE_ALL_CLOSE(got[1], ref, 1e-5, 1e-5);
    }
  }
  k::conv_local_copy_floats() = 0;
  k::conv_tile_target() = saved_tile;
}

TEST_CASE("conv2d: the 1x1 input gradient with >= 192 output channels runs as a forward reading gY in place") {
  // gX = conv(gY, Wᵀ): the op's gradient bitwise that kernel's (and the phase copy's, spec marked not pointwise),
  // close to the definition; batches, groups, positions past the last whole panel. With 300 output channels per
  // group the GEMM path would round differently (its K chunks of 256 against the implicit kernel's one), so the
  // bitwise check also says which path the op took.
  const std::vector<ConvCase> cs = {
      {"40->200 at 9x70", {1, 40, 9, 70}, {200, 40, 1, 1}, false, {}},
      {"groups 2, batch 2, 80->600 at 5x33", {2, 80, 5, 33}, {600, 40, 1, 1}, false, {1, 0, 1, 2}},
  };
  namespace d = gatedrccb::detail;
  namespace k = gatedrccb::kernels;
  uint64_t seed = 2500;
  for (const auto& c : cs) {
    const std::string name = c.name;
    CAPTURE(name);
    TD xd = gradcheck::uniform(c.x, seed++), wd = gradcheck::uniform(c.w, seed++);
    const TD gyd = gradcheck::uniform(naive_conv(xd, wd, TD(), c.o).shape(), seed++);
    const TF w = to_float(wd), gy = to_float(gyd);
    TF x = to_float(xd).requires_grad_();
    gatedrccb::conv2d(x, w, TF(), 1, 0, 1, c.o.groups).backward(gy);
    k::ConvSpec s = d::conv_spec(x, w, TF(), 1, 0, 1, c.o.groups, d::ConvPath::Auto);
    REQUIRE(s.pointwise);
    REQUIRE(k::implicit_backward_input_ok(s));
    std::vector<float> got[2];
    for (int inplace = 0; inplace < 2; ++inplace) {
      s.pointwise = inplace == 1;
      TF gk = TF::empty(x.shape());
      k::conv_backward_input_implicit_avx512(s, gy.data(), w.data(), gk.data());
      got[inplace] = gk.to_vector();
    }
    CHECK(got[0] == got[1]);
    CHECK(x.grad().to_vector() == got[1]);
    check_close(got[1], naive_input_grad(gyd, wd, c.x, c.o), 1e-5 * std::sqrt(double(c.w[0] / c.o.groups) / 32.0));
  }
}
#endif
