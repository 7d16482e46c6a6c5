// Depth metrics on hand-computed cases: ranges, the prediction clip, the Gated2Depth protocol and crop, the mean
// over frames (not over points), day/night aggregation, the tables and the JSON.
#include <doctest/doctest.h>

#include <cmath>

#include <gatedrccb/eval/metrics.hpp>
#include <gatedrccb/eval/report.hpp>
#ifdef GATEDRCCB_WITH_IO
#include <gatedrccb/eval/report_json.hpp>
#endif

#include "gradcheck.hpp"

namespace gr = gatedrccb;
namespace ev = gatedrccb::eval;
using TF = gr::Tensor<float>;

namespace {
// gt:   [0, 10, 20, 170;  5, 100, 40, 50]
// pred: [7, 12, 20, 100;  0.01, 90, 60, 95]
TF case_gt() { return TF::from_vector({1, 2, 4}, {0, 10, 20, 170, 5, 100, 40, 50}); }
TF case_pred() { return TF::from_vector({1, 2, 4}, {7, 12, 20, 100, 0.01f, 90, 60, 95}); }
}  // namespace

TEST_CASE("0-160 m: gt = 0 and gt > 160 excluded, prediction clipped to 0.1 m, every metric by hand") {
  const ev::Metrics m = ev::depth_metrics(case_pred(), case_gt(), ev::range_sparse_0_160());
  // counted: (10,12) (20,20) (5,0.1) (100,90) (40,60) (50,95); errors 2, 0, -4.9, -10, 20, 45
  CHECK(m.points == 6);
  CHECK(m.frames == 1);
  // Sums in double of exactly representable errors (the 0.1 m clip is applied in double): rtol 1e-14.
  CHECK_CLOSE(m.rmse, std::sqrt((4 + 0 + 24.01 + 100 + 400 + 2025) / 6.0), 1e-14);
  CHECK_CLOSE(m.mae, 81.9 / 6, 1e-14);
  CHECK_CLOSE(m.ard, (0.2 + 0 + 0.98 + 0.1 + 0.5 + 0.9) / 6, 1e-14);
  // ratios 1.2, 1, 50, 1.11, 1.5, 1.9 against 1.25, 1.5625, 1.953125
  CHECK_CLOSE(m.delta1, 50.0, 1e-14);
  CHECK_CLOSE(m.delta2, 400.0 / 6, 1e-14);
  CHECK_CLOSE(m.delta3, 500.0 / 6, 1e-14);
}

TEST_CASE("a prediction of exactly 0 is no prediction: left out of every metric and counted as uncovered") {
  // The case above with two predictions set to 0 (the (10, 12) and (40, 60) points): the other four are scored as
  // before, the two are counted, and a tiny positive prediction is still clipped to 0.1 m and scored.
  TF pred = TF::from_vector({1, 2, 4}, {7, 0, 20, 100, 0.01f, 90, 0, 95});
  const ev::Metrics m = ev::depth_metrics(pred, case_gt(), ev::range_sparse_0_160());
  CHECK(m.points == 4);
  CHECK(m.uncovered == 2);
  // counted: (20,20) (5,0.1) (100,90) (50,95): errors 0, -4.9, -10, 45
  CHECK_CLOSE(m.mae, 59.9 / 4, 1e-14);
  // A prediction of 0 where there is no ground truth (gt = 0) or outside the range is not counted at all.
  TF pred2 = TF::from_vector({1, 2, 4}, {0, 12, 20, 0, 0.01f, 90, 60, 95});
  CHECK(ev::depth_metrics(pred2, case_gt(), ev::range_sparse_0_160()).uncovered == 0);
  // Aggregates sum the uncovered points, also of frames that have none scored.
  ev::MetricsMean mm;
  mm.add(m);
  mm.add(ev::depth_metrics(TF::zeros({1, 2, 4}), case_gt(), ev::range_sparse_0_160()));
  CHECK(mm.mean().uncovered == 2 + 6);
  CHECK(mm.mean().frames == 1);
}

TEST_CASE("100-220 m: the lower bound excludes near points, bounds are inclusive") {
  const ev::Metrics m = ev::depth_metrics(case_pred(), case_gt(), ev::range_accumulated_100_220());
  // counted: (170,100) and (100,90): errors -70, -10
  CHECK(m.points == 2);
  CHECK_CLOSE(m.rmse, 50.0, 1e-14);
  CHECK_CLOSE(m.mae, 40.0, 1e-14);
  CHECK_CLOSE(m.ard, (70.0 / 170 + 0.1) / 2, 1e-14);
  CHECK_CLOSE(m.delta1, 50.0, 1e-14);
  CHECK_CLOSE(m.delta2, 50.0, 1e-14);
  CHECK_CLOSE(m.delta3, 100.0, 1e-14);
  // 0-220 counts all seven points with gt > 0
  CHECK(ev::depth_metrics(case_pred(), case_gt(), ev::range_accumulated_0_220()).points == 7);
}

