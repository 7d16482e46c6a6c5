// Per-node autograd overhead in µs: a long chain of tiny ops (4-element tensors, so the arithmetic is negligible)
// run without recording (no input requires grad), with recording, and its backward. The recording cost per node
// is (recorded forward − plain forward) / nodes; the backward cost per node is backward time / nodes. Then one
// linear and one conv2d forward+backward of network size, where the engine's bookkeeping (recording, version
// checks of the saved tensors, the backward pass's scheduling) should vanish next to the kernels.
//
//   bench_autograd [out.json]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <string>

#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/activation.hpp>
#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/ops/conv2d.hpp>
#include <gatedrccb/ops/matmul.hpp>
#include <gatedrccb/ops/reduce.hpp>

#include "bench_util.hpp"

namespace gr = gatedrccb;
using TF = gr::Tensor<float>;

namespace {

constexpr int kSteps = 2000;  // each step records 3 nodes

// y <- relu(y * w + 0.5) repeated; the leaves' requires_grad decides whether a graph is recorded.
TF chain(const TF& x, const TF& w) {
  TF y = x;
  for (int i = 0; i < kSteps; ++i) y = gr::relu(y * w + 0.5f);
  return gr::sum(y);
}

}  // namespace

int main(int argc, char** argv) {
  const std::string json = argc > 1 ? argv[1] : "bench_autograd.json";
  const int threads = gr::get_num_threads();
  gr::set_num_threads(1);  // tiny tensors: parallel_for makes one block anyway
  const int64_t nodes = 3 * kSteps + 1;
  const std::string shape = "[4] x " + std::to_string(nodes) + " nodes";
  bench::Report rep("autograd per-node overhead (chain of tiny ops)");
  rep.header();
  TF x = TF::full({4}, 0.25f), w = TF::full({4}, 0.999f);

  bench::Timing plain = bench::time_it([&] {
    TF s = chain(x, w);
    bench::do_not_optimize(s);
  });
  TF xg = x.clone(), wg = w.clone();
  xg.requires_grad_(true);
  wg.requires_grad_(true);
  bench::Timing recorded = bench::time_it([&] {
    TF s = chain(xg, wg);
    bench::do_not_optimize(s);
  });  // the graph is dropped unused at the end of each run (its destruction is included)
  // Backward alone: build the graph outside the timed region each time.
  std::vector<double> back_ms;
  for (int r = 0; r < 15; ++r) {
    TF s = chain(xg, wg);
    const auto t0 = std::chrono::steady_clock::now();
    s.backward();
    back_ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
  }
  std::sort(back_ms.begin(), back_ms.end());
  bench::Timing back{back_ms[back_ms.size() / 2], back_ms.front(), int(back_ms.size())};

  rep.add({"forward, no recording", shape, 1, plain, 0, 0, 0, ""});
  rep.add({"forward, recording", shape, 1, recorded, 0, 0, plain.median_ms / recorded.median_ms, "no recording"});
  rep.add({"backward", shape, 1, back, 0, 0, 0, ""});
  const double us_op = plain.median_ms * 1e3 / double(nodes);
  const double us_rec = (recorded.median_ms - plain.median_ms) * 1e3 / double(nodes);
  const double us_back = back.median_ms * 1e3 / double(nodes);
  std::printf("per node: op without recording %.3f us, recording adds %.3f us, backward %.3f us\n", us_op, us_rec,
              us_back);
  // The per-node figures as rows of their own: their time fields hold the time of ONE node.
  auto per_node = [&](const char* name, double us) {
    bench::Timing t{us * 1e-3, us * 1e-3, plain.reps};
    rep.add({name, "per node", 1, t, 0, 0, 0, ""});
  };
  per_node("per node: op, no recording", us_op);
  per_node("per node: recording overhead", us_rec);
  per_node("per node: backward", us_back);

  // Network-size ops, forward + backward with every input requiring grad, on the default thread count.
  gr::set_num_threads(threads);
  gr::Generator gen(7);
  auto leaf = [&](const gr::Shape& s) { return TF::randn(s, gen).requires_grad_(); };
  auto fwd_bwd = [&](const char* name, const std::string& sh, const std::function<TF()>& f) {
    bench::Timing t = bench::time_it([&] {
      TF loss = f();
      loss.backward();
      bench::do_not_optimize(loss);
    });
    rep.add({name, sh, threads, t, 0, 0, 0, ""});
  };
  TF lx = leaf({1024, 256}), lw = leaf({256, 256}), lb = leaf({256});
  fwd_bwd("linear forward+backward", "[1024,256] x [256,256]", [&] { return gr::sum(gr::linear(lx, lw, lb)); });
  TF cx = leaf({1, 32, 64, 128}), cw = leaf({32, 32, 3, 3}), cb = leaf({32});
  fwd_bwd("conv2d 3x3 forward+backward", "[1,32,64,128] * [32,32,3,3]",
          [&] { return gr::sum(gr::conv2d(cx, cw, cb, 1, 1)); });
  rep.write_json(json);
  std::printf("JSON written to %s\n", json.c_str());
  return 0;
}
