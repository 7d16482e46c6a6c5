// Training steps through the trainer (train/trainer.hpp, docs/TRAINING.md) against the bare step, one process per
// case and thread count:
//   crestereo-bare     CREStereo (the full 5,432,948-parameter model), one fixed 128×256 batch made once by
//                      make_train_batch, then per step: zero_grad, crestereo_loss (10 iterations, 20 predictions,
//                      the L1 sequence loss), backward, Adam 4e-4 (no clipping, no schedule): the model's own cost;
//   crestereo-trainer  the same model, crop, iterations and optimizer through train_run: the loader threads
//                      (num_workers 1, prefetch 2), crop and photometric jitter of a new batch every step, the
//                      constant schedule, the gradient norm, train.csv, the progress callback;
//   gated-cpu-trainer, gated-paper-trainer  the `cpu` and `paper` presets as `gatedrccb config` writes them (their
//                      crops, batch, grad_accum, cs_training alternation), through train_run;
//   <case>-recompute   the same with model.recompute_update (the update block recomputed in backward);
//   <case>-views4      a Gated-RCCB case predicting the four cameras in each multi-modal step (losses.views).
// --grad-accum N replaces the presets' grad_accum_steps (the paper preset's 4 micro-batches take ~9 min a step at
// 1 thread; its step time scales with the count).
// Data: `frames` frames simulated at --scale (default 0.25: gated 320×180, RCCB 960×540) into a temporary folder.
// Times: a trainer case's step time is the interval between two consecutive on_step callbacks (everything the loop
// does between them), the median over the steps after the first (the first pays the allocator's and the loader's
// start); the bare case times each step the same way. Peak RSS: VmHWM of the process at the end.
//   bench_train [--cases a,b] [--threads 1,2] [--steps N] [--scale S] [--grad-accum N] [--json F]
// Without --case the program re-runs itself once per case and thread count and prints one line per run:
//   case threads median_step_s steps peak_rss_MiB median_multimodal_s median_unimodal_s
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <gatedrccb/core/parallel.hpp>
#include <gatedrccb/train/crestereo_step.hpp>
#include <gatedrccb/train/optim_setup.hpp>
#include <gatedrccb/train/run_config_presets.hpp>
#include <gatedrccb/train/trainer.hpp>

#include "../tests/train_trainer/train_fixture.hpp"
#include "bench_util.hpp"

namespace gr = gatedrccb;
namespace tr = gatedrccb::train;
namespace fs = std::filesystem;

