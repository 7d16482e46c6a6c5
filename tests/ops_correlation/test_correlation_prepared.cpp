// group_correlation with a prepared right map (prepare_correlation_right, the form a cascade uses to copy its right
// features to the correlation's layout once): the same bits as the plain call in the output and every gradient,
// in both modes, with a right map of another size in Sample mode; its gradient in double; a prepared map that does
// not belong to its `right` is an error.
#include <doctest/doctest.h>

#include <cstring>
#include <vector>

#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/ops/correlation.hpp>
#include <gatedrccb/ops/reduce.hpp>

#include "gradcheck.hpp"

namespace gr = gatedrccb;
using TF = gr::Tensor<float>;
using TD = gr::Tensor<double>;

namespace {
bool same_bits(const TF& a, const TF& b) {
  return a.shape() == b.shape() && std::memcmp(a.data(), b.data(), size_t(a.numel()) * sizeof(float)) == 0;
}
}  // namespace

TEST_CASE("group_correlation: the prepared right map gives the plain call's bits, forward and backward") {
  gr::Generator gen(5);
  struct Case {
    gr::CorrelationMode mode;
    gr::CorrelationWindow win;
    int64_t Hr, Wr;
    bool offsets;
  };
  const Case cases[] = {{gr::CorrelationMode::WarpThenShift, {1, 9, 1}, 5, 7, false},
                        {gr::CorrelationMode::WarpThenShift, {3, 3, 1}, 5, 7, false},
                        {gr::CorrelationMode::Sample, {1, 9, 1}, 5, 7, true},
                        {gr::CorrelationMode::Sample, {3, 3, 2}, 4, 9, true}};
  for (const auto& c : cases) {
    const int64_t K = c.win.rows * c.win.cols;
    const TF l0 = TF::randn({2, 8, 5, 7}, gen), r0 = TF::randn({2, 8, c.Hr, c.Wr}, gen);
    const TF f0 = TF::randn({2, 2, 5, 7}, gen) * 2.f;
    const TF o0 = c.offsets ? TF::randn({2, 2 * K, 5, 7}, gen) * 0.5f : TF();
    const TF cot = TF::randn({2, 2 * K, 5, 7}, gen);
    std::vector<TF> outs, grads;
    for (int prepared = 0; prepared < 2; ++prepared) {
      TF l = l0.clone().requires_grad_(true), r = r0.clone().requires_grad_(true), f = f0.clone().requires_grad_(true);
      TF o = c.offsets ? o0.clone().requires_grad_(true) : TF();
      TF y = prepared ? gr::group_correlation(l, gr::prepare_correlation_right(r), f, o, c.win, 2, c.mode)
                      : gr::group_correlation(l, r, f, o, c.win, 2, c.mode);
      gr::sum(y * cot).backward();
      outs.push_back(y.detach());
      grads.push_back(l.grad());
      grads.push_back(r.grad());
      grads.push_back(f.grad());
      if (c.offsets) grads.push_back(o.grad());
    }
    CHECK(same_bits(outs[0], outs[1]));
    const size_t half = grads.size() / 2;
    for (size_t i = 0; i < half; ++i) CHECK(same_bits(grads[i], grads[half + i]));
  }
}

TEST_CASE("group_correlation with a prepared right map: gradient (double, central differences)") {
  const TD off = gradcheck::uniform({1, 18, 3, 4}, 4, -0.7, 0.7);
  gradcheck::check_all(
      {{"group_correlation(prepared)",
        [&](const std::vector<TD>& x) {
          return gr::group_correlation(x[0], gr::prepare_correlation_right(x[1]), x[2], off, gr::CorrelationWindow{3, 3, 1},
                                       2, gr::CorrelationMode::Sample);
        },
        {gradcheck::uniform({1, 4, 3, 4}, 1), gradcheck::uniform({1, 4, 3, 4}, 2), gradcheck::uniform({1, 2, 3, 4}, 3, -0.8, 0.8)}}});
}

TEST_CASE("group_correlation: a prepared map of another tensor is refused") {
  const TF l = TF::zeros({1, 4, 3, 4}), f = TF::zeros({1, 2, 3, 4});
  auto p = gr::prepare_correlation_right(TF::zeros({1, 4, 3, 5}));
  p.right = TF::zeros({1, 4, 3, 4});
  CHECK_GR_ERROR(gr::group_correlation(l, p, f, TF(), gr::CorrelationWindow{1, 9, 1}, 2, gr::CorrelationMode::WarpThenShift),
                 "group_correlation", "prepared right map", "[1,4,3,4]");
  CHECK_GR_ERROR(gr::prepare_correlation_right(TF::zeros({4, 3, 4})), "prepare_correlation_right", "[4,3,4]");
}
