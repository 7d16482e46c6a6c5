// train::train_run (include/gatedrccb/train/trainer.hpp) on a tiny dataset simulated here (the simulator API and the
// layout writer, --scale 0.1: gated 128×72, RCCB 384×216) with a tiny Gated-RCCB (the cpu preset shrunk:
// CREStereo-encoder backbones 8/8/16, D = 16, iterations {1, 1, 2}, gated crop 32×64):
//   - the training loss falls by >= 50 % within 60 steps on 2 frames (AdamW 2e-3, constant), with two validations
//     (val.csv, val.json, the best checkpoint);
//   - a run stopped by SIGTERM after step 2 (2 threads) and resumed to step 4 (1 thread) ends with the weights and
//     optimizer state of an uninterrupted 4-step run (1 thread), bit for bit; train.csv has a header + 4 lines;
//   - a truncated or corrupt checkpoint is refused with an error naming the file, the earlier one still verifies;
//   - a changed configuration is refused on resume unless forced; a dataset smaller than a batch names both numbers.
#include <doctest/doctest.h>

#include <csignal>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <gatedrccb/core/parallel.hpp>
#include <gatedrccb/data/own_layout_writer.hpp>
#include <gatedrccb/imaging/simulator.hpp>
#include <gatedrccb/io/atomic_file.hpp>
#include <gatedrccb/train/run_config_presets.hpp>
#include <gatedrccb/train/trainer.hpp>

#include "tiny_gated_rccb.hpp"

namespace fs = std::filesystem;
namespace gr = gatedrccb;
namespace tr = gatedrccb::train;

