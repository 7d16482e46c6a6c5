// avg_pool2d, max_pool2d, adaptive_avg_pool2d: PyTorch's output sizes (ceil_mode, padding), divisors
// (count_include_pad), first-max gradient routing and NaN, gradients in double across options, errors.
#include <doctest/doctest.h>

#include <cmath>
#include <limits>

#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/pool.hpp>

#include "gradcheck.hpp"

using gatedrccb::Int2;
using gatedrccb::Shape;
using TD = gatedrccb::Tensor<double>;
using TF = gatedrccb::Tensor<float>;

namespace {
TF img3() { return TF::from_vector({1, 1, 3, 3}, {1, 2, 3, 4, 5, 6, 7, 8, 9}); }
void check_close(const std::vector<float>& a, const std::vector<float>& b) {
  CHECK_ALL_CLOSE(a, b, 1e-6, 1e-7);  // atol: some expected values are 0
}
}  // namespace

TEST_CASE("avg_pool2d: hand-computed windows and divisors") {
  std::vector<float> v(16);
  for (int i = 0; i < 16; ++i) v[size_t(i)] = float(i + 1);
  TF x4 = TF::from_vector({1, 1, 4, 4}, v);
  check_close(gatedrccb::avg_pool2d(x4, 2).to_vector(), {3.5f, 5.5f, 11.5f, 13.5f});
  // k 3, s 2, p 1 on 1..9: padded zeros count in the divisor (9) or not (4).
  check_close(gatedrccb::avg_pool2d(img3(), 3, 2, 1).to_vector(), {12 / 9.f, 16 / 9.f, 24 / 9.f, 28 / 9.f});
  check_close(gatedrccb::avg_pool2d(img3(), 3, 2, 1, false, false).to_vector(), {3, 4, 6, 7});
  // ceil_mode: the extra windows hang over the right/bottom edge; beyond the padding they do not count.
  TF c = gatedrccb::avg_pool2d(img3(), 2, 2, 0, true);
  CHECK(c.shape() == Shape{1, 1, 2, 2});
  check_close(c.to_vector(), {3, 4.5f, 7.5f, 9});
  // 3-d input (C×H×W) as PyTorch.
  CHECK(gatedrccb::avg_pool2d(TF::ones({2, 4, 6}), 2).shape() == Shape{2, 2, 3});
}

TEST_CASE("pool output sizes follow PyTorch's ceil_mode rule") {
  // 5 wide, k 2, s 2, p 1: floor gives 3; ceil would give 4 but that window would start in the right padding.
  TF x = TF::ones({1, 1, 5, 5});
  CHECK(gatedrccb::max_pool2d(x, 2, 2, 1, 1, false).shape() == Shape{1, 1, 3, 3});
  CHECK(gatedrccb::max_pool2d(x, 2, 2, 1, 1, true).shape() == Shape{1, 1, 3, 3});
  CHECK(gatedrccb::avg_pool2d(x, 2, 2, 1, true).shape() == Shape{1, 1, 3, 3});
  // 6 wide, k 3, s 2: floor 2, ceil 3.
  TF y = TF::ones({1, 1, 6, 6});
  CHECK(gatedrccb::max_pool2d(y, 3, 2, 0, 1, false).shape() == Shape{1, 1, 2, 2});
  CHECK(gatedrccb::max_pool2d(y, 3, 2, 0, 1, true).shape() == Shape{1, 1, 3, 3});
  // dilation 2, k 3 on 7: effective kernel 5 -> 3 outputs with stride 1.
  CHECK(gatedrccb::max_pool2d(TF::ones({1, 1, 7, 7}), 3, 1, 0, 2).shape() == Shape{1, 1, 3, 3});
  // rectangular.
  CHECK(gatedrccb::max_pool2d(TF::ones({1, 2, 7, 8}), Int2(3, 2), Int2(2, 2), Int2(1, 0)).shape() ==
        Shape{1, 2, 4, 4});
}

TEST_CASE("max_pool2d: values, first-max gradient on ties, NaN wins") {
  check_close(gatedrccb::max_pool2d(img3(), 2, 1).to_vector(), {5, 6, 8, 9});
  check_close(gatedrccb::max_pool2d(img3(), 3, 2, 1).to_vector(), {5, 6, 8, 9});
  // Ties: [[1, 3], [3, 2]] -> 3, gradient only to the first 3 (row-major).
  TF t = TF::from_vector({1, 1, 2, 2}, {1, 3, 3, 2}).requires_grad_();
  TF m = gatedrccb::max_pool2d(t, 2);
  CHECK(m.item() == 3);
  m.backward(TF::ones({1, 1, 1, 1}));
  CHECK(t.grad().to_vector() == std::vector<float>{0, 1, 0, 0});
  // Overlapping windows add their gradients into a shared maximum.
  TF u = TF::from_vector({1, 1, 1, 3}, {0, 5, 1}).requires_grad_();
  gatedrccb::max_pool2d(u, Int2(1, 2), Int2(1, 1)).backward(TF::from_vector({1, 1, 1, 2}, {2, 3}));
  CHECK(u.grad().to_vector() == std::vector<float>{0, 5, 0});
  // NaN propagates as in PyTorch.
  TF n = TF::from_vector({1, 1, 1, 4}, {1, std::numeric_limits<float>::quiet_NaN(), 7, 2});
  auto r = gatedrccb::max_pool2d(n, Int2(1, 2)).to_vector();
  CHECK(std::isnan(r[0]));
  CHECK(r[1] == 7);
}

