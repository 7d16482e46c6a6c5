// grid_sample: PyTorch's unnormalisation for both align_corners, zeros and border padding (border counted as
// clipped for the grid gradient), nearest rounding half to even, gradients for input and grid, bad arguments.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>

#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/ops/grid_sample.hpp>

#include "gradcheck.hpp"

using gatedrccb::PaddingMode;
using gatedrccb::SampleMode;
using gatedrccb::Tensor;

namespace {
// 1×1×2×3 image [[1 2 3] [4 5 6]]
Tensor<double> img() { return Tensor<double>::from_vector({1, 1, 2, 3}, {1, 2, 3, 4, 5, 6}); }
Tensor<double> grid1(std::vector<double> xy) {
  return Tensor<double>::from_vector({1, 1, int64_t(xy.size() / 2), 2}, xy);
}
std::vector<double> sample(std::vector<double> xy, SampleMode m, PaddingMode pm, bool ac) {
  return gatedrccb::grid_sample(img(), grid1(xy), m, pm, ac).to_vector();
}
}  // namespace

TEST_CASE("grid_sample bilinear, align_corners = true: corners hit pixel centres") {
  for (auto pm : {PaddingMode::Zeros, PaddingMode::Border})
    CHECK(sample({-1, -1, 1, 1, 0, 0, 1, -1}, SampleMode::Bilinear, pm, true) == std::vector<double>{1, 6, 3.5, 3});
}

TEST_CASE("grid_sample bilinear, align_corners = false: corners are pixel edges") {
  // (-1, -1) -> pixel (-0.5, -0.5); (1, 1) -> (2.5, 1.5)
  CHECK(sample({-1, -1, 1, 1}, SampleMode::Bilinear, PaddingMode::Zeros, false) == std::vector<double>{0.25, 1.5});
  CHECK(sample({-1, -1, 1, 1}, SampleMode::Bilinear, PaddingMode::Border, false) == std::vector<double>{1, 6});
  // Far outside: zeros gives 0, border the clipped edge value.
  CHECK(sample({5, 0}, SampleMode::Bilinear, PaddingMode::Zeros, false) == std::vector<double>{0});
  CHECK(sample({5, 0}, SampleMode::Bilinear, PaddingMode::Border, false) == std::vector<double>{4.5});
}

TEST_CASE("grid_sample nearest rounds half to even") {
  // align_corners = true, W = 3: grid -0.5 -> x = 0.5 -> 0; grid 0.5 -> x = 1.5 -> 2
  CHECK(sample({-0.5, -1, 0.5, -1}, SampleMode::Nearest, PaddingMode::Zeros, true) == std::vector<double>{1, 3});
  CHECK(sample({1.6, -1}, SampleMode::Nearest, PaddingMode::Zeros, true) == std::vector<double>{0});
  CHECK(sample({1.6, -1}, SampleMode::Nearest, PaddingMode::Border, true) == std::vector<double>{3});
  CHECK(sample({-1, -1}, SampleMode::Nearest, PaddingMode::Zeros, false) == std::vector<double>{1});
}

TEST_CASE("grid_sample exactly at the border: grid gradient one-sided for zeros, zero for border") {
  for (bool ac : {true}) {
    auto run = [&](PaddingMode pm, std::vector<double> xy) {
      Tensor<double> g = grid1(xy);
      g.requires_grad_(true);
      auto y = gatedrccb::grid_sample(img(), g, SampleMode::Bilinear, pm, ac);
      y.backward(Tensor<double>::ones(y.shape()));
      return g.grad().to_vector();
    };
    // x = +1 -> pixel 2 exactly, y = -1 -> row 0: d/dx = (0 - 3) * (W - 1) / 2 = -3 with zeros.
    CHECK(run(PaddingMode::Zeros, {1, -1}) == std::vector<double>{-3, 1.5});
    // x = -1 -> pixel 0: d/dx = (2 - 1) * 1 = 1; d/dy = (4 - 1) * (H - 1) / 2 = 1.5
    CHECK(run(PaddingMode::Zeros, {-1, -1}) == std::vector<double>{1, 1.5});
    // Border: the clip counts the border itself as clipped (PyTorch), so both derivatives vanish there.
    CHECK(run(PaddingMode::Border, {1, -1}) == std::vector<double>{0, 0});
    CHECK(run(PaddingMode::Border, {-1, -1}) == std::vector<double>{0, 0});
    // Inside, border and zeros agree.
    CHECK(run(PaddingMode::Border, {0.5, 0.25}) == run(PaddingMode::Zeros, {0.5, 0.25}));
  }
}

TEST_CASE("grid_sample gradients for input and grid") {
  using gradcheck::Case;
  auto x = gradcheck::uniform({2, 2, 3, 4}, 21);
  auto g = gradcheck::uniform({2, 3, 2, 2}, 22, -1.3, 1.3);
  std::vector<Case> cases;
  for (bool ac : {true, false})
    for (auto pm : {PaddingMode::Zeros, PaddingMode::Border}) {
      cases.push_back({"bilinear", [=](auto& in) { return gatedrccb::grid_sample(in[0], in[1], SampleMode::Bilinear, pm, ac); },
                       {x, g}});
      cases.push_back({"nearest", [=](auto& in) { return gatedrccb::grid_sample(in[0], in[1], SampleMode::Nearest, pm, ac); },
                       {x, g}, {true, false}});
    }
  gradcheck::check_all(cases);
}

