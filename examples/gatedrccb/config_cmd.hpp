#pragma once
// The pure parts of `gatedrccb config` (cmd_config.cpp): the preset list of its --help, a preset as the JSON text
// it prints, and --check.
#include <algorithm>
#include <string>

#include <gatedrccb/train/run_config.hpp>
#include <gatedrccb/train/run_config_presets.hpp>

namespace gatedrccb_cli::config {

// "presets:" and one line per preset: its name, padded, and its description.
inline std::string presets_help() {
  const auto names = gatedrccb::train::run_config_presets();
  size_t width = 0;
  for (const auto& n : names) width = std::max(width, n.size());
  std::string s = "Presets (--preset NAME):\n";
  for (const auto& n : names)
    s += "  " + n + std::string(width + 2 - n.size(), ' ') + gatedrccb::train::run_config_preset_description(n) + "\n";
  return s;
}

// The complete JSON of a preset, 2-space indent, with a final newline.
inline std::string preset_json(const std::string& name) {
  return gatedrccb::train::to_json(gatedrccb::train::run_config_preset(name)).dump(2) + "\n";
}

// Loads and checks a run configuration file; throws gatedrccb::Error naming the file and the problem.
inline void check_file(const std::string& path) { (void)gatedrccb::train::load_run_config(path); }

}  // namespace gatedrccb_cli::config