TEST_CASE("adaptive_avg_pool2d: PyTorch's overlapping bins") {
  TF x = TF::from_vector({1, 1, 1, 5}, {1, 2, 3, 4, 5});
  // 5 -> 3: bins [0,2), [1,4), [3,5).
  check_close(gatedrccb::adaptive_avg_pool2d(x, Int2(1, 3)).to_vector(), {1.5f, 3, 4.5f});
  check_close(gatedrccb::adaptive_avg_pool2d(img3(), 1).to_vector(), {5});
  // Upsampling bins repeat pixels.
  check_close(gatedrccb::adaptive_avg_pool2d(TF::from_vector({1, 1, 1, 2}, {1, 2}), Int2(1, 4)).to_vector(),
              {1, 1, 2, 2});
  CHECK(gatedrccb::adaptive_avg_pool2d(TF::ones({2, 3, 7, 9}), Int2(2, 4)).shape() == Shape{2, 3, 2, 4});
}

TEST_CASE("pool gradients across options") {
  TD x = gradcheck::uniform({2, 2, 5, 6}, 11), y = gradcheck::uniform({1, 3, 7, 7}, 12),
     z = gradcheck::uniform({1, 1, 1, 1}, 13), r = gradcheck::uniform({1, 2, 5, 8}, 14);
  using V = std::vector<TD>;
  gradcheck::check_all({
      {"avg k2", [](const V& v) { return gatedrccb::avg_pool2d(v[0], 2); }, {x}},
      {"avg k3 s2 p1", [](const V& v) { return gatedrccb::avg_pool2d(v[0], 3, 2, 1); }, {y}},
      {"avg k3 s2 p1 no pad count", [](const V& v) { return gatedrccb::avg_pool2d(v[0], 3, 2, 1, false, false); }, {y}},
      {"avg k2 ceil", [](const V& v) { return gatedrccb::avg_pool2d(v[0], 2, 2, 0, true); }, {y}},
      {"avg k3 s2 p1 ceil no pad count", [](const V& v) { return gatedrccb::avg_pool2d(v[0], 3, 2, 1, true, false); }, {x}},
      {"avg rect (2,3) s (1,2)", [](const V& v) { return gatedrccb::avg_pool2d(v[0], Int2(2, 3), Int2(1, 2)); }, {r}},
      {"avg size 1", [](const V& v) { return gatedrccb::avg_pool2d(v[0], 1); }, {z}},
      {"max k2", [](const V& v) { return gatedrccb::max_pool2d(v[0], 2); }, {x}},
      {"max k3 s2 p1", [](const V& v) { return gatedrccb::max_pool2d(v[0], 3, 2, 1); }, {y}},
      {"max k3 s1 dil 2", [](const V& v) { return gatedrccb::max_pool2d(v[0], 3, 1, 0, 2); }, {y}},
      {"max k2 ceil", [](const V& v) { return gatedrccb::max_pool2d(v[0], 2, 2, 0, 1, true); }, {y}},
      {"max rect (3,2) p (1,0)", [](const V& v) { return gatedrccb::max_pool2d(v[0], Int2(3, 2), 2, Int2(1, 0)); }, {r}},
      {"max size 1", [](const V& v) { return gatedrccb::max_pool2d(v[0], 1); }, {z}},
      {"adaptive 5x6 -> 3x4", [](const V& v) { return gatedrccb::adaptive_avg_pool2d(v[0], Int2(3, 4)); }, {x}},
      {"adaptive 7x7 -> 1", [](const V& v) { return gatedrccb::adaptive_avg_pool2d(v[0], 1); }, {y}},
      {"adaptive 5x8 -> 7x3 (up and down)", [](const V& v) { return gatedrccb::adaptive_avg_pool2d(v[0], Int2(7, 3)); }, {r}},
  });
}

TEST_CASE("pool: bad arguments name the op and the shape") {
  TF x = TF::zeros({1, 3, 4, 4});
  CHECK_GR_ERROR(gatedrccb::avg_pool2d(TF::zeros({4, 4}), 2), "avg_pool2d:", "[4,4]");
  CHECK_GR_ERROR(gatedrccb::avg_pool2d(x, 2, 2, 2), "avg_pool2d:", "half the kernel", "[1,3,4,4]");
  CHECK_GR_ERROR(gatedrccb::max_pool2d(x, 5), "max_pool2d:", "too small", "[1,3,4,4]");
  CHECK_GR_ERROR(gatedrccb::max_pool2d(x, 2, 0), "max_pool2d:", "stride");
  CHECK_GR_ERROR(gatedrccb::max_pool2d(x, 2, 2, 0, 0), "max_pool2d:", "dilation");
  CHECK_GR_ERROR(gatedrccb::adaptive_avg_pool2d(x, Int2(0, 2)), "adaptive_avg_pool2d:", "output_size", "[1,3,4,4]");
  CHECK_GR_ERROR(gatedrccb::adaptive_avg_pool2d(TF::zeros({1, 3, 0, 4}), 2), "adaptive_avg_pool2d:", "[1,3,0,4]");
}