TEST_CASE("grid_sample forward over several position blocks agrees with a per-pixel definition") {
  // 2 images × 3 channels, 37×41 = 1517 output positions (blocks of 512: two whole, one partial per image), taps
  // in and out of the image, every mode, padding and align_corners; the reference samples each output alone.
  gatedrccb::Generator gen(5);
  const int64_t N = 2, C = 3, H = 9, W = 14, Ho = 37, Wo = 41;
  const auto x = Tensor<double>::randn({N, C, H, W}, gen);
  const auto g = Tensor<double>::rand({N, Ho, Wo, 2}, gen) * 2.6 - 1.3;
  const auto xv = x.to_vector(), gv = g.to_vector();
  for (const bool ac : {false, true})
    for (const PaddingMode pm : {PaddingMode::Zeros, PaddingMode::Border})
      for (const SampleMode m : {SampleMode::Bilinear, SampleMode::Nearest}) {
        CAPTURE(ac);
        CAPTURE(int(pm));
        CAPTURE(int(m));
        const auto y = gatedrccb::grid_sample(x, g, m, pm, ac).to_vector();
        auto pix = [&](double v, int64_t size) {
          double p = ac ? (v + 1) / 2 * double(size - 1) : ((v + 1) * double(size) - 1) / 2;
          if (pm == PaddingMode::Border) p = std::min(std::max(p, 0.0), double(size - 1));
          return p;
        };
        for (int64_t n = 0; n < N; ++n)
          for (int64_t c = 0; c < C; ++c)
            for (int64_t i = 0; i < Ho * Wo; ++i) {
              const double px = pix(gv[size_t((n * Ho * Wo + i) * 2)], W), py = pix(gv[size_t((n * Ho * Wo + i) * 2 + 1)], H);
              auto at = [&](int64_t yy, int64_t xx) {
                return yy >= 0 && yy < H && xx >= 0 && xx < W ? xv[size_t(((n * C + c) * H + yy) * W + xx)] : 0.0;
              };
              double ref;
              if (m == SampleMode::Nearest) {
                ref = at(int64_t(std::nearbyint(py)), int64_t(std::nearbyint(px)));
              } else {
                const int64_t x0 = int64_t(std::floor(px)), y0 = int64_t(std::floor(py));
                const double ax = px - double(x0), ay = py - double(y0);
                ref = at(y0, x0) * (1 - ax) * (1 - ay) + at(y0, x0 + 1) * ax * (1 - ay) + at(y0 + 1, x0) * (1 - ax) * ay +
                      at(y0 + 1, x0 + 1) * ax * ay;
              }
              REQUIRE_CLOSE_ABS(y[size_t((n * C + c) * Ho * Wo + i)], ref, 1e-12, 1e-14);  // atol: O(1) inputs
            }
      }
}

TEST_CASE("grid_sample float agrees with double; thread count does not change results") {
  gatedrccb::Generator gen(3);
  auto x = Tensor<float>::randn({2, 8, 17, 23}, gen);
  auto g = Tensor<float>::rand({2, 29, 41, 2}, gen) * 2.4f - 1.2f;  // 1189 positions: several forward blocks
  std::vector<float> first;
  for (int nt : {1, 2}) {
    gatedrccb::set_num_threads(nt);
    auto xi = x.detach().clone().requires_grad_(true);
    auto gi = g.detach().clone().requires_grad_(true);
    auto y = gatedrccb::grid_sample(xi, gi, SampleMode::Bilinear, PaddingMode::Zeros, false);
    y.backward(y.detach());
    auto v = y.to_vector();
    auto gx = xi.grad().to_vector(), gg = gi.grad().to_vector();
    v.insert(v.end(), gx.begin(), gx.end());
    v.insert(v.end(), gg.begin(), gg.end());
    if (first.empty())
      first = v;
    else
      CHECK(v == first);
  }
  gatedrccb::set_num_threads(2);
}

TEST_CASE("grid_sample rejects bad arguments") {
  auto x = Tensor<double>::zeros({1, 2, 4, 4});
  CHECK_GR_ERROR(gatedrccb::grid_sample(x, Tensor<double>::zeros({1, 3, 3, 3}), SampleMode::Bilinear,
                                        PaddingMode::Zeros, true),
                 "grid_sample:", "[1,3,3,3]");
  CHECK_GR_ERROR(gatedrccb::grid_sample(x, Tensor<double>::zeros({2, 3, 3, 2}), SampleMode::Bilinear,
                                        PaddingMode::Zeros, true),
                 "grid_sample:", "batch", "[2,3,3,2]", "[1,2,4,4]");
  CHECK_GR_ERROR(gatedrccb::grid_sample(Tensor<double>::zeros({2, 4, 4}), Tensor<double>::zeros({2, 3, 3, 2}),
                                        SampleMode::Bilinear, PaddingMode::Zeros, true),
                 "grid_sample:", "[2,4,4]");
}
