// `gatedrccb infer`: CREStereo disparity for rectified stereo pairs with the released weights (models/crestereo.hpp,
// crestereo_infer.hpp, crestereo_weights.hpp). Input: --left/--right or a --list of "left right" lines; PNG, JPEG or
// TIFF (8-bit as is, 16-bit scaled to 0..255, converted to BGR), PFM, or .npy passed unchanged (infer_util.hpp).
// Without --size the pair is padded at the bottom/right to a multiple of 8 by edge replication and the disparity
// cropped back; with --size HxW it is resized bilinearly (align_corners = false, as OpenCV) to HxW, and the
// disparity resized back bilinearly and multiplied by W_in / W_eval (the official test recipe). Per pair, in --out,
// named after the left file's stem: <stem>.npy (H×W float32), <stem>.pfm, <stem>.png (KITTI 16-bit: disparity ×
// 256) and <stem>_color.png (turbo with a scale bar), each written atomically once the pair's disparity is complete.
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>
#include <system_error>
#include <vector>

#include <gatedrccb/core/autograd.hpp>
#include <gatedrccb/core/parallel.hpp>
#include <gatedrccb/io/image.hpp>
#include <gatedrccb/io/npy.hpp>
#include <gatedrccb/io/pfm.hpp>
#include <gatedrccb/models/crestereo.hpp>
#include <gatedrccb/models/crestereo_infer.hpp>
#include <gatedrccb/models/crestereo_weights.hpp>
#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/ops/interpolate.hpp>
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

int run_infer(const InferOptions& o) {
  const bool single = !o.left.empty() || !o.right.empty();
  if (single == !o.list.empty()) gr::fail("infer", "give either --left and --right, or --list");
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

gatedrccb_cli::Registrar reg({"infer", "CREStereo disparity of rectified stereo pairs with the released weights",
                              [](CLI::App& sub) -> std::function<int()> {
                                auto o = std::make_shared<InferOptions>();
                                auto* l = sub.add_option("--left", o->left, "left image (PNG, JPEG, TIFF, PFM or .npy)");
                                auto* r = sub.add_option("--right", o->right, "right image");
                                auto* li = sub.add_option("--list", o->list,
                                                          "file of 'left right' lines (# comments; paths relative to it)");
                                li->excludes(l)->excludes(r);
                                sub.add_option("--weights", o->weights, "CREStereo weights (.safetensors)")->required();
                                sub.add_option("--iters", o->iters, "refinement iterations per pass")->capture_default_str();
                                sub.add_option("--passes", o->passes, "1, or 2: half-size pass then full size")
                                    ->capture_default_str();
                                sub.add_option("--size", o->size,
                                               "HxW: run at this size (multiples of 8) and resize back; "
                                               "default: pad to a multiple of 8");
                                sub.add_option("--out", o->out, "output folder (created)")->capture_default_str();
                                sub.add_option("--threads", o->threads, "threads (0: the library default)")
                                    ->capture_default_str();
                                sub.add_flag("--quiet", o->quiet, "no progress bar and per-pair lines");
                                return [o]() { return run_infer(*o); };
                              }});

}  // namespace
