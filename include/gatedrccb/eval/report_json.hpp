#pragma once
// JSON form of an evaluation report (nlohmann_json, the io component):
// { "method", "modality", "train",
//   "summary": [ { "ground_truth": "sparse", "range": "0-160m", "lo_m", "hi_m", "protocol": "range"|"clip_both",
//                  "day": {metrics}, "night": {metrics} }, ... ],
//   "frames": [ { "id", "daytime": "day"|"night", "<gt>/<range>": {metrics} or null, ... }, ... ] }
// with {metrics} = { "rmse_m", "mae_m", "ard", "delta1_pct", "delta2_pct", "delta3_pct", "points", "uncovered", "frames" };
// a daytime without frames (or a frame without counted points) gives null metric values.
#include <nlohmann/json.hpp>

#include "report.hpp"

namespace gatedrccb::eval {

inline nlohmann::json metrics_to_json(const Metrics& m) {
  auto num = [](double v) { return std::isnan(v) ? nlohmann::json(nullptr) : nlohmann::json(v); };
  return {{"rmse_m", num(m.rmse)},         {"mae_m", num(m.mae)},           {"ard", num(m.ard)},
          {"delta1_pct", num(m.delta1)},   {"delta2_pct", num(m.delta2)},   {"delta3_pct", num(m.delta3)},
          {"points", m.points},            {"uncovered", m.uncovered},      {"frames", m.frames}};
}

inline nlohmann::json report_to_json(const Report& r, bool with_frames = true) {
  nlohmann::json j;
  j["method"] = r.method;
  j["modality"] = r.modality;
  j["train"] = r.train;
  j["summary"] = nlohmann::json::array();
  for (size_t i = 0; i < r.specs.size(); ++i) {
    const EvalSpec& s = r.specs[i];
    j["summary"].push_back({{"ground_truth", ground_truth_name(s.gt)},
                            {"range", s.range.name},
                            {"lo_m", s.range.lo},
                            {"hi_m", s.range.hi},
                            {"protocol", s.range.protocol == Protocol::Range ? "range" : "clip_both"},
                            {"day", metrics_to_json(r.mean(i, false))},
                            {"night", metrics_to_json(r.mean(i, true))}});
  }
  j["frames"] = nlohmann::json::array();
  if (with_frames)
    for (const auto& f : r.frames) {
      nlohmann::json fj = {{"id", f.id}, {"daytime", f.night ? "night" : "day"}};
      for (size_t i = 0; i < r.specs.size(); ++i)
        fj[r.specs[i].key()] = f.per_spec[i].valid() ? metrics_to_json(f.per_spec[i]) : nlohmann::json(nullptr);
      j["frames"].push_back(fj);
    }
  return j;
}

}  // namespace gatedrccb::eval
