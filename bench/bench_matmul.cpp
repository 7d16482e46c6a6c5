// GEMM throughput: our deterministic tiled detail::gemm (and the matmul op on top of it) against calling Eigen
// directly on the same buffers, in the same run, interleaved (A B A B ...), on 1 and 2 threads.
//
// The library builds with EIGEN_DONT_PARALLELIZE (Eigen's blocking would depend on the thread count). This one TU
// turns Eigen's threading back on so that "Eigen direct, 2 threads" is Eigen's own parallel GEMM: the fair peer.
// Our path sets Eigen::setNbThreads(1), so inside our tiles Eigen runs exactly its serial code, as in the library.
//
//   bench_matmul [out.json] [--explore] [--kernel-ab] [--only NAME]
//   --kernel-ab: only the 1-thread CPU-time A/B of the AVX-512 tile kernel against Eigen in the same tiles
//   --explore also times several tilings per shape (how the tiling rule was chosen); --only runs matching cases
#undef EIGEN_DONT_PARALLELIZE
// GCC 12's false -Wmaybe-uninitialized inside its AVX-512 intrinsics once Eigen's kernels are inlined (see gemm.hpp).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
#include <Eigen/Core>

#include <malloc.h>
#include <time.h>

#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/gemm.hpp>
#include <gatedrccb/ops/matmul.hpp>

#include "bench_util.hpp"

namespace gr = gatedrccb;

namespace {

struct Case {
  const char* name;
  bool ta, tb;
  int64_t m, n, k;
};

using Mat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using MapC = Eigen::Map<const Mat, Eigen::Unaligned, Eigen::OuterStride<>>;
using MapM = Eigen::Map<Mat, Eigen::Unaligned, Eigen::OuterStride<>>;

// Eigen called directly: C = op(A) op(B), the same row-major buffers as ours.
void eigen_direct(const Case& c, const float* a, const float* b, float* out) {
  const int64_t lda = c.ta ? c.m : c.k, ldb = c.tb ? c.k : c.n;
  MapC A(a, c.ta ? c.k : c.m, c.ta ? c.m : c.k, Eigen::OuterStride<>(lda));
  MapC B(b, c.tb ? c.n : c.k, c.tb ? c.k : c.n, Eigen::OuterStride<>(ldb));
  MapM C(out, c.m, c.n, Eigen::OuterStride<>(c.n));
  if (c.ta && c.tb)
    C.noalias() = A.transpose() * B.transpose();
  else if (c.ta)
    C.noalias() = A.transpose() * B;
  else if (c.tb)
    C.noalias() = A * B.transpose();
  else
    C.noalias() = A * B;
}

void ours(const Case& c, const gr::detail::GemmTiling* t, const float* a, const float* b, float* out) {
  const int64_t lda = c.ta ? c.m : c.k, ldb = c.tb ? c.k : c.n;
  if (t)
    gr::detail::gemm_tiled(*t, c.ta, c.tb, c.m, c.n, c.k, 1.0f, a, lda, b, ldb, 0.0f, out, c.n);
  else
    gr::detail::gemm(c.ta, c.tb, c.m, c.n, c.k, 1.0f, a, lda, b, ldb, 0.0f, out, c.n);
}

// Times f and g alternately (so drifting load on the shared machine hits both alike): medians of each.
std::pair<bench::Timing, bench::Timing> time_pair(const std::function<void()>& f, const std::function<void()>& g,
                                                  double budget_s) {
  using clk = std::chrono::steady_clock;
  f();
  g();
  std::vector<double> tf, tg;
  const auto start = clk::now();
  while (tf.size() < 41) {
    auto t0 = clk::now();
    f();
    auto t1 = clk::now();
    g();
    auto t2 = clk::now();
    tf.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
    tg.push_back(std::chrono::duration<double, std::milli>(t2 - t1).count());
    if (tf.size() >= 5 && std::chrono::duration<double>(clk::now() - start).count() > budget_s) break;
  }
  auto med = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return bench::Timing{v[v.size() / 2], v.front(), int(v.size())};
  };
  return {med(tf), med(tg)};
}

// Thread CPU time of f and g alternately: on a machine shared with other jobs, time spent descheduled does not
// count, so 1-thread A/B ratios stay steady where wall-clock medians swing by 2x.
std::pair<bench::Timing, bench::Timing> cpu_time_pair(const std::function<void()>& f, const std::function<void()>& g,
                                                      int reps) {
  auto now = [] {
    timespec t;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
    return t.tv_sec * 1e3 + t.tv_nsec * 1e-6;
  };
  f();
  g();
  std::vector<double> tf, tg;
  for (int r = 0; r < reps; ++r) {
    const double t0 = now();
    f();
    const double t1 = now();
    g();
    const double t2 = now();
    tf.push_back(t1 - t0);
    tg.push_back(t2 - t1);
  }
  auto med = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return bench::Timing{v[v.size() / 2], v.front(), int(v.size())};
  };
  return {med(tf), med(tg)};
}

