// ODR check, part 2 of 2 (see odr_a.cpp).
#include <doctest/doctest.h>

#include <gatedrccb/gatedrccb.hpp>
#include <gatedrccb/ops/matmul.hpp>

#include "gradcheck.hpp"

namespace gr = gatedrccb;

int odr_a_num_threads();
double odr_a_matmul_sum();

int odr_b_set_threads(int n) {
  gr::set_num_threads(n);
  return n;
}
double odr_b_linear_value() {
  auto x = gr::Tensor<double>::from_vector({1, 3}, {1, 2, 3});
  auto w = gr::Tensor<double>::from_vector({1, 3}, {1, 0, 1});
  auto b = gr::Tensor<double>::from_vector({1}, {4});
  return gr::linear(x, w, b).item();  // 1 + 3 + 4
}

TEST_CASE("odr b: ops and the other TU agree") {
  CHECK(odr_a_matmul_sum() == 54.0);
  const int before = gr::get_num_threads();
  gr::set_num_threads(1);
  CHECK(odr_a_num_threads() == 1);
  gr::set_num_threads(before);
  auto img = gr::Tensor<float>::ones({1, 1, 4, 4});
  auto w = gr::Tensor<float>::ones({1, 1, 3, 3});
  auto y = gr::conv2d(img, w, {}, 1, 1);
  CHECK(y.shape() == gr::Shape{1, 1, 4, 4});
  CHECK(y.to_vector()[5] == 9.0f);  // an interior pixel sees all 9 ones
  CHECK(y.to_vector()[0] == 4.0f);  // a corner sees 4
}
