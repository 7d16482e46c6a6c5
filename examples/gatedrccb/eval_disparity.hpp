#pragma once
// `gatedrccb eval`'s disparity mode (cmd_eval.cpp calls it when --dataset is plain stereo data,
// data::is_plain_stereo, or with --layout plain): the disparity metrics of eval/disparity_metrics.hpp (EPE,
// bad-1/2/3, D1-all; per frame, then the mean over frames) of one prediction per frame id in --pred against the
// dataset's left disparity (data/plain_stereo.hpp; docs/EVAL.md, "Plain stereo data and disparity metrics").
// Predictions, looked up in this order:
//   <id>.npy  float32 (or any dtype io::load_npy reads) pixels, H×W or 1×H×W
//   <id>.pfm  one-channel PFM (rows bottom to top in the file, as Middlebury and Scene Flow write them)
//   <id>.png  16-bit one-channel KITTI PNG, disparity × 256
// A prediction's H×W must be the ground truth's; a non-finite prediction where the ground truth is valid stops the
// run (disparity_metrics' error, with the frame and the file in front). Prints a Markdown table, writes it to
// --markdown and a JSON report to --out (both atomically: io::write_file_atomic).
#include <cmath>
#include <cstdio>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include <gatedrccb/data/plain_stereo.hpp>
#include <gatedrccb/eval/disparity_metrics.hpp>
#include <gatedrccb/io/atomic_file.hpp>
#include <gatedrccb/io/npy.hpp>

