// `gatedrccb infer --dataset` (examples/gatedrccb/cmd_infer.cpp) end to end on a tiny simulated dataset
// (`gatedrccb simulate --scale 0.1`, 2 frames, split all): a tiny random Gated-RCCB model saved with its config
// JSON beside it, the per-frame <id>.npy / <id>.png / <id>_color.png at the ground truth's resolution, accepted by
// `gatedrccb eval --pred`; an RCCB target through --config, whose pixels not covered by the reprojection are
// reported and 0 in the files; the mode's errors and --help.
// The program is looked up next to this test's build folder (<build>/examples/gatedrccb), or at $GATEDRCCB_CLI;
// where the build has no CLI target the cases are skipped with a message, where it has one not built yet they fail.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <sys/wait.h>

#include <gatedrccb/eval/depth_files.hpp>
#include <gatedrccb/io/npy.hpp>
#include <gatedrccb/train/run_config.hpp>
#include <gatedrccb/models/gated_rccb.hpp>
#include <gatedrccb/train/gated_rccb_files.hpp>

#include "../io_files/io_test_util.hpp"
#include "cli_run.hpp"
#include "tiny_gated_rccb.hpp"

namespace fs = std::filesystem;
namespace gr = gatedrccb;

namespace {

using clitest::contains;
using clitest::Run;
Run run(const std::string& cli, const std::string& args) { return clitest::run_cli(cli, args); }

// The tiny model of these tests (CREStereo-encoder backbones, 16 channels, one iteration per level) for the
// simulator's rig: RCCB at 3× the gated resolution, 5 gated channels.
gr::models::GatedRCCBConfig tiny() { return clitest::tiny_gated_rccb(); }

}  // namespace

TEST_CASE("infer --dataset: depth files at the ground truth's resolution that eval --pred reads") {
  GATEDRCCB_CLI_OR_SKIP(cli);
  const std::string root = iotest::tmp_path("infer_dataset");
  fs::remove_all(root);
  const std::string data = root + "/data", pred = root + "/pred", w = root + "/model.safetensors";
  const Run sim = run(cli, "simulate --out '" + data + "' --frames 2 --seed 3 --scale 0.1 --quiet");
  REQUIRE_MESSAGE(sim.status == 0, sim.err);
  gr::Generator gen(1);
  const gr::models::GatedRCCBStereo<float> model(tiny(), gen);
  gr::train::save_gated_rccb(model, w);

  const Run inf = run(cli, "infer --dataset '" + data + "' --split all --weights '" + w + "' --out '" + pred + "'");
  REQUIRE_MESSAGE(inf.status == 0, inf.err);
  CHECK(contains(inf.out, "infer: 2 frames of"));
  CHECK(contains(inf.out, "area 3x3"));
  CHECK(contains(inf.out, "0 of 18432 pixels"));
  CHECK(contains(inf.err, "infer ["));  // the progress bar
  for (const char* id : {"000000", "000001"}) {
    CAPTURE(id);
    const std::string base = pred + "/" + id;
    REQUIRE(fs::is_regular_file(base + ".npy"));
    CHECK(fs::is_regular_file(base + ".png"));
    CHECK(fs::is_regular_file(base + "_color.png"));
    const gr::Tensor<float> z = gr::io::load_npy<float>(base + ".npy");
    const gr::Tensor<float> gt = gr::eval::load_depth_map(data + "/lidar_vls128_gated_left/" + std::string(id) + ".npy");
    CHECK(z.shape() == gr::Shape{gt.size(1), gt.size(2)});
    CHECK(z.shape() == gr::Shape{72, 128});
    int64_t positive = 0;
    for (float v : z.to_vector()) positive += std::isfinite(v) && v > 0;
    CHECK(positive == z.numel());
    // The PNG is the same depth × 256 (eval's other format).
    const gr::Tensor<float> p = gr::eval::load_depth_map(base + ".png");
    CHECK(std::abs(p.to_vector()[100] - std::min(z.to_vector()[100], 65535.0f / 256.0f)) <= 1.0f / 256.0f);
  }
  const Run ev = run(cli, "eval --dataset '" + data + "' --pred '" + pred + "' --split all --out '" + root + "/r.json'");
  CHECK_MESSAGE(ev.status == 0, ev.err);
  CHECK(fs::is_regular_file(root + "/r.json"));

  // An RCCB target (same weights: the target carries none) through --config: the reprojection's holes are
  // reported and 0 in the files.
  gr::train::RunConfig rc = gr::train::load_run_config(root + "/model.json");
  rc.model.gated_rccb.target = gr::models::Camera::RccbLeft;
  gr::train::save_run_config(root + "/rccb.json", rc);
  const Run ir = run(cli, "infer --dataset '" + data + "' --split all --weights '" + w + "' --config '" + root +
                              "/rccb.json' --out '" + root + "/pred_rccb' --quiet");
  REQUIRE_MESSAGE(ir.status == 0, ir.err);
  CHECK(contains(ir.out, "z-buffer from rccb-left"));
  CHECK(ir.err.empty());  // --quiet
  int64_t zeros = 0;
  for (const char* id : {"000000", "000001"})
    for (float v : gr::io::load_npy<float>(root + "/pred_rccb/" + std::string(id) + ".npy").to_vector()) zeros += v == 0;
  CHECK(contains(ir.out, "infer: " + std::to_string(zeros) + " of 18432 pixels"));
  fs::remove_all(root);
}

TEST_CASE("infer --dataset: errors and help") {
  GATEDRCCB_CLI_OR_SKIP(cli);
  const std::string root = iotest::tmp_path("infer_dataset_err");
  fs::remove_all(root);
  fs::create_directories(root);
  const Run help = run(cli, "infer --help");
  CHECK(help.status == 0);
  CHECK(contains(help.out, "DISPARITY x 256"));
  CHECK(contains(help.out, "DEPTH in m x"));
  CHECK(contains(help.out, "--dataset"));
  const Run both = run(cli, "infer --dataset '" + root + "' --left a.png --right b.png --weights w.safetensors");
  CHECK(both.status != 0);
  const Run layout = run(cli, "infer --dataset '" + root + "' --weights w.safetensors");
  CHECK(layout.status != 0);
  CHECK(contains(layout.err, "not a dataset in this project's layout"));
  // A dataset folder whose weights have no config beside them.
  fs::create_directories(root + "/splits");
  iotest::write_bytes(root + "/splits/all.txt", "000000 day\n");
  iotest::write_bytes(root + "/w.safetensors", "x");
  const Run nojson = run(cli, "infer --dataset '" + root + "' --split all --weights '" + root + "/w.safetensors'");
  CHECK(nojson.status != 0);
  CHECK(contains(nojson.err, "w.json: no such config file"));
  const Run pass = run(cli, "infer --dataset '" + root + "' --split all --passes 1 --weights '" + root + "/w.safetensors'");
  CHECK(pass.status != 0);
  CHECK(contains(pass.err, "pair mode's"));
  fs::remove_all(root);
}
