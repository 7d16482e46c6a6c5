// GatedRCCBStereo: every valid combination of the paper's Table-3 switches, targets and backbones builds and runs at
// a tiny size; each switch changes the graph as documented (submodules present or absent); switches that cannot
// apply to a modality are errors that say why; bad inputs are errors that name the input and its shape.
#include <doctest/doctest.h>

#include <vector>

#include "gated_rccb_fixture.hpp"
#include "gradcheck.hpp"

using namespace grt;
using gr::models::BackboneKind;
using gr::models::Camera;
using gr::models::Modality;

namespace {

std::vector<GatedRCCBConfig> all_combinations() {
  std::vector<GatedRCCBConfig> out;
  for (Modality m : {Modality::StereoRccbGated, Modality::StereoGated, Modality::StereoRccb, Modality::RccbGated,
                     Modality::MonoGated})
    for (Camera t : {Camera::GatedLeft, Camera::GatedRight, Camera::RccbLeft, Camera::RccbRight})
      for (BackboneKind b : {BackboneKind::MPViT, BackboneKind::CREStereo})
        for (int bits = 0; bits < 8; ++bits) {
          GatedRCCBConfig c = tiny_config();
          c.modality = m;
          c.target = t;
          c.backbone = b;
          c.full_resolution = bits & 1;
          c.pose_refinement = bits & 2;
          c.attention_fusion = bits & 4;
          c.albedo_head = c.uses_gated();
          try {
            c.validate();
          } catch (const gr::Error&) {
            continue;
          }
          out.push_back(c);
        }
  return out;
}

}  // namespace

TEST_CASE("GatedRCCBStereo: every valid switch combination builds and runs (eval, tiny inputs)") {
  const auto combos = all_combinations();
  // 5 modalities: stereo-rccb-gated 4 targets × 2 backbones × 8 switch settings, rccb-gated 2 × 2 × 8,
  // stereo-gated and stereo-rccb 2 × 2, mono-gated 1 × 2.
  CHECK(combos.size() == 64 + 32 + 4 + 4 + 2);
  const auto in = random_inputs(1, 12, 20, 2, 5);
  for (const auto& c : combos) {
    INFO(to_string(c.modality), " ", to_string(c.target), " ", to_string(c.backbone), " fr=", c.full_resolution,
         " pose=", c.pose_refinement, " att=", c.attention_fusion);
    auto mp = make_model(c, 1);
    GatedRCCBStereo<float>& m = *mp;
    m.eval();
    auto o = run_model(m, in);
    const bool gated_target = gr::models::is_gated(c.target);
    const int64_t s = gated_target ? c.scale() : 1;
    const int64_t H = gated_target ? 12 * s : 24, W = gated_target ? 20 * s : 40;
    REQUIRE(o.disparities.size() == 1);
    CHECK(o.disparities[0].shape() == gr::Shape{1, 1, H, W});
    CHECK(o.depth.shape() == gr::Shape{1, 1, H, W});
    CHECK(all_finite(o.disparities[0]));
    CHECK(all_finite(o.depth));
    CHECK(o.xi.shape() == gr::Shape{1, 6});
    if (c.albedo_head) {
      CHECK(o.albedo.shape() == gr::Shape{1, 1, 12, 20});
      CHECK(o.ambient.shape() == gr::Shape{1, 1, 12, 20});
    }
    // The graph of each switch.
    CHECK(has_name(m, "fnet_gated.") == c.uses_gated());
    CHECK(has_name(m, "fnet_rccb.") == c.uses_rccb());
    CHECK(has_name(m, "fnet_gated.backbone.") == (c.uses_gated() && c.backbone == BackboneKind::MPViT));
    CHECK(has_name(m, "fnet_gated.layer1.") == (c.uses_gated() && c.backbone == BackboneKind::CREStereo));
    CHECK(has_name(m, "csm.") == c.cross_spectral());
    CHECK(has_name(m, "csm.posenet.") == (c.cross_spectral() && c.pose_refinement));
    CHECK(has_name(m, "csm.fusion.a_u.") == (c.cross_spectral() && c.attention_fusion));
    CHECK(has_name(m, "csm.fusion.proj.") == (c.cross_spectral() && !c.attention_fusion));
    CHECK(has_name(m, "self_att_fn.") == c.target_pair());
    CHECK(has_name(m, "mono_corr.") == (c.modality == Modality::MonoGated));
    CHECK(has_name(m, "conv_offset_16.") == (c.modality != Modality::MonoGated));
    if (!c.pose_refinement) CHECK(gr::amax(gr::abs(o.xi)).item() == 0.f);
  }
}