namespace gatedrccb_cli {

struct DisparityEvalOptions {
  std::string dataset, pred, out, markdown, method = "prediction";
  bool no_frames = false;
};

// dir/<id>.npy, .pfm or .png, the first that exists; throws naming all three when none does.
inline std::string find_disparity_prediction(const std::string& dir, const std::string& id) {
  for (const char* ext : {".npy", ".pfm", ".png"}) {
    const std::string p = dir + "/" + id + ext;
    if (gatedrccb::io::file_exists(p)) return p;
  }
  gatedrccb::fail("eval", "no prediction for frame '", id, "': none of ", dir, "/", id, ".npy, .pfm, .png exists");
}

// A prediction as 1×H×W pixels (values as stored; disparity_metrics checks them where they count).
inline gatedrccb::Tensor<float> load_disparity_prediction(const std::string& path) {
  namespace gr = gatedrccb;
  const bool npy = path.size() >= 4 && path.compare(path.size() - 4, 4, ".npy") == 0;
  if (!npy) return gr::data::load_disparity(path);
  gr::Tensor<float> t = gr::io::load_npy<float>(path).contiguous();
  if (t.dim() == 2) return gr::Tensor<float>::from_vector({1, t.size(0), t.size(1)}, t.to_vector());
  if (t.dim() != 3 || t.size(0) != 1)
    gr::fail("eval", path, ": expected an H×W or 1×H×W disparity map, got ", t.shape());
  return t;
}

inline nlohmann::json disparity_metrics_json(const gatedrccb::eval::DisparityMetrics& m) {
  auto num = [](double v) { return std::isnan(v) ? nlohmann::json(nullptr) : nlohmann::json(v); };
  return {{"epe_px", num(m.epe)},      {"bad1_pct", num(m.bad1)},     {"bad2_pct", num(m.bad2)},
          {"bad3_pct", num(m.bad3)},   {"d1_all_pct", num(m.d1_all)}, {"pixels", m.pixels},
          {"frames", m.frames}};
}

// "%.<digits>f", or "-" for NaN (no frame had a valid pixel).
inline std::string disparity_fmt(double v, int digits) {
  if (std::isnan(v)) return "-";
  char b[64];
  std::snprintf(b, sizeof(b), "%.*f", digits, v);
  return b;
}

inline std::string disparity_markdown(const DisparityEvalOptions& o, const gatedrccb::eval::DisparityMetrics& m,
                                      int64_t listed, int64_t skipped) {
  std::string md = "## " + o.method + " on " + o.dataset + " (disparity)\n\n";
  md += "| method | frames | pixels | EPE [px] | bad-1 [%] | bad-2 [%] | bad-3 [%] | D1-all [%] |\n";
  md += "|---|---:|---:|---:|---:|---:|---:|---:|\n";
  md += "| " + o.method + " | " + std::to_string(m.frames) + " | " + std::to_string(m.pixels) + " | " +
        disparity_fmt(m.epe, 3) + " | " + disparity_fmt(m.bad1, 2) + " | " + disparity_fmt(m.bad2, 2) + " | " +
        disparity_fmt(m.bad3, 2) + " | " + disparity_fmt(m.d1_all, 2) + " |\n";
  md += "\nMean over frames of each frame's metrics; " + std::to_string(listed) + " frames listed";
  md += skipped > 0 ? ", " + std::to_string(skipped) + " without a valid ground-truth pixel (skipped).\n" : ".\n";
  return md;
}

inline int run_disparity_eval(const DisparityEvalOptions& o) {
  namespace gr = gatedrccb;
  namespace ev = gatedrccb::eval;
  const std::vector<gr::data::PlainStereoEntry> entries = gr::data::list_plain_stereo(o.dataset);
  // Predictions are named by id: every frame needs ground truth and an id of its own (checked before any file is read).
  std::map<std::string, std::string> seen;
  for (const auto& e : entries) {
    if (e.disparity.empty())
      gr::fail("eval", o.dataset, ": frame '", e.id, "' (", e.left,
               ") has no ground-truth disparity (a disp/ folder or a third list column)");
    const auto ins = seen.emplace(e.id, e.left);
    if (!ins.second)
      gr::fail("eval", o.dataset, ": two frames have the id '", e.id, "' (", ins.first->second, " and ", e.left,
               "): their predictions would be one file");
  }
  ev::DisparityMetricsMean acc;
  nlohmann::json frames = nlohmann::json::array();
  for (size_t k = 0; k < entries.size(); ++k) {
    const auto& e = entries[k];
    const gr::data::Sample<float> s = gr::data::read_plain_stereo(e);
    const std::string pred_path = find_disparity_prediction(o.pred, e.id);
    const gr::Tensor<float> pred = load_disparity_prediction(pred_path);
    if (pred.shape() != s.disparity_left.shape())
      gr::fail("eval", pred_path, " is ", pred.shape(), " but the ground truth ", e.disparity, " is ",
               s.disparity_left.shape());
    ev::DisparityMetrics m;
    try {
      m = ev::disparity_metrics(pred, s.disparity_left, s.disparity_valid);
    } catch (const gr::Error& err) {
      gr::fail("eval", "frame '", e.id, "' (", pred_path, "): ", err.what());
    }
    acc.add(m);
    if (!o.no_frames)
      frames.push_back({{"id", e.id},
                        {"prediction", pred_path},
                        {"metrics", m.valid() ? disparity_metrics_json(m) : nlohmann::json(nullptr)}});
    std::fprintf(stderr, "\reval: %zu/%zu frames", k + 1, entries.size());
  }
  std::fprintf(stderr, "\n");
  const ev::DisparityMetrics mean = acc.mean();
  const std::string md = disparity_markdown(o, mean, int64_t(entries.size()), acc.skipped());
  std::printf("%s", md.c_str());
  if (!o.markdown.empty()) gr::io::write_file_atomic(o.markdown, md, "eval");
  if (!o.out.empty()) {
    nlohmann::json j = {{"mode", "disparity"},
                        {"method", o.method},
                        {"dataset", o.dataset},
                        {"predictions", o.pred},
                        {"listed_frames", int64_t(entries.size())},
                        {"skipped_frames", acc.skipped()},
                        {"summary", disparity_metrics_json(mean)},
                        {"frames", frames}};
    gr::io::write_file_atomic(o.out, j.dump(2) + "\n", "eval");
    std::printf("wrote %s\n", o.out.c_str());
  }
  return 0;
}

}  // namespace gatedrccb_cli
