// CREStereo end to end (docs/CRESTEREO.md), the cases of bench/torch_crestereo.py (the PyTorch port, the peer):
//   forward_256x512_it10     eval, one pass, 10 iterations, 1×3×256×512
//   twopass_384x512_it20     eval, the two-pass recipe at 384×512, 20 iterations per pass
//   train_step_128x256_it10  train mode: forward with 10 iterations (20 predictions), L1 sequence loss, backward,
//                            Adam (lr 4e-4)
// Weights and images are the parity fixtures' formulas (tests/models/formula_weights.hpp), as in the peer; the
// train step's ground truth is a fixed pattern in [0, 32). Every case runs in its own process (the peak RSS, VmHWM,
// only grows), once per thread count: without --case the program re-runs itself per case and thread count and
// prints one line each, "case threads median_s peak_rss_MiB", plus --json FILE. --profile prints the per-op table
// (self and total time per op over one run) of each case after its timed runs.
//   bench_crestereo [--cases a,b] [--threads 1,2] [--reps 3] [--json out.json] [--profile]
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <gatedrccb/core/parallel.hpp>
#include <gatedrccb/core/profiler.hpp>
#include <gatedrccb/losses/sequence_loss.hpp>
#include <gatedrccb/models/crestereo.hpp>
#include <gatedrccb/models/crestereo_infer.hpp>
#include <gatedrccb/optim/adam.hpp>

#include "../tests/models/formula_weights.hpp"
#include "bench_util.hpp"

namespace gr = gatedrccb;
using TF = gr::Tensor<float>;

namespace {

const char* kCases[] = {"forward_256x512_it10", "twopass_384x512_it20", "train_step_128x256_it10"};

// One case in this process: warm-up, `reps` timed runs, the median; then the profile if asked.
int run_case(const std::string& name, int threads, int reps, bool profile) {
  gr::set_num_threads(threads);
  gr::models::CREStereo<float> model;
  formula::set_weights(model);
  std::function<void()> run;
  if (name == "forward_256x512_it10") {
    TF l = formula::image<float>(256, 512, 0), r = formula::image<float>(256, 512, 4);
    run = [&, l, r] { bench::do_not_optimize(gr::models::crestereo_infer(model, l, r, 10, 1)); };
  } else if (name == "twopass_384x512_it20") {
    TF l = formula::image<float>(384, 512, 0), r = formula::image<float>(384, 512, 4);
    run = [&, l, r] { bench::do_not_optimize(gr::models::crestereo_infer(model, l, r, 20, 2)); };
  } else if (name == "train_step_128x256_it10") {
    TF l = formula::image<float>(128, 256, 0), r = formula::image<float>(128, 256, 4);
    TF d = TF::empty({1, 1, 128, 256});
    for (int64_t i = 0; i < d.numel(); ++i) d.data()[i] = float((i * 7919) % 3200) / 100.f;
    auto opt = std::make_shared<gr::optim::Adam<float>>(model.parameters(), gr::optim::AdamOptions(4e-4));
    model.train();
    run = [&, l, r, d, opt] {
      opt->zero_grad();
      auto preds = model.forward(l, r, 10);
      TF loss = gr::losses::sequence_loss(preds, d);
      loss.backward();
      opt->step();
    };
  } else {
    std::fprintf(stderr, "bench_crestereo: unknown case '%s'\n", name.c_str());
    return 2;
  }
  run();  // warm-up
  std::vector<double> s;
  for (int i = 0; i < reps; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    run();
    s.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  std::sort(s.begin(), s.end());
  std::printf("%s %d %.4f %.1f\n", name.c_str(), threads, s[s.size() / 2], bench::vm_mib("VmHWM:"));
  std::fflush(stdout);
  if (profile) {
    gr::profiler::reset();
    gr::profiler::enable(true);
    run();
    gr::profiler::enable(false);
    std::printf("%s", gr::profiler::report(name + ", " + std::to_string(threads) + " thread(s)").c_str());
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  std::string one, json;
  std::vector<std::string> cases(std::begin(kCases), std::end(kCases));
  std::vector<int> threads{1, 2};
  int reps = 3;
  bool profile = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "bench_crestereo: %s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--case") one = next();
    else if (a == "--cases") cases = bench::split_list(next());
    else if (a == "--threads") {
      threads.clear();
      for (auto& t : bench::split_list(next())) threads.push_back(std::atoi(t.c_str()));
    } else if (a == "--reps") reps = std::max(1, std::atoi(next().c_str()));
    else if (a == "--json") json = next();
    else if (a == "--profile") profile = true;
    else {
      std::fprintf(stderr, "usage: bench_crestereo [--cases a,b] [--threads 1,2] [--reps N] [--json F] [--profile]\n");
      return 2;
    }
  }
  if (!one.empty()) return run_case(one, threads.empty() ? 1 : threads[0], reps, profile);

  std::printf("== CREStereo (one process per case; median of %d after a warm-up) ==\ncase threads median_s peak_rss_MiB\n",
              reps);
  std::fflush(stdout);
  std::string rows;
  char self[4096];
  const ssize_t len = readlink("/proc/self/exe", self, sizeof self - 1);
  if (len <= 0) return 1;
  self[len] = 0;
  for (auto& c : cases)
    for (int t : threads) {
      std::string cmd = std::string(self) + " --case " + c + " --threads " + std::to_string(t) + " --reps " +
                        std::to_string(reps) + (profile ? " --profile" : "");
      FILE* p = popen(cmd.c_str(), "r");
      if (!p) return 1;
      char buf[4096];
      std::string out;
      while (std::fgets(buf, sizeof buf, p)) {
        std::fputs(buf, stdout);
        std::fflush(stdout);
        out += buf;
      }
      if (pclose(p) != 0) return 1;
      char name[128];
      int th = 0;
      double med = 0, rss = 0;
      if (std::sscanf(out.c_str(), "%127s %d %lf %lf", name, &th, &med, &rss) == 4)
        rows += std::string(rows.empty() ? "" : ",\n") + "  {\"case\": \"" + name + "\", \"threads\": " +
                std::to_string(th) + ", \"median_s\": " + std::to_string(med) + ", \"peak_rss_MiB\": " +
                std::to_string(rss) + "}";
    }
  if (!json.empty()) {
    std::ofstream f(json + ".tmp");
    f << "{\"title\": \"CREStereo\", \"rows\": [\n" << rows << "\n]}\n";
    f.close();
    std::rename((json + ".tmp").c_str(), json.c_str());
  }
  return 0;
}
