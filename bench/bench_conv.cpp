// conv2d forward and forward+backward on the network's real shapes at a 256×512 input, plus pooling,
// interpolate and grid_sample, on 1 and 2 threads. GFLOP/s against docs/PERFORMANCE.md's limits (fp32 FMA peak ≈ 217 GFLOP/s on 1 core,
// ≈ 410 on 2; oneDNN ≈ 350 on its best 3×3 shapes); GB/s for pooling and resampling (triad ≈ 16 GB/s).
// bench/torch_conv.py runs the same cases in PyTorch and prints the ratio against this program's JSON.
//
// Shapes (N = 1), with the scales they come from at a 256×512 input:
//   CREStereo encoder: stem 7×7 3→64 s2 at 256×512 (→ 1/2, 128×256); 3×3 64→64 at 1/2; 3×3 64→96 s2 at 1/2
//   (→ 1/4); 3×3 96→96, 96→128, 128→128 at 1/4 (64×128); head 1×1 128→256 at 1/4.
//   Update block at the 1/4 level (64×128): convc1 1×1 36→256 (4 groups × 9 candidates), convc2 3×3 256→192,
//   convf1 7×7 2→128, SepConvGRU 1×5 and 5×1 384→128 (hidden 128 + input 256).
//   MPViT (xsmall/small widths): stem 3×3 3→32 s2 at 256×512; depthwise 3×3 at 1/4 (64 ch, 64×128) and 1/8
//   (128 ch, 32×64); pointwise 1×1 64→64 at 1/4 and 128→128 at 1/8.
//   Pooling: CREStereo's 1/8 and 1/16 features, avg 2×2 and 4×4 of the 1/4 map (256 ch, 64×128).
//   Interpolate: flow hand-over 2 ch 32×64 → 64×128 bilinear align_corners=true; gated features upsampled 256 ch
//   64×128 → 128×256 bilinear align_corners=false.
//   grid_sample (bilinear, gradients for input and grid): the registration's warp of 128-ch 1/4 features
//   (zeros) and of a 3-ch 256×512 image (border), on a grid of a few pixels' motion.
// Usage: bench_conv [out.json] [filter-substring] [--cpu]
// --cpu: 1 thread only, timed by the thread's CPU clock (min over the runs). On the shared, overloaded 2-core box
// wall-clock medians mostly measure the other processes; CPU time measures the kernel (torch_conv.py --cpu too).
#include <algorithm>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <functional>
#include <string>
#include <vector>

#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/ops/conv2d.hpp>
#include <gatedrccb/ops/grid_sample.hpp>
#include <gatedrccb/ops/interpolate.hpp>
#include <gatedrccb/ops/pool.hpp>

#include "bench_util.hpp"

using gatedrccb::Int2;
using gatedrccb::Shape;
using TF = gatedrccb::Tensor<float>;

