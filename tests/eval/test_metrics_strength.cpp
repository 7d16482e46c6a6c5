// Checks at the exact boundaries of the depth metrics (tests/README.md, "Tolerances"): every δ threshold is
// strict from both sides (ratios exactly 1.25, 1.5625 and 1.953125, all exact in binary), both range bounds are
// inclusive (g = lo and g = hi count, the next float outside does not), and the scaled Gated2Depth crop rounds to
// the nearest pixel (sizes whose exact crop has a fraction above one half).
#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <vector>

#include <gatedrccb/eval/metrics.hpp>

#include "close.hpp"

namespace ev = gatedrccb::eval;
using TF = gatedrccb::Tensor<float>;

namespace {
ev::Metrics one_row(const std::vector<float>& pred, const std::vector<float>& gt, const ev::EvalRange& r) {
  const int64_t n = int64_t(gt.size());
  return ev::depth_metrics(TF::from_vector({1, n}, pred), TF::from_vector({1, n}, gt), r);
}
}  // namespace

TEST_CASE("delta thresholds are strict at exactly 1.25, 1.25^2 and 1.25^3, over- and under-predicting") {
  // gt 64: predictions 80, 100, 125 are ratios 1.25, 1.5625, 1.953125; then the same ratios as g/p.
  const ev::EvalRange r = ev::range_sparse_0_160();
  const ev::Metrics over = one_row({80, 100, 125}, {64, 64, 64}, r);
  REQUIRE(over.points == 3);
  CHECK(over.delta1 == 0.0);
  CHECK(over.delta2 == 100.0 / 3.0);  // only 1.25 < 1.5625
  CHECK(over.delta3 == 200.0 / 3.0);  // 1.25 and 1.5625 < 1.953125, 1.953125 is not
  const ev::Metrics under = one_row({64, 64, 64}, {80, 100, 125}, r);
  CHECK(under.delta1 == 0.0);
  CHECK(under.delta2 == 100.0 / 3.0);
  CHECK(under.delta3 == 200.0 / 3.0);
  // Just inside every threshold.
  const ev::Metrics in = one_row({79.99f, 99.99f, 124.99f}, {64, 64, 64}, r);
  CHECK(in.delta1 == 100.0 / 3.0);
  CHECK(in.delta2 == 200.0 / 3.0);
  CHECK(in.delta3 == 100.0);
}

TEST_CASE("range bounds are inclusive at both ends, for every paper range") {
  struct Case {
    ev::EvalRange r;
    float lo, hi;
  };
  for (const Case& c : {Case{ev::range_sparse_0_160(), 0, 160}, Case{ev::range_accumulated_0_220(), 0, 220},
                        Case{ev::range_accumulated_100_220(), 100, 220}}) {
    CAPTURE(c.r.name);
    // gt = hi counts, the next float above does not; for 100-220 also gt = lo counts and the float below does not
    // (for the 0-x ranges the third point repeats hi and the fourth is below 0: no ground truth).
    const float above = std::nextafter(c.hi, 1e9f), below = std::nextafter(c.lo, -1e9f);
    const float third = c.lo > 0 ? c.lo : c.hi;
    const ev::Metrics m = one_row({150, 150, 150, 150}, {c.hi, above, third, below}, c.r);
    CHECK(m.points == 2);
    CHECK_CLOSE(m.mae, (std::abs(150.0 - c.hi) + std::abs(150.0 - third)) / 2, 1e-12);
  }
}

TEST_CASE("the scaled Gated2Depth crop rounds to the nearest pixel") {
  // W 100: 100·980/1280 = 76.5625 -> 77, x0 = (100 − 77)/2 = 11; H 100: 100·420/720 = 58.33 -> 58, y0 = 21.
  const ev::Crop c = ev::gated2depth_crop(100, 100);
  CHECK(c.x0 == 11);
  CHECK(c.x1 == 88);
  CHECK(c.y0 == 21);
  CHECK(c.y1 == 79);
  // H 90: 52.5 -> 53 (llround rounds halves away from zero), y0 = 18; W 320 (--scale 0.25): exactly 245.
  const ev::Crop d = ev::gated2depth_crop(90, 320);
  CHECK(d.y1 - d.y0 == 53);
  CHECK(d.y0 == 18);
  CHECK(d.x1 - d.x0 == 245);
  CHECK(d.x0 == 37);
}

TEST_CASE("Gated2Depth protocol: a non-finite or non-positive ground truth is no ground truth, not a clipped one") {
  // Both protocol clips would turn +inf into 80 m and −1 into 3 m; neither may count.
  const float inf = std::numeric_limits<float>::infinity();
  const ev::EvalRange r = ev::range_gated2depth();
  ev::EvalRange nocrop = r;
  nocrop.g2d_crop = false;
  const ev::Metrics m = one_row({80, 3, 10, 12}, {inf, -1, 0, 10}, nocrop);
  CHECK(m.points == 1);
  CHECK_CLOSE(m.mae, 2.0, 1e-12);
}
