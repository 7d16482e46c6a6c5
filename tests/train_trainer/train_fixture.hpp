// What the trainer suites share: a scratch directory per process, a small simulated dataset in this project's
// layout (--scale 0.1: gated 128×72, RCCB 384×216; every frame in split train) and the tiny run configuration
// (tests/common/tiny_gated_rccb.hpp with iterations {1, 1, 2}, gated crop 32×64, AdamW 2e-3 constant).
#pragma once

#include <filesystem>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include <unistd.h>

#include <gatedrccb/core/error.hpp>
#include <gatedrccb/data/own_layout_writer.hpp>
#include <gatedrccb/imaging/simulator.hpp>
#include <gatedrccb/io/atomic_file.hpp>
#include <gatedrccb/train/run_config_presets.hpp>

#include "../common/tiny_gated_rccb.hpp"

namespace traintest {

namespace fs = std::filesystem;
namespace gr = gatedrccb;
namespace tr = gatedrccb::train;

inline std::string tmp(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("gatedrccb_train_trainer_" + std::to_string(::getpid())) / name;
  fs::create_directories(p.parent_path());
  return p.string();
}

// `frames` frames simulated at `scale` (seed 3) written to `root` in this project's layout, with calib.json and the
// splits (frames 0..7 in train); bench/bench_train.cpp writes its data with it too.
inline void write_dataset(const std::string& root, int64_t frames, double scale) {
  gr::imaging::SimConfig cfg;
  cfg.scale = scale;
  gr::data::prepare_root(root, false);
  gr::io::save_calibration(root + "/calib.json", gr::data::rig_calibration(gr::imaging::Rig::make(cfg.scale), cfg));
  std::vector<std::pair<uint64_t, bool>> done;
  for (int64_t i = 0; i < frames; ++i) {
    gr::data::write_frame(root, gr::data::frame_id(uint64_t(i)), gr::imaging::simulate_frame(3, uint64_t(i), cfg));
    done.emplace_back(uint64_t(i), false);
  }
  gr::data::write_splits(root, done);
}

// `frames` simulated frames at scale 0.1 in this process's scratch directory; written once per process (the first
// call's count holds).
inline const std::string& dataset(int64_t frames) {
  static std::string root;
  if (!root.empty()) return root;
  root = tmp("data");
  write_dataset(root, frames, 0.1);
  return root;
}

inline tr::RunConfig tiny(int64_t steps) {
  tr::RunConfig c = tr::run_config_preset("cpu");
  auto& g = c.model.gated_rccb;
  g = clitest::tiny_gated_rccb();
  g.iterations = {1, 1, 2};
  c.data.crop = {32, 64};
  c.data.num_workers = 0;
  c.data.prefetch = 0;
  c.optimizer.lr = 2e-3;
  c.schedule.name = tr::ScheduleKind::Constant;
  c.schedule.steps = steps;
  c.schedule.warmup = 0;
  c.intervals = {0, 2, 0};
  c.validate();
  return c;
}

inline bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

inline std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const gr::Error& e) {
    return e.what();
  }
  return "";
}

}  // namespace traintest