namespace {

struct ConvCase {
  std::string name;
  int64_t cin, cout, h, w;
  Int2 k, s, p;
  int64_t groups;
  bool input_grad;  // false for the stems (the image needs no gradient)
};

const std::vector<ConvCase>& conv_cases() {
  static const std::vector<ConvCase> cs = {
      {"cre stem 7x7 3-64 s2", 3, 64, 256, 512, 7, 2, 3, 1, false},
      {"cre 3x3 64-64 @1/2", 64, 64, 128, 256, 3, 1, 1, 1, true},
      {"cre 3x3 64-96 s2 @1/2", 64, 96, 128, 256, 3, 2, 1, 1, true},
      {"cre 3x3 96-96 @1/4", 96, 96, 64, 128, 3, 1, 1, 1, true},
      {"cre 3x3 96-128 @1/4", 96, 128, 64, 128, 3, 1, 1, 1, true},
      {"cre 3x3 128-128 @1/4", 128, 128, 64, 128, 3, 1, 1, 1, true},
      {"cre head 1x1 128-256 @1/4", 128, 256, 64, 128, 1, 1, 0, 1, true},
      {"upd convc1 1x1 36-256", 36, 256, 64, 128, 1, 1, 0, 1, true},
      {"upd convc2 3x3 256-192", 256, 192, 64, 128, 3, 1, 1, 1, true},
      {"upd convf1 7x7 2-128", 2, 128, 64, 128, 7, 1, 3, 1, true},
      {"upd gru 1x5 384-128", 384, 128, 64, 128, Int2(1, 5), 1, Int2(0, 2), 1, true},
      {"upd gru 5x1 384-128", 384, 128, 64, 128, Int2(5, 1), 1, Int2(2, 0), 1, true},
      {"mpvit stem 3x3 3-32 s2", 3, 32, 256, 512, 3, 2, 1, 1, false},
      {"mpvit dw 3x3 64 @1/4", 64, 64, 64, 128, 3, 1, 1, 64, true},
      {"mpvit dw 3x3 128 @1/8", 128, 128, 32, 64, 3, 1, 1, 128, true},
      {"mpvit pw 1x1 64-64 @1/4", 64, 64, 64, 128, 1, 1, 0, 1, true},
      {"mpvit pw 1x1 128-128 @1/8", 128, 128, 32, 64, 1, 1, 0, 1, true},
  };
  return cs;
}

std::string shape_of(const ConvCase& c) {
  char b[128];
  std::snprintf(b, sizeof b, "1x%lldx%lldx%lld k%lldx%lld s%lld g%lld", (long long)c.cin, (long long)c.h,
                (long long)c.w, (long long)c.k.h, (long long)c.k.w, (long long)c.s.h, (long long)c.groups);
  return b;
}

bool g_cpu_mode = false;

double thread_cpu_ms() {
  timespec t;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return double(t.tv_sec) * 1e3 + double(t.tv_nsec) * 1e-6;
}

// bench::time_it, or in --cpu mode the thread's CPU time (median and min of a few runs after one warm-up).
bench::Timing timed(const std::function<void()>& f) {
  if (!g_cpu_mode) return bench::time_it(f);
  f();
  std::vector<double> ms;
  double total = 0;
  while (ms.size() < 5 && (ms.size() < 3 || total < 2000)) {
    const double t0 = thread_cpu_ms();
    f();
    ms.push_back(thread_cpu_ms() - t0);
    total += ms.back();
  }
  std::sort(ms.begin(), ms.end());
  return {ms[ms.size() / 2], ms.front(), int(ms.size())};
}

// A row; on 2 threads the ratio is the speed-up over the 1-thread run of the same case.
bench::Row row(const std::string& name, const std::string& shape, int nt, const bench::Timing& t, double gflops,
               double gbytes, double t1_ms) {
  bench::Row r;
  r.name = name, r.shape = shape, r.threads = nt, r.t = t, r.gflops = gflops, r.gbytes = gbytes;
  if (nt > 1 && t1_ms > 0) r.ratio = t1_ms / t.median_ms, r.ref = "1 thread";
  return r;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> args;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--cpu") == 0)
      g_cpu_mode = true;
    else
      args.push_back(argv[i]);
  }
  const std::string json = args.size() > 0 ? args[0] : "bench_conv.json";
  const std::string filter = args.size() > 1 ? args[1] : "";
  const std::vector<int> thread_counts = g_cpu_mode ? std::vector<int>{1} : std::vector<int>{1, 2};
  bench::Report rep(g_cpu_mode ? "conv2d, pooling, interpolate (fp32), thread CPU time"
                               : "conv2d, pooling, interpolate (fp32)");
  rep.header();
  gatedrccb::Generator gen(1);
  for (const auto& c : conv_cases()) {
    if (!filter.empty() && c.name.find(filter) == std::string::npos) continue;
    TF x = TF::randn({1, c.cin, c.h, c.w}, gen);
    TF w = TF::randn({c.cout, c.cin / c.groups, c.k.h, c.k.w}, gen) * 0.1f;
    TF b = TF::randn({c.cout}, gen);
    const int64_t ho = (c.h + 2 * c.p.h - c.k.h) / c.s.h + 1, wo = (c.w + 2 * c.p.w - c.k.w) / c.s.w + 1;
    const double fwd_flop = 2.0 * double(c.cout) * double(ho * wo) * double(c.cin / c.groups) * double(c.k.h * c.k.w);
    const double bwd_flop = fwd_flop * (c.input_grad ? 2.0 : 1.0);
    TF gy = TF::randn({1, c.cout, ho, wo}, gen);
    double t1f = 0, t1b = 0;
    for (int nt : thread_counts) {
      gatedrccb::set_num_threads(nt);
      auto tf = timed([&] {
        gatedrccb::NoGradGuard ng;
        TF y = gatedrccb::conv2d(x, w, b, c.s, c.p, 1, c.groups);
        bench::do_not_optimize(y);
      });
      rep.add(row(c.name + " fwd", shape_of(c), nt, tf, fwd_flop / tf.median_ms * 1e-6, 0, t1f));
      auto tb = timed([&] {
        TF xi = x.detach().requires_grad_(c.input_grad);
        TF wi = w.detach().requires_grad_(), bi = b.detach().requires_grad_();
        TF y = gatedrccb::conv2d(xi, wi, bi, c.s, c.p, 1, c.groups);
        y.backward(gy);
        bench::do_not_optimize(wi);
      });
      rep.add(row(c.name + " fwd+bwd", shape_of(c), nt, tb, (fwd_flop + bwd_flop) / tb.median_ms * 1e-6, 0, t1b));
      if (nt == 1) t1f = tf.median_ms, t1b = tb.median_ms;
    }
  }
  // Bandwidth-bound ops: bytes = input + output (+ gradients both ways for backward).
  struct MemCase {
    std::string name;
    Shape in;
    std::function<TF(const TF&)> f;
  };
  using gatedrccb::InterpMode;
  const std::vector<MemCase> ms = {
      {"avg_pool2d 2x2 256ch @1/4", {1, 256, 64, 128}, [](const TF& t) { return gatedrccb::avg_pool2d(t, 2); }},
      {"avg_pool2d 4x4 256ch @1/4", {1, 256, 64, 128}, [](const TF& t) { return gatedrccb::avg_pool2d(t, 4); }},
      {"max_pool2d 3x3 s2 p1 64ch @1/2", {1, 64, 128, 256}, [](const TF& t) { return gatedrccb::max_pool2d(t, 3, 2, 1); }},
      {"interp bilinear ac 2ch 32x64->64x128", {1, 2, 32, 64},
       [](const TF& t) { return gatedrccb::interpolate(t, Int2(64, 128), InterpMode::Bilinear, true); }},
      {"interp bilinear 256ch 64x128->128x256", {1, 256, 64, 128},
       [](const TF& t) { return gatedrccb::interpolate(t, Int2(128, 256), InterpMode::Bilinear, false); }},
      {"interp nearest 256ch 64x128->128x256", {1, 256, 64, 128},
       [](const TF& t) { return gatedrccb::interpolate(t, Int2(128, 256), InterpMode::Nearest, false); }},
  };
  for (const auto& m : ms) {
    if (!filter.empty() && m.name.find(filter) == std::string::npos) continue;
    TF x = TF::randn(m.in, gen);
    TF y0;
    {
      gatedrccb::NoGradGuard ng;
      y0 = m.f(x);
    }
    TF gy = TF::randn(y0.shape(), gen);
    const double bytes = 4.0 * double(x.numel() + y0.numel());
    std::string shp = gatedrccb::shape_str(m.in) + "->" + gatedrccb::shape_str(y0.shape());
    double t1f = 0, t1b = 0;
    for (int nt : thread_counts) {
      gatedrccb::set_num_threads(nt);
      auto tf = timed([&] {
        gatedrccb::NoGradGuard ng;
        TF y = m.f(x);
        bench::do_not_optimize(y);
      });
      rep.add(row(m.name + " fwd", shp, nt, tf, 0, bytes / tf.median_ms * 1e-6, t1f));
      auto tb = timed([&] {
        TF xi = x.detach().requires_grad_();
        TF y = m.f(xi);
        y.backward(gy);
        bench::do_not_optimize(xi);
      });
      rep.add(row(m.name + " fwd+bwd", shp, nt, tb, 0, 2.0 * bytes / tb.median_ms * 1e-6, t1b));
      if (nt == 1) t1f = tf.median_ms, t1b = tb.median_ms;
    }
  }
  // grid_sample, bilinear, gradients for the input and the grid (pose refinement learns through it): the
  // registration's warp of 1/4 features (align_corners=false, zeros) and a full-size image warp (border). The grid
  // is the identity (pixel centres) plus N(0, 0.05²) in normalised units: a few pixels of motion.
  struct GridCase {
    std::string name;
    Shape in;
    gatedrccb::PaddingMode pad;
  };
  const std::vector<GridCase> gcs = {
      {"grid_sample bilinear zeros 128ch 64x128", {1, 128, 64, 128}, gatedrccb::PaddingMode::Zeros},
      {"grid_sample bilinear border 3ch 256x512", {1, 3, 256, 512}, gatedrccb::PaddingMode::Border},
  };
  for (const auto& c : gcs) {
    if (!filter.empty() && c.name.find(filter) == std::string::npos) continue;
    const int64_t H = c.in[2], W = c.in[3];
    std::vector<float> gv(size_t(H * W * 2));
    TF noise = TF::randn({H * W * 2}, gen);
    const float* np = noise.data();
    for (int64_t h = 0; h < H; ++h)
      for (int64_t w = 0; w < W; ++w) {
        const size_t i = size_t((h * W + w) * 2);
        gv[i] = float(2 * w + 1) / float(W) - 1.f + 0.05f * np[i];
        gv[i + 1] = float(2 * h + 1) / float(H) - 1.f + 0.05f * np[i + 1];
      }
    const TF grid = TF::from_vector({1, H, W, 2}, gv), x = TF::randn(c.in, gen);
    auto f = [&](const TF& xi, const TF& gi) {
      return gatedrccb::grid_sample(xi, gi, gatedrccb::SampleMode::Bilinear, c.pad, false);
    };
    TF gy = TF::randn(c.in, gen);
    const double bytes = 4.0 * double(2 * x.numel() + grid.numel());
    const std::string shp = gatedrccb::shape_str(c.in) + " grid " + gatedrccb::shape_str(grid.shape());
    double t1f = 0, t1b = 0;
    for (int nt : thread_counts) {
      gatedrccb::set_num_threads(nt);
      auto tf = timed([&] {
        gatedrccb::NoGradGuard ng;
        bench::do_not_optimize(f(x, grid));
      });
      rep.add(row(c.name + " fwd", shp, nt, tf, 0, bytes / tf.median_ms * 1e-6, t1f));
      auto tb = timed([&] {
        TF xi = x.detach().requires_grad_(), gi = grid.detach().requires_grad_();
        f(xi, gi).backward(gy);
        bench::do_not_optimize(gi);
      });
      rep.add(row(c.name + " fwd+bwd", shp, nt, tb, 0, 2.0 * bytes / tb.median_ms * 1e-6, t1b));
      if (nt == 1) t1f = tf.median_ms, t1b = tb.median_ms;
    }
  }
  rep.write_json(json);
  std::printf("wrote %s\n", json.c_str());
  return 0;
}
