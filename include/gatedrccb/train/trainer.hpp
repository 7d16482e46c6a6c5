#pragma once
// train::train_run(cfg, options): one training run of Gated-RCCB or CREStereo (docs/TRAINING.md).
//
// The run directory options.out holds: config.json (the run configuration), command.txt (one line per invocation),
// train.csv (a header, then one line per completed optimizer step: the step, every loss term, [modal,] lr, the
// gradient norm before clipping, the step's seconds), val.csv and val.json (one row per validation), loss_curves.png,
// and the checkpoints of train/checkpoint.hpp: ckpt-<step> (the last options.keep_last of them), `last` (a copy of
// the newest: DIR/last.safetensors + DIR/last.json load as a model) and `best` (the lowest validation RMSE, or EPE on
// plain stereo data).
//
// One optimizer step: grad_accum_steps micro-batches of data.batch samples each (train_data.hpp, made ahead by
// data.num_workers loader threads up to data.prefetch batches, prefetch.hpp), the loss of the
// model (gated_rccb_step.hpp, crestereo_step.hpp) divided by grad_accum_steps and back-propagated, gradients clipped
// to optimizer.grad_clip (clip_grad_norm_; 0: the norm is only measured), the optimizer step, the scheduler step.
// With losses.cs_training, even steps (0-based) are multi-modal (predicting losses.views, or the target) and odd
// steps uni-modal (forward(inputs, unimodal = true)), alternately the target's modality and the other one alone
// (unimodal_view).
// Gradients are reset to none before every step, so a parameter without gradient in a step is not updated.
//
// Stopping: at schedule.steps (the end of the schedule), at options.stop_after (this invocation only), or on
// SIGINT/SIGTERM (options.handle_signals): the step under way completes, a checkpoint is written, and train_run
// returns (result.signal says which signal). Resume (options.resume) reads checkpoint options.resume_from
// (default `last`), refuses a configuration that differs from config.json unless options.force (the message names
// the first differing keys), verifies the checkpoint's files (a corrupt or truncated one is refused, naming the file;
// the other checkpoints stay), restores weights, optimizer state, scheduler epoch, the run's generator and the
// default generator, and the data position, and drops the log lines after the checkpoint's step. Everything that
// decides the numbers is in the checkpoint or a pure function of (seed, step, position), so a resumed run ends
// bitwise equal to an uninterrupted one, for any thread count. train_run reseeds the default generator with the
// run's seed at the start of a fresh run (nothing else in a step draws from it).
#include <algorithm>
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <limits>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "../core/error.hpp"
#include "../core/generator.hpp"
#include "../io/atomic_file.hpp"
#include "../io/calibration.hpp"
#include "../models/crestereo.hpp"
#include "../models/gated_rccb.hpp"
#include "../models/gated_rccb_weights.hpp"
#include "../nn/state_dict.hpp"
#include "../optim/clip_grad.hpp"
#include "../optim/state_file.hpp"
#include "checkpoint.hpp"
#include "crestereo_step.hpp"
#include "gated_rccb_files.hpp"
#include "gated_rccb_step.hpp"
#include "optim_setup.hpp"
#include "prefetch.hpp"
#include "run_config.hpp"
#include "train_data.hpp"
#include "train_log.hpp"
#include "validate.hpp"

