// Disparity metrics on hand-computed cases: EPE, bad-1/2/3 and D1-all (and where they differ), the thresholds'
// strictness, the valid mask and non-finite ground truth, a frame without valid pixels, the mean over frames, and the
// errors (shapes, non-finite predictions).
#include <doctest/doctest.h>

#include <cmath>
#include <limits>

#include <gatedrccb/eval/disparity_metrics.hpp>

#include "gradcheck.hpp"

namespace gr = gatedrccb;
namespace ev = gatedrccb::eval;
using TF = gr::Tensor<float>;

namespace {
// gt   [10, 20, 40;  100, 5, 50]
// pred [10.5, 21.5, 42.5;  104, 1000, 53.5], pixel (1, 1) not valid.
// Counted errors 0.5, 1.5, 2.5, 4, 3.5 (all exact in float).
TF case_gt() { return TF::from_vector({1, 2, 3}, {10, 20, 40, 100, 5, 50}); }
TF case_pred() { return TF::from_vector({1, 2, 3}, {10.5f, 21.5f, 42.5f, 104, 1000, 53.5f}); }
TF case_valid() { return TF::from_vector({1, 2, 3}, {1, 1, 1, 1, 0, 1}); }
}  // namespace

TEST_CASE("disparity_metrics: a 2x3 map by hand; D1-all differs from bad-3 (4 px on 100 px is no outlier)") {
  const ev::DisparityMetrics m = ev::disparity_metrics(case_pred(), case_gt(), case_valid());
  CHECK(m.pixels == 5);
  CHECK(m.frames == 1);
  CHECK(m.valid());
  CHECK_CLOSE(m.epe, 12.0 / 5.0, 1e-15);  // (0.5 + 1.5 + 2.5 + 4 + 3.5) / 5; the invalid pixel's 995 px is left out
  CHECK(m.bad1 == 80.0);                  // 1.5, 2.5, 4, 3.5
  CHECK(m.bad2 == 60.0);                  // 2.5, 4, 3.5
  CHECK(m.bad3 == 40.0);                  // 4, 3.5
  CHECK(m.d1_all == 20.0);                // 3.5 > 3 and > 0.05·50 = 2.5; 4 > 3 but not > 0.05·100 = 5
}

TEST_CASE("disparity_metrics: the thresholds are strict; D1's 5 % of |gt|") {
  // errors exactly 1, 2, 3 px (not bad), then 3.25 px at gt 60 (> 3, > 3: outlier) and at gt 80 (> 3, not > 4).
  const TF gt = TF::from_vector({1, 5}, {10, 20, 30, 60, 80});
  const TF pred = TF::from_vector({1, 5}, {11, 18, 33, 63.25f, 76.75f});
  const ev::DisparityMetrics m = ev::disparity_metrics(pred, gt, TF::ones({1, 5}));
  CHECK(m.pixels == 5);
  CHECK(m.bad1 == 80.0);  // 2, 3, 3.25, 3.25
  CHECK(m.bad2 == 60.0);  // 3, 3.25, 3.25
  CHECK(m.bad3 == 40.0);  // 3.25, 3.25
  CHECK(m.d1_all == 20.0);
  CHECK_CLOSE(m.epe, (1 + 2 + 3 + 3.25 + 3.25) / 5.0, 1e-15);
}

TEST_CASE("disparity_metrics: H×W and 1×H×W mix; non-finite gt and valid <= 0 do not count") {
  const float inf = std::numeric_limits<float>::infinity(), nan = std::numeric_limits<float>::quiet_NaN();
  const TF gt = TF::from_vector({2, 2}, {10, inf, nan, 4});
  const TF pred = TF::from_vector({1, 2, 2}, {12, 0, 0, 4.5f});
  const TF valid = TF::from_vector({2, 2}, {1, 1, 1, 1});
  const ev::DisparityMetrics m = ev::disparity_metrics(pred, gt, valid);
  CHECK(m.pixels == 2);
  CHECK(m.epe == 1.25);
  CHECK(m.bad1 == 50.0);
  CHECK(m.bad3 == 0.0);
  // A negative or NaN mask value is "not valid".
  const ev::DisparityMetrics n = ev::disparity_metrics(pred, gt, TF::from_vector({2, 2}, {-1, 1, 1, nan}));
  CHECK(n.pixels == 0);
}

