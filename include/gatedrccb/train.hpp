#pragma once
// Umbrella of the train/ layer: the run configuration and its presets (needs the I/O libraries: nlohmann_json, the
// gatedrccb::io target).
#include "train/run_config.hpp"
#include "train/run_config_presets.hpp"
