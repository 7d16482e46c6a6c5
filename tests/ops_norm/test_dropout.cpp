// dropout and drop_path: statistics, scaling, per-sample masks, determinism (generator state, thread count),
// gradients through the mask.
#include <doctest/doctest.h>

#include <cmath>

#include <gatedrccb/ops/dropout.hpp>

#include "gradcheck.hpp"

using gatedrccb::Generator;
using gatedrccb::Tensor;
using TD = Tensor<double>;
using TF = Tensor<float>;

TEST_CASE("dropout: eval or p = 0 returns the input itself; p = 1 zeroes") {
  Generator g(1);
  auto x = TF::ones({3, 4});
  CHECK(gatedrccb::dropout(x, 0.5f, false, g).impl() == x.impl());
  CHECK(gatedrccb::dropout(x, 0.0f, true, g).impl() == x.impl());
  for (float v : gatedrccb::dropout(x, 1.0f, true, g).to_vector()) CHECK(v == 0.0f);
  CHECK_GR_ERROR(gatedrccb::dropout(x, 1.5f, true, g), "dropout:", "1.5", "[3,4]");
  CHECK_GR_ERROR(gatedrccb::dropout(x, -0.1f, true, g), "dropout:", "[3,4]");
}

TEST_CASE("dropout keeps about 1 - p of the elements and scales them by 1/(1-p)") {
  Generator g(2);
  const int64_t n = 200000;
  for (float p : {0.1f, 0.3f, 0.75f}) {
    auto y = gatedrccb::dropout(TF::ones({n}), p, true, g).to_vector();
    int64_t kept = 0;
    const float scale = float(1.0 / (1.0 - double(p)));
    for (float v : y) {
      if (v != 0.0f) {
        ++kept;
        CHECK_MESSAGE(v == scale, v);
      }
    }
    const double frac = double(kept) / double(n);
    const double sigma = std::sqrt(double(p) * (1 - double(p)) / double(n));
    CHECK_MESSAGE(std::abs(frac - (1 - double(p))) < 5 * sigma, "p=" << p << " kept " << frac);
  }
}

TEST_CASE("dropout masks depend only on the generator state, not on the thread count") {
  const int saved = gatedrccb::get_num_threads();
  gatedrccb::Generator gen(5);
  auto x = TF::randn({100003}, gen);
  Generator g(9);
  const auto st = g.state();
  gatedrccb::set_num_threads(1);
  auto a = gatedrccb::dropout(x, 0.4f, true, g).to_vector();
  auto b = gatedrccb::dropout(x, 0.4f, true, g).to_vector();  // a fresh mask
  g.set_state(st);
  gatedrccb::set_num_threads(2);
  auto c = gatedrccb::dropout(x, 0.4f, true, g).to_vector();
  gatedrccb::set_num_threads(saved);
  CHECK(a == c);
  CHECK(a != b);
}

TEST_CASE("drop_path drops whole samples, scales the kept ones, about 1 - p of them") {
  Generator g(3);
  const int64_t n = 2000;
  auto x = TD::ones({n, 3, 2});
  const double p = 0.25;
  auto y = gatedrccb::drop_path(x, p, true, g).to_vector();
  int64_t kept = 0;
  for (int64_t i = 0; i < n; ++i) {
    const double first = y[size_t(i * 6)];
    CHECK((first == 0.0 || first == 1.0 / 0.75));
    for (int64_t j = 1; j < 6; ++j) CHECK(y[size_t(i * 6 + j)] == first);
    kept += first != 0.0;
  }
  const double sigma = std::sqrt(p * (1 - p) / double(n));
  CHECK(std::abs(double(kept) / double(n) - 0.75) < 5 * sigma);
  CHECK(gatedrccb::drop_path(x, 0.5, false, g).impl() == x.impl());
  for (double v : gatedrccb::drop_path(x, 1.0, true, g).to_vector()) CHECK(v == 0.0);
  CHECK_GR_ERROR(gatedrccb::drop_path(x, 2.0, true, g), "drop_path:", "[2000,3,2]");
  CHECK_GR_ERROR(gatedrccb::drop_path(TD::scalar(1), 0.5, true, g), "drop_path:", "[]");
}

TEST_CASE("gradients of dropout and drop_path go through the mask") {
  // The same seed in every evaluation gives the same mask, as backward sees it.
  gradcheck::check_all({
      {"dropout p=0.4",
       [](const std::vector<TD>& a) {
         Generator g(17);
         return gatedrccb::dropout(a[0], 0.4, true, g);
       },
       {gradcheck::uniform({4, 5}, 1)}},
      {"drop_path p=0.5",
       [](const std::vector<TD>& a) {
         Generator g(18);
         return gatedrccb::drop_path(a[0], 0.5, true, g);
       },
       {gradcheck::uniform({6, 2, 2}, 2)}},
  });
  // and some were dropped and some kept in those masks (so the test sees both branches)
  Generator g(17);
  auto m = gatedrccb::dropout(TD::ones({4, 5}), 0.4, true, g).to_vector();
  int zeros = 0;
  for (double v : m) zeros += v == 0.0;
  CHECK(zeros > 0);
  CHECK(zeros < 20);
}
