// Elementwise throughput in GB/s against the machine's memory bandwidth (≈ 16 GB/s triad, docs/PERFORMANCE.md), on 1
// and 2 threads. Bytes counted as STREAM does: each element read once and written once (no write-allocate).
//
// Rows per op: the op as users call it (a fresh output tensor each call, so the page faults of first touching a
// large new buffer are included), and the same kernel (detail::map/map2 loop body) writing into a preallocated
// buffer with the library's grain, which separates the kernel from the allocation. The triad a = b + s·c over
// preallocated buffers is the reference measured in the same run.
//
//   bench_elementwise [out.json]
#include <cmath>
#include <cstdio>
#include <string>

#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/activation.hpp>
#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/ops/kernels.hpp>
#include <gatedrccb/ops/unary.hpp>

#include "bench_util.hpp"

namespace gr = gatedrccb;
using TF = gr::Tensor<float>;

int main(int argc, char** argv) {
  const std::string json = argc > 1 ? argv[1] : "bench_elementwise.json";
  const int64_t n = int64_t(1) << 24;  // 16 M floats = 64 MiB per tensor, far beyond the caches
  gr::Generator gen(3);
  TF a = TF::randn({n}, gen), b = TF::randn({n}, gen);
  TF pre = TF::zeros({n}), pre2 = TF::zeros({n});
  const std::string shape = "[16777216] float";
  bench::Report rep("elementwise throughput (GB/s; triad reference in the same run)");
  rep.header();
  const int max_threads = gr::has_openmp() ? 2 : 1;
  for (int thr = 1; thr <= max_threads; ++thr) {
    gr::set_num_threads(thr);
    const float* pa = a.data();
    const float* pb = b.data();
    float* po = pre.data();
    float* po2 = pre2.data();
    // Reference: triad over preallocated buffers, same blocks as the library's elementwise kernels.
    bench::Timing tri = bench::time_it([&] {
      gr::parallel_for(0, n, gr::detail::kElemGrain, [&](int64_t s, int64_t e) {
        for (int64_t i = s; i < e; ++i) po[i] = pa[i] + 1.5f * pb[i];
      });
      bench::do_not_optimize(po[0]);
    });
    const double tri_gbs = 12.0 * double(n) / (tri.median_ms * 1e6);
    rep.add({"triad (preallocated)", shape, thr, tri, 0, tri_gbs, 0, ""});

    struct Op {
      const char* name;
      double bytes_per_elem;
      std::function<TF()> op;                      // the public op, fresh output
      std::function<void(int64_t, int64_t)> body;  // its kernel into a preallocated buffer
    };
    const Op ops[] = {
        {"add", 12, [&] { return a + b; },
         [&](int64_t s, int64_t e) {
           for (int64_t i = s; i < e; ++i) po2[i] = pa[i] + pb[i];
         }},
        {"mul", 12, [&] { return a * b; },
         [&](int64_t s, int64_t e) {
           for (int64_t i = s; i < e; ++i) po2[i] = pa[i] * pb[i];
         }},
        {"exp", 8, [&] { return gr::exp(a); },
         [&](int64_t s, int64_t e) {
           for (int64_t i = s; i < e; ++i) po2[i] = std::exp(pa[i]);
         }},
        {"relu", 8, [&] { return gr::relu(a); },
         [&](int64_t s, int64_t e) {
           for (int64_t i = s; i < e; ++i) po2[i] = pa[i] > 0 ? pa[i] : 0.0f;
         }},
    };
    for (const Op& o : ops) {
      bench::Timing t = bench::time_it([&] {
        TF r = o.op();
        bench::do_not_optimize(r);
      });
      const double gbs = o.bytes_per_elem * double(n) / (t.median_ms * 1e6);
      rep.add({std::string(o.name) + " (op, fresh output)", shape, thr, t, 0, gbs, gbs / tri_gbs, "triad GB/s"});
      bench::Timing tk = bench::time_it([&] {
        gr::parallel_for(0, n, gr::detail::kElemGrain, o.body);
        bench::do_not_optimize(po2[0]);
      });
      const double gbk = o.bytes_per_elem * double(n) / (tk.median_ms * 1e6);
      rep.add({std::string(o.name) + " (kernel, preallocated)", shape, thr, tk, 0, gbk, gbk / tri_gbs,
               "triad GB/s"});
    }
  }
  rep.write_json(json);
  std::printf("JSON written to %s (ratio column: GB/s of the row / GB/s of the triad, same thread count)\n",
              json.c_str());
  return 0;
}