std::string shape_of(const Case& c) {
  char buf[96];
  std::snprintf(buf, sizeof buf, "%s%lldx%lld * %s%lldx%lld", c.ta ? "T" : "", (long long)c.m, (long long)c.k,
                c.tb ? "T" : "", (long long)c.k, (long long)c.n);
  return buf;
}

}  // namespace

int main(int argc, char** argv) {
  // Eigen allocates its packing workspace on every product. With glibc's default (dynamic) mmap/trim thresholds
  // that memory often goes back to the OS between calls, and on this project's VMs each fresh 4 KiB page costs
  // ~50 us: Eigen direct on 256×256·256×256 took 1.1 ms instead of 0.24 ms. Keeping freed memory in the heap
  // takes the allocator out of the comparison (both sides allocate alike); bench/README.md has the figures.
  mallopt(M_MMAP_THRESHOLD, 128 << 20);
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  std::string json = "bench_matmul.json";
  bool explore = false, kernel_ab = false;
  std::string only;  // --only SUBSTRING: just the cases whose name contains it
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--explore") == 0)
      explore = true;
    else if (std::strcmp(argv[i], "--kernel-ab") == 0)
      kernel_ab = true;
    else if (std::strcmp(argv[i], "--only") == 0 && i + 1 < argc)
      only = argv[++i];
    else
      json = argv[i];
  }
  const std::vector<Case> cases = {
      {"square 256", false, false, 256, 256, 256},
      {"square 512", false, false, 512, 512, 512},
      {"square 1024", false, false, 1024, 1024, 1024},
      {"square 2048", false, false, 2048, 2048, 2048},
      // conv 3x3 128->128 at 64x128 as im2col: W (Cout x Cin*9) * cols (Cin*9 x H*W)
      {"conv3x3 fwd W*cols", false, false, 128, 8192, 1152},
      // its weight gradient dY (Cout x HW) * cols^T and input gradient W^T * dY
      {"conv3x3 dW dY*cols^T", false, true, 128, 1152, 8192},
      {"conv3x3 dcols W^T*dY", true, false, 1152, 8192, 128},
      // 1/16 scale, 256 channels at 32x64
      {"conv3x3 256ch 32x64", false, false, 256, 2048, 2304},
      // the stem 7x7 3->64 stride 2 at 256x512: 64 x 147 x (128*256)
      {"stem 7x7 W*cols", false, false, 64, 32768, 147},
      // linear layers of the attention at 1/16: tokens x 256 -> 256, x * W^T
      {"linear 2048x256->256", false, true, 2048, 256, 256},
      {"1x1 conv 64->64 64x128", false, false, 64, 8192, 64},
      {"small 64^3", false, false, 64, 64, 64},
  };
  bench::Report rep("matmul (float): ours vs Eigen direct on the same buffers");
  rep.header();
  const int max_threads = gr::has_openmp() ? 2 : 1;
  for (const Case& c : cases) {
    if (!only.empty() && std::string(c.name).find(only) == std::string::npos) continue;
    gr::Generator gen(1);
    std::vector<float> a(size_t(c.m * c.k)), b(size_t(c.k * c.n)), c1(size_t(c.m * c.n)), c2(size_t(c.m * c.n));
    gen.fill_uniform<float>(a.data(), int64_t(a.size()), -1, 1);
    gen.fill_uniform<float>(b.data(), int64_t(b.size()), -1, 1);
    const double flop = 2.0 * double(c.m) * double(c.n) * double(c.k);
    const double budget = flop > 1e10 ? 3.0 : 1.5;
    if (kernel_ab) {
      // 1 thread, thread CPU time: the AVX-512 tile kernel against Eigen in the same tiles.
      gr::set_num_threads(1);
      Eigen::setNbThreads(1);
      auto own = [&] {
        gr::detail::own_sgemm_enabled() = true;
        ours(c, nullptr, a.data(), b.data(), c2.data());
      };
      auto eig_tiles = [&] {
        gr::detail::own_sgemm_enabled() = false;
        ours(c, nullptr, a.data(), b.data(), c2.data());
        gr::detail::own_sgemm_enabled() = true;
      };
      const int reps = int(std::clamp(2e10 / flop, 5.0, 200.0));
      auto [tk, te] = cpu_time_pair(own, eig_tiles, reps);
      rep.add({std::string("cpu A/B: tiles on Eigen ") + c.name, shape_of(c), 1, te, flop / te.median_ms * 1e-6, 0,
               0, ""});
      rep.add({std::string("cpu A/B: AVX-512 kernel ") + c.name, shape_of(c), 1, tk, flop / tk.median_ms * 1e-6, 0,
               te.median_ms / tk.median_ms, "tiles on Eigen (cpu time)"});
      continue;
    }
    for (int thr = 1; thr <= max_threads; ++thr) {
      gr::set_num_threads(thr);
      auto eig = [&] {
        Eigen::setNbThreads(thr);
        eigen_direct(c, a.data(), b.data(), c1.data());
      };
      auto our = [&] {
        Eigen::setNbThreads(1);
        ours(c, nullptr, a.data(), b.data(), c2.data());
      };
      auto [te, to] = time_pair(eig, our, budget);
      bench::Row re{"eigen direct", shape_of(c), thr, te, flop / te.median_ms * 1e-6, 0, 0, ""};
      bench::Row ro{std::string("ours ") + c.name, shape_of(c), thr, to, flop / to.median_ms * 1e-6, 0,
                    te.median_ms / to.median_ms, "eigen direct"};
      rep.add(re);
      rep.add(ro);
      if (GATEDRCCB_HAS_AVX512_SGEMM && gr::detail::own_sgemm_enabled()) {
        // The same tiles with Eigen inside instead of the AVX-512 kernel.
        auto our_eigen = [&] {
          Eigen::setNbThreads(1);
          gr::detail::own_sgemm_enabled() = false;
          ours(c, nullptr, a.data(), b.data(), c2.data());
          gr::detail::own_sgemm_enabled() = true;
        };
        auto [te4, tq] = time_pair(our, our_eigen, budget);
        rep.add({std::string("  tiles on Eigen ") + c.name, shape_of(c), thr, tq, flop / tq.median_ms * 1e-6, 0,
                 te4.median_ms / tq.median_ms, "ours (AVX-512 kernel)"});
      }
      // The public op on tensors over the same data (a fresh output each call; transposes as strided views).
      {
        using TF = gr::Tensor<float>;
        TF ta = TF::from_vector({c.ta ? c.k : c.m, c.ta ? c.m : c.k}, a);
        TF tb = TF::from_vector({c.tb ? c.n : c.k, c.tb ? c.k : c.n}, b);
        if (c.ta) ta = TF::make_view(ta, {c.m, c.k}, {1, c.m}, 0);
        if (c.tb) tb = TF::make_view(tb, {c.k, c.n}, {1, c.k}, 0);
        auto op = [&] {
          Eigen::setNbThreads(1);
          TF r = gr::matmul(ta, tb);
          bench::do_not_optimize(r);
        };
        auto [te3, tm] = time_pair(eig, op, budget);
        rep.add({std::string("matmul op ") + c.name, shape_of(c), thr, tm, flop / tm.median_ms * 1e-6, 0,
                 te3.median_ms / tm.median_ms, "eigen direct"});
      }
      if (explore) {
        using T = gr::detail::GemmTiling;
        auto rows = [&](int64_t p) {
          T t;
          t.tn = c.n;
          t.tm = gr::detail::round_up((c.m + p - 1) / p, 8);
          t.row_tiles = (c.m + t.tm - 1) / t.tm;
          return t;
        };
        auto cols = [&](int64_t p) {
          T t;
          t.tm = c.m;
          t.tn = gr::detail::round_up((c.n + p - 1) / p, 16);
          t.col_tiles = (c.n + t.tn - 1) / t.tn;
          return t;
        };
        auto grid = [&](int64_t pr, int64_t pc) {
          T t = rows(pr);
          T u = cols(pc);
          t.tn = u.tn;
          t.col_tiles = u.col_tiles;
          return t;
        };
        const std::pair<const char*, T> tilings[] = {{"one tile", rows(1)}, {"rows/2", rows(2)}, {"rows/4", rows(4)},
                                                     {"rows/8", rows(8)}, {"cols/2", cols(2)}, {"cols/4", cols(4)},
                                                     {"cols/8", cols(8)}, {"2x2", grid(2, 2)}};
        for (auto& [tn, t] : tilings) {
          auto ot = [&, t = t] {
            Eigen::setNbThreads(1);
            ours(c, &t, a.data(), b.data(), c2.data());
          };
          auto [te2, tt] = time_pair(eig, ot, budget);
          // Exploring on a busy machine: the ratio of the minima (the uncontended speed) is the steadier guide.
          rep.add({std::string("  tiling ") + tn, shape_of(c), thr, tt, flop / tt.min_ms * 1e-6, 0,
                   te2.min_ms / tt.min_ms, "eigen direct (min)"});
        }
      }
    }
  }
  rep.write_json(json);
  std::printf("JSON written to %s\n", json.c_str());
  return 0;
}
