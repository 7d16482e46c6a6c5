// `gatedrccb infer`, two modes sharing --weights, --out, --threads and --quiet:
//
// Pair mode (--left/--right or --list): CREStereo disparity for rectified stereo pairs with the released weights
// (models/crestereo.hpp, crestereo_infer.hpp, crestereo_weights.hpp). Input: PNG, JPEG or TIFF (8-bit as is,
// 16-bit scaled to 0..255, converted to BGR), PFM, or .npy passed unchanged (infer_util.hpp). Without --size the
// pair is padded at the bottom/right to a multiple of 8 by edge replication and the disparity cropped back; with
// --size HxW it is resized bilinearly (align_corners = false, as OpenCV) to HxW, and the disparity resized back
// bilinearly and multiplied by W_in / W_eval (the official test recipe). Per pair, in --out, named after the left
// file's stem: <stem>.npy (H×W float32 disparity in pixels), <stem>.pfm, <stem>.png (KITTI 16-bit: DISPARITY ×
// 256) and <stem>_color.png (turbo with a scale bar), each written atomically once the pair's disparity is complete.
//
// Dataset mode (--dataset DIR [--split NAME] --weights W.safetensors [--config C.json]): the Gated-RCCB network
// (models/gated_rccb.hpp) on every frame of a split of a dataset in this project's layout (data/own_layout.hpp;
// the only layout with RCCB images). The model is built from the run configuration beside the weights (W.json,
// train/gated_rccb_files.hpp) or --config. Per frame: the inputs from the Sample (train/model_inputs.hpp), one
// eval forward, the depth brought to gated-left at the ground truth's resolution (models/gated_rccb_infer.hpp:
// area downsampling of a gated-left target at s×, a z-buffer reprojection of any other target, whose uncovered
// pixels are 0 = no value, counted and reported), written to --out as <id>.npy (H×W float32 metres) and <id>.png
// (16-bit, DEPTH in metres × 256, 0 = no value), the files `gatedrccb eval --pred` reads, plus <id>_color.png
// (viz::colorize_depth, 0-160 m, black = no value).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>
#include <system_error>
#include <vector>

#include <gatedrccb/core/autograd.hpp>
#include <gatedrccb/core/parallel.hpp>
#include <gatedrccb/data/collate.hpp>
#include <gatedrccb/data/own_layout.hpp>
#include <gatedrccb/io/image.hpp>
#include <gatedrccb/io/npy.hpp>
#include <gatedrccb/io/pfm.hpp>
#include <gatedrccb/models/crestereo.hpp>
#include <gatedrccb/models/crestereo_infer.hpp>
#include <gatedrccb/models/crestereo_weights.hpp>
#include <gatedrccb/models/gated_rccb_infer.hpp>
#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/ops/interpolate.hpp>
#include <gatedrccb/train/gated_rccb_files.hpp>
#include <gatedrccb/train/model_inputs.hpp>
#include <gatedrccb/viz/colorize.hpp>
#include <gatedrccb/viz/save_rgb.hpp>
#include <gatedrccb/viz/scale_bar.hpp>

#include "commands.hpp"
#include "infer_run.hpp"
#include "infer_util.hpp"
#include "progress.hpp"

