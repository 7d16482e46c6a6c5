// `gatedrccb demo`: the Quick-start main job until the network exists. Simulates a small day and a small night
// frame (this project's dataset layout, under OUT/dataset), writes the pictures (contact sheet, gated slices as
// RGB, colourised depth, error maps) and a metrics table of a simple baseline — depth from the gated slices'
// intensity ratios (imaging/ratio_depth.hpp) — against the ground truth. The metrics (RMSE, MAE, ARD, δ1 as
// IMAGING.md defines them: ground truth > 0 and in range, predictions clipped to [0.1, 250] m, per frame) are
// computed in this file, because eval/ had not landed when it was written.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include <gatedrccb/data/own_layout.hpp>
#include <gatedrccb/imaging/ratio_depth.hpp>
#include <gatedrccb/imaging/simulator.hpp>
#include <gatedrccb/imaging/visualize.hpp>

#include "commands.hpp"

namespace {

struct DemoOptions {
  std::string out = "gatedrccb-demo";
  double scale = 0.2;
  uint64_t seed = 7;
  int threads = 0;
};

struct Metrics {
  double rmse = NAN, mae = NAN, ard = NAN, d1 = NAN;
  int64_t n = 0;
};

Metrics depth_metrics(const gatedrccb::Tensor<float>& pred, const gatedrccb::Tensor<float>& gt, double lo, double hi) {
  Metrics m;
  const auto p = pred.to_vector(), g = gt.to_vector();
  double se = 0, ae = 0, re = 0, d1 = 0;
  for (size_t i = 0; i < g.size(); ++i) {
    if (!(g[i] > 0) || g[i] < lo || g[i] > hi) continue;
    const double pv = std::min(250.0, std::max(0.1, double(p[i]))), gv = g[i];
    se += (pv - gv) * (pv - gv), ae += std::abs(pv - gv), re += std::abs(pv - gv) / gv;
    d1 += std::max(pv / gv, gv / pv) < 1.25 ? 1.0 : 0.0;
    ++m.n;
  }
  if (m.n) m.rmse = std::sqrt(se / m.n), m.mae = ae / m.n, m.ard = re / m.n, m.d1 = 100.0 * d1 / m.n;
  return m;
}

int run_demo(const DemoOptions& o) {
  using namespace gatedrccb;
  using namespace gatedrccb::imaging;
  if (o.threads > 0) set_num_threads(o.threads);
  const auto t0 = std::chrono::steady_clock::now();
  const std::string ds = o.out + "/dataset", pics = o.out + "/pictures";
  data::prepare_root(ds, false);
  data::detail::make_dirs(pics);
  SimConfig cfg;
  cfg.scale = o.scale;
  io::save_calibration(ds + "/calib.json", data::rig_calibration(Rig::make(o.scale), cfg));
  struct Row {
    std::string cond, gt;
    Metrics m;
  };
  std::vector<Row> rows;
  nlohmann::json js = nlohmann::json::array();
  std::vector<std::pair<uint64_t, bool>> frames;
  for (int i = 0; i < 2; ++i) {
    const bool night = i == 1;
    cfg.night = night;
    std::fprintf(stderr, "demo: simulating the %s frame (scale %.2f) ...\n", night ? "night" : "day", o.scale);
    const FrameData f = simulate_frame(o.seed, uint64_t(i), cfg);
    const std::string id = data::frame_id(uint64_t(i)), tag = night ? "night" : "day";
    data::write_frame(ds, id, f);
    frames.emplace_back(uint64_t(i), night);
    // Baseline: ratio depth from the left slices and the long passive capture.
    const int64_t h = f.passive_left.size(1), w = f.passive_left.size(2);
    std::vector<float> pl(f.passive_left.data() + h * w, f.passive_left.data() + 2 * h * w);
    const auto& ex = night ? cfg.gated.exposure_night_us : cfg.gated.exposure_day_us;
    const Tensor<float> pred = ratio_depth(f.gated_left, Tensor<float>::from_vector({1, h, w}, pl), ex[1], cfg.gated);
    data::detail::save_npy_f32(o.out + "/baseline_ratio_depth_" + tag + ".npy", pred);
    save_rgb(pics + "/contact_sheet_" + tag + ".png", contact_sheet(f));
    save_rgb(pics + "/gated_slices_rgb_" + tag + ".png", slices_rgb(f.gated_left));
    save_rgb(pics + "/depth_gt_" + tag + ".png", colorize_depth(f.depth_left));
    save_rgb(pics + "/depth_baseline_" + tag + ".png", colorize_depth(pred));
    save_rgb(pics + "/error_baseline_vs_accumulated_" + tag + ".png", error_map(pred, f.lidar_dense, 20.0));
    save_rgb(pics + "/error_baseline_vs_exact_" + tag + ".png", error_map(pred, f.depth_left, 20.0));
    const struct {
      const char* name;
      const Tensor<float>* gt;
      double lo, hi;
    } evals[] = {{"sparse LiDAR 0-160 m", &f.lidar_sparse, 0, 160},
                 {"accumulated LiDAR 0-220 m", &f.lidar_dense, 0, 220},
                 {"accumulated LiDAR 100-220 m", &f.lidar_dense, 100, 220}};
    for (const auto& e : evals) {
      const Metrics m = depth_metrics(pred, *e.gt, e.lo, e.hi);
      rows.push_back({tag, e.name, m});
      js.push_back({{"daytime", tag}, {"ground_truth", e.name}, {"points", m.n}, {"rmse_m", m.rmse},
                    {"mae_m", m.mae}, {"ard", m.ard}, {"delta1_pct", m.d1}});
    }
  }
  data::write_splits(ds, frames);
  std::string md = "# gatedrccb demo: gated intensity-ratio baseline vs. simulated ground truth\n\n";
  md += "Scale " + std::to_string(o.scale) + ", seed " + std::to_string(o.seed) +
        "; one frame per condition; predictions clipped to [0.1, 250] m.\n\n";
  md += "| daytime | ground truth | points | RMSE [m] | MAE [m] | ARD | δ1 [%] |\n|---|---|---:|---:|---:|---:|---:|\n";
  char buf[256];
  for (const Row& r : rows) {
    std::snprintf(buf, sizeof(buf), "| %s | %s | %lld | %.2f | %.2f | %.3f | %.1f |\n", r.cond.c_str(), r.gt.c_str(),
                  static_cast<long long>(r.m.n), r.m.rmse, r.m.mae, r.m.ard, r.m.d1);
    md += buf;
  }
  io::write_file_atomic(o.out + "/metrics.md", md, "demo");
  io::save_json(o.out + "/metrics.json", js, "demo");
  std::printf("%s", md.c_str());
  std::printf("\nwrote %s/{dataset,pictures,metrics.md,metrics.json} in %.1f s\n", o.out.c_str(),
              std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  return 0;
}

gatedrccb_cli::Registrar reg({"demo", "Simulate a small day and night frame, write pictures and a baseline metrics table",
                              [](CLI::App& sub) -> std::function<int()> {
                                auto o = std::make_shared<DemoOptions>();
                                sub.add_option("--out", o->out, "output folder")->capture_default_str();
                                sub.add_option("--scale", o->scale, "resolution scale in (0, 1]")->capture_default_str();
                                sub.add_option("--seed", o->seed, "random seed")->capture_default_str();
                                sub.add_option("--threads", o->threads, "threads (0: the library default)")
                                    ->capture_default_str();
                                return [o]() { return run_demo(*o); };
                              }});

}  // namespace
