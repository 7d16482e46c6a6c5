#pragma once
// Umbrella of the train/ layer: the run configuration and its presets, the network's inputs from a Sample, the
// model files (weights + config JSON) (needs the I/O libraries: nlohmann_json, the gatedrccb::io target).
#include "train/augment.hpp"
#include "train/checkpoint.hpp"
#include "train/crestereo_step.hpp"
#include "train/gated_rccb_files.hpp"
#include "train/gated_rccb_step.hpp"
#include "train/model_inputs.hpp"
#include "train/optim_setup.hpp"
#include "train/prefetch.hpp"
#include "train/run_config.hpp"
#include "train/run_config_presets.hpp"
#include "train/train_data.hpp"
#include "train/train_log.hpp"
#include "train/trainer.hpp"
#include "train/validate.hpp"
