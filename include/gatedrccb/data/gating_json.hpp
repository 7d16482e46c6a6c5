#pragma once
// The gating parameters in a calibration file's "extra.gating" object (this project's layout, calib.json): the
// JSON record of imaging::GatingConfig, written by the simulator's writer and read back by every reader of the
// layout. Errors name the file: gatedrccb::Error "load_calibration: <path>: ...".
#include <cmath>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "../core/error.hpp"
#include "../imaging/gating.hpp"
#include "../io/calibration.hpp"

namespace gatedrccb::data {

inline nlohmann::json gating_to_json(const imaging::GatingConfig& g) {
  nlohmann::json j;
  j["model"] = g.use_chebyshev ? "chebyshev_degree6" : "analytic_gate_pulse";
  j["pulse_shape"] = g.pulse == imaging::PulseShape::rectangular ? "rectangular" : "gaussian";
  j["z0_m"] = g.z0;
  j["sigma_per_m"] = g.sigma;
  j["units"] = "C_k in DN/1023 per unit NIR albedo; amplitude in DN/1023*m^2; delay/gate/pulse in range metres (c*t/2)";
  j["slices"] = nlohmann::json::array();
  for (int k = 0; k < 3; ++k) {
    const auto& s = g.slices[size_t(k)];
    j["slices"].push_back({{"amplitude", s.amplitude}, {"delay_m", s.delay_m}, {"gate_m", s.gate_m}, {"pulse_m", s.pulse_m},
                           {"dark_level", g.dark[size_t(k)]}});
  }
  if (g.use_chebyshev) {
    j["chebyshev"] = nlohmann::json::array();
    for (const auto& c : g.cheb) j["chebyshev"].push_back(std::vector<double>(c.begin(), c.end()));
  }
  return j;
}

inline imaging::GatingConfig gating_from_json(const nlohmann::json& j, const std::string& path) {
  imaging::GatingConfig g = imaging::GatingConfig::defaults();
  const char* op = "load_calibration";
  if (!j.is_object() || !j.contains("slices") || !j["slices"].is_array() || j["slices"].size() != 3)
    fail(op, path, ": gating needs 3 slices");
  for (size_t k = 0; k < 3; ++k) {
    const auto& s = j["slices"][k];
    const std::string where = "gating.slices[" + std::to_string(k) + "]";
    g.slices[k] = {io::detail::get_num(s, "amplitude", path, where), io::detail::get_num(s, "delay_m", path, where),
                   io::detail::get_num(s, "gate_m", path, where), io::detail::get_num(s, "pulse_m", path, where)};
    g.dark[k] = io::detail::get_num(s, "dark_level", path, where);
  }
  if (j.contains("pulse_shape") && j["pulse_shape"] == "gaussian") g.pulse = imaging::PulseShape::gaussian;
  if (j.contains("z0_m")) g.z0 = io::detail::get_num(j, "z0_m", path, "gating");
  if (j.contains("sigma_per_m")) g.sigma = io::detail::get_num(j, "sigma_per_m", path, "gating");
  if (j.contains("chebyshev")) {
    const auto& c = j["chebyshev"];
    if (!c.is_array() || c.size() != 3) fail(op, path, ": gating.chebyshev must hold 3 rows of 7");
    for (size_t k = 0; k < 3; ++k) {
      if (!c[k].is_array() || c[k].size() != 7) fail(op, path, ": gating.chebyshev must hold 3 rows of 7");
      for (size_t i = 0; i < 7; ++i) {
        // get<double>() on a string throws nlohmann's type_error, not gatedrccb::Error (an input run through
        // fuzz_calibration).
        if (!c[k][i].is_number() || !std::isfinite(c[k][i].get<double>()))
          fail(op, path, ": gating.chebyshev[", k, "][", i, "] is not a finite number");
        g.cheb[k][i] = c[k][i].get<double>();
      }
    }
    g.use_chebyshev = true;
  }
  try {
    g.validate("load_calibration");
  } catch (const Error& e) {
    fail(op, path, ": ", e.what());
  }
  return g;
}

}  // namespace gatedrccb::data
