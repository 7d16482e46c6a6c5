#pragma once
// Umbrella of the train/ layer: the run configuration and its presets, the network's inputs from a Sample, the
// model files (weights + config JSON) (needs the I/O libraries: nlohmann_json, the gatedrccb::io target).
#include "train/gated_rccb_files.hpp"
#include "train/model_inputs.hpp"
#include "train/run_config.hpp"
#include "train/run_config_presets.hpp"
