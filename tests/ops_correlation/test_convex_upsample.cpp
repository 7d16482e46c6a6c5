// convex_upsample: the §8 constant-flow check, agreement with the direct oracle and with the composed reference
// (softmax + unfold + sum), gradients for flow and mask, thread determinism, bad arguments.
#include <doctest/doctest.h>

#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/ops/convex_upsample.hpp>
#include <gatedrccb/ops/correlation_reference.hpp>

#include "corr_oracle.hpp"
#include "gradcheck.hpp"

using gatedrccb::Tensor;
using TD = Tensor<double>;

TEST_CASE("CREStereo §8: a constant flow c comes out as f·c inside and is pulled towards 0 at the border") {
  const int64_t f = 4, H = 3, W = 4;
  TD flow = TD::full({1, 2, H, W}, 1.5);
  TD mask = gradcheck::uniform({1, 9 * f * f, H, W}, 5, -3, 3);
  auto O = oracle::img(gatedrccb::convex_upsample(flow, mask, f));
  for (int64_t c = 0; c < 2; ++c)
    for (int64_t y = 0; y < f * H; ++y)
      for (int64_t x = 0; x < f * W; ++x) {
        const bool border = y < f || y >= f * (H - 1) || x < f || x >= f * (W - 1);
        if (border)
          CHECK(O.at(0, c, y, x) < 6.0 - 1e-6);
        else
          CHECK_CLOSE(O.at(0, c, y, x), 6.0, 1e-14);
        CHECK(O.at(0, c, y, x) > 0);
      }
}

TEST_CASE("convex_upsample agrees with the oracle and the composed reference") {
  for (int64_t f : {1, 2, 4}) {
    CAPTURE(f);
    TD flow = gradcheck::uniform({2, 2, 3, 5}, 10 + f, -4, 4), mask = gradcheck::uniform({2, 9 * f * f, 3, 5}, 20 + f, -3, 3);
    TD got = gatedrccb::convex_upsample(flow, mask, f);
    CHECK(got.shape() == gatedrccb::Shape{2, 2, 3 * f, 5 * f});
    CHECK(oracle::rel_err(got, oracle::convex(flow, mask, f)) < 1e-13);
    CHECK(oracle::rel_err(got, gatedrccb::convex_upsample_reference(flow, mask, f)) < 1e-12);
    auto gf = gatedrccb::convex_upsample(Tensor<float>::from_vector(flow.shape(), [&] {
                                           auto v = flow.to_vector();
                                           return std::vector<float>(v.begin(), v.end());
                                         }()),
                                         Tensor<float>::from_vector(mask.shape(), [&] {
                                           auto v = mask.to_vector();
                                           return std::vector<float>(v.begin(), v.end());
                                         }()),
                                         f);
    CHECK(oracle::rel_err(gf, got) < 1e-5);
  }
}

TEST_CASE("convex_upsample gradients for flow and mask") {
  using gradcheck::Case;
  std::vector<Case> cases;
  for (int64_t f : {1, 2, 3})
    cases.push_back({"convex f=" + std::to_string(f),
                     [f](const std::vector<TD>& x) { return gatedrccb::convex_upsample(x[0], x[1], f); },
                     {gradcheck::uniform({2, 2, 3, 4}, 30 + f, -2, 2), gradcheck::uniform({2, 9 * f * f, 3, 4}, 40 + f)}});
  gradcheck::check_all(cases);
  // And the same gradients as the composed reference.
  TD cot = gradcheck::uniform({1, 2, 12, 16}, 77);
  std::vector<TD> g[2];
  for (int ref = 0; ref < 2; ++ref) {
    TD fl = gradcheck::uniform({1, 2, 3, 4}, 50).requires_grad_(true);
    TD mk = gradcheck::uniform({1, 144, 3, 4}, 51).requires_grad_(true);
    (ref ? gatedrccb::convex_upsample_reference(fl, mk, 4) : gatedrccb::convex_upsample(fl, mk, 4)).backward(cot);
    g[ref] = {fl.grad(), mk.grad()};
  }
  CHECK(oracle::rel_err(g[0][0], g[1][0]) < 1e-12);
  CHECK(oracle::rel_err(g[0][1], g[1][1]) < 1e-12);
}

