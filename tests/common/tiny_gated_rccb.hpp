// The smallest Gated-RCCB model the tests that run it end to end use (inference, weight files, the trainer): the cpu
// preset with CREStereo-encoder backbones of 8/8/16 channels, 16-channel features, 2 heads, one iteration per level
// and an 8-wide PoseNet; the rig's RCCB at 3× the gated resolution as the simulator writes it (change
// resolution_ratio for other inputs).
#pragma once

#include <gatedrccb/models/gated_rccb_config.hpp>

namespace clitest {

inline gatedrccb::models::GatedRCCBConfig tiny_gated_rccb() {
  gatedrccb::models::GatedRCCBConfig c = gatedrccb::models::GatedRCCBConfig::cpu();
  c.backbone = gatedrccb::models::BackboneKind::CREStereo;
  c.encoder_stem = 8;
  c.encoder_layers = {8, 8, 16};
  c.feature_channels = 16;
  c.attention_heads = 2;
  c.iterations = {1, 1, 1};
  c.posenet_hidden = 8;
  return c;
}

}  // namespace clitest
