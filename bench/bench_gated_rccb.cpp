// The Gated-RCCB network end to end and its MPViT-small backbone alone (bench/gated_rccb.md). One case per process
// (the peak RSS only grows), named by what it runs:
//   <preset>-<mode>-s<S>-<H>x<W>   GatedRCCBStereo<float>: preset cpu (GatedRCCBConfig::cpu()) or paper
//                                  (GatedRCCBConfig::paper(): MPViT-small backbones, D = 256, 5/5/10 iterations);
//                                  mode fwd (eval: no graph, the last prediction only) or train (training mode:
//                                  forward, a loss on every output, backward); S = 1 (full_resolution = false: the
//                                  target grid is the gated H×W) or 3 (full_resolution = true: the target grid is
//                                  3H×3W); the gated images N×5×H×W, the RCCB ones N×3×3H×3W (resolution_ratio 3).
//   mpvit-<mode>-<H>x<W>           MPViT<float>(MPViTConfig::small()) alone, forward_features of 1×3×H×W (the peer:
//                                  bench/torch_mpvit.py); train: training mode, loss mean(last stage), backward.
// The loss of a train case: Σ_i mean|d_i| over every disparity of the training-mode output (5 + 5 + 10 for the
// paper preset) + mean(albedo) + mean(ambient) + mean|ξ|. Batch 1; weights from the constructors' init with a fixed
// seed; inputs uniform in [0, 1) with the calibration of tests/models_gated_rccb/gated_rccb_fixture.hpp (RCCB at 3×
// the gated resolution, 0.2 m beside the gated camera). Parameter gradients are cleared before each run.
//
//   bench_gated_rccb --case NAME [--threads T] [--repeats R] [--warmup W] [--profile] [--mem-limit-gib G]
//                    [--rss-every S] [--iters A,B,C]
// prints one line
//   RESULT case=NAME threads=T median_s=... min_s=... repeats=R warmup=W peak_rss_MiB=... model_rss_MiB=...
//          params=... times=t1,t2,... cpu_median_s=... cpu_times=c1,c2,...
// peak_rss_MiB is getrusage's ru_maxrss at the end (the whole process: program, weights, inputs, every run);
// model_rss_MiB the RSS after the model and the inputs were built, before the first run; cpu_*: the process CPU
// time (user + system over all threads) of each timed run, which on the shared machine says more than wall time
// (a parallel region waits for its slowest thread, and another job's process can hold a core for a time slice). --repeats 0 with --profile
// runs only the profiled run. --profile prints the per-op table (core/profiler.hpp: self and total time per op,
// backward node and model scope) of one more run after the timed ones, and its wall time as "PROFILED ... s".
// --mem-limit-gib sets RLIMIT_AS so that a case too large for the machine fails on its own allocation (a line
// "FAILED ... peak_rss_MiB=...") instead of pushing the shared machine into the OOM killer; --rss-every S prints
// "RSS t=... rss_MiB=... peak_MiB=..." to stderr every S seconds (the memory growth of a long or failing case).
// --iters A,B,C replaces the preset's iterations at 1/16, 1/8, 1/4 (the RESULT line then names them, iters=A,B,C):
// an eval forward builds no graph, so its peak RSS does not grow with the iterations, and 1,1,1 measures the peak of
// a size whose full forward would run too long (every level and the CSM still run once; PCW needs iteration 2).
// On a machine shared with other jobs, time 2 threads with OMP_WAIT_POLICY=PASSIVE: with libgomp's default
// spin-wait a loaded machine slowed the MPViT-small forward+backward from 2.6 s to 44 s (bench/gated_rccb.md).
#include <sys/resource.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <fstream>
#include <functional>
#include <memory>
#include <new>
#include <string>
#include <thread>
#include <vector>

#include <gatedrccb/core/parallel.hpp>
#include <gatedrccb/core/profiler.hpp>
#include <gatedrccb/models/gated_rccb.hpp>
#include <gatedrccb/models/mpvit.hpp>
#include <gatedrccb/ops/reduce.hpp>
#include <gatedrccb/ops/unary.hpp>

#include "../tests/models_gated_rccb/gated_rccb_fixture.hpp"
#include "bench_util.hpp"

namespace gr = gatedrccb;
using TF = gr::Tensor<float>;

