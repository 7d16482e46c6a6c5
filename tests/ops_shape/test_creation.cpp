// arange, linspace, meshgrid: values, edge cases, meshgrid's gradient.
#include <doctest/doctest.h>

#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/ops/creation.hpp>

#include "gradcheck.hpp"

using gatedrccb::Shape;
using gatedrccb::Tensor;
namespace gr = gatedrccb;
using TD = Tensor<double>;
using TF = Tensor<float>;

TEST_CASE("arange") {
  CHECK(gr::arange<float>(5).to_vector() == std::vector<float>{0, 1, 2, 3, 4});
  CHECK(gr::arange<double>(0).shape() == Shape{0});
  CHECK(gr::arange<float>(1, 4).to_vector() == std::vector<float>{1, 2, 3});
  CHECK(gr::arange<double>(0, 1, 0.25).to_vector() == std::vector<double>{0, 0.25, 0.5, 0.75});
  CHECK(gr::arange<double>(0, 1.1, 0.5).to_vector() == std::vector<double>{0, 0.5, 1.0});
  CHECK(gr::arange<float>(3, 0, -1).to_vector() == std::vector<float>{3, 2, 1});
  CHECK(gr::arange<float>(2, 2).numel() == 0);
  CHECK_GR_ERROR(gr::arange<float>(-1), "arange:", "-1");
  CHECK_GR_ERROR(gr::arange<float>(0, 1, 0), "arange:", "step");
  CHECK_GR_ERROR(gr::arange<float>(0, 1, -1), "arange:", "wrong sign");
}

TEST_CASE("linspace hits both ends exactly") {
  CHECK(gr::linspace<float>(0, 1, 5).to_vector() == std::vector<float>{0, 0.25f, 0.5f, 0.75f, 1});
  CHECK(gr::linspace<double>(2, -2, 3).to_vector() == std::vector<double>{2, 0, -2});
  CHECK(gr::linspace<float>(3, 7, 1).to_vector() == std::vector<float>{3});
  CHECK(gr::linspace<float>(3, 7, 0).numel() == 0);
  auto v = gr::linspace<double>(-1, 1, 7).to_vector();
  CHECK(v.front() == -1.0);
  CHECK(v.back() == 1.0);
  CHECK(v[3] == 0.0);
  CHECK_GR_ERROR(gr::linspace<float>(0, 1, -2), "linspace:", "-2");
}

TEST_CASE("meshgrid uses ij indexing and shares its inputs' storage") {
  TF x = TF::from_vector({2}, {1, 2}), y = TF::from_vector({3}, {10, 20, 30});
  auto g = gr::meshgrid({x, y});
  REQUIRE(g.size() == 2);
  CHECK(g[0].shape() == Shape{2, 3});
  CHECK(g[0].to_vector() == std::vector<float>{1, 1, 1, 2, 2, 2});
  CHECK(g[1].to_vector() == std::vector<float>{10, 20, 30, 10, 20, 30});
  CHECK(g[0].shares_storage(x));
  auto h = gr::meshgrid(std::vector<TF>{x, y, TF::scalar(5)});
  CHECK(h[2].shape() == Shape{2, 3, 1});
  CHECK_GR_ERROR(gr::meshgrid({x, TF::zeros({2, 2})}), "meshgrid:", "[2,2]");
  CHECK_GR_ERROR(gr::meshgrid(std::vector<TF>{}), "meshgrid:", "empty");
}

TEST_CASE("meshgrid gradient") {
  using V = std::vector<TD>;
  gradcheck::check_all({{"meshgrid",
                         [](const V& v) {
                           auto g = gr::meshgrid({v[0], v[1]});
                           return g[0] * g[1] + g[0];
                         },
                         {gradcheck::uniform({3}, 1), gradcheck::uniform({4}, 2)}}});
}