namespace {

const char* kCases[] = {"crestereo-bare", "crestereo-trainer", "gated-cpu-trainer", "gated-paper-trainer"};

std::string make_dataset(const std::string& root, double scale, int64_t frames) {
  if (!fs::exists(root + "/splits/all.txt")) traintest::write_dataset(root, frames, scale);
  return root;
}

// The CREStereo run of both crestereo cases.
tr::RunConfig crestereo_config(int64_t steps) {
  tr::RunConfig c = tr::run_config_preset("crestereo");
  c.model.crestereo = gr::models::CREStereoConfig();
  c.model.iters = 10;
  c.data.crop = {128, 256};
  c.data.batch = 1;
  c.data.num_workers = 1;
  c.data.prefetch = 2;
  c.optimizer.name = tr::OptimizerKind::Adam;
  c.optimizer.lr = 4e-4;
  c.optimizer.weight_decay = 0;
  c.optimizer.grad_clip = 0;
  c.optimizer.grad_accum_steps = 1;
  c.schedule.name = tr::ScheduleKind::Constant;
  c.schedule.warmup = 0;
  c.schedule.steps = steps;
  c.intervals = {0, 0, 0};
  c.data.split = "all";
  c.validate();
  return c;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}

int run_case(const std::string& full, int threads, int64_t steps, const std::string& data, int64_t accum) {
  gr::set_num_threads(threads);
  std::string name = full;
  auto strip = [&name](const std::string& suffix) {
    const bool has =
        name.size() > suffix.size() && name.compare(name.size() - suffix.size(), suffix.size(), suffix) == 0;
    if (has) name.resize(name.size() - suffix.size());
    return has;
  };
  const bool views4 = strip("-views4");
  const bool recompute = strip("-recompute");
  std::vector<double> s;
  std::vector<bool> uni;  // per step: a uni-modal step of cs_training (Gated-RCCB)
  using clk = std::chrono::steady_clock;
  if (name == "crestereo-bare") {
    const tr::RunConfig c = crestereo_config(steps);
    const tr::TrainFrames frames(data, c.data.split);
    gr::Generator gen(c.seed);
    gr::models::CREStereo<float> model(c.model.crestereo, gen);
    model.recompute_update = recompute;
    model.train();
    auto opt = tr::make_optimizer<float>(c.optimizer, model.parameters());
    const tr::TrainBatch b = tr::make_train_batch(frames, c, 0, c.data.batch);
    for (int64_t k = 0; k < steps; ++k) {
      const auto t0 = clk::now();
      opt->zero_grad(true);
      tr::crestereo_loss(model, b, c).total.backward();
      opt->step();
      s.push_back(std::chrono::duration<double>(clk::now() - t0).count());
    }
  } else {
    tr::RunConfig c;
    if (name == "crestereo-trainer") {
      c = crestereo_config(steps);
    } else if (name == "gated-cpu-trainer" || name == "gated-paper-trainer") {
      c = tr::run_config_preset(name == "gated-cpu-trainer" ? "cpu" : "paper");
      c.schedule.steps = std::max(c.schedule.steps, steps);
      c.intervals = {0, 0, 0};
      c.data.split = "all";
      if (accum > 0) c.optimizer.grad_accum_steps = accum;
      if (views4)
        c.losses.views = {gr::models::Camera::GatedLeft, gr::models::Camera::GatedRight, gr::models::Camera::RccbLeft,
                          gr::models::Camera::RccbRight};
    } else {
      std::fprintf(stderr, "bench_train: unknown case '%s'\n", name.c_str());
      return 2;
    }
    c.model.recompute_update = recompute;
    tr::TrainOptions o;
    o.dataset = data;
    o.out = data + "/../run-" + name + "-" + std::to_string(threads) + "-" + std::to_string(::getpid());
    o.stop_after = steps;
    o.handle_signals = false;
    o.on_log = [](const std::string&) {};
    auto last = clk::now();
    o.on_step = [&](const tr::StepRecord& r) {
      const auto now = clk::now();
      s.push_back(std::chrono::duration<double>(now - last).count());
      uni.push_back(r.unimodal);
      last = now;
    };
    tr::train_run(c, o);
    fs::remove_all(o.out);
  }
  // The first step pays the start (allocator, loader, first batch): the medians are over the others, all of them
  // and, where cs_training alternates, the multi-modal and the uni-modal ones apart (0: none of that kind).
  std::vector<double> rest, multi_s, uni_s;
  for (size_t i = 1; i < s.size(); ++i) {
    rest.push_back(s[i]);
    (i < uni.size() && uni[i] ? uni_s : multi_s).push_back(s[i]);
  }
  std::printf("%s %d %.4f %zu %.1f %.4f %.4f\n", full.c_str(), threads, median(rest), rest.size(),
              bench::vm_mib("VmHWM:"), median(multi_s), median(uni_s));
  std::fflush(stdout);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  std::string one, json;
  std::vector<std::string> cases(std::begin(kCases), std::end(kCases));
  std::vector<int> threads{1, 2};
  int64_t steps = 5, accum = 0;
  double scale = 0.25;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "bench_train: %s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--case") one = next();
    else if (a == "--cases") cases = bench::split_list(next());
    else if (a == "--threads") {
      threads.clear();
      for (auto& t : bench::split_list(next())) threads.push_back(std::max(1, std::atoi(t.c_str())));
    } else if (a == "--steps") steps = std::max<int64_t>(2, std::atoll(next().c_str()));
    else if (a == "--scale") scale = std::atof(next().c_str());
    else if (a == "--grad-accum") accum = std::max<int64_t>(1, std::atoll(next().c_str()));
    else if (a == "--json") json = next();
    else {
      std::fprintf(stderr, "usage: bench_train [--cases a,b] [--threads 1,2] [--steps N] [--scale S] [--grad-accum N] "
                           "[--json F]\n");
      return 2;
    }
  }
  const std::string root = (fs::temp_directory_path() / ("gatedrccb_bench_train_" + std::to_string(scale))).string();
  const std::string data = make_dataset(root + "/data", scale, 4);
  if (!one.empty()) return run_case(one, threads.empty() ? 1 : threads[0], steps, data, accum);

  std::printf("== training steps (one process per case; median step after the first of %lld) ==\n"
              "case threads median_step_s steps peak_rss_MiB median_multimodal_s median_unimodal_s\n",
              static_cast<long long>(steps));
  std::fflush(stdout);
  std::string rows;
  for (const auto& c : cases)
    for (int t : threads) {
      const std::string cmd = std::string(argv[0]) + " --case " + c + " --threads " + std::to_string(t) +
                              " --steps " + std::to_string(steps) + " --scale " + std::to_string(scale) +
                              (accum > 0 ? " --grad-accum " + std::to_string(accum) : std::string());
      FILE* p = popen(cmd.c_str(), "r");
      if (!p) continue;
      char buf[512];
      std::string line;
      while (std::fgets(buf, sizeof buf, p)) line += buf;
      const int rc = pclose(p);
      std::printf("%s", rc == 0 ? line.c_str() : (c + " " + std::to_string(t) + " FAILED\n").c_str());
      std::fflush(stdout);
      if (rc == 0) {
        char n[128];
        int th = 0;
        double med = 0, rss = 0, mm = 0, mu = 0;
        size_t cnt = 0;
        if (std::sscanf(line.c_str(), "%127s %d %lf %zu %lf %lf %lf", n, &th, &med, &cnt, &rss, &mm, &mu) == 7)
          rows += std::string(rows.empty() ? "" : ",\n") + "  {\"case\": \"" + n + "\", \"threads\": " +
                  std::to_string(th) + ", \"median_step_s\": " + std::to_string(med) + ", \"steps\": " +
                  std::to_string(cnt) + ", \"peak_rss_MiB\": " + std::to_string(rss) +
                  ", \"median_multimodal_s\": " + std::to_string(mm) + ", \"median_unimodal_s\": " +
                  std::to_string(mu) + "}";
      }
    }
  if (!json.empty()) {
    const std::string tmp = json + ".tmp";
    std::ofstream f(tmp);
    f << "[\n" << rows << "\n]\n";
    f.close();
    if (f) std::rename(tmp.c_str(), json.c_str());
  }
  return 0;
}