TEST_CASE("convex_upsample: bitwise identical for 1 and 2 threads") {
  gatedrccb::Generator gen(4);
  auto fl = Tensor<float>::randn({1, 2, 24, 32}, gen), mk = Tensor<float>::randn({1, 144, 24, 32}, gen);
  std::vector<float> first;
  for (int nt : {1, 2}) {
    gatedrccb::set_num_threads(nt);
    auto a = fl.clone().requires_grad_(true), b = mk.clone().requires_grad_(true);
    auto y = gatedrccb::convex_upsample(a, b, 4);
    y.backward(y.detach());
    auto v = y.to_vector(), ga = a.grad().to_vector(), gb = b.grad().to_vector();
    v.insert(v.end(), ga.begin(), ga.end());
    v.insert(v.end(), gb.begin(), gb.end());
    if (first.empty())
      first = v;
    else
      CHECK(v == first);
  }
  gatedrccb::set_num_threads(2);
}

TEST_CASE("convex_upsample rejects bad arguments") {
  CHECK_GR_ERROR(gatedrccb::convex_upsample(TD::zeros({1, 2, 3, 4}), TD::zeros({1, 143, 3, 4}), 4),
                 "convex_upsample:", "[1,144,3,4]", "[1,143,3,4]");
  CHECK_GR_ERROR(gatedrccb::convex_upsample(TD::zeros({2, 3, 4}), TD::zeros({1, 144, 3, 4}), 4), "convex_upsample:",
                 "[2,3,4]");
  CHECK_GR_ERROR(gatedrccb::convex_upsample(TD::zeros({1, 2, 3, 4}), TD::zeros({1, 9, 3, 4}), 0), "convex_upsample:",
                 "factor");
}

TEST_CASE("convex_upsample's float exponential: within 3e-7 relative of std::exp, vector lanes and scalar tail alike") {
  // Rows of 37: two 16-lane vectors and a scalar tail of 5 (with AVX-512), all scalar otherwise.
  std::vector<float> m(37 * 200), mx(37 * 200, 0.0f), e(37 * 200);
  for (size_t i = 0; i < m.size(); ++i) m[i] = -87.0f + 87.0f * float(i) / float(m.size() - 1);
  double worst = 0;
  for (int64_t r = 0; r < 200; ++r) gatedrccb::detail::softmax_exp_row(&m[size_t(r * 37)], &mx[size_t(r * 37)], &e[size_t(r * 37)], 37);
  for (size_t i = 0; i < m.size(); ++i) {
    const double want = std::exp(double(m[i]));
    worst = std::max(worst, std::abs(double(e[i]) - want) / want);
  }
  CHECK(worst < 3e-7);
  CHECK(worst > 0);  // it is an approximation, not std::exp
}

TEST_CASE("convex_upsample, float on a wide map (vector paths and tails) agrees with double: values and gradients") {
  const int64_t f = 4, H = 3, W = 37;
  TD flow = gradcheck::uniform({1, 2, H, W}, 61, -4, 4), mask = gradcheck::uniform({1, 9 * f * f, H, W}, 62, -3, 3);
  TD cot = gradcheck::uniform({1, 2, f * H, f * W}, 63);
  auto to_f = [](const TD& t) {
    auto v = t.to_vector();
    return Tensor<float>::from_vector(t.shape(), std::vector<float>(v.begin(), v.end()));
  };
  TD a = flow.clone().requires_grad_(true), b = mask.clone().requires_grad_(true);
  TD yd = gatedrccb::convex_upsample(a, b, f);
  yd.backward(cot);
  auto af = to_f(flow).requires_grad_(true), bf = to_f(mask).requires_grad_(true);
  auto yf = gatedrccb::convex_upsample(af, bf, f);
  yf.backward(to_f(cot));
  CHECK(oracle::rel_err(yd, oracle::convex(flow, mask, f)) < 1e-13);
  CHECK(oracle::rel_err(yf, yd) < 1e-5);
  CHECK(oracle::rel_err(af.grad(), a.grad()) < 1e-5);
  CHECK(oracle::rel_err(bf.grad(), b.grad()) < 1e-5);
}

TEST_CASE("convex_upsample: a NaN in the mask comes out as NaN (vector lanes and the scalar tail)") {
  const int64_t f = 2, H = 2, W = 37;
  for (int64_t x : {3, 35}) {  // inside the first 16-lane vector, and in the tail of 5
    CAPTURE(x);
    std::vector<float> mk(size_t(9 * f * f * H * W), 0.5f), fl(size_t(2 * H * W), 1.0f);
    mk[size_t(1 * W + x)] = std::nanf("");  // neighbour 0, sub-pixel 0, row 1
    auto out = gatedrccb::convex_upsample(Tensor<float>::from_vector({1, 2, H, W}, fl),
                                          Tensor<float>::from_vector({1, 9 * f * f, H, W}, mk), f);
    const float v = out.data()[(f * 1) * (f * W) + f * x];  // channel 0, output row f·1, column f·x
    CHECK(std::isnan(v));
    CHECK(std::isfinite(out.data()[0]));
  }
}