namespace {

namespace gr = gatedrccb;
namespace inf = gatedrccb_cli::infer;

struct InferOptions {
  std::string left, right, list, weights, size, out = "gatedrccb-infer";
  std::string dataset, split = "test", config;
  int iters = 20, passes = 2, threads = 0;
  bool quiet = false;
};

std::string hw_str(const gr::Tensor<float>& img) {
  return std::to_string(img.size(-2)) + "x" + std::to_string(img.size(-1));
}

// The disparity (H×W at the input size) of one pair.
gr::Tensor<float> run_pair(gr::models::CREStereo<float>& model, const inf::InferPair& p, const InferOptions& o,
                           const inf::EvalSize& eval, std::string& how) {
  const gr::Tensor<float> l = inf::load_stereo_image(p.left), r = inf::load_stereo_image(p.right);
  if (l.shape() != r.shape())
    gr::fail("infer", "left ", p.left, " is ", hw_str(l), " but right ", p.right, " is ", hw_str(r),
             " (a rectified pair has one size)");
  return inf::disparity_at_input_size(model, l, r, o.iters, o.passes, eval, &how);
}

// The four files of one pair; every picture is computed before the first file is written, and each file is
// written atomically (temporary name + rename).
void write_outputs(const std::string& base, const gr::Tensor<float>& disp) {
  const gr::Tensor<float> kitti = inf::kitti_disparity_png(disp);
  const gr::viz::ValueRange vr = gr::viz::finite_range(disp);
  const gr::Tensor<float> color =
      gr::viz::add_scale_bar(gr::viz::colorize_range(disp, vr.lo, vr.hi), vr.lo, vr.hi);
  gr::io::save_npy(base + ".npy", disp);
  gr::io::save_pfm(base + ".pfm", disp);
  gr::io::save_png16(base + ".png", kitti);
  gr::viz::save_rgb(base + "_color.png", color);
}


// ---- dataset mode --------------------------------------------------------------------------------------------

// The split files a name stands for (as `gatedrccb eval`): <name>.txt itself, else <name>_day.txt and
// <name>_night.txt.
std::vector<std::string> split_names(const std::string& root, const std::string& name) {
  const std::string dir = root + "/splits";
  if (gr::io::file_exists(dir + "/" + name + ".txt")) return {name};
  std::vector<std::string> out;
  for (const char* t : {"_day", "_night"})
    if (gr::io::file_exists(dir + "/" + name + t + ".txt")) out.push_back(name + t);
  if (out.empty()) gr::fail("infer", dir, ": no split '", name, "' (", name, ".txt or ", name, "_{day,night}.txt)");
  return out;
}

// Depth PNG values (the depth files' convention, eval/depth_files.hpp): round(z · 256) clipped to 0..65535, 0 where
// z has no value (z <= 0 or not finite).
gr::Tensor<float> depth_png_values(const gr::Tensor<float>& depth) {
  std::vector<float> v = depth.to_vector();
  for (float& z : v) z = std::isfinite(z) && z > 0 ? float(std::min(65535.0, std::round(double(z) * 256.0))) : 0.0f;
  return gr::Tensor<float>::from_vector({1, depth.size(-2), depth.size(-1)}, v);
}

int run_infer_dataset(const InferOptions& o) {
  const char* op = "infer";
  if (!o.size.empty() || o.iters != 20 || o.passes != 2)
    gr::fail(op, "--size, --iters and --passes are the pair mode's; with --dataset the config sets the iterations");
  gr::check(gr::io::file_exists(o.dataset + "/splits/all.txt") || gr::io::file_exists(o.dataset + "/calib.json"), op,
            o.dataset, ": not a dataset in this project's layout (no splits/all.txt or calib.json); --dataset needs ",
            "the RCCB images and calibration of that layout (`gatedrccb simulate` writes one)");
  const std::vector<std::string> splits = split_names(o.dataset, o.split);
  std::vector<std::unique_ptr<gr::data::OwnDataset<float>>> sets;
  int64_t total = 0;
  for (const auto& s : splits) {
    sets.push_back(std::make_unique<gr::data::OwnDataset<float>>(o.dataset, s));
    total += sets.back()->size();
  }
  if (total == 0) gr::fail(op, "split '", o.split, "' of ", o.dataset, " lists no frames");
  if (o.threads > 0) gr::set_num_threads(o.threads);
  const gr::train::LoadedGatedRCCB<float> loaded = gr::train::load_gated_rccb<float>(o.weights, o.config);
  gr::models::GatedRCCBStereo<float>& model = *loaded.model;
  const gr::models::GatedRCCBConfig& cfg = model.config;
  std::error_code ec;
  std::filesystem::create_directories(o.out, ec);
  if (ec || !std::filesystem::is_directory(o.out))
    gr::fail(op, o.out, ": cannot create the output folder (", ec ? ec.message() : "not a folder", ")");

  gr::NoGradGuard no_grad;
  gatedrccb_cli::Progress bar("infer", total, "frames", o.quiet);
  bar.update(0);
  int64_t done = 0, uncovered = 0, pixels = 0, frames_with_holes = 0;
  std::string method;
  for (const auto& ds : sets)
    for (int64_t i = 0; i < ds->size(); ++i) {
      const double t0 = bar.elapsed();
      const gr::data::Sample<float> batch = gr::data::collate<float>({ds->get(i)});
      const std::string id = batch.ids.at(0);
      const gr::models::GatedRCCBInputs<float> in = gr::train::gated_rccb_inputs(batch, cfg);
      // The ground truth's grid: the LiDAR map's size (the gated-left view), else the gated image's.
      const gr::Tensor<float>& gt = batch.lidar_sparse.defined() ? batch.lidar_sparse : batch.depth_left;
      gr::Int2 dst{0, 0};
      if (gt.defined()) dst = gr::Int2{gt.size(-2), gt.size(-1)};
      else if (batch.gated_left.defined()) dst = gr::Int2{batch.gated_left.size(-2), batch.gated_left.size(-1)};
      const gr::models::GatedRCCBOutput<float> out = gr::models::gated_rccb_infer(model, in);
      const gr::models::GatedLeftDepth<float> gl = gr::models::depth_in_gated_left(out, in, cfg, dst);
      method = gl.method;
      const gr::Tensor<float> depth = gr::reshape(gl.depth, {gl.depth.size(2), gl.depth.size(3)}).contiguous();
      const gr::Tensor<float> depth1 = gr::reshape(depth, {1, depth.size(0), depth.size(1)});
      // Every picture first, then the files (each atomic).
      const gr::Tensor<float> png = depth_png_values(depth);
      const gr::Tensor<float> color = gr::viz::colorize_depth(depth1, 160.0);
      const std::string base = o.out + "/" + id;
      gr::io::save_npy(base + ".npy", depth);
      gr::io::save_png16(base + ".png", png);
      gr::viz::save_rgb(base + "_color.png", color);
      const int64_t holes = gl.total_uncovered();
      uncovered += holes;
      pixels += depth.numel();
      frames_with_holes += holes > 0;
      char buf[160];
      std::snprintf(buf, sizeof(buf), " (%lldx%lld, %s, %lld pixels without a value, %.2f s)",
                    static_cast<long long>(depth.size(0)), static_cast<long long>(depth.size(1)), gl.method.c_str(),
                    static_cast<long long>(holes), bar.elapsed() - t0);
      bar.message("infer: " + id + " -> " + base + ".{npy,png}" + buf);
      bar.update(++done);
    }
  const double secs = bar.elapsed();
  std::printf("infer: %lld frame%s of %s split %s in %s (%.2f s per frame, %s, %s) -> %s\n",
              static_cast<long long>(done), done == 1 ? "" : "s", o.dataset.c_str(), o.split.c_str(),
              gatedrccb_cli::format_duration(secs).c_str(), secs / double(done), gr::models::to_string(cfg.modality),
              method.c_str(), o.out.c_str());
  std::printf("infer: %lld of %lld pixels (%.3f %%) in %lld frame%s have no value (not covered by the reprojection "
              "into gated-left): 0 in the files, no depth\n",
              static_cast<long long>(uncovered), static_cast<long long>(pixels),
              pixels ? 100.0 * double(uncovered) / double(pixels) : 0.0, static_cast<long long>(frames_with_holes),
              frames_with_holes == 1 ? "" : "s");
  return 0;
}

int run_infer(const InferOptions& o) {
  const bool dataset = !o.dataset.empty();
  if (dataset && (!o.left.empty() || !o.right.empty() || !o.list.empty()))
    gr::fail("infer", "give --dataset, or --left and --right, or --list (one mode)");
  if (dataset) return run_infer_dataset(o);
  if (!o.config.empty()) gr::fail("infer", "--config is the dataset mode's (--dataset)");
  const bool single = !o.left.empty() || !o.right.empty();
  if (single == !o.list.empty()) gr::fail("infer", "give --left and --right, or --list, or --dataset");
  if (single && (o.left.empty() || o.right.empty())) gr::fail("infer", "--left and --right go together");
  gr::check(o.iters >= 1, "infer", "--iters must be >= 1, got ", o.iters);
  gr::check(o.passes == 1 || o.passes == 2, "infer", "--passes must be 1 or 2, got ", o.passes);
  const inf::EvalSize eval = inf::parse_size(o.size);
  std::vector<inf::InferPair> pairs;
  if (single) {
    pairs.push_back({o.left, o.right, 0, ""});
    inf::assign_output_names(pairs);
  } else {
    pairs = inf::read_pair_list(o.list);
  }
  // Everything that can be checked before the first pair runs: the inputs exist, the weights are CREStereo's.
  for (const auto& p : pairs)
    for (const std::string* f : {&p.left, &p.right})
      if (!gr::io::file_exists(*f))
        gr::fail("infer", *f, ": no such file", p.line > 0 ? " (" + o.list + " line " + std::to_string(p.line) + ")" : "");
  gr::check(gr::io::file_exists(o.weights), "infer", o.weights, ": no such weights file");
  if (o.threads > 0) gr::set_num_threads(o.threads);
  auto model = std::make_shared<gr::models::CREStereo<float>>();
  model->eval();
  gr::models::load_crestereo_weights(*model, o.weights);
  std::error_code ec;
  std::filesystem::create_directories(o.out, ec);
  if (ec || !std::filesystem::is_directory(o.out))
    gr::fail("infer", o.out, ": cannot create the output folder (", ec ? ec.message() : "not a folder", ")");

  gr::NoGradGuard no_grad;
  gatedrccb_cli::Progress bar("infer", int64_t(pairs.size()), "pairs", o.quiet);
  bar.update(0);
  for (size_t i = 0; i < pairs.size(); ++i) {
    const inf::InferPair& p = pairs[i];
    const double t0 = bar.elapsed();
    std::string how;
    const gr::Tensor<float> disp = run_pair(*model, p, o, eval, how);
    const std::string base = o.out + "/" + p.name;
    write_outputs(base, disp);
    char buf[96];
    std::snprintf(buf, sizeof(buf), ", %.2f s)", bar.elapsed() - t0);
    bar.message("infer: " + p.left + " -> " + base + ".{npy,pfm,png} (" + hw_str(disp) + ", " + how + buf);
    bar.update(int64_t(i + 1));
  }
  const double secs = bar.elapsed();
  std::printf("infer: %zu pair%s in %s (%.2f s per pair, %d iteration%s x %d pass%s) -> %s\n", pairs.size(),
              pairs.size() == 1 ? "" : "s", gatedrccb_cli::format_duration(secs).c_str(),
              secs / double(pairs.size()), o.iters, o.iters == 1 ? "" : "s", o.passes, o.passes == 1 ? "" : "es",
              o.out.c_str());
  return 0;
}

gatedrccb_cli::Registrar reg({"infer",
                              "CREStereo disparity of rectified stereo pairs (--left/--right, --list), or Gated-RCCB "
                              "depth of a dataset's frames (--dataset)",
                              [](CLI::App& sub) -> std::function<int()> {
                                auto o = std::make_shared<InferOptions>();
                                sub.footer(
                                    "Pair mode writes per pair <stem>.npy (float32 disparity, px), <stem>.pfm, "
                                    "<stem>.png (16-bit KITTI: DISPARITY x 256) and <stem>_color.png. Dataset mode "
                                    "writes per frame <id>.npy (float32 depth, m) and <id>.png (16-bit: DEPTH in m x "
                                    "256), which `gatedrccb eval --pred` reads, and <id>_color.png; 0 = no value.");
                                auto* l = sub.add_option("--left", o->left, "left image (PNG, JPEG, TIFF, PFM or .npy)");
                                auto* r = sub.add_option("--right", o->right, "right image");
                                auto* li = sub.add_option("--list", o->list,
                                                          "file of 'left right' lines (# comments; paths relative to it)");
                                li->excludes(l)->excludes(r);
                                auto* ds = sub.add_option("--dataset", o->dataset,
                                                          "dataset root in this project's layout (gatedrccb simulate): "
                                                          "Gated-RCCB depth of every frame of --split");
                                ds->excludes(l)->excludes(r)->excludes(li);
                                sub.add_option("--split", o->split, "--dataset: split name (test: test_day + test_night)")
                                    ->capture_default_str()
                                    ->needs(ds);
                                sub.add_option("--weights", o->weights,
                                               "pair mode: CREStereo weights (.safetensors); --dataset: Gated-RCCB "
                                               "weights <name>.safetensors, its config <name>.json beside it")
                                    ->required();
                                sub.add_option("--config", o->config,
                                               "--dataset: the run configuration JSON (default: <name>.json beside "
                                               "the weights)")
                                    ->needs(ds);
                                sub.add_option("--iters", o->iters, "pair mode: refinement iterations per pass")
                                    ->capture_default_str();
                                sub.add_option("--passes", o->passes, "pair mode: 1, or 2: half-size pass then full size")
                                    ->capture_default_str();
                                sub.add_option("--size", o->size,
                                               "pair mode: HxW: run at this size (multiples of 8) and resize back; "
                                               "default: pad to a multiple of 8");
                                sub.add_option("--out", o->out,
                                               "output folder (created); the PNGs hold disparity x 256 (pairs) or "
                                               "depth in m x 256 (--dataset)")
                                    ->capture_default_str();
                                sub.add_option("--threads", o->threads, "threads (0: the library default)")
                                    ->capture_default_str();
                                sub.add_flag("--quiet", o->quiet, "no progress bar and per-item lines");
                                return [o]() { return run_infer(*o); };
                              }});

}  // namespace
