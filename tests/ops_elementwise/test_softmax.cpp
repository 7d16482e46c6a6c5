// softmax / log_softmax: hand values, stability, any dim, strided inputs, 0-dim, thread determinism, gradient
// checks over every dim and errors.
#include <doctest/doctest.h>

#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/ops/softmax.hpp>

#include "elementwise_util.hpp"
#include "gradcheck.hpp"

using namespace ew_test;
namespace gr = gatedrccb;

namespace {
// Independent reference: softmax of every line along `d` of a contiguous tensor, by index arithmetic in long double.
std::vector<double> reference_softmax(const TD& x, int64_t d, bool log) {
  const auto& s = x.shape();
  int64_t outer = 1, inner = 1;
  for (int64_t i = 0; i < d; ++i) outer *= s[size_t(i)];
  for (size_t i = size_t(d) + 1; i < s.size(); ++i) inner *= s[i];
  const int64_t n = s[size_t(d)];
  auto v = x.to_vector();
  std::vector<double> out(v.size());
  for (int64_t o = 0; o < outer; ++o)
    for (int64_t i = 0; i < inner; ++i) {
      long double mx = -INFINITY, sum = 0;
      for (int64_t j = 0; j < n; ++j) mx = std::max<long double>(mx, v[size_t((o * n + j) * inner + i)]);
      for (int64_t j = 0; j < n; ++j) sum += std::exp((long double)v[size_t((o * n + j) * inner + i)] - mx);
      for (int64_t j = 0; j < n; ++j) {
        const long double z = (long double)v[size_t((o * n + j) * inner + i)] - mx;
        out[size_t((o * n + j) * inner + i)] = double(log ? z - std::log(sum) : std::exp(z) / sum);
      }
    }
  return out;
}
}  // namespace

TEST_CASE("hand-computed values") {
  TD x = vec({1, 2, 3});
  check_values(gr::softmax(x, 0), {0.09003057317038046, 0.24472847105479764, 0.6652409557748219}, 1e-14);
  check_values(gr::log_softmax(x, 0), {-2.4076059644443806, -1.4076059644443806, -0.4076059644443806}, 1e-14);
  check_values(gr::softmax(TD::from_vector({2, 2}, {0, 0, 1, 1}), 1), {0.5, 0.5, 0.5, 0.5});
  check_values(gr::softmax(TD::from_vector({2, 2}, {0, 0, 1, 1}), 0),
               {0.2689414213699951, 0.2689414213699951, 0.7310585786300049, 0.7310585786300049}, 1e-14);
}

TEST_CASE("numerically stable for large inputs, -inf entries and NaN") {
  check_values(gr::softmax(vec({1000, 1001}), 0), {0.2689414213699951, 0.7310585786300049}, 1e-14);
  check_values(gr::log_softmax(vec({-1000, 0}), 0), {-1000, 0}, 1e-14);
  TF f = TF::from_vector({3}, {100.f, 101.f, 102.f});
  check_values(gr::softmax(f, 0), {0.09003057317038046, 0.24472847105479764, 0.6652409557748219}, 1e-6);
  check_values(gr::softmax(vec({-kInf, 0}), 0), {0, 1});
  check_values(gr::log_softmax(vec({-kInf, 0}), 0), {-kInf, 0});
  check_values(gr::softmax(vec({-kInf, -kInf}), 0), {kNaN, kNaN});  // as PyTorch
  check_values(gr::softmax(TD::from_vector({2, 2}, {kNaN, 0, 1, 1}), 1), {kNaN, kNaN, 0.5, 0.5});
  check_values(gr::softmax(TD::from_vector({2, 2}, {0, kNaN, 1, 1}), 1), {kNaN, kNaN, 0.5, 0.5});
}