namespace {

std::string tmp(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("gatedrccb_train_trainer_" + std::to_string(::getpid())) / name;
  fs::create_directories(p.parent_path());
  return p.string();
}

// `frames` simulated frames (all in split train: indices 0..7 go to train) at scale 0.1.
const std::string& dataset(int64_t frames) {
  static std::string root;
  if (!root.empty()) return root;
  root = tmp("data");
  gr::imaging::SimConfig cfg;
  cfg.scale = 0.1;
  gr::data::prepare_root(root, false);
  gr::io::save_calibration(root + "/calib.json", gr::data::rig_calibration(gr::imaging::Rig::make(cfg.scale), cfg));
  std::vector<std::pair<uint64_t, bool>> done;
  for (int64_t i = 0; i < frames; ++i) {
    gr::data::write_frame(root, gr::data::frame_id(uint64_t(i)), gr::imaging::simulate_frame(3, uint64_t(i), cfg));
    done.emplace_back(uint64_t(i), false);
  }
  gr::data::write_splits(root, done);
  return root;
}

tr::RunConfig tiny(int64_t steps) {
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

tr::TrainOptions options(const std::string& out) {
  tr::TrainOptions o;
  o.dataset = dataset(4);
  o.out = out;
  o.handle_signals = true;
  o.on_log = [](const std::string&) {};
  return o;
}

bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const gr::Error& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST_CASE("train_run: the loss of a tiny Gated-RCCB falls by half within 60 steps; validation every 30") {
  gr::set_num_threads(2);
  tr::RunConfig c = tiny(60);
  c.seed = 5;
  tr::TrainOptions o = options(tmp("drop"));
  // Two frames only: train on a split of frames 0 and 1.
  const std::string root = o.dataset;
  gr::io::write_file_atomic(root + "/splits/two.txt", std::string("000000\n000001\n"));
  c.data.split = "two";
  c.data.val_split = "two";  // validation on the training frames, whole, every 30 steps
  c.intervals.validate = 30;
  const tr::TrainResult r = tr::train_run(c, o);
  REQUIRE(r.losses.size() == 60);
  const double first = (r.losses[0] + r.losses[1]) / 2;
  double last = 0;
  for (size_t i = r.losses.size() - 4; i < r.losses.size(); ++i) last += r.losses[i] / 4;
  MESSAGE("loss: first two steps " << first << ", last four " << last << " (" << 100.0 * (1 - last / first)
                                   << " % lower)");
  CHECK(last <= 0.5 * first);
  CHECK(fs::exists(o.out + "/loss_curves.png"));
  CHECK(fs::exists(o.out + "/last.safetensors"));
  CHECK(fs::exists(o.out + "/last.json"));
  CHECK(gr::io::read_text_lines(o.out + "/val.csv").size() == 3);
  CHECK(fs::exists(o.out + "/val.json"));
  CHECK(tr::load_checkpoint_state(o.out, "best").best_step > 0);
}

TEST_CASE("train_run: stop by SIGTERM at step 2, resume, and get bitwise the weights of an uninterrupted run") {
  const tr::RunConfig c = tiny(4);
  // Uninterrupted, 1 thread.
  gr::set_num_threads(1);
  tr::TrainOptions a = options(tmp("a"));
  const tr::TrainResult ra = tr::train_run(c, a);
  CHECK(ra.finished);
  // Stopped by SIGTERM after step 2 (2 threads), then resumed with 1 thread.
  gr::set_num_threads(2);
  tr::TrainOptions b = options(tmp("b"));
  b.on_step = [](const tr::StepRecord& s) {
    if (s.step == 2) std::raise(SIGTERM);
  };
  const tr::TrainResult rb1 = tr::train_run(c, b);
  CHECK(rb1.signal == SIGTERM);
  CHECK(rb1.step == 2);
  CHECK_FALSE(rb1.finished);
  CHECK(fs::exists(b.out + "/ckpt-000002.state.json"));
  gr::set_num_threads(1);
  b.on_step = nullptr;
  b.resume = true;
  const tr::TrainResult rb2 = tr::train_run(c, b);
  CHECK(rb2.start_step == 2);
  CHECK(rb2.finished);
  for (const char* f : {"/last.safetensors", "/last.optim.safetensors", "/last.json"})
    CHECK_MESSAGE(gr::io::read_file_bytes(a.out + f) == gr::io::read_file_bytes(b.out + f), f);
  for (size_t i = 0; i < 2; ++i) CHECK(ra.losses[i + 2] == rb2.losses[i]);
  const auto lines = gr::io::read_text_lines(b.out + "/train.csv");
  CHECK(lines.size() == 5);
  CHECK(contains(lines[0], "step,loss,reproj"));

  // A changed configuration is refused (before anything is written).
  tr::RunConfig d = c;
  d.optimizer.lr = 1e-3;
  d.schedule.steps = 5;
  const std::string ec = error_of([&] { tr::train_run(d, b); });
  CHECK(contains(ec, "optimizer.lr"));
  CHECK(contains(ec, "--force"));

  // A truncated or corrupt checkpoint is refused; the earlier ones are kept and still verify.
  const std::string w = b.out + "/last.safetensors";
  auto bytes = gr::io::read_file_bytes(w);
  gr::io::write_file_atomic(w, bytes.data(), bytes.size() / 2);
  const std::string e1 = error_of([&] { tr::train_run(c, b); });
  CHECK(contains(e1, "last.safetensors is corrupt or truncated"));
  bytes[bytes.size() / 2] ^= 0x40;
  gr::io::write_file_atomic(w, bytes.data(), bytes.size());
  const std::string e2 = error_of([&] { tr::train_run(c, b); });
  CHECK(contains(e2, "last.safetensors is corrupt or truncated"));
  CHECK(contains(e2, "hash"));
  CHECK(tr::load_checkpoint_state(b.out, "ckpt-000002").step == 2);
  CHECK(tr::load_checkpoint_state(b.out, "ckpt-000004").step == 4);

  // Forced, from the intact ckpt-000004, one more step.
  b.force = true;
  b.resume_from = "ckpt-000004";
  const tr::TrainResult rf = tr::train_run(d, b);
  CHECK(rf.start_step == 4);
  CHECK(rf.step == 5);
}

TEST_CASE("train_run: a dataset smaller than a batch names both numbers") {
  tr::RunConfig c = tiny(2);
  c.data.batch = 5;
  tr::TrainOptions o = options(tmp("small"));
  const std::string e = error_of([&] { tr::train_run(c, o); });
  CHECK(contains(e, "4 frames"));
  CHECK(contains(e, "data.batch = 5"));
}
