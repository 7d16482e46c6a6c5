// GatedRCCBStereo as a training target: one backward of a loss on every output gives every parameter a finite
// gradient (each Table-3 row); the cpu configuration's forward is bitwise the same for 1 and 2 threads and a rerun.
#include <doctest/doctest.h>

#include <gatedrccb/core/parallel.hpp>

#include "gated_rccb_fixture.hpp"
#include "gradcheck.hpp"

using namespace grt;
using gr::models::BackboneKind;
using gr::models::Modality;

namespace {

// L1 on every disparity and the depth, plus the albedo/ambient maps and ξ.
TF loss_on_all(const gr::models::GatedRCCBOutput<float>& o) {
  TF l = gr::mean(gr::abs(o.depth)) * 1e-3f + gr::sum(o.xi * o.xi);
  for (auto& d : o.disparities) l = l + gr::mean(gr::abs(d - 2.f));
  if (o.albedo.defined()) l = l + gr::mean(o.albedo) + gr::mean(o.ambient);
  return l;
}

}  // namespace

TEST_CASE("GatedRCCBStereo: one backward reaches every parameter with a finite gradient (each Table-3 row)") {
  struct Row {
    const char* name;
    void (*edit)(GatedRCCBConfig&);
  };
  const Row rows[] = {
      {"full", [](GatedRCCBConfig&) {}},
      {"no-full-resolution", [](GatedRCCBConfig& c) { c.full_resolution = false; }},
      {"no-pose-refinement", [](GatedRCCBConfig& c) { c.pose_refinement = false; }},
      {"no-attention-fusion", [](GatedRCCBConfig& c) { c.attention_fusion = false; }},
      {"no-mpvit", [](GatedRCCBConfig& c) { c.backbone = BackboneKind::CREStereo; }},
      {"rccb-gated", [](GatedRCCBConfig& c) { c.modality = Modality::RccbGated; }},
      {"mono-gated",
       [](GatedRCCBConfig& c) {
         c.modality = Modality::MonoGated;
         c.full_resolution = c.pose_refinement = c.attention_fusion = false;
       }},
  };
  const auto in = random_inputs(2, 12, 20, 2, 21);
  for (const Row& r : rows) {
    INFO(std::string(r.name));
    GatedRCCBConfig c = tiny_config();
    r.edit(c);
    auto mp = make_model(c, 3);
    GatedRCCBStereo<float>& m = *mp;
    m.train();
    auto o = run_model(m, in);
    CHECK(int64_t(o.disparities.size()) == m.num_predictions());
    TF loss = loss_on_all(o);
    REQUIRE(all_finite(loss));
    loss.backward();
    int64_t missing = 0, nonfinite = 0, zero = 0;
    for (auto& p : m.named_parameters()) {
      const TF g = p.second.grad();
      if (!g.defined()) {
        ++missing;
        MESSAGE("no gradient: ", p.first);
        continue;
      }
      if (!all_finite(g)) ++nonfinite;
      if (gr::amax(gr::abs(g)).item() == 0.f) ++zero;
    }
    CHECK(missing == 0);
    CHECK(nonfinite == 0);
    // At initialisation only PoseNet's convs (weight and bias of each of its 3 layers) get exact zeros: every path
    // from them passes through its zero-initialised head.
    CHECK(zero == (c.cross_spectral() && c.pose_refinement ? 6 : 0));
    MESSAGE(std::string(r.name), ": ", m.named_parameters().size(), " parameter tensors, ", zero,
            " with an all-zero gradient");
  }
}

TEST_CASE("GatedRCCBStereo: the cpu configuration is bitwise the same for 1 and 2 threads and for a rerun") {
  const auto in = random_inputs(1, 12, 20, 3, 8);
  auto run = [&](int threads) {
    const int before = gr::get_num_threads();
    gr::set_num_threads(threads);
    // The preset as it is (its 1/4 level reaches the secondary modality at iterations 2 and 3).
    auto mp = make_model(GatedRCCBConfig::cpu(), 5);
    GatedRCCBStereo<float>& m = *mp;
    m.train();
    auto o = run_model(m, in);
    TF loss = loss_on_all(o);
    loss.backward();
    std::vector<TF> out = o.disparities;
    out.push_back(o.albedo);
    out.push_back(o.xi);
    for (auto& p : m.named_parameters()) out.push_back(p.second.grad());
    gr::set_num_threads(before);
    return out;
  };
  const auto a = run(1), b = run(2), c = run(2);
  REQUIRE(a.size() == b.size());
  REQUIRE(a.size() == c.size());
  bool same12 = true, rerun = true;
  for (size_t i = 0; i < a.size(); ++i) {
    same12 = same12 && same_bits(a[i], b[i]);
    rerun = rerun && same_bits(b[i], c[i]);
  }
  CHECK(same12);
  CHECK(rerun);
}

TEST_CASE("GatedRCCBStereo: a uni-modal forward ignores the RCCB pair and leaves the CSM without a gradient") {
  auto m = make_model(tiny_config(), 6);
  m->train();
  auto in = random_inputs(2, 12, 20, 2, 31);
  auto other = in;
  other.rccb_left = other.rccb_left * 0.5f;
  other.rccb_right = TF::zeros(in.rccb_right.shape());
  const auto a = run_model(*m, in, true), b = run_model(*m, other, true);
  REQUIRE(a.disparities.size() == b.disparities.size());
  for (size_t i = 0; i < a.disparities.size(); ++i) CHECK(same_bits(a.disparities[i], b.disparities[i]));
  CHECK(gr::amax(gr::abs(a.xi)).item() == 0.f);
  // The multi-modal forward does read them.
  const auto c = run_model(*m, in), d = run_model(*m, other);
  CHECK_FALSE(same_bits(c.disparities.back(), d.disparities.back()));
  // One backward of the uni-modal outputs: the CSM and the RCCB network get no gradient, the rest does.
  TF loss = loss_on_all(a);
  loss.backward();
  for (auto& p : m->named_parameters()) {
    INFO(p.first);
    const bool rccb_side = p.first.rfind("csm.", 0) == 0 || p.first.rfind("fnet_rccb.", 0) == 0;
    CHECK(p.second.grad().defined() == !rccb_side);
  }
  // Only stereo-rccb-gated has a uni-modal form.
  GatedRCCBConfig rg = tiny_config();
  rg.modality = Modality::RccbGated;
  auto mr = make_model(rg, 6);
  CHECK_GR_ERROR(run_model(*mr, in, true), "GatedRCCBStereo::forward", "uni-modal", "rccb-gated");
}
