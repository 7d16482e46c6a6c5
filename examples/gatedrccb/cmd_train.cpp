// `gatedrccb train`: trains Gated-RCCB or CREStereo on a dataset in this project's layout (train/trainer.hpp,
// docs/TRAINING.md). --config is a preset name (`gatedrccb config --list`) or a run-configuration JSON file;
// --steps N stops this invocation after step N (the schedule's length stays schedule.steps); --resume continues the
// run in --out from its last checkpoint (a changed configuration is refused unless --force); SIGINT/SIGTERM write a
// checkpoint and exit cleanly (status 0). Progress: a bar with the step, the loss terms, steps/s and the ETA.
#include <chrono>
#include <cstdio>
#include <memory>
#include <string>

#include <gatedrccb/core/parallel.hpp>
#include <gatedrccb/io/atomic_file.hpp>
#include <gatedrccb/train/run_config_presets.hpp>
#include <gatedrccb/train/trainer.hpp>

#include "commands.hpp"
#include "progress.hpp"

namespace {

struct TrainCliOptions {
  std::string dataset, config, out, split;
  int64_t steps = 0;
  int threads = 0;
  bool resume = false, force = false, quiet = false;
  std::string command_line;
};

gatedrccb::train::RunConfig config_of(const std::string& s) {
  using namespace gatedrccb;
  for (const auto& p : train::run_config_presets())
    if (p == s) return train::run_config_preset(s);
  if (io::file_exists(s)) return train::load_run_config(s);
  std::string list;
  for (const auto& p : train::run_config_presets()) list += (list.empty() ? "" : ", ") + p;
  fail("train", "--config ", s, ": neither a preset (", list, ") nor a file");
}

int run_train(const TrainCliOptions& o) {
  using namespace gatedrccb;
  if (o.threads > 0) set_num_threads(o.threads);
  check(o.steps >= 0, "train", "--steps must be >= 0, got ", o.steps);
  train::RunConfig cfg = config_of(o.config);
  if (!o.split.empty()) cfg.data.split = o.split;
  cfg.validate(o.config);
  train::TrainOptions t;
  t.dataset = o.dataset;
  t.out = o.out;
  t.resume = o.resume;
  t.force = o.force;
  t.stop_after = o.steps;
  t.command_line = o.command_line;
  const auto start = std::chrono::steady_clock::now();
  int64_t first = -1;
  size_t shown = 0;  // length of the bar on screen (0: none)
  t.on_log = [&](const std::string& line) {
    if (o.quiet) return;
    std::fprintf(stderr, "\r%s%s\n", line.c_str(), std::string(shown > line.size() ? shown - line.size() : 0, ' ').c_str());
    shown = 0;
  };
  t.on_step = [&](const train::StepRecord& r) {
    if (o.quiet) return;
    if (first < 0) first = r.step - 1;
    const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    const double rate = el > 0 ? double(r.step - first) / el : 0;
    // The ETA of progress_line counts from step 0; this invocation's own rate gives it here.
    std::string s = gatedrccb_cli::progress_line("train", r.step, r.end_step, "steps", el);
    const size_t eta = s.find(", ETA");
    if (eta != std::string::npos) s = s.substr(0, eta);
    char b[96];
    if (rate > 0 && r.step < r.end_step) s += ", ETA " + gatedrccb_cli::format_duration(double(r.end_step - r.step) / rate);
    std::snprintf(b, sizeof(b), ", %.3g steps/s", rate);
    s += b;
    for (const auto& [name, v] : r.terms) {
      if (v == 0 && name != "loss") continue;
      std::snprintf(b, sizeof(b), " %s %.4g", name.c_str(), v);
      s += b;
    }
    std::fprintf(stderr, "\r%s%s", s.c_str(), std::string(shown > s.size() ? shown - s.size() : 0, ' ').c_str());
    shown = s.size();
    if (r.step >= r.end_step) {
      std::fprintf(stderr, "\n");
      shown = 0;
    }
    std::fflush(stderr);
  };
  const train::TrainResult r = train::train_run(cfg, t);
  if (!o.quiet) {
    std::fprintf(stderr, "train: steps %lld..%lld of %lld in %s; checkpoint %s/%s%s\n",
                 static_cast<long long>(r.start_step), static_cast<long long>(r.step),
                 static_cast<long long>(cfg.schedule.steps), o.out.c_str(), o.out.c_str(),
                 r.checkpoint.empty() ? "(none)" : "last.safetensors",
                 r.signal ? " (stopped by a signal)" : r.finished ? " (schedule complete)" : "");
  }
  return 0;
}

gatedrccb_cli::Registrar reg(
    {"train", "Train Gated-RCCB or CREStereo on a dataset in this project's layout",
     [](CLI::App& sub) -> std::function<int()> {
       auto o = std::make_shared<TrainCliOptions>();
       sub.add_option("--dataset", o->dataset, "dataset folder (this project's layout, `gatedrccb simulate`)")
           ->required();
       sub.add_option("--config", o->config, "a preset name (gatedrccb config --list) or a run-config JSON file")
           ->required();
       sub.add_option("--out", o->out, "run directory: config, logs, checkpoints")->required();
       sub.add_flag("--resume", o->resume, "continue the run in --out from its last checkpoint");
       sub.add_flag("--force", o->force, "with --resume: accept a configuration that differs from the run's");
       sub.add_option("--steps", o->steps, "stop this invocation after step N (0: at the schedule's end)")
           ->capture_default_str();
       sub.add_option("--split", o->split, "training split (overrides data.split)");
       sub.add_option("--threads", o->threads, "threads (0: the library default)")->capture_default_str();
       sub.add_flag("--quiet", o->quiet, "no progress bar or log lines");
       return [o, &sub]() {
         std::string cmd = "gatedrccb train";
         o->command_line = cmd + " --dataset " + o->dataset + " --config " + o->config + " --out " + o->out +
                           (o->resume ? " --resume" : "") + (o->force ? " --force" : "") +
                           (o->steps ? " --steps " + std::to_string(o->steps) : "") +
                           (o->split.empty() ? "" : " --split " + o->split) +
                           (o->threads ? " --threads " + std::to_string(o->threads) : "") +
                           (o->quiet ? " --quiet" : "");
         return run_train(*o);
       };
     }});

}  // namespace
