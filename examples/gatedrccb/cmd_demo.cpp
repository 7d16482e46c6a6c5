// `gatedrccb demo`: the Quick-start main job until the network exists. Simulates a small day and a small night
// frame (this project's dataset layout, under OUT/dataset), writes the pictures (contact sheet, gated slices as
// RGB, colourised depth, error maps) and a metrics table of a simple baseline — depth from the gated slices'
// intensity ratios (imaging/ratio_depth.hpp) — against the ground truth, with the paper's metrics and ranges
// from eval/metrics.hpp (ground truth > 0 and in range, predictions clipped to [0.1, 250] m).
#include <chrono>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include <gatedrccb/data/own_layout_writer.hpp>
#include <gatedrccb/eval/metrics.hpp>
#include <gatedrccb/imaging/ratio_depth.hpp>
#include <gatedrccb/imaging/simulator.hpp>
#include <gatedrccb/viz/colorize.hpp>
#include <gatedrccb/viz/contact_sheet.hpp>
#include <gatedrccb/viz/save_rgb.hpp>

#include "commands.hpp"

namespace {

struct DemoOptions {
  std::string out = "gatedrccb-demo";
  double scale = 0.2;
  uint64_t seed = 7;
  int threads = 0;
};

int run_demo(const DemoOptions& o) {
  using namespace gatedrccb;
  using namespace gatedrccb::imaging;
  using namespace gatedrccb::viz;
  if (o.threads > 0) set_num_threads(o.threads);
  const auto t0 = std::chrono::steady_clock::now();
  const std::string ds = o.out + "/dataset", pics = o.out + "/pictures";
  data::prepare_root(ds, false);
  data::detail::make_dirs(pics);
  data::detail::make_dirs(o.out + "/baseline_pred");
  SimConfig cfg;
  cfg.scale = o.scale;
  io::save_calibration(ds + "/calib.json", data::rig_calibration(Rig::make(o.scale), cfg));
  struct Row {
    std::string cond, gt;
    eval::Metrics m;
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
    // Baseline: ratio depth from the left slices and the passive captures.
    const auto& ex = night ? cfg.gated.exposure_night_us : cfg.gated.exposure_day_us;
    const Tensor<float> pred = ratio_depth(f.gated_left, f.passive_left, ex, cfg.gated);
    data::detail::save_npy_f32(o.out + "/baseline_pred/" + id + ".npy", pred);  // `gatedrccb eval --pred` reads these
    save_rgb(pics + "/contact_sheet_" + tag + ".png", contact_sheet(f));
    save_rgb(pics + "/gated_slices_rgb_" + tag + ".png", slices_rgb(f.gated_left));
    save_rgb(pics + "/depth_gt_" + tag + ".png", colorize_depth(f.depth_left));
    save_rgb(pics + "/depth_baseline_" + tag + ".png", colorize_depth(pred));
    save_rgb(pics + "/error_baseline_vs_accumulated_" + tag + ".png", error_map(pred, f.lidar_dense, 20.0));
    save_rgb(pics + "/error_baseline_vs_exact_" + tag + ".png", error_map(pred, f.depth_left, 20.0));
    const struct {
      const char* name;
      const Tensor<float>* gt;
      eval::EvalRange range;
    } evals[] = {{"sparse LiDAR 0-160 m", &f.lidar_sparse, eval::range_sparse_0_160()},
                 {"accumulated LiDAR 0-220 m", &f.lidar_dense, eval::range_accumulated_0_220()},
                 {"accumulated LiDAR 100-220 m", &f.lidar_dense, eval::range_accumulated_100_220()}};
    for (const auto& e : evals) {
      const eval::Metrics m = eval::depth_metrics(pred, *e.gt, e.range);
      rows.push_back({tag, e.name, m});
      js.push_back({{"daytime", tag}, {"ground_truth", e.name}, {"points", m.points}, {"rmse_m", m.rmse},
                    {"mae_m", m.mae}, {"ard", m.ard}, {"delta1_pct", m.delta1}, {"delta2_pct", m.delta2},
                    {"delta3_pct", m.delta3}});
    }
  }
  data::write_splits(ds, frames);
  std::string md = "# gatedrccb demo: gated intensity-ratio baseline vs. simulated ground truth\n\n";
  md += "Scale " + std::to_string(o.scale) + ", seed " + std::to_string(o.seed) +
        "; one frame per condition; predictions clipped to [0.1, 250] m.\n\n";
  md += "| daytime | ground truth | points | RMSE [m] | MAE [m] | ARD | δ1 [%] | δ2 [%] | δ3 [%] |\n"
        "|---|---|---:|---:|---:|---:|---:|---:|---:|\n";
  char buf[256];
  for (const Row& r : rows) {
    std::snprintf(buf, sizeof(buf), "| %s | %s | %lld | %.2f | %.2f | %.3f | %.1f | %.1f | %.1f |\n", r.cond.c_str(),
                  r.gt.c_str(), static_cast<long long>(r.m.points), r.m.rmse, r.m.mae, r.m.ard, r.m.delta1,
                  r.m.delta2, r.m.delta3);
    md += buf;
  }
  io::write_file_atomic(o.out + "/metrics.md", md, "demo");
  io::save_json(o.out + "/metrics.json", js, "demo");
  std::printf("%s", md.c_str());
  std::printf("\nwrote %s/{dataset,pictures,baseline_pred,metrics.md,metrics.json} in %.1f s\n", o.out.c_str(),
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
