// `gatedrccb eval --dataset DIR --pred DIR [--split NAME] [--out FILE.json]`: the paper's depth metrics
// (eval/metrics.hpp: RMSE, MAE, ARD, δ1–3 on sparse LiDAR 0–160 m and accumulated LiDAR 0–160/0–220/100–220 m,
// per frame then the mean over frames, day and night apart; --g2d adds the Gated2Depth-compatible protocol) of
// one depth file per frame id in --pred (<id>.npy float32 metres or <id>.png 16-bit metres × 256), against the
// ground truth of a dataset in this project's layout (data/own_layout.hpp), the Gated2Depth layout or the Gated
// Stereo layout (data/gated2depth.hpp, data/gated_stereo.hpp; --layout, default: detected). Prints the Markdown
// tables shaped like the paper's Tables 1 and 2, writes them to --markdown, and the JSON report to --out.
// Disparity mode (eval_disparity.hpp): when --dataset is plain stereo data (a .txt list or a folder with left/ and
// right/, data/plain_stereo.hpp; or --layout plain), --pred holds one disparity per id (<id>.npy, .pfm or KITTI
// .png × 256) and the command reports EPE, bad-1/2/3 and D1-all (eval/disparity_metrics.hpp) instead.
#include <sys/stat.h>

#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include <gatedrccb/data/gated2depth.hpp>
#include <gatedrccb/data/gated_stereo.hpp>
#include <gatedrccb/data/own_layout.hpp>
#include <gatedrccb/eval/depth_files.hpp>
#include <gatedrccb/eval/report_json.hpp>

#include "commands.hpp"
#include "eval_disparity.hpp"

