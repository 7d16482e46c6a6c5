// Group correlation (CREStereo's AGCL) and convex upsampling: the fused kernels against the composed reference
// (grid_sample, pad, *, mean from this engine) measured in the same run, per case: median time, GFLOP/s and GB/s,
// and the share of this machine's limits (docs/PERFORMANCE.md, measured on the AVX-512 VM: ~217 / ~410 GFLOP/s fp32 peak on 1 / 2 cores, ~16 GB/s
// triad) as the roofline time max(flops / peak, bytes / bandwidth) over the measured time.
//
//   bench_correlation                 the full grid: C {64,128,256} × {48×64, 96×128, 192×256} × groups {1,4,8}
//                                     × windows {1×9, 3×3} × {Sample + offsets, Sample, WarpThenShift}
//                                     × {fwd, bwd, fwd+bwd} × threads {1, 2}; the composed reference is timed
//                                     for fwd and fwd+bwd (--no-ref skips it; it is most of the run time)
//   bench_correlation --quick         the target shapes only (C=256, 96×128, 4 groups), every pass with its
//                                     reference ratio, and convex upsampling
// Columns: median wall time, GFLOP/s and GB/s from the analytic counts in cost(), the share of the roofline
// bound, the median process CPU time (all threads; for "bwd" it includes the untimed forward) as a figure that a
// loaded machine distorts less, and the composed reference's median over ours.
//   --filter TEXT                     only cases whose name contains TEXT (e.g. "C256 96x128 g4 1x9 sample+off")
//   --threads 1,2   --no-ref   --layout (also time an NCHW variant of the forward)   --json PATH (default
//   bench_correlation.json)   --budget SECONDS (per measurement, default 0.5)
// To add a case, append to the `cases` vector in main(); the name is what --filter matches and what
// bench/torch_correlation.py reads back from the JSON to time the same case with PyTorch.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/ops/convex_upsample.hpp>
#include <gatedrccb/ops/correlation.hpp>
#include <gatedrccb/ops/correlation_reference.hpp>

#include "bench_util.hpp"

using namespace gatedrccb;
using clk = std::chrono::steady_clock;