TEST_CASE("GatedRCCBConfig: a switch that cannot apply to the modality is an error that says why") {
  auto bad = [](auto edit, std::initializer_list<const char*> frags) {
    GatedRCCBConfig c = tiny_config();
    edit(c);
    std::vector<std::string> f(frags.begin(), frags.end());
    bool thrown = false;
    try {
      make_model(c, 1);
    } catch (const gr::Error& e) {
      thrown = true;
      for (auto& x : f) CHECK_MESSAGE(std::string(e.what()).find(x) != std::string::npos, e.what(), " lacks ", x);
    }
    CHECK(thrown);
  };
  bad([](GatedRCCBConfig& c) { c.modality = Modality::StereoGated; }, {"GatedRCCBConfig", "full_resolution", "stereo-gated"});
  bad([](GatedRCCBConfig& c) {
        c.modality = Modality::MonoGated;
        c.full_resolution = false;
      },
      {"pose_refinement", "mono-gated"});
  bad([](GatedRCCBConfig& c) {
        c.modality = Modality::StereoRccb;
        c.target = Camera::RccbLeft;
        c.full_resolution = c.pose_refinement = false;
        c.albedo_head = false;
      },
      {"attention_fusion", "stereo-rccb"});
  bad([](GatedRCCBConfig& c) {
        c.modality = Modality::StereoRccb;
        c.target = Camera::RccbLeft;
        c.full_resolution = c.pose_refinement = c.attention_fusion = false;
      },
      {"albedo_head", "stereo-rccb"});
  bad([](GatedRCCBConfig& c) { c.modality = Modality::RccbGated, c.target = Camera::GatedRight; },
      {"rccb-gated", "gated-right", "left camera"});
  bad([](GatedRCCBConfig& c) {
        c.modality = Modality::StereoGated;
        c.full_resolution = c.pose_refinement = c.attention_fusion = false;
        c.target = Camera::RccbLeft;
      },
      {"stereo-gated", "rccb-left", "gated-left or gated-right"});
  bad([](GatedRCCBConfig& c) { c.feature_channels = 30; }, {"feature_channels"});
  bad([](GatedRCCBConfig& c) { c.iterations = {1, 1}; }, {"iterations"});
  bad([](GatedRCCBConfig& c) { c.mpvit = "huge"; }, {"mpvit", "huge"});
  CHECK_THROWS_AS(gr::models::parse_modality("stereo"), gr::Error);
  CHECK(gr::models::parse_modality("rccb-gated") == Modality::RccbGated);
  CHECK(gr::models::parse_camera("rccb-right") == Camera::RccbRight);
}

TEST_CASE("GatedRCCBStereo::forward: missing or inconsistent inputs name the input and its shape") {
  auto mp = make_model(tiny_config(), 2);
  GatedRCCBStereo<float>& m = *mp;
  m.eval();
  auto in = random_inputs(1, 12, 20, 2, 5);
  auto expect = [&](GatedRCCBInputs<float> x, std::initializer_list<const char*> frags) {
    std::vector<std::string> f(frags.begin(), frags.end());
    bool thrown = false;
    try {
      run_model(m, x);
    } catch (const gr::Error& e) {
      thrown = true;
      for (auto& s : f) CHECK_MESSAGE(std::string(e.what()).find(s) != std::string::npos, e.what(), " lacks ", s);
    }
    CHECK(thrown);
  };
  auto a = in;
  a.rccb_right = TF();
  expect(a, {"GatedRCCBStereo::forward", "rccb_right"});
  a = in;
  a.gated_right = TF::zeros({1, 5, 12, 21});
  expect(a, {"gated_right", "[1,5,12,21]"});
  a = in;
  a.gated_left = TF::zeros({1, 4, 12, 20});
  expect(a, {"gated_left", "N×5×H×W"});
  a = in;
  a.K_rccb = TF::zeros({2, 3, 3});
  expect(a, {"K_rccb", "[2,3,3]"});
  a = in;
  a.baseline_gated = TF::zeros({3});
  expect(a, {"baseline_gated"});
}