namespace gatedrccb::train {

struct StepRecord {
  int64_t step = 0;         // the step just completed (1-based)
  int64_t total_steps = 0;  // schedule.steps
  int64_t end_step = 0;     // where this invocation stops
  std::vector<std::pair<std::string, double>> terms;  // "loss" first
  double lr = 0, grad_norm = 0, seconds = 0;
  bool unimodal = false;
};

struct TrainOptions {
  std::string dataset;  // a dataset in this project's layout
  std::string out;      // the run directory (created)
  bool resume = false;
  bool force = false;          // resume with a changed configuration
  int64_t stop_after = 0;      // stop this invocation after this step (0: at schedule.steps)
  std::string resume_from = "last";
  int64_t keep_last = 3;       // ckpt-<step> checkpoints kept
  std::string command_line;    // recorded in command.txt
  bool handle_signals = true;  // SIGINT / SIGTERM checkpoint and stop
  std::function<void(const StepRecord&)> on_step;  // after every step (progress bars)
  std::function<void(const std::string&)> on_log;  // log lines (default: stderr)
};

struct TrainResult {
  int64_t start_step = 0, step = 0;  // where this invocation started and stopped
  bool finished = false;             // schedule.steps reached
  int signal = 0;                    // the signal that stopped it, 0 if none
  std::string checkpoint;            // the newest checkpoint's name
  std::vector<double> losses;        // the total loss of every step of this invocation
};

namespace detail {

inline std::atomic<int>& stop_signal() {
  static std::atomic<int> s{0};
  return s;
}
inline void train_signal_handler(int sig) { stop_signal().store(sig); }

struct SignalScope {
  bool on;
  void (*old_int)(int) = SIG_DFL;
  void (*old_term)(int) = SIG_DFL;
  explicit SignalScope(bool enable) : on(enable) {
    stop_signal().store(0);
    if (!on) return;
    old_int = std::signal(SIGINT, train_signal_handler);
    old_term = std::signal(SIGTERM, train_signal_handler);
  }
  ~SignalScope() {
    if (!on) return;
    std::signal(SIGINT, old_int);
    std::signal(SIGTERM, old_term);
  }
};

// The first keys (dotted paths) where two JSON objects differ.
inline void json_diff(const nlohmann::json& a, const nlohmann::json& b, const std::string& path,
                      std::vector<std::string>& out) {
  if (out.size() >= 4) return;
  if (a.is_object() && b.is_object()) {
    for (auto it = a.begin(); it != a.end(); ++it)
      json_diff(it.value(), b.contains(it.key()) ? b[it.key()] : nlohmann::json(), path.empty() ? it.key() : path + "." + it.key(), out);
    for (auto it = b.begin(); it != b.end(); ++it)
      if (!a.contains(it.key())) out.push_back((path.empty() ? it.key() : path + "." + it.key()) + " (new)");
    return;
  }
  if (a != b) out.push_back(path + ": " + a.dump() + " -> " + b.dump());
}

inline std::vector<std::string> checkpoints_on_disk(const std::string& dir) {
  std::vector<std::string> names;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    const std::string f = e.path().filename().string();
    const std::string suf = ".state.json";
    if (f.rfind("ckpt-", 0) == 0 && f.size() > suf.size() && f.compare(f.size() - suf.size(), suf.size(), suf) == 0)
      names.push_back(f.substr(0, f.size() - suf.size()));
  }
  std::sort(names.begin(), names.end());
  return names;
}

}  // namespace detail