namespace {

double peak_rss_mib() {
  struct rusage u {};
  getrusage(RUSAGE_SELF, &u);
  return double(u.ru_maxrss) / 1024.0;  // KiB on Linux
}

double rss_mib() {
  std::ifstream f("/proc/self/status");
  for (std::string line; std::getline(f, line);)
    if (line.rfind("VmRSS:", 0) == 0) return std::atof(line.c_str() + 6) / 1024.0;
  return -1;
}

std::string g_case;
int g_threads = 1;

[[noreturn]] void on_terminate() {
  std::string what = "unknown";
  if (auto e = std::current_exception()) {
    try {
      std::rethrow_exception(e);
    } catch (const std::bad_alloc&) {
      what = "bad_alloc";
    } catch (const std::exception& x) {
      what = x.what();
    } catch (...) {
    }
  }
  std::printf("FAILED case=%s threads=%d peak_rss_MiB=%.1f what=%s\n", g_case.c_str(), g_threads, peak_rss_mib(),
              what.c_str());
  std::fflush(stdout);
  std::_Exit(3);
}

struct Case {
  std::function<void()> run;
  int64_t params = 0;
  std::string about;
};

int64_t count_params(gr::nn::Module<float>& m) {
  int64_t n = 0;
  for (auto& p : m.parameters()) n += p.numel();
  return n;
}

// "<preset>-<mode>-s<S>-<H>x<W>" or "mpvit-<mode>-<H>x<W>".
std::vector<int64_t> g_iters;  // --iters; empty: the preset's

Case make_case(const std::string& name) {
  std::vector<std::string> part;
  for (size_t a = 0, b; a <= name.size(); a = b + 1) {
    b = name.find('-', a);
    if (b == std::string::npos) b = name.size();
    part.push_back(name.substr(a, b - a));
  }
  auto size_of = [&](const std::string& s, int64_t& h, int64_t& w) {
    if (std::sscanf(s.c_str(), "%ldx%ld", &h, &w) != 2 || h < 1 || w < 1) gr::fail("bench_gated_rccb", "bad size ", s);
  };
  Case c;
  if (part.size() == 3 && part[0] == "mpvit") {
    const bool train = part[1] == "train";
    if (!train && part[1] != "fwd") gr::fail("bench_gated_rccb", "bad mode in ", name);
    int64_t h = 0, w = 0;
    size_of(part[2], h, w);
    gr::models::MPViTConfig cfg = gr::models::MPViTConfig::small();
    cfg.classifier = false;
    gr::Generator gen(1);
    auto net = std::make_shared<gr::models::MPViT<float>>(cfg, gen);
    TF x = TF::rand({1, 3, h, w}, gen);
    c.params = count_params(*net);
    c.about = "MPViT-small backbone, 1x3x" + std::to_string(h) + "x" + std::to_string(w);
    if (train) {
      net->train();
      c.run = [net, x] {
        net->zero_grad();
        auto f = net->forward_features(x);
        TF loss = gr::mean(f.back());
        loss.backward();
        bench::do_not_optimize(loss);
      };
    } else {
      net->eval();
      c.run = [net, x] {
        gr::NoGradGuard ng;
        bench::do_not_optimize(net->forward_features(x));
      };
    }
    return c;
  }
  if (part.size() != 4 || (part[0] != "cpu" && part[0] != "paper") || (part[1] != "fwd" && part[1] != "train") ||
      (part[2] != "s1" && part[2] != "s3"))
    gr::fail("bench_gated_rccb", "unknown case '", name,
             "' (expected cpu|paper-fwd|train-s1|s3-HxW or mpvit-fwd|train-HxW)");
  const bool train = part[1] == "train";
  int64_t h = 0, w = 0;
  size_of(part[3], h, w);
  gr::models::GatedRCCBConfig cfg =
      part[0] == "paper" ? gr::models::GatedRCCBConfig::paper() : gr::models::GatedRCCBConfig::cpu();
  cfg.resolution_ratio = 3;
  cfg.full_resolution = part[2] == "s3";
  if (!g_iters.empty()) cfg.iterations = g_iters;
  gr::Generator gen(1);
  auto net = std::make_shared<gr::models::GatedRCCBStereo<float>>(cfg, gen);
  auto in = std::make_shared<gr::models::GatedRCCBInputs<float>>(grt::random_inputs<float>(1, h, w, 3, 2));
  c.params = count_params(*net);
  c.about = part[0] + " preset, gated 1x5x" + std::to_string(h) + "x" + std::to_string(w) + ", RCCB 1x3x" +
            std::to_string(3 * h) + "x" + std::to_string(3 * w) + ", target grid " +
            std::to_string(h * cfg.scale()) + "x" + std::to_string(w * cfg.scale());
  if (train) {
    net->train();
    c.run = [net, in] {
      net->zero_grad();
      gr::models::GatedRCCBOutput<float> o = net->forward(*in);
      TF loss = gr::mean(o.albedo) + gr::mean(o.ambient) + gr::mean(gr::abs(o.xi));
      for (const TF& d : o.disparities) loss = loss + gr::mean(gr::abs(d));
      loss.backward();
      bench::do_not_optimize(loss);
    };
  } else {
    net->eval();
    c.run = [net, in] { bench::do_not_optimize(net->forward(*in)); };
  }
  return c;
}

std::string iters_tag() {
  if (g_iters.empty()) return "";
  return " iters=" + std::to_string(g_iters[0]) + "," + std::to_string(g_iters[1]) + "," + std::to_string(g_iters[2]);
}

double cpu_seconds() {
  struct rusage u {};
  getrusage(RUSAGE_SELF, &u);
  return double(u.ru_utime.tv_sec + u.ru_stime.tv_sec) + 1e-6 * double(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

double g_last_cpu = 0;  // CPU seconds of the last seconds() call

double seconds(const std::function<void()>& f) {
  const double c0 = cpu_seconds();
  const auto t0 = std::chrono::steady_clock::now();
  f();
  const double t = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  g_last_cpu = cpu_seconds() - c0;
  return t;
}

std::string join(const std::vector<double>& v) {
  std::string out;
  for (double t : v) out += (out.empty() ? "" : ",") + std::to_string(t);
  return out;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

}  // namespace

int main(int argc, char** argv) {
  int repeats = 3, warmup = 1;
  bool profile = false;
  double mem_limit_gib = 0, rss_every = 0;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "bench_gated_rccb: %s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--case") g_case = next();
    else if (a == "--threads") g_threads = std::max(1, std::atoi(next().c_str()));
    else if (a == "--repeats") repeats = std::max(0, std::atoi(next().c_str()));
    else if (a == "--warmup") warmup = std::max(0, std::atoi(next().c_str()));
    else if (a == "--profile") profile = true;
    else if (a == "--mem-limit-gib") mem_limit_gib = std::atof(next().c_str());
    else if (a == "--rss-every") rss_every = std::atof(next().c_str());
    else if (a == "--iters") {
      const std::string v = next();
      long x[3];
      if (std::sscanf(v.c_str(), "%ld,%ld,%ld", &x[0], &x[1], &x[2]) != 3) {
        std::fprintf(stderr, "bench_gated_rccb: --iters needs A,B,C, got %s\n", v.c_str());
        return 2;
      }
      g_iters = {x[0], x[1], x[2]};
    }
    else {
      std::fprintf(stderr,
                   "usage: bench_gated_rccb --case NAME [--threads T] [--repeats R] [--warmup W] [--profile] "
                   "[--mem-limit-gib G] [--rss-every S] [--iters A,B,C]\n");
      return 2;
    }
  }
  if (g_case.empty() || (repeats == 0 && !profile)) {
    std::fprintf(stderr, "bench_gated_rccb: --case NAME is required (and --repeats 0 only with --profile)\n");
    return 2;
  }
  std::set_terminate(on_terminate);
  if (mem_limit_gib > 0) {
    struct rlimit r {};
    r.rlim_cur = r.rlim_max = rlim_t(mem_limit_gib * 1024.0 * 1024.0 * 1024.0);
    if (setrlimit(RLIMIT_AS, &r) != 0) std::perror("setrlimit");
  }
  std::atomic<bool> done{false};
  std::thread watcher;
  if (rss_every > 0)
    watcher = std::thread([&] {
      const auto t0 = std::chrono::steady_clock::now();
      auto last = t0;
      while (!done.load()) {
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
        const auto now = std::chrono::steady_clock::now();
        if (std::chrono::duration<double>(now - last).count() < rss_every) continue;
        last = now;
        std::fprintf(stderr, "RSS t=%.0f rss_MiB=%.0f peak_MiB=%.0f\n",
                     std::chrono::duration<double>(now - t0).count(), rss_mib(), peak_rss_mib());
      }
    });

  gr::set_num_threads(g_threads);
  Case c = make_case(g_case);
  const double model_rss = rss_mib();
  std::fprintf(stderr, "%s: %s, %ld parameters, %d thread(s), RSS after setup %.0f MiB\n", g_case.c_str(),
               c.about.c_str(), long(c.params), g_threads, model_rss);
  for (int i = 0; i < warmup; ++i) std::fprintf(stderr, "warm-up %.3f s\n", seconds(c.run));
  std::vector<double> s, cpu;
  for (int i = 0; i < repeats; ++i) {
    s.push_back(seconds(c.run));
    cpu.push_back(g_last_cpu);
    std::fprintf(stderr, "run %d %.3f s (CPU %.3f s)\n", i, s.back(), cpu.back());
  }
  if (!s.empty()) {
    std::printf("RESULT case=%s%s threads=%d median_s=%.4f min_s=%.4f repeats=%d warmup=%d peak_rss_MiB=%.1f "
                "model_rss_MiB=%.1f params=%ld times=%s cpu_median_s=%.4f cpu_times=%s\n",
                g_case.c_str(), iters_tag().c_str(), g_threads, median(s), *std::min_element(s.begin(), s.end()),
                repeats, warmup, peak_rss_mib(), model_rss, long(c.params), join(s).c_str(), median(cpu),
                join(cpu).c_str());
    std::fflush(stdout);
  }
  if (profile) {
    gr::profiler::reset();
    gr::profiler::enable(true);
    const double t = seconds(c.run);
    gr::profiler::enable(false);
    std::printf("PROFILED case=%s%s threads=%d s=%.4f cpu_s=%.4f peak_rss_MiB=%.1f\n", g_case.c_str(),
                iters_tag().c_str(), g_threads, t, g_last_cpu, peak_rss_mib());
    std::printf("%s", gr::profiler::report(g_case + ", " + std::to_string(g_threads) + " thread(s)").c_str());
    std::fflush(stdout);
  }
  done = true;
  if (watcher.joinable()) watcher.join();
  return 0;
}