TEST_CASE("every dim, negative dims, wide inner extents") {
  for (auto shape : {gr::Shape{2, 3, 4}, gr::Shape{3, 70}, gr::Shape{1, 5, 1}, gr::Shape{130, 2, 3}}) {
    TD x = gradcheck::uniform(shape, 31, -5, 5);
    const int64_t nd = int64_t(shape.size());
    for (int64_t d = -nd; d < nd; ++d) {
      CAPTURE(gr::shape_str(shape));
      CAPTURE(d);
      const int64_t pd = d < 0 ? d + nd : d;
      check_values(gr::softmax(x, d), reference_softmax(x, pd, false), 1e-14);
      check_values(gr::log_softmax(x, d), reference_softmax(x, pd, true), 1e-14);
    }
  }
  // float: sums in double, results within float rounding
  TF xf = TF::from_vector({2, 3}, {0.1f, -2.f, 3.f, 7.f, 7.f, -1.f});
  TD xd = TD::from_vector({2, 3}, {0.1f, -2.f, 3.f, 7.f, 7.f, -1.f});
  check_values(gr::softmax(xf, -1), reference_softmax(xd, 1, false), 1e-6);
}

TEST_CASE("strided input equals its contiguous copy; 0-dim and empty tensors") {
  TD base = gradcheck::uniform({4, 6}, 32, -3, 3);
  TD v = transposed_view(base);
  REQUIRE_FALSE(v.is_contiguous());
  for (int64_t d : {0, 1}) {
    CHECK(gr::softmax(v, d).to_vector() == gr::softmax(v.contiguous(), d).to_vector());
    CHECK(gr::log_softmax(v, d).to_vector() == gr::log_softmax(v.contiguous(), d).to_vector());
  }
  check_values(gr::softmax(TD::scalar(3), 0), {1});
  check_values(gr::log_softmax(TD::scalar(3), -1), {0});
  CHECK(gr::softmax(TD::zeros({0, 4}), 1).shape() == gr::Shape{0, 4});
}

TEST_CASE("gradient checks over every dim") {
  using gradcheck::Case;
  using gradcheck::uniform;
  using V = std::vector<TD>;
  TD x = uniform({2, 3, 4}, 33, -2, 2);
  std::vector<Case> cases;
  for (int64_t d : {0, 1, 2, -1, -3}) {
    cases.push_back({"softmax dim " + std::to_string(d), [d](const V& v) { return gr::softmax(v[0], d); }, {x}});
    cases.push_back(
        {"log_softmax dim " + std::to_string(d), [d](const V& v) { return gr::log_softmax(v[0], d); }, {x}});
  }
  TD wide = uniform({2, 70}, 34, -2, 2);  // inner extent 70 spans two inner chunks when reducing dim 0
  cases.push_back({"softmax wide inner", [](const V& v) { return gr::softmax(v[0], 0); }, {wide}});
  cases.push_back({"log_softmax wide inner", [](const V& v) { return gr::log_softmax(v[0], 0); }, {wide}});
  cases.push_back({"softmax of log_softmax", [](const V& v) { return gr::softmax(gr::log_softmax(v[0], 1), 0); },
                   {uniform({3, 4}, 35, -2, 2)}});
  cases.push_back({"softmax 0-dim", [](const V& v) { return gr::softmax(v[0], 0) * v[0]; }, {TD::scalar(0.7)}});
  gradcheck::check_all(cases);
}

TEST_CASE("1 and 2 threads give bitwise-identical results and gradients") {
  gr::Generator gen(36);
  TF x = TF::rand({300, 40, 9}, gen);
  auto run = [&](int threads) {
    gr::set_num_threads(threads);
    TF xl = x.clone().requires_grad_(true);
    TF y = gr::log_softmax(xl, 1) * gr::softmax(xl, -1);
    y.backward(TF::ones(y.shape()));
    auto out = y.to_vector();
    auto g = xl.grad().to_vector();
    out.insert(out.end(), g.begin(), g.end());
    return out;
  };
  const int prev = gr::get_num_threads();
  const auto before = gr::detail::multi_block_calls().load();
  auto one = run(1);
  auto two = run(2);
  gr::set_num_threads(prev);
  CHECK(gr::detail::multi_block_calls().load() > before);  // the kernels really split into several blocks
  CHECK(one == two);
}

TEST_CASE("errors name the op and the shape") {
  TD x = TD::zeros({2, 3});
  CHECK_GR_ERROR(gr::softmax(x, 2), "softmax:", "dim 2", "[2,3]");
  CHECK_GR_ERROR(gr::log_softmax(x, -3), "log_softmax:", "dim -3", "[2,3]");
  CHECK_GR_ERROR(gr::softmax(TD::scalar(1), 1), "softmax:", "[]");
}
