// The one translation unit that instantiates GatedRCCBStereo<float>'s constructor and forward for these tests.
#include "gated_rccb_fixture.hpp"

namespace grt {

std::unique_ptr<GatedRCCBStereo<float>> make_model(const GatedRCCBConfig& c, uint64_t seed) {
  gr::Generator gen(seed);
  return std::make_unique<GatedRCCBStereo<float>>(c, gen);
}

gr::models::GatedRCCBOutput<float> run_model(GatedRCCBStereo<float>& m, const GatedRCCBInputs<float>& in,
                                            bool unimodal) {
  return m.forward(in, unimodal);
}

}  // namespace grt