TEST_CASE("disparity_metrics: no valid pixel gives pixels = 0, frames = 0 and NaN metrics; the mean skips it") {
  const ev::DisparityMetrics m = ev::disparity_metrics(case_pred(), case_gt(), TF::zeros({1, 2, 3}));
  CHECK(m.pixels == 0);
  CHECK(m.frames == 0);
  CHECK_FALSE(m.valid());
  CHECK(std::isnan(m.epe));
  CHECK(std::isnan(m.bad1));
  CHECK(std::isnan(m.bad2));
  CHECK(std::isnan(m.bad3));
  CHECK(std::isnan(m.d1_all));

  ev::DisparityMetricsMean empty;
  CHECK(std::isnan(empty.mean().epe));
  CHECK(empty.mean().frames == 0);

  ev::DisparityMetricsMean acc;
  acc.add(ev::disparity_metrics(case_pred(), case_gt(), case_valid()));  // EPE 2.4, bad1 80, D1 20, 5 px
  acc.add(m);                                                             // skipped
  // A second frame: errors 0 and 6 at gt 10 and 100 -> EPE 3, bad-1..3 50 %, D1 50 % (6 > 5).
  acc.add(ev::disparity_metrics(TF::from_vector({1, 2}, {10, 106}), TF::from_vector({1, 2}, {10, 100}),
                                TF::ones({1, 2})));
  const ev::DisparityMetrics mean = acc.mean();
  CHECK(acc.skipped() == 1);
  CHECK(mean.frames == 2);
  CHECK(mean.pixels == 7);
  // The mean of the frames' metrics, not of the pooled pixels (pooled EPE would be 18/7).
  CHECK_CLOSE(mean.epe, (2.4 + 3.0) / 2, 1e-15);
  CHECK(mean.bad1 == 65.0);
  CHECK(mean.bad2 == 55.0);
  CHECK(mean.bad3 == 45.0);
  CHECK(mean.d1_all == 35.0);
}

TEST_CASE("disparity_metrics: errors name the op and the shapes or the count of non-finite predictions") {
  const float nan = std::numeric_limits<float>::quiet_NaN(), inf = std::numeric_limits<float>::infinity();
  CHECK_GR_ERROR(ev::disparity_metrics(TF::zeros({1, 2, 3}), TF::zeros({2, 2}), TF::ones({2, 2})),
                 "disparity_metrics:", "[1,2,3]", "[2,2]");
  CHECK_GR_ERROR(ev::disparity_metrics(TF::zeros({2, 3}), TF::zeros({2, 3}), TF::ones({2, 2})),
                 "disparity_metrics:", "valid mask [2,2]");
  CHECK_GR_ERROR(ev::disparity_metrics(TF::zeros({3, 2, 3}), TF::zeros({3, 2, 3}), TF::ones({3, 2, 3})),
                 "disparity_metrics:", "[3,2,3]");
  CHECK_GR_ERROR(ev::disparity_metrics(TF(), TF::zeros({2, 3}), TF::ones({2, 3})), "disparity_metrics:", "defined");
  // Two non-finite predictions where the ground truth is valid: the count and the first pixel.
  const TF pred = TF::from_vector({2, 3}, {1, nan, 1, 1, 1, inf});
  CHECK_GR_ERROR(ev::disparity_metrics(pred, TF::ones({2, 3}), TF::ones({2, 3})), "disparity_metrics:",
                 "2 non-finite", "y=0, x=1");
  // The same predictions where the ground truth is not valid are ignored.
  const ev::DisparityMetrics m =
      ev::disparity_metrics(pred, TF::ones({2, 3}), TF::from_vector({2, 3}, {1, 0, 1, 1, 1, 0}));
  CHECK(m.pixels == 4);
  CHECK(m.epe == 0.0);
}
