// ODR check, part 1 of 2: this TU and odr_b.cpp both include the whole library through the umbrella header and
// are linked into one binary. A non-inline function or variable defined in a header would fail the link; a
// function-local static duplicated per TU would break the cross-TU checks below.
#include <doctest/doctest.h>

#include <gatedrccb/gatedrccb.hpp>
#include <gatedrccb/ops/matmul.hpp>

#include "gradcheck.hpp"

namespace gr = gatedrccb;

// Read from the other TU: state behind inline functions must be one object for the whole program.
int odr_a_num_threads() { return gr::get_num_threads(); }
double odr_a_matmul_sum() {
  auto a = gr::Tensor<double>::from_vector({2, 2}, {1, 2, 3, 4});
  return gr::sum(gr::matmul(a, a)).item();  // [[7,10],[15,22]] -> 54
}

TEST_CASE("odr a: an autograd chain through ops of several headers") {
  auto x = gr::Tensor<float>::from_vector({2, 3}, {1, 2, 3, 4, 5, 6});
  x.requires_grad_(true);
  auto y = gr::sum(gr::relu(gr::matmul(x, gr::transpose(x, 0, 1))));  // sum of x xᵀ
  y.backward();
  CHECK(y.item() == 14 + 32 + 32 + 77);
  // d/dx sum(x xᵀ) = (1 1ᵀ + 1 1ᵀ) x: each element twice its column sum
  CHECK(x.grad().to_vector() == std::vector<float>{10, 14, 18, 10, 14, 18});
}

double odr_b_linear_value();
int odr_b_set_threads(int n);

TEST_CASE("odr a: state set in the other TU is seen here") {
  const int before = gr::get_num_threads();
  odr_b_set_threads(1);
  CHECK(gr::get_num_threads() == 1);
  odr_b_set_threads(before);
  CHECK(gr::get_num_threads() == before);
  CHECK(odr_b_linear_value() == 8.0);
}