namespace {

namespace gr = gatedrccb;
namespace ev = gatedrccb::eval;

struct EvalOptions {
  std::string dataset, pred, split = "test", out, markdown, layout = "auto";
  std::string method = "prediction", modality = "", train = "";
  bool g2d = false, no_frames = false;
};

// The split files a name stands for: <name>.txt itself, else <name>_day.txt and <name>_night.txt.
std::vector<std::string> split_names(const std::string& splits_dir, const std::string& name) {
  if (gr::io::file_exists(splits_dir + "/" + name + ".txt")) return {name};
  std::vector<std::string> out;
  for (const char* t : {"_day", "_night"})
    if (gr::io::file_exists(splits_dir + "/" + name + t + ".txt")) out.push_back(name + t);
  if (out.empty())
    gr::fail("eval", splits_dir, ": no split '", name, "' (", name, ".txt or ", name, "_{day,night}.txt)");
  return out;
}

// Own layout: the sparse and accumulated LiDAR .npy maps of each frame of the split.
std::vector<ev::EvalItem> own_items(const std::string& root, const std::string& split) {
  std::vector<ev::EvalItem> items;
  for (const auto& name : split_names(root + "/splits", split))
    for (const auto& e : gr::data::read_split(root, name))
      items.push_back({e.id, e.night, ev::find_depth_file(root + "/" + gr::data::OwnLayout::sparse_dir, e.id),
                       ev::find_depth_file(root + "/" + gr::data::OwnLayout::dense_dir, e.id)});
  return items;
}

// Gated2Depth: ids of splits/{real,syn}_*.txt, LiDAR (real) or dense simulated depth (syn) as the sparse ground
// truth; there is no accumulated LiDAR.
std::vector<ev::EvalItem> gated2depth_items(const std::string& root, const std::string& split) {
  gr::data::Gated2DepthLayout l{root, split.rfind("syn", 0) != 0};
  std::vector<ev::EvalItem> items;
  for (const auto& name : split_names(root + "/splits", split))
    for (const auto& e : gr::data::read_gated2depth_split(l, name)) items.push_back({e.id, e.night, l.lidar_path(e.id), ""});
  return items;
}

// Gated Stereo: "<rec>,<idx>" entries; predictions are named <rec>_<idx>; VLS-128 LiDAR as the sparse ground truth.
std::vector<ev::EvalItem> gated_stereo_items(const std::string& root, const std::string& split) {
  gr::data::GatedStereoLayout l{root};
  std::vector<ev::EvalItem> items;
  for (const auto& name : split_names(root + "/splits", split))
    for (const auto& e : gr::data::read_gated_stereo_split(l, name))
      items.push_back({e.id(), e.night, gr::data::gated_stereo_lidar_path(l, e), ""});
  return items;
}

std::string detect_layout(const std::string& root) {
  struct stat st;
  auto is_dir = [&](const std::string& p) { return ::stat(p.c_str(), &st) == 0 && S_ISDIR(st.st_mode); };
  if (gr::io::file_exists(root + "/splits/all.txt") || gr::io::file_exists(root + "/calib.json")) return "own";
  if (is_dir(root + "/data/real") || is_dir(root + "/data/sim")) return "gated2depth";
  return "gatedstereo";
}

int run_eval(const EvalOptions& o) {
  if (o.layout == "plain" || (o.layout == "auto" && gr::data::is_plain_stereo(o.dataset)))
    return gatedrccb_cli::run_disparity_eval({o.dataset, o.pred, o.out, o.markdown, o.method, o.no_frames});
  std::string layout = o.layout == "auto" ? detect_layout(o.dataset) : o.layout;
  std::vector<ev::EvalItem> items;
  if (layout == "own")
    items = own_items(o.dataset, o.split);
  else if (layout == "gated2depth")
    items = gated2depth_items(o.dataset, o.split);
  else if (layout == "gatedstereo")
    items = gated_stereo_items(o.dataset, o.split);
  else
    gr::fail("eval", "unknown --layout '", layout, "' (own, gated2depth, gatedstereo, plain)");
  if (items.empty()) gr::fail("eval", "split '", o.split, "' of ", o.dataset, " lists no frames");

  ev::Report rep(ev::paper_specs(o.g2d));
  rep.method = o.method;
  rep.modality = o.modality;
  rep.train = o.train;
  for (size_t k = 0; k < items.size(); ++k) {
    const ev::EvalItem& it = items[k];
    const std::string pred_path = ev::find_depth_file(o.pred, it.id);
    const gr::Tensor<float> pred = ev::load_depth_map(pred_path);
    const gr::Tensor<float> sparse = ev::load_depth_map(it.sparse_path);
    const gr::Tensor<float> dense = it.dense_path.empty() ? gr::Tensor<float>() : ev::load_depth_map(it.dense_path);
    ev::FrameResult fr{it.id, it.night, {}};
    for (const auto& s : rep.specs) {
      const gr::Tensor<float>& gt = s.gt == ev::GroundTruth::Sparse ? sparse : dense;
      if (!gt.defined()) {
        fr.per_spec.push_back(ev::Metrics{});
        continue;
      }
      if (gt.shape() != pred.shape())
        gr::fail("eval", pred_path, " is ", pred.shape(), " but the ground truth ",
                 s.gt == ev::GroundTruth::Sparse ? it.sparse_path : it.dense_path, " is ", gt.shape());
      fr.per_spec.push_back(ev::depth_metrics(pred, gt, s.range));
    }
    rep.add_frame(std::move(fr));
    std::fprintf(stderr, "\reval: %zu/%zu frames", k + 1, items.size());
  }
  std::fprintf(stderr, "\n");

  std::string md = "## " + o.method + " on " + o.dataset + " (split " + o.split + ")\n\n" + ev::table1_markdown(rep) +
                   "\nAccumulated LiDAR (Table 2 layout):\n\n" + ev::table2_markdown(rep);
  if (o.g2d) {
    const int64_t g = rep.find(ev::GroundTruth::Sparse, ev::range_gated2depth().name);
    md += "\nGated2Depth-compatible protocol (both clipped to [3, 80] m, 980×420 centre crop):\n\n" +
          ev::table1_markdown(rep, g);
  }
  std::printf("%s", md.c_str());
  if (!o.markdown.empty()) gr::io::write_file_atomic(o.markdown, md, "eval");
  if (!o.out.empty()) {
    nlohmann::json j = ev::report_to_json(rep, !o.no_frames);
    j["dataset"] = o.dataset;
    j["predictions"] = o.pred;
    j["split"] = o.split;
    j["layout"] = layout;
    gr::io::save_json(o.out, j, "eval");
    std::printf("wrote %s\n", o.out.c_str());
  }
  return 0;
}

gatedrccb_cli::Registrar reg({"eval", "Depth metrics of predictions against a dataset's LiDAR ground truth (paper Tables 1-2); "
                                      "on plain stereo data, disparity metrics (EPE, bad-1/2/3, D1-all)",
                              [](CLI::App& sub) -> std::function<int()> {
                                auto o = std::make_shared<EvalOptions>();
                                sub.add_option("--dataset", o->dataset,
                                               "dataset root; plain stereo data (a .txt list, or a folder with left/ "
                                               "and right/) selects the disparity mode")
                                    ->required();
                                sub.add_option("--pred", o->pred,
                                               "folder of <id>.npy (float32 m) or <id>.png (16-bit, m x 256); disparity "
                                               "mode: <id>.npy (float32 px), <id>.pfm or <id>.png (16-bit, px x 256)")
                                    ->required();
                                sub.add_option("--split", o->split,
                                               "split name (test: test_day + test_night; not used in disparity mode)")
                                    ->capture_default_str();
                                sub.add_option("--out", o->out, "JSON report to write");
                                sub.add_option("--markdown", o->markdown, "Markdown tables to write");
                                sub.add_option("--layout", o->layout,
                                               "dataset layout: auto, own, gated2depth, gatedstereo, plain")
                                    ->capture_default_str();
                                sub.add_option("--method", o->method, "method name in the tables")->capture_default_str();
                                sub.add_option("--modality", o->modality, "modality column of Table 1");
                                sub.add_option("--train", o->train, "train column of Table 1");
                                sub.add_flag("--g2d", o->g2d, "also the Gated2Depth-compatible protocol ([3, 80] m, crop)");
                                sub.add_flag("--no-frames", o->no_frames, "leave the per-frame results out of the JSON");
                                return [o]() { return run_eval(*o); };
                              }});

}  // namespace
