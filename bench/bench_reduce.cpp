// Reductions and shape ops: GB/s against the ≈ 16 GB/s triad (docs/PERFORMANCE.md), each next to a plain serial loop
// over the same buffer measured in the same run (the ratio), on 1 and 2 threads.
//
//   bench_reduce [out.json]
#include <cstdio>
#include <string>
#include <vector>

#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/reduce.hpp>
#include <gatedrccb/ops/shape_ops.hpp>
#include <gatedrccb/ops/arithmetic.hpp>

#include "bench_util.hpp"

namespace gr = gatedrccb;
using TF = gr::Tensor<float>;

int main(int argc, char** argv) {
  bench::Report rep("reductions and shape ops (float)");
  rep.header();
  gr::Generator gen(1);
  const int max_threads = gr::get_num_threads();
  auto gbs = [](double bytes, const bench::Timing& t) { return bytes / (t.median_ms * 1e6); };

  TF big = TF::randn({1 << 24}, gen);  // 64 MB
  TF mat = TF::randn({4096, 4096}, gen);
  TF img = TF::randn({4, 64, 128, 256}, gen);  // 32 MB, N×C×H×W
  TF img2 = TF::randn({4, 64, 128, 256}, gen);

  for (int thr : {1, std::min(2, max_threads)}) {
    gr::set_num_threads(thr);
    // Plain serial loop with a double accumulator: the reference for the full sum.
    auto ref_full = bench::time_it([&] {
      const float* p = big.data();
      double s = 0;
      for (int64_t i = 0; i < big.numel(); ++i) s += p[i];
      bench::do_not_optimize(s);
    });
    auto t = bench::time_it([&] { bench::do_not_optimize(gr::sum(big)); });
    rep.add({"sum(x)", "[16777216]", thr, t, 0, gbs(4.0 * big.numel(), t), ref_full.median_ms / t.median_ms, "serial loop"});
    t = bench::time_it([&] { bench::do_not_optimize(gr::norm(big)); });
    rep.add({"norm(x)", "[16777216]", thr, t, 0, gbs(4.0 * big.numel(), t), ref_full.median_ms / t.median_ms, "serial sum loop"});

    auto ref_rows = bench::time_it([&] {
      std::vector<float> o(4096);
      const float* p = mat.data();
      for (int64_t i = 0; i < 4096; ++i) {
        double s = 0;
        for (int64_t j = 0; j < 4096; ++j) s += p[i * 4096 + j];
        o[size_t(i)] = float(s);
      }
      bench::do_not_optimize(o);
    });
    t = bench::time_it([&] { bench::do_not_optimize(gr::sum(mat, -1)); });
    rep.add({"sum(x, -1)", "[4096,4096]", thr, t, 0, gbs(4.0 * mat.numel(), t), ref_rows.median_ms / t.median_ms, "serial row loop"});
    auto ref_cols = bench::time_it([&] {
      std::vector<double> o(4096, 0.0);
      const float* p = mat.data();
      for (int64_t i = 0; i < 4096; ++i)
        for (int64_t j = 0; j < 4096; ++j) o[size_t(j)] += p[i * 4096 + j];
      bench::do_not_optimize(o);
    });
    t = bench::time_it([&] { bench::do_not_optimize(gr::sum(mat, 0)); });
    rep.add({"sum(x, 0)", "[4096,4096]", thr, t, 0, gbs(4.0 * mat.numel(), t), ref_cols.median_ms / t.median_ms, "serial row-order loop"});
    t = bench::time_it([&] { bench::do_not_optimize(gr::sum(img, {0, 2, 3})); });
    rep.add({"sum(x, {0,2,3}) (bias grad)", "[4,64,128,256]", thr, t, 0, gbs(4.0 * img.numel(), t), 0, ""});
    t = bench::time_it([&] { bench::do_not_optimize(gr::mean(img, {2, 3}, true)); });
    rep.add({"mean(x, {2,3}, keepdim)", "[4,64,128,256]", thr, t, 0, gbs(4.0 * img.numel(), t), 0, ""});
    t = bench::time_it([&] { bench::do_not_optimize(gr::amax(img, 1, true)); });
    rep.add({"amax(x, 1, keepdim)", "[4,64,128,256]", thr, t, 0, gbs(4.0 * img.numel(), t), 0, ""});

    // Shape ops: bytes read + written.
    t = bench::time_it([&] { bench::do_not_optimize(gr::cat({img, img2}, 1)); });
    rep.add({"cat dim 1", "2x[4,64,128,256]", thr, t, 0, gbs(4.0 * 4 * img.numel(), t), 0, ""});
    t = bench::time_it([&] { bench::do_not_optimize(gr::permute(img, {0, 2, 3, 1}).contiguous()); });
    rep.add({"permute(0,2,3,1).contiguous()", "[4,64,128,256]", thr, t, 0, gbs(4.0 * 2 * img.numel(), t), 0, ""});
    t = bench::time_it([&] { bench::do_not_optimize(gr::expand(gr::narrow(img, 1, 0, 1), {4, 64, 128, 256}).contiguous()); });
    rep.add({"expand(C 1->64).contiguous()", "[4,1,128,256]", thr, t, 0, gbs(4.0 * (1 + 1.0 / 64) * img.numel(), t), 0, ""});
    // Backward of cat + sum (the autograd path of a concatenation).
    t = bench::time_it([&] {
      TF a = img.detach(), b = img2.detach();
      a.requires_grad_(true);
      b.requires_grad_(true);
      TF c = gr::cat({a, b}, 1);
      c.backward(TF::ones(c.shape()));
      bench::do_not_optimize(a.grad());
    });
    rep.add({"cat dim 1 forward+backward", "2x[4,64,128,256]", thr, t, 0, 0, 0, ""});
  }
  gr::set_num_threads(max_threads);
  if (argc > 1) rep.write_json(argv[1]);
  return 0;
}