inline TrainResult train_run(RunConfig cfg, const TrainOptions& o) {
  const char* op = "train";
  cfg.validate("<config>");
  check(!o.out.empty() && !o.dataset.empty(), op, "needs a dataset and an output directory");
  auto log = [&](const std::string& s) {
    if (o.on_log)
      o.on_log(s);
    else
      std::fprintf(stderr, "%s\n", s.c_str());
  };
  const bool gated = cfg.model.name == ModelKind::GatedRCCB;
  check_trainable(cfg);
  std::filesystem::create_directories(o.out);
  const std::string dir = o.out, config_path = dir + "/config.json";

  // The configuration of the run directory.
  if (o.resume) {
    check(io::file_exists(config_path), op, dir, " holds no run to resume (no config.json)");
    const RunConfig saved = load_run_config(config_path);
    const nlohmann::json a = to_json(saved), b = to_json(cfg);
    if (a != b) {
      std::vector<std::string> d;
      detail::json_diff(a, b, "", d);
      std::string list;
      for (const auto& x : d) list += (list.empty() ? "" : "; ") + x;
      check(o.force, op, "the configuration differs from the run's ", config_path, " (", list,
            "): resume with the same configuration, or force it (--force)");
      log("train: resuming with a changed configuration (forced): " + list);
      save_run_config(config_path, cfg);
    }
  } else {
    check(!io::file_exists(checkpoint_state_path(dir, "last")), op, dir, " already holds a run (",
          checkpoint_state_path(dir, "last"), "): continue it with --resume, or use another --out");
    save_run_config(config_path, cfg);
  }
  if (!o.command_line.empty()) {
    std::FILE* f = std::fopen((dir + "/command.txt").c_str(), "ab");
    check(f != nullptr, op, dir, "/command.txt: cannot open");
    std::fprintf(f, "%s\n", o.command_line.c_str());
    std::fclose(f);
  }

  // Data.
  const TrainFrames frames(o.dataset, cfg.data.split);
  check(frames.size() >= cfg.data.batch, op, "split '", cfg.data.split, "' of ", o.dataset, " has ", frames.size(),
        " frame", frames.size() == 1 ? "" : "s", ", fewer than one batch (data.batch = ", cfg.data.batch, ")");
  check(!(gated && frames.plain_stereo()), op, o.dataset, " is plain stereo data (data/plain_stereo.hpp), which only ",
        "model crestereo trains on; model gated-rccb needs a dataset in this project's layout");
  const TrainFrames val(o.dataset, cfg.data.val_split);
  if (val.size() == 0 && cfg.intervals.validate > 0)
    log("train: validation split '" + cfg.data.val_split + "' of " + o.dataset + " is empty or missing: no validation");
  if (gated && cfg.losses.cs_training && !unimodal_supported(cfg.model.gated_rccb))
    log("train: losses.cs_training: modality " + std::string(models::to_string(cfg.model.gated_rccb.modality)) +
        " has no uni-modal form the model can run; every step is multi-modal");

  // Model, optimizer, schedule.
  Generator gen(cfg.seed);
  std::shared_ptr<models::GatedRCCBStereo<float>> grccb;
  std::shared_ptr<models::CREStereo<float>> cre;
  nn::Module<float>* model = nullptr;
  if (gated) {
    grccb = std::make_shared<models::GatedRCCBStereo<float>>(cfg.model.gated_rccb, gen);
    model = grccb.get();
  } else {
    cre = std::make_shared<models::CREStereo<float>>(cfg.model.crestereo, gen);
    model = cre.get();
  }
  if (grccb) grccb->recompute_update = cfg.model.recompute_update;
  if (cre) cre->recompute_update = cfg.model.recompute_update;
  model->train();
  const std::vector<Tensor<float>> params = model->parameters();
  auto opt = make_optimizer<float>(cfg.optimizer, params);
  auto sched = make_scheduler(cfg, *opt);
  auto write_weights = [&](const std::string& path) {
    if (gated) {
      save_gated_rccb(*grccb, path, &cfg);
    } else {
      io::save_state_dict(*cre, path);
      save_run_config(path.substr(0, path.size() - std::string(".safetensors").size()) + ".json", cfg);
    }
  };

  CheckpointState st;
  const int64_t per_step = cfg.data.batch * cfg.optimizer.grad_accum_steps;
  std::vector<std::string> names = gated ? gated_rccb_term_names() : crestereo_term_names();
  std::vector<std::string> header{"step"};
  header.insert(header.end(), names.begin(), names.end());
  if (gated) header.push_back("modal");
  for (const char* h : {"lr", "grad_norm", "seconds"}) header.push_back(h);
  CsvLog train_csv(dir + "/train.csv", header);
  CsvLog val_csv(dir + "/val.csv", val.plain_stereo() ? std::vector<std::string>{"step", "frames", "pixels", "epe", "bad1",
                                                                                 "bad2", "bad3", "d1_all"}
                                                      : std::vector<std::string>{"step", "frames", "range", "rmse",
                                                                                 "mae", "ard", "delta1", "delta2",
                                                                                 "delta3"});
  if (o.resume) {
    st = load_checkpoint_state(dir, o.resume_from);
    const std::string base = dir + "/" + o.resume_from;
    if (gated)
      models::load_gated_rccb_weights(*grccb, base + ".safetensors");
    else
      io::load_state_dict(*cre, base + ".safetensors", true);
    io::load_optimizer_state(*opt, base + ".optim.safetensors");
    sched->set_last_epoch(st.scheduler_epoch);
    gen.set_state(st.generator);
    default_generator().set_state(st.default_generator);
    train_csv.truncate_after(st.step);
    val_csv.truncate_after(st.step);
    log("train: resumed from " + base + " at step " + std::to_string(st.step));
  } else {
    default_generator().manual_seed(cfg.seed);
    train_csv.truncate_after(-1);
    val_csv.truncate_after(-1);
  }
  st.generator = gen.state();

  // The loss-curve rows (from train.csv, so a resumed run plots the whole run).
  std::vector<std::vector<double>> rows;
  const std::vector<std::string> csv_lines = io::read_text_lines(train_csv.path());
  for (size_t i = 1; i < csv_lines.size(); ++i) {
    const std::string& line = csv_lines[i];
    std::vector<double> r;
    size_t a = 0;
    for (size_t k = 0; k <= names.size(); ++k) {
      const size_t e = line.find(',', a);
      r.push_back(std::strtod(line.substr(a, e - a).c_str(), nullptr));
      a = e == std::string::npos ? line.size() : e + 1;
    }
    rows.push_back(std::move(r));
  }
  nlohmann::json val_json = nlohmann::json::array();
  if (io::file_exists(dir + "/val.json")) {
    const nlohmann::json old = io::load_json(dir + "/val.json", op);
    if (old.is_array())
      for (const auto& e : old)
        if (e.value("step", int64_t(0)) <= st.step) val_json.push_back(e);
  }

  const int64_t total = cfg.schedule.steps;
  const int64_t end = o.stop_after > 0 ? std::min(o.stop_after, total) : total;
  TrainResult res;
  res.start_step = res.step = st.step;
  detail::SignalScope signals(o.handle_signals);
  bool written = false;
  auto checkpoint = [&](bool best) {
    st.generator = gen.state();
    st.default_generator = default_generator().state();
    st.scheduler_epoch = sched->last_epoch();
    const std::string name = checkpoint_name(st.step);
    save_checkpoint<float>(dir, name, write_weights, *opt, st);
    copy_checkpoint(dir, name, "last");
    if (best) copy_checkpoint(dir, name, "best");
    auto on_disk = detail::checkpoints_on_disk(dir);
    for (size_t i = 0; i + size_t(std::max<int64_t>(1, o.keep_last)) < on_disk.size(); ++i)
      remove_checkpoint(dir, on_disk[i]);
    res.checkpoint = name;
    written = true;
    plot_loss_curves(dir + "/loss_curves.png", names, rows);
  };

  // The loader starts at the consumed position (a resumed run's too); what it made ahead is dropped at the end.
  BatchPrefetcher loader(frames, cfg, st.data_position, cfg.data.num_workers, cfg.data.prefetch);
  while (st.step < end) {
    const auto t0 = std::chrono::steady_clock::now();
    written = false;
    opt->zero_grad(/*set_to_none=*/true);
    model->train();
    const bool uni = gated && cfg.losses.cs_training && st.step % 2 == 1 && unimodal_supported(cfg.model.gated_rccb);
    const models::Camera uni_view = unimodal_view(cfg.model.gated_rccb, st.step / 2);
    std::vector<double> sums(names.size(), 0.0);
    const int64_t accum = cfg.optimizer.grad_accum_steps;
    for (int64_t k = 0; k < accum; ++k) {
      const TrainBatch b = loader.next();
      st.data_position += cfg.data.batch;
      StepLoss L = !gated ? crestereo_loss(*cre, b, cfg)
                   : uni  ? gated_rccb_loss(*grccb, b, cfg, frames.gating(), {uni_view}, true)
                          : gated_rccb_loss(*grccb, b, cfg, frames.gating(), step_views(cfg), false);
      (accum == 1 ? L.total : L.total * (1.f / float(accum))).backward();
      for (size_t i = 0; i < names.size(); ++i) sums[i] += L.terms[i].second / double(accum);
    }
    const double clip = cfg.optimizer.grad_clip > 0 ? cfg.optimizer.grad_clip : std::numeric_limits<double>::infinity();
    const double gn = optim::clip_grad_norm_(params, clip);
    const double lr = opt->lr();
    opt->step();
    sched->step();
    ++st.step;
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    check(st.data_position == st.step * per_step && loader.position() == st.data_position, op,
          "internal: data position ", st.data_position, " (loader ", loader.position(), ") at step ", st.step);

    StepRecord rec;
    rec.step = st.step, rec.total_steps = total, rec.end_step = end, rec.lr = lr, rec.grad_norm = gn;
    rec.seconds = secs, rec.unimodal = uni;
    std::vector<std::string> line{std::to_string(st.step)};
    std::vector<double> row{double(st.step)};
    for (size_t i = 0; i < names.size(); ++i) {
      rec.terms.emplace_back(names[i], sums[i]);
      line.push_back(csv_number(sums[i]));
      row.push_back(sums[i]);
    }
    if (gated) line.push_back(!uni ? "multi" : models::is_gated(uni_view) ? "uni-gated" : "uni-rccb");
    for (double v : {lr, gn, secs}) line.push_back(csv_number(v));
    train_csv.append(line);
    rows.push_back(row);
    res.losses.push_back(sums[0]);
    res.step = st.step;
    if (o.on_step) o.on_step(rec);
    if (cfg.intervals.log > 0 && st.step % cfg.intervals.log == 0) {
      std::string s = "train: step " + std::to_string(st.step) + "/" + std::to_string(total);
      for (size_t i = 0; i < names.size(); ++i) s += " " + names[i] + " " + csv_number(sums[i]);
      log(s + " lr " + csv_number(lr) + " |g| " + csv_number(gn));
    }

    bool best = false;
    if (cfg.intervals.validate > 0 && st.step % cfg.intervals.validate == 0 && val.size() > 0) {
      const ValidationResult v = gated ? validate_gated_rccb(*grccb, val, cfg) : validate_crestereo(*cre, val, cfg);
      auto num = [](double x) { return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(); };
      double score = 0;  // lower is better: RMSE [m], or EPE [px] on plain stereo data
      std::string what;
      if (v.disparity) {
        const eval::DisparityMetrics& m = v.disp;
        val_csv.append({std::to_string(st.step), std::to_string(v.frames), std::to_string(m.pixels),
                        csv_number(m.epe), csv_number(m.bad1), csv_number(m.bad2), csv_number(m.bad3),
                        csv_number(m.d1_all)});
        val_json.push_back({{"step", st.step}, {"frames", v.frames}, {"pixels", m.pixels}, {"epe", num(m.epe)},
                            {"bad1", num(m.bad1)}, {"bad2", num(m.bad2)}, {"bad3", num(m.bad3)},
                            {"d1_all", num(m.d1_all)}});
        log("train: validation at step " + std::to_string(st.step) + ": " + std::to_string(v.frames) + " frames, EPE " +
            csv_number(m.epe) + " px, bad-3 " + csv_number(m.bad3) + " %, D1-all " + csv_number(m.d1_all) + " %");
        score = m.epe, what = "epe";
      } else {
        const eval::Metrics& m = v.metrics;
        val_csv.append({std::to_string(st.step), std::to_string(v.frames), v.range, csv_number(m.rmse),
                        csv_number(m.mae), csv_number(m.ard), csv_number(m.delta1), csv_number(m.delta2),
                        csv_number(m.delta3)});
        val_json.push_back({{"step", st.step}, {"frames", v.frames}, {"range", v.range}, {"rmse", num(m.rmse)},
                            {"mae", num(m.mae)}, {"ard", num(m.ard)}, {"delta1", num(m.delta1)},
                            {"delta2", num(m.delta2)}, {"delta3", num(m.delta3)}});
        log("train: validation at step " + std::to_string(st.step) + ": " + std::to_string(v.frames) + " frames, " +
            v.range + " RMSE " + csv_number(m.rmse) + " m, MAE " + csv_number(m.mae) + " m");
        score = m.rmse, what = "rmse " + v.range;
      }
      io::save_json(dir + "/val.json", val_json, op);
      if (std::isfinite(score) && !(score >= st.best_value)) {
        st.best_metric = what, st.best_value = score, st.best_step = st.step;
        best = true;
      }
    }
    const int sig = detail::stop_signal().load();
    if (best || (cfg.intervals.checkpoint > 0 && st.step % cfg.intervals.checkpoint == 0) || st.step == end || sig)
      checkpoint(best);
    if (sig) {
      res.signal = sig;
      log("train: stopped by signal " + std::to_string(sig) + " after step " + std::to_string(st.step) +
          "; checkpoint " + dir + "/" + res.checkpoint);
      break;
    }
  }
  if (!written && st.step > res.start_step) checkpoint(false);
  if (st.step == res.start_step) plot_loss_curves(dir + "/loss_curves.png", names, rows);
  res.finished = st.step >= total;
  return res;
}

}  // namespace gatedrccb::train