namespace {

struct Case {
  int64_t C, H, W, groups;
  CorrelationWindow win;
  CorrelationMode mode;
  bool offsets;
  std::string name() const {
    char b[160];
    std::snprintf(b, sizeof b, "C%lld %lldx%lld g%lld %lldx%lld %s", (long long)C, (long long)H, (long long)W,
                  (long long)groups, (long long)win.rows, (long long)win.cols,
                  mode == CorrelationMode::WarpThenShift ? "warp" : offsets ? "sample+off" : "sample");
    return b;
  }
};

// Analytic flop and minimum-byte counts (float) of one forward / backward.
struct Cost {
  double fwd_flop, bwd_flop, fwd_bytes, bwd_bytes;
};
Cost cost(const Case& c) {
  const double P = double(c.H * c.W), C = double(c.C), K = double(c.win.rows * c.win.cols), G = double(c.groups);
  const double img = 4 * C * P, flow = 4 * 2 * P, off = c.offsets ? 4 * 2 * K * P : 0, out = 4 * G * K * P;
  Cost r;
  if (c.mode == CorrelationMode::Sample) {
    r.fwd_flop = 8 * P * K * C;   // 4 taps × (mul + add) per channel and candidate
    r.bwd_flop = 24 * P * K * C;  // left/flow pass 16, right gather 8
  } else {
    r.fwd_flop = (8 + 2 * K) * P * C;
    r.bwd_flop = (4 * K + 16) * P * C;
  }
  r.fwd_bytes = 2 * img + flow + off + out;
  r.bwd_bytes = out + 2 * img + flow + off + 2 * img + flow + off;  // reads (g, inputs) + gradient writes
  return r;
}

double cpu_now_ms() {
  timespec t;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return double(t.tv_sec) * 1e3 + double(t.tv_nsec) * 1e-6;
}

struct Timer {
  double budget_s;
  int reps;
  mutable double cpu_ms = 0;  // median process CPU time per call (all threads), for a loaded machine
  // Median of f() (fwd or fwd+bwd), or of the part timed by f's own stopwatch when it returns >= 0 ms.
  bench::Timing run(const std::function<double()>& f) const {
    for (int i = 0; i < 1; ++i) f();
    std::vector<double> ms, cpu;
    const auto start = clk::now();
    while (int(ms.size()) < reps) {
      const auto t0 = clk::now();
      const double c0 = cpu_now_ms();
      double part = f();
      cpu.push_back(cpu_now_ms() - c0);
      const double whole = std::chrono::duration<double, std::milli>(clk::now() - t0).count();
      ms.push_back(part >= 0 ? part : whole);
      if (ms.size() >= 3 && std::chrono::duration<double>(clk::now() - start).count() > budget_s) break;
    }
    std::sort(ms.begin(), ms.end());
    std::sort(cpu.begin(), cpu.end());
    cpu_ms = cpu[cpu.size() / 2];
    return {ms[ms.size() / 2], ms.front(), int(ms.size())};
  }
};

struct Out {
  std::string name, pass, shape;
  int threads;
  bench::Timing t;
  double gflops, gbs, bound_ms, ref_ms, cpu_ms = 0;
};

std::vector<Out> results;
double peak_gflops(int threads) { return threads >= 2 ? 410.0 : 217.0; }
constexpr double kBandwidthGBs = 16.0;

void emit(const Out& o) {
  results.push_back(o);
  std::printf("%-34s %-7s %d thr  %9.3f ms  %7.1f GFLOP/s  %6.2f GB/s  %5.1f%% of bound", o.name.c_str(),
              o.pass.c_str(), o.threads, o.t.median_ms, o.gflops, o.gbs, 100 * o.bound_ms / o.t.median_ms);
  std::printf("  cpu %8.3f ms", o.cpu_ms);
  if (o.ref_ms > 0) std::printf("  x%.1f vs composed", o.ref_ms / o.t.median_ms);
  std::printf("\n");
  std::fflush(stdout);
}

void write_json(const std::string& path) {
  std::ofstream f(path);
  f << "{\"title\": \"group correlation and convex upsampling\", \"rows\": [\n";
  for (size_t i = 0; i < results.size(); ++i) {
    const Out& o = results[i];
    f << "  {\"name\": \"" << o.name << "\", \"pass\": \"" << o.pass << "\", \"shape\": \"" << o.shape
      << "\", \"threads\": " << o.threads << ", \"median_ms\": " << o.t.median_ms << ", \"min_ms\": " << o.t.min_ms
      << ", \"reps\": " << o.t.reps << ", \"gflops\": " << o.gflops << ", \"gbytes_per_s\": " << o.gbs
      << ", \"bound_ms\": " << o.bound_ms << ", \"ref_ms\": " << o.ref_ms << ", \"cpu_ms\": " << o.cpu_ms
      << ", \"ratio\": " << (o.ref_ms > 0 ? o.ref_ms / o.t.median_ms : 0) << "}"
      << (i + 1 < results.size() ? ",\n" : "\n");
  }
  f << "]}\n";
}

struct Inputs {
  Tensor<float> l, r, f, o;
};
Inputs make_inputs(const Case& c) {
  Generator gen(42);
  Inputs in;
  in.l = Tensor<float>::randn({1, c.C, c.H, c.W}, gen);
  in.r = Tensor<float>::randn({1, c.C, c.H, c.W}, gen);
  // Stereo-like flow: smooth, horizontal -2..-10 px (the match is left of p, some samples fall outside the image),
  // vertical within ±0.5 px; learned offsets small (σ = 0.3 px) and per pixel.
  in.f = Tensor<float>::empty({1, 2, c.H, c.W});
  for (int64_t y = 0; y < c.H; ++y)
    for (int64_t x = 0; x < c.W; ++x) {
      in.f.data()[y * c.W + x] = -6.0f + 4.0f * std::sin(0.05f * float(x) + 0.03f * float(y));
      in.f.data()[(c.H + y) * c.W + x] = 0.5f * std::cos(0.04f * float(x));
    }
  if (c.offsets) in.o = Tensor<float>::randn({1, 2 * c.win.rows * c.win.cols, c.H, c.W}, gen) * 0.3f;
  return in;
}

// One pass ("fwd", "bwd", "fwd+bwd") of the fused op or the reference; returns the backward-only time for "bwd".
double run_pass(const Inputs& in, const Case& c, const std::string& pass, bool ref) {
  auto fn = [&](const Tensor<float>& l, const Tensor<float>& r, const Tensor<float>& f, const Tensor<float>& o) {
    return ref ? group_correlation_reference(l, r, f, o, c.win, c.groups, c.mode)
               : group_correlation(l, r, f, o, c.win, c.groups, c.mode);
  };
  if (pass == "fwd") {
    NoGradGuard ng;
    auto y = fn(in.l, in.r, in.f, in.o);
    bench::do_not_optimize(y);
    return -1;
  }
  auto l = in.l.detach().requires_grad_(true), r = in.r.detach().requires_grad_(true);
  auto f = in.f.detach().requires_grad_(true);
  auto o = in.o.defined() ? in.o.detach().requires_grad_(true) : Tensor<float>();
  auto y = fn(l, r, f, o);
  const auto t1 = clk::now();
  y.backward(Tensor<float>::ones(y.shape()));
  const auto t2 = clk::now();
  bench::do_not_optimize(l.grad());
  return pass == "bwd" ? std::chrono::duration<double, std::milli>(t2 - t1).count() : -1;
}

// The layout alternative the kernel was measured against: NCHW, taps precomputed per row and candidate, then a
// channel-outer loop over planes (each tap a gather H·W elements away from the next channel's).
Tensor<float> nchw_forward(const Inputs& in, const Case& c) {
  const int64_t C = c.C, H = c.H, W = c.W, P = H * W, K = c.win.rows * c.win.cols, G = c.groups, Cg = C / G;
  Tensor<float> out = Tensor<float>::zeros({1, G * K, H, W});
  const float *L = in.l.data(), *R = in.r.data(), *F = in.f.data(), *O = in.o.defined() ? in.o.data() : nullptr;
  float* Y = out.data();
  parallel_for(0, H, 1, [&](int64_t y0, int64_t y1) {
    std::vector<int64_t> idx(size_t(K * W * 4));
    std::vector<float> wt(size_t(K * W * 4));
    for (int64_t y = y0; y < y1; ++y) {
      for (int64_t k = 0; k < K; ++k)
        for (int64_t x = 0; x < W; ++x) {
          const int64_t p = y * W + x;
          float qx = float(x) + F[p] + float((k % c.win.cols - c.win.cols / 2) * c.win.dilation);
          float qy = float(y) + F[P + p] + float((k / c.win.cols - c.win.rows / 2) * c.win.dilation);
          if (O) qx += O[2 * k * P + p], qy += O[(2 * k + 1) * P + p];
          detail::BilinearTaps<float> tp;
          detail::bilinear_taps(qx, qy, H, W, tp);
          for (int j = 0; j < 4; ++j) {
            idx[size_t((k * W + x) * 4 + j)] = tp.idx[j] < 0 ? 0 : tp.idx[j];
            wt[size_t((k * W + x) * 4 + j)] = tp.idx[j] < 0 ? 0.f : tp.w[j];
          }
        }
      for (int64_t g = 0; g < G; ++g)
        for (int64_t k = 0; k < K; ++k) {
          float* yr = Y + (g * K + k) * P + y * W;
          for (int64_t ch = g * Cg; ch < (g + 1) * Cg; ++ch) {
            const float* rp = R + ch * P;
            const float* lp = L + ch * P + y * W;
            const int64_t* ix = idx.data() + k * W * 4;
            const float* w = wt.data() + k * W * 4;
            for (int64_t x = 0; x < W; ++x)
              yr[x] += lp[x] * (w[4 * x] * rp[ix[4 * x]] + w[4 * x + 1] * rp[ix[4 * x + 1]] +
                                w[4 * x + 2] * rp[ix[4 * x + 2]] + w[4 * x + 3] * rp[ix[4 * x + 3]]);
          }
          for (int64_t x = 0; x < W; ++x) yr[x] /= float(Cg);
        }
    }
  });
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  bool quick = false, no_ref = false, layout = false;
  std::string filter, json = "bench_correlation.json";
  std::vector<int> threads{1, 2};
  double budget = 0.5;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "%s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--quick") quick = true;
    else if (a == "--no-ref") no_ref = true;
    else if (a == "--layout") layout = true;
    else if (a == "--filter") filter = next();
    else if (a == "--json") json = next();
    else if (a == "--budget") budget = std::atof(next().c_str());
    else if (a == "--threads") {
      threads.clear();
      std::string s = next();
      for (size_t p = 0; p < s.size();) {
        size_t q = s.find(',', p);
        threads.push_back(std::atoi(s.substr(p, q - p).c_str()));
        p = q == std::string::npos ? s.size() : q + 1;
      }
    } else {
      std::printf("usage: %s [--quick] [--filter TEXT] [--threads 1,2] [--no-ref] [--layout] [--json PATH] "
                  "[--budget S]\n", argv[0]);
      return a == "--help" || a == "-h" ? 0 : 2;
    }
  }

  std::vector<Case> cases;
  const CorrelationWindow w19{1, 9, 1}, w33{3, 3, 1};
  if (quick) {
    for (auto w : {w19, w33}) {
      cases.push_back({256, 96, 128, 4, w, CorrelationMode::Sample, true});
      cases.push_back({256, 96, 128, 4, w, CorrelationMode::WarpThenShift, false});
    }
  } else {
    for (int64_t C : {64, 128, 256})
      for (auto hw : {std::pair<int64_t, int64_t>{48, 64}, {96, 128}, {192, 256}})
        for (int64_t g : {1, 4, 8})
          for (auto w : {w19, w33}) {
            cases.push_back({C, hw.first, hw.second, g, w, CorrelationMode::Sample, true});
            cases.push_back({C, hw.first, hw.second, g, w, CorrelationMode::Sample, false});
            cases.push_back({C, hw.first, hw.second, g, w, CorrelationMode::WarpThenShift, false});
          }
  }
  std::printf("== group correlation (float, N = 1; bound = max(flop/peak, bytes/16 GB/s)) ==\n");
  for (const Case& c : cases) {
    const std::string nm = c.name();
    if (!filter.empty() && nm.find(filter) == std::string::npos) continue;
    const Inputs in = make_inputs(c);
    const Cost k = cost(c);
    char shape[128];
    std::snprintf(shape, sizeof shape, "left/right 1x%lldx%lldx%lld K=%lld", (long long)c.C, (long long)c.H,
                  (long long)c.W, (long long)(c.win.rows * c.win.cols));
    for (int nt : threads) {
      set_num_threads(nt);
      for (const std::string pass : {"fwd", "bwd", "fwd+bwd"}) {
        const double flop = pass == "fwd" ? k.fwd_flop : pass == "bwd" ? k.bwd_flop : k.fwd_flop + k.bwd_flop;
        const double bytes = pass == "fwd" ? k.fwd_bytes : pass == "bwd" ? k.bwd_bytes : k.fwd_bytes + k.bwd_bytes;
        Timer tm{budget, 15};
        bench::Timing t = tm.run([&] { return run_pass(in, c, pass, false); });
        double ref_ms = 0;
        // The full grid times the reference for fwd and fwd+bwd only (it dominates the run time).
        if (!no_ref && (quick || pass != "bwd")) {
          Timer tr{budget, 3};
          ref_ms = tr.run([&] { return run_pass(in, c, pass, true); }).median_ms;
        }
        const double bound = std::max(flop / (peak_gflops(nt) * 1e9), bytes / (kBandwidthGBs * 1e9)) * 1e3;
        emit({nm, pass, shape, nt, t, flop / (t.median_ms * 1e6), bytes / (t.median_ms * 1e6), bound, ref_ms, tm.cpu_ms});
      }
      if (layout && c.mode == CorrelationMode::Sample) {
        Timer tm{budget, 15};
        bench::Timing t = tm.run([&] {
          auto y = nchw_forward(in, c);
          bench::do_not_optimize(y);
          return -1.0;
        });
        const double bound = std::max(k.fwd_flop / (peak_gflops(nt) * 1e9), k.fwd_bytes / (kBandwidthGBs * 1e9)) * 1e3;
        emit({nm, "fwd-nchw", shape, nt, t, k.fwd_flop / (t.median_ms * 1e6), k.fwd_bytes / (t.median_ms * 1e6), bound,
              0, tm.cpu_ms});
      }
    }
  }

  // Convex upsampling at the 1/4 level of a 384×512 input: 96×128 -> 384×512, f = 4, flow N×2.
  const std::string cname = "convex_upsample 2x96x128 f4";
  if (filter.empty() || cname.find(filter) != std::string::npos) {
    Generator gen(7);
    auto fl = Tensor<float>::randn({1, 2, 96, 128}, gen), mk = Tensor<float>::randn({1, 144, 96, 128}, gen);
    const double P = 96 * 128, flop_f = P * 16 * (9 * 4 + 2 * 9 * 2), flop_b = P * 16 * (2 * 9 * 2 * 2 + 9 * 4);
    const double bytes_f = 4 * (2 * P + 144 * P + 2 * 16 * P), bytes_b = 4 * (2 * 16 * P + 144 * P + 2 * P) * 2;
    for (int nt : threads) {
      set_num_threads(nt);
      for (const std::string pass : {"fwd", "bwd", "fwd+bwd"}) {
        auto run = [&](bool ref) -> double {
          auto f = [&](const Tensor<float>& a, const Tensor<float>& b) {
            return ref ? convex_upsample_reference(a, b, 4) : convex_upsample(a, b, 4);
          };
          if (pass == "fwd") {
            NoGradGuard ng;
            auto y = f(fl, mk);
            bench::do_not_optimize(y);
            return -1;
          }
          auto a = fl.detach().requires_grad_(true), b = mk.detach().requires_grad_(true);
          auto y = f(a, b);
          const auto t1 = clk::now();
          y.backward(Tensor<float>::ones(y.shape()));
          const auto t2 = clk::now();
          return pass == "bwd" ? std::chrono::duration<double, std::milli>(t2 - t1).count() : -1;
        };
        Timer tm{budget, 15};
        bench::Timing t = tm.run([&] { return run(false); });
        double ref_ms = 0;
        if (!no_ref) ref_ms = Timer{budget, 5}.run([&] { return run(true); }).median_ms;
        const double flop = pass == "fwd" ? flop_f : pass == "bwd" ? flop_b : flop_f + flop_b;
        const double bytes = pass == "fwd" ? bytes_f : pass == "bwd" ? bytes_b : bytes_f + bytes_b;
        const double bound = std::max(flop / (peak_gflops(nt) * 1e9), bytes / (kBandwidthGBs * 1e9)) * 1e3;
        emit({cname, pass, "flow 1x2x96x128 mask 1x144x96x128 -> 1x2x384x512", nt, t, flop / (t.median_ms * 1e6),
              bytes / (t.median_ms * 1e6), bound, ref_ms, tm.cpu_ms});
      }
    }
  }
  write_json(json);
  std::printf("wrote %s (%zu rows)\n", json.c_str(), results.size());
  return 0;
}