TEST_CASE("predictions above 250 m and +inf are clipped to 250 m; non-finite gt is no ground truth") {
  TF gt = TF::from_vector({1, 3}, {200, 200, std::nanf("")});
  TF pred = TF::from_vector({1, 3}, {1000, INFINITY, 5});
  const ev::Metrics m = ev::depth_metrics(pred, gt, ev::range_accumulated_0_220());
  CHECK(m.points == 2);
  CHECK_CLOSE(m.mae, 50.0, 1e-14);
  CHECK_CLOSE(m.delta1, 0.0, 0);  // 250 / 200 = 1.25 is not < 1.25
  CHECK_CLOSE(m.delta2, 100.0, 1e-14);
}

TEST_CASE("the 1.25 threshold is strict") {
  TF gt = TF::from_vector({1, 2}, {100, 100});
  TF pred = TF::from_vector({1, 2}, {125, 124});
  const ev::Metrics m = ev::depth_metrics(pred, gt, ev::range_sparse_0_160());
  CHECK_CLOSE(m.delta1, 50.0, 1e-14);
}

TEST_CASE("Gated2Depth protocol: 980x420 centre crop, both clipped to [3, 80] m") {
  const ev::Crop c = ev::gated2depth_crop(720, 1280);
  CHECK(c.y0 == 150);
  CHECK(c.y1 == 570);
  CHECK(c.x0 == 150);
  CHECK(c.x1 == 1130);
  const ev::Crop h = ev::gated2depth_crop(360, 640);  // --scale 0.5
  CHECK(h.x1 - h.x0 == 490);
  CHECK(h.y1 - h.y0 == 210);
  CHECK(h.x0 == 75);
  CHECK(h.y0 == 75);

  std::vector<float> g(720 * 1280, 0.f), p(720 * 1280, 10.f);
  auto at = [](int y, int x) { return size_t(y) * 1280 + size_t(x); };
  g[at(100, 640)] = 10, p[at(100, 640)] = 50;   // above the crop: ignored
  g[at(360, 149)] = 10, p[at(360, 149)] = 50;   // left of the crop: ignored
  g[at(570, 640)] = 10, p[at(570, 640)] = 50;   // first row below the crop: ignored
  g[at(360, 640)] = 1.5, p[at(360, 640)] = 2;   // both clipped to 3: error 0
  g[at(569, 1129)] = 95, p[at(569, 1129)] = 70; // gt clipped to 80: error 10
  g[at(150, 150)] = 50, p[at(150, 150)] = 200;  // prediction clipped to 80: error 30
  const ev::Metrics m = ev::depth_metrics(TF::from_vector({720, 1280}, p), TF::from_vector({1, 720, 1280}, g),
                                          ev::range_gated2depth());
  CHECK(m.points == 3);
  CHECK_CLOSE(m.mae, 40.0 / 3, 1e-14);
  CHECK_CLOSE(m.rmse, std::sqrt(1000.0 / 3), 1e-14);
  CHECK_CLOSE(m.ard, (0 + 10.0 / 80 + 30.0 / 50) / 3, 1e-14);
  CHECK_CLOSE(m.delta1, 200.0 / 3, 1e-14);  // ratios 1, 80/70 = 1.14, 80/50 = 1.6
}

