// models::gated_rccb_infer (eval without a graph, the training flag restored, concurrent calls on one eval-mode
// model), the weights file (models/gated_rccb_weights.hpp: bitwise round trip, files of another configuration or
// model refused) and the JSON-beside convention (train/gated_rccb_files.hpp: save/load, --config override, missing
// and corrupt files named). A tiny model (CREStereo-encoder backbone, 16 channels, one iteration per level).
#include <doctest/doctest.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <gatedrccb/train/run_config.hpp>
#include <gatedrccb/models/gated_rccb_infer.hpp>
#include <gatedrccb/models/gated_rccb_weights.hpp>
#include <gatedrccb/nn/linear.hpp>
#include <gatedrccb/nn/state_dict.hpp>
#include <gatedrccb/train/gated_rccb_files.hpp>

#include "../io_files/io_test_util.hpp"
#include "gradcheck.hpp"
#include "tiny_gated_rccb.hpp"

namespace gr = gatedrccb;
namespace fs = std::filesystem;
using TF = gr::Tensor<float>;
using gr::models::GatedRCCBConfig;
using gr::models::GatedRCCBInputs;
using gr::models::GatedRCCBStereo;

namespace {

GatedRCCBConfig tiny() {
  GatedRCCBConfig c = clitest::tiny_gated_rccb();
  c.resolution_ratio = 2;
  return c;
}

GatedRCCBInputs<float> inputs(uint64_t seed) {
  gr::Generator gen(seed);
  GatedRCCBInputs<float> in;
  const int64_t h = 16, w = 24;
  in.gated_left = TF::rand({1, 5, h, w}, gen);
  in.gated_right = TF::rand({1, 5, h, w}, gen);
  in.rccb_left = TF::rand({1, 3, 2 * h, 2 * w}, gen);
  in.rccb_right = TF::rand({1, 3, 2 * h, 2 * w}, gen);
  in.K_gated = TF::from_vector({1, 3, 3}, {20, 0, 11.5f, 0, 20, 7.5f, 0, 0, 1});
  in.K_rccb = TF::from_vector({1, 3, 3}, {40, 0, 23.5f, 0, 40, 15.5f, 0, 0, 1});
  in.X_rccb_to_gated = TF::from_vector({1, 4, 4}, {1, 0, 0, 0.2f, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1});
  in.baseline_gated = TF::full({1}, 0.76f);
  in.baseline_rccb = TF::full({1}, 0.76f);
  in.time_offset = TF::full({1}, 0.01f);
  return in;
}

bool same_bits(const TF& a, const TF& b) {
  if (!a.defined() || !b.defined()) return a.defined() == b.defined();
  const TF x = a.contiguous(), y = b.contiguous();
  return x.shape() == y.shape() && std::memcmp(x.data(), y.data(), size_t(x.numel()) * sizeof(float)) == 0;
}

bool same_weights(const GatedRCCBStereo<float>& a, const GatedRCCBStereo<float>& b) {
  const auto sa = a.state_dict(), sb = b.state_dict();
  if (sa.size() != sb.size()) return false;
  for (size_t i = 0; i < sa.size(); ++i)
    if (sa[i].first != sb[i].first || !same_bits(sa[i].second, sb[i].second)) return false;
  return true;
}

std::string tmp_dir(const std::string& name) {
  const std::string d = iotest::tmp_path(name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

}  // namespace

TEST_CASE("gated_rccb_infer: an eval forward without a graph, the training flag restored") {
  gr::Generator gen(1);
  GatedRCCBStereo<float> m(tiny(), gen);
  const auto in = inputs(2);
  CHECK(m.is_training());
  const auto out = gr::models::gated_rccb_infer(m, in);
  CHECK(m.is_training());
  REQUIRE(out.disparities.size() == 1);
  CHECK(out.depth.shape() == gr::Shape{1, 1, 32, 48});
  CHECK_FALSE(out.depth.requires_grad());
  CHECK(out.albedo.shape() == gr::Shape{1, 1, 16, 24});
  m.eval();
  gr::NoGradGuard ng;
  const auto by_hand = m.forward(in);
  CHECK(same_bits(out.depth, by_hand.depth));
  CHECK_FALSE(m.is_training());
  const auto again = gr::models::gated_rccb_infer(m, in);  // an eval-mode model stays in eval mode
  CHECK_FALSE(m.is_training());
  CHECK(same_bits(again.depth, out.depth));
  const auto gl = gr::models::gated_rccb_infer_gated_left(m, in);
  CHECK(gl.depth.shape() == gr::Shape{1, 1, 16, 24});
  CHECK(gl.method == "area 2x2");
  CHECK(gl.total_uncovered() == 0);
  // A bad input is the forward's error, and the flag is still restored.
  m.train();
  auto bad = in;
  bad.rccb_right = TF();
  CHECK_GR_ERROR(gr::models::gated_rccb_infer(m, bad), "needs rccb_right");
  CHECK(m.is_training());
}

TEST_CASE("gated_rccb_infer: concurrent calls on one eval-mode model give the serial results") {
  gr::Generator gen(3);
  GatedRCCBStereo<float> m(tiny(), gen);
  m.eval();
  const auto a = inputs(4), b = inputs(5);
  const TF ra = gr::models::gated_rccb_infer(m, a).depth, rb = gr::models::gated_rccb_infer(m, b).depth;
  TF ta, tb;
  std::thread t1([&] { ta = gr::models::gated_rccb_infer(m, a).depth; });
  std::thread t2([&] { tb = gr::models::gated_rccb_infer(m, b).depth; });
  t1.join();
  t2.join();
  CHECK(same_bits(ta, ra));
  CHECK(same_bits(tb, rb));
}

TEST_CASE("gated_rccb weights: bitwise round trip with the architecture in the metadata") {
  const std::string dir = tmp_dir("gr_weights");
  gr::Generator g1(1), g2(2);
  GatedRCCBStereo<float> a(tiny(), g1), b(tiny(), g2);
  CHECK_FALSE(same_weights(a, b));
  gr::models::save_gated_rccb_weights(a, dir + "/a.safetensors");
  const auto content = gr::io::read_safetensors<float>(dir + "/a.safetensors");
  bool arch = false;
  for (const auto& kv : content.metadata)
    arch = arch || (kv.first == "gatedrccb.architecture" && kv.second == gr::models::gated_rccb_architecture(tiny()));
  CHECK(arch);
  CHECK(gr::models::gated_rccb_architecture(tiny()).rfind("modality=stereo-rccb-gated;backbone=crestereo;", 0) == 0);
  gr::models::load_gated_rccb_weights(b, dir + "/a.safetensors");
  CHECK(same_weights(a, b));
  // Settings without weights may differ (more iterations at test time).
  GatedRCCBConfig more = tiny();
  more.iterations = {2, 2, 3};
  more.csm_period = 1;
  gr::Generator g3(3);
  GatedRCCBStereo<float> c(more, g3);
  gr::models::load_gated_rccb_weights(c, dir + "/a.safetensors");
  CHECK(same_weights(a, c));
}

TEST_CASE("gated_rccb weights: files of another configuration or model are refused, saying so") {
  const std::string dir = tmp_dir("gr_weights_bad");
  gr::Generator g1(1);
  GatedRCCBStereo<float> a(tiny(), g1);
  gr::models::save_gated_rccb_weights(a, dir + "/a.safetensors");
  GatedRCCBConfig wide = tiny();
  wide.feature_channels = 24;
  wide.attention_heads = 4;
  GatedRCCBStereo<float> w(wide, g1);
  CHECK_GR_ERROR(gr::models::load_gated_rccb_weights(w, dir + "/a.safetensors"), "load_gated_rccb_weights",
                 "a.safetensors", "another configuration", "feature_channels 16 (this model: 24)",
                 "attention_heads 2 (this model: 4)");
  // Same shapes, another meaning: still refused through the metadata.
  GatedRCCBConfig heads = tiny();
  heads.attention_heads = 4;
  GatedRCCBStereo<float> hm(heads, g1);
  CHECK_GR_ERROR(gr::models::load_gated_rccb_weights(hm, dir + "/a.safetensors"), "attention_heads 2 (this model: 4)");
  // Without metadata (a plain state_dict file): the shapes tell.
  gr::io::save_state_dict(w, dir + "/plain_wide.safetensors");
  CHECK_GR_ERROR(gr::models::load_gated_rccb_weights(a, dir + "/plain_wide.safetensors"), "plain_wide.safetensors",
                 "another configuration", "differ in shape");
  gr::nn::Linear<float> lin(4, 3);
  gr::io::save_state_dict(lin, dir + "/linear.safetensors");
  CHECK_GR_ERROR(gr::models::load_gated_rccb_weights(a, dir + "/linear.safetensors"), "linear.safetensors",
                 "not a GatedRCCBStereo state_dict", "'weight'");
  gr::io::save_safetensors<float>(dir + "/other.safetensors", a.state_dict(), {{"gatedrccb.model", "CREStereo"}});
  CHECK_GR_ERROR(gr::models::load_gated_rccb_weights(a, dir + "/other.safetensors"), "other.safetensors",
                 "the weights of a CREStereo, not of a GatedRCCBStereo");
  // Another modality (no CSM): the architecture says which.
  GatedRCCBConfig sg = tiny();
  sg.modality = gr::models::Modality::StereoGated;
  sg.full_resolution = sg.pose_refinement = sg.attention_fusion = false;
  GatedRCCBStereo<float> sgm(sg, g1);
  CHECK_GR_ERROR(gr::models::load_gated_rccb_weights(sgm, dir + "/a.safetensors"),
                 "modality stereo-rccb-gated (this model: stereo-gated)");
  // Truncated: the reader's error names the file.
  const std::string bytes = iotest::read_bytes(dir + "/a.safetensors");
  iotest::write_bytes(dir + "/cut.safetensors", bytes.substr(0, bytes.size() / 2));
  CHECK_GR_ERROR(gr::models::load_gated_rccb_weights(a, dir + "/cut.safetensors"), "cut.safetensors");
}

TEST_CASE("gated_rccb files: the config JSON beside the weights, a config override, missing and corrupt files") {
  const std::string dir = tmp_dir("gr_files");
  gr::Generator g1(1);
  GatedRCCBStereo<float> a(tiny(), g1);
  const std::string w = dir + "/model.safetensors";
  CHECK(gr::train::gated_rccb_config_path(w) == dir + "/model.json");
  gr::train::save_gated_rccb(a, w);
  REQUIRE(fs::is_regular_file(dir + "/model.json"));
  const gr::train::RunConfig rc = gr::train::load_run_config(dir + "/model.json");
  CHECK(rc.model.name == gr::train::ModelKind::GatedRCCB);
  CHECK(gr::models::gated_rccb_architecture(rc.model.gated_rccb) == gr::models::gated_rccb_architecture(tiny()));
  CHECK(rc.model.gated_rccb.iterations == tiny().iterations);

  const auto loaded = gr::train::load_gated_rccb<float>(w);
  CHECK(loaded.config_path == dir + "/model.json");
  CHECK_FALSE(loaded.model->is_training());
  CHECK(same_weights(a, *loaded.model));
  // The loaded model runs as the original does.
  const auto in = inputs(7);
  CHECK(same_bits(gr::models::gated_rccb_infer(a, in).depth, gr::models::gated_rccb_infer(*loaded.model, in).depth));

  // --config: another file with more iterations.
  gr::train::RunConfig more = rc;
  more.model.gated_rccb.iterations = {1, 1, 2};
  gr::train::save_run_config(dir + "/more.json", more);
  const auto lm = gr::train::load_gated_rccb<float>(w, dir + "/more.json");
  CHECK(lm.model->config.iterations == std::vector<int64_t>{1, 1, 2});
  CHECK(same_weights(a, *lm.model));
  // A config of another architecture is refused by the weights' check.
  gr::train::RunConfig wide = rc;
  wide.model.gated_rccb.feature_channels = 24;
  wide.model.gated_rccb.attention_heads = 4;
  gr::train::save_run_config(dir + "/wide.json", wide);
  CHECK_GR_ERROR(gr::train::load_gated_rccb<float>(w, dir + "/wide.json"), "model.safetensors", "another configuration");
  // A CREStereo run configuration.
  gr::train::RunConfig cre;
  cre.model.name = gr::train::ModelKind::CREStereo;
  cre.losses.cs_training = false;
  cre.losses.c1 = cre.losses.c2 = 0;
  gr::train::save_run_config(dir + "/cre.json", cre);
  CHECK_GR_ERROR(gr::train::load_gated_rccb<float>(w, dir + "/cre.json"), "cre.json", "model.name is crestereo");
  // Missing and corrupt files.
  CHECK_GR_ERROR(gr::train::load_gated_rccb<float>(dir + "/none.safetensors"), "none.safetensors", "no such weights");
  fs::copy_file(w, dir + "/alone.safetensors");
  CHECK_GR_ERROR(gr::train::load_gated_rccb<float>(dir + "/alone.safetensors"), "alone.json", "no such config file",
                 "beside");
  iotest::write_bytes(dir + "/alone.json", "{\"model\": ");
  CHECK_GR_ERROR(gr::train::load_gated_rccb<float>(dir + "/alone.safetensors"), "alone.json");
  iotest::write_bytes(dir + "/junk.safetensors", "not a safetensors file");
  fs::copy_file(dir + "/model.json", dir + "/junk.json");
  CHECK_GR_ERROR(gr::train::load_gated_rccb<float>(dir + "/junk.safetensors"), "junk.safetensors");
  CHECK_GR_ERROR(gr::train::gated_rccb_config_path(dir + "/model.bin"), "model.bin", "<name>.safetensors");
  // run_config_for: a modality without the cross-spectral parts still gives a valid file.
  GatedRCCBConfig mono = tiny();
  mono.modality = gr::models::Modality::MonoGated;
  mono.full_resolution = mono.pose_refinement = mono.attention_fusion = false;
  CHECK_NOTHROW(gr::train::run_config_for(mono).validate());
  fs::remove_all(dir);
}
