#pragma once
// An evaluation run: per-frame metrics for every (ground truth, range) pair, their means over frames for day and
// night separately, and Markdown tables shaped like the paper's Table 1 (RMSE, ARD, MAE, δ1–3 on LiDAR points,
// night block then day block) and Table 2 (RMSE and MAE for 0–160 m, 0–220 m and 100–220 m on accumulated LiDAR).
// The paper prints RMSE/MAE in metres with two decimals, ARD as a fraction with two decimals, δ in percent with
// two decimals; so do these tables. JSON output: eval/report_json.hpp.
#include <array>
#include <cstdio>
#include <string>
#include <vector>

#include "metrics.hpp"

namespace gatedrccb::eval {

enum class GroundTruth { Sparse, Accumulated };
inline const char* ground_truth_name(GroundTruth g) { return g == GroundTruth::Sparse ? "sparse" : "accumulated"; }

struct EvalSpec {
  GroundTruth gt = GroundTruth::Sparse;
  EvalRange range;
  std::string key() const { return std::string(ground_truth_name(gt)) + "/" + range.name; }
};

// The paper's evaluations: Table 1 (sparse LiDAR, 0–160 m) and Table 2 (accumulated LiDAR, 0–160 m, 0–220 m and
// 100–220 m: its 0–160 m column differs from Table 1's, so it is on the accumulated maps too), optionally the
// Gated2Depth-compatible protocol on the sparse LiDAR.
inline std::vector<EvalSpec> paper_specs(bool with_gated2depth = false) {
  std::vector<EvalSpec> s = {{GroundTruth::Sparse, range_sparse_0_160()},
                             {GroundTruth::Accumulated, range_sparse_0_160()},
                             {GroundTruth::Accumulated, range_accumulated_0_220()},
                             {GroundTruth::Accumulated, range_accumulated_100_220()}};
  if (with_gated2depth) s.push_back({GroundTruth::Sparse, range_gated2depth()});
  return s;
}

struct FrameResult {
  std::string id;
  bool night = false;
  std::vector<Metrics> per_spec;  // one per Report::specs entry
};

struct Report {
  std::string method = "prediction", modality = "", train = "";
  std::vector<EvalSpec> specs;
  std::vector<FrameResult> frames;

  explicit Report(std::vector<EvalSpec> s = paper_specs()) : specs(std::move(s)) {}

  void add_frame(FrameResult f) {
    check(f.per_spec.size() == specs.size(), "eval_report", "frame ", f.id, " has ", f.per_spec.size(),
          " results, expected ", specs.size());
    frames.push_back(std::move(f));
  }

  // Mean over the frames of one daytime (night = false: day) for spec i.
  Metrics mean(size_t spec, bool night) const {
    MetricsMean m;
    for (const auto& f : frames)
      if (f.night == night) m.add(f.per_spec.at(spec));
    return m.mean();
  }

  // Index of the spec with this ground truth and range name; -1 if none.
  int64_t find(GroundTruth gt, const std::string& range_name) const {
    for (size_t i = 0; i < specs.size(); ++i)
      if (specs[i].gt == gt && specs[i].range.name == range_name) return int64_t(i);
    return -1;
  }
};

namespace detail {
inline std::string fmt2(double v) {
  if (std::isnan(v)) return "–";
  char b[64];
  std::snprintf(b, sizeof(b), "%.2f", v);
  return b;
}
}  // namespace detail

// Table 1 of the paper: | | Method | Modality | Train | RMSE [m] | ARD | MAE [m] | δ1 [%] | δ2 [%] | δ3 [%] |, a
// night block and a day block, on the given spec (default: sparse LiDAR, 0–160 m).
inline std::string table1_markdown(const Report& r, int64_t spec = -1) {
  if (spec < 0) spec = r.find(GroundTruth::Sparse, "0-160m");
  check(spec >= 0 && spec < int64_t(r.specs.size()), "table1_markdown", "no such evaluation in the report");
  const size_t s = size_t(spec);
  std::string md = "Evaluation on " + std::string(ground_truth_name(r.specs[s].gt)) + " LiDAR ground truth, " +
                   r.specs[s].range.name + " (mean over frames).\n\n";
  md += "| | Method | Modality | Train | RMSE [m] | ARD | MAE [m] | δ1 [%] | δ2 [%] | δ3 [%] |\n";
  md += "|---|---|---|---|---:|---:|---:|---:|---:|---:|\n";
  for (bool night : {true, false}) {
    const Metrics m = r.mean(s, night);
    md += std::string("| **Test Data – ") + (night ? "Night" : "Day") +
          " (Evaluated on LiDAR Ground-Truth Points)** | | | | | | | | | |\n";
    md += "| | " + r.method + " | " + r.modality + " | " + r.train + " | " + detail::fmt2(m.rmse) + " | " +
          detail::fmt2(m.ard) + " | " + detail::fmt2(m.mae) + " | " + detail::fmt2(m.delta1) + " | " +
          detail::fmt2(m.delta2) + " | " + detail::fmt2(m.delta3) + " |\n";
  }
  int64_t uncovered = 0, points = 0;
  for (bool night : {true, false}) {
    uncovered += r.mean(s, night).uncovered;
    points += r.mean(s, night).points;
  }
  if (uncovered > 0)
    md += "\n" + std::to_string(uncovered) + " ground-truth points had no prediction (0 in the prediction files) and " +
          "are left out of the metrics, beside " + std::to_string(points) + " scored.\n";
  return md;
}

// Table 2 of the paper: RMSE and MAE per range (0–160 m, 0–220 m, 100–220 m) on accumulated LiDAR, night row then
// day row. Falls back to the sparse 0–160 m result when the report has no accumulated 0–160 m spec.
inline std::string table2_markdown(const Report& r) {
  int64_t c160 = r.find(GroundTruth::Accumulated, "0-160m");
  if (c160 < 0) c160 = r.find(GroundTruth::Sparse, "0-160m");
  const int64_t cols[3] = {c160, r.find(GroundTruth::Accumulated, "0-220m"),
                           r.find(GroundTruth::Accumulated, "100-220m")};
  std::string md = "| | Method | 0-160 m RMSE | 0-160 m MAE | 0-220 m RMSE | 0-220 m MAE | 100-220 m RMSE | "
                   "100-220 m MAE |\n|---|---|---:|---:|---:|---:|---:|---:|\n";
  for (bool night : {true, false}) {
    md += std::string("| **") + (night ? "Night" : "Day") + "** | " + r.method;
    for (int64_t c : cols) {
      const Metrics m = c >= 0 ? r.mean(size_t(c), night) : Metrics{};
      md += " | " + detail::fmt2(m.rmse) + " | " + detail::fmt2(m.mae);
    }
    md += " |\n";
  }
  return md;
}

}  // namespace gatedrccb::eval