TEST_CASE("mean over frames, not over points; frames without points are skipped; day and night apart") {
  ev::Report r({{ev::GroundTruth::Sparse, ev::range_sparse_0_160()}});
  r.method = "Baseline";
  r.modality = "Mono-Gated";
  r.train = "D";
  auto frame = [&](const std::string& id, bool night, std::vector<float> gt, std::vector<float> pred) {
    const int64_t n = int64_t(gt.size());
    ev::FrameResult f{id, night, {ev::depth_metrics(TF::from_vector({1, n}, pred), TF::from_vector({1, n}, gt),
                                                    r.specs[0].range)}};
    r.add_frame(f);
  };
  frame("000001", false, {10}, {11});              // MAE 1
  frame("000002", false, {10, 10, 10}, {13, 13, 13});  // MAE 3
  frame("000003", false, {0, 0}, {5, 5});          // no ground truth: skipped
  frame("000004", true, {20}, {30});               // night: MAE 10
  const ev::Metrics day = r.mean(0, false), night = r.mean(0, true);
  CHECK(day.frames == 2);
  CHECK(day.points == 4);
  CHECK_CLOSE(day.mae, 2.0, 1e-14);  // pooled would be 10/4 = 2.5
  CHECK_CLOSE(day.rmse, 2.0, 1e-14);
  CHECK_CLOSE(day.ard, 0.2, 1e-14);
  CHECK(night.frames == 1);
  CHECK_CLOSE(night.mae, 10.0, 1e-14);
  CHECK_CLOSE(night.delta1, 0.0, 0);
  CHECK_CLOSE(night.delta2, 100.0, 1e-14);

  const std::string md = ev::table1_markdown(r);
  CHECK(md.find("| | Method | Modality | Train | RMSE [m] | ARD | MAE [m] | δ1 [%] | δ2 [%] | δ3 [%] |") !=
        std::string::npos);
  const size_t pn = md.find("Night"), pd = md.find("Day (Evaluated");
  REQUIRE(pn != std::string::npos);
  REQUIRE(pd != std::string::npos);
  CHECK(pn < pd);  // night block first, as the paper
  CHECK(md.find("| | Baseline | Mono-Gated | D | 10.00 | 0.50 | 10.00 | 0.00 | 100.00 | 100.00 |") != std::string::npos);
  CHECK(md.find("| | Baseline | Mono-Gated | D | 2.00 | 0.20 | 2.00 | 50.00 | 100.00 | 100.00 |") != std::string::npos);
  const std::string t2 = ev::table2_markdown(r);  // only the sparse 0-160 exists: the other columns are empty
  CHECK(t2.find("| **Night** | Baseline | 10.00 | 10.00 | – | – | – | – |") != std::string::npos);

#ifdef GATEDRCCB_WITH_IO
  const nlohmann::json j = ev::report_to_json(r);
  CHECK(j["method"] == "Baseline");
  REQUIRE(j["summary"].size() == 1);
  CHECK(j["summary"][0]["ground_truth"] == "sparse");
  CHECK(j["summary"][0]["range"] == "0-160m");
  CHECK_CLOSE(j["summary"][0]["day"]["mae_m"].get<double>(), 2.0, 1e-14);
  CHECK(j["summary"][0]["night"]["frames"] == 1);
  REQUIRE(j["frames"].size() == 4);
  CHECK(j["frames"][2]["sparse/0-160m"].is_null());
  CHECK(j["frames"][3]["daytime"] == "night");
#endif
}

TEST_CASE("paper specs") {
  const auto s = ev::paper_specs(true);
  REQUIRE(s.size() == 5);
  CHECK(s[0].key() == "sparse/0-160m");
  CHECK(s[1].key() == "accumulated/0-160m");
  CHECK(s[2].key() == "accumulated/0-220m");
  CHECK(s[3].key() == "accumulated/100-220m");
  CHECK(s[4].range.protocol == ev::Protocol::ClipBoth);
  CHECK(s[4].range.lo == 3);
  CHECK(s[4].range.hi == 80);
}

TEST_CASE("errors") {
  TF a = TF::zeros({1, 2, 3}), b = TF::zeros({1, 3, 2});
  CHECK_GR_ERROR(ev::depth_metrics(a, b, ev::range_sparse_0_160()), "depth_metrics:", "[1,2,3]", "[1,3,2]");
  CHECK_GR_ERROR(ev::depth_metrics(TF::zeros({2, 2, 3}), a, ev::range_sparse_0_160()), "depth_metrics:",
                 "[2,2,3]");
  TF gt = TF::from_vector({1, 2}, {5, 0}), pred = TF::from_vector({1, 2}, {std::nanf(""), std::nanf("")});
  CHECK_GR_ERROR(ev::depth_metrics(pred, gt, ev::range_sparse_0_160()), "depth_metrics:", "NaN", "x=0");
  // a NaN where there is no ground truth is ignored
  TF gt2 = TF::from_vector({1, 2}, {0, 5}), pred2 = TF::from_vector({1, 2}, {std::nanf(""), 5});
  CHECK(ev::depth_metrics(pred2, gt2, ev::range_sparse_0_160()).points == 1);
  ev::Report r;
  CHECK_GR_ERROR(r.add_frame({"x", false, {}}), "eval_report:", "expected 4");
}
