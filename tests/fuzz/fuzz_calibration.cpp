// libFuzzer target for the calibration JSON readers (io::load_calibration, io::load_camera_info) and the gating
// block of this project's calibration (data::gating_from_json). Only gatedrccb::Error may come out; a crash, a
// sanitizer report (UBSan: float-to-int casts of huge numbers), another exception (nlohmann's type_error) or a
// stack overflow on deep nesting is a finding.
#include <cstdint>
#include <cstdlib>
#include <string>

#include <gatedrccb/data/own_layout.hpp>
#include <gatedrccb/io/calibration.hpp>

#include "fuzz_util.hpp"

namespace {
const std::string& input_path() {
  static const std::string p = fuzz::scratch_path("calibration", ".json");
  return p;
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (!fuzz::write_file(input_path(), data, size)) return 0;
  try {
    const auto c = gatedrccb::io::load_calibration(input_path());
    for (const auto& [name, cam] : c.cameras)
      if (cam.width <= 0 || cam.height <= 0) std::abort();
  } catch (const gatedrccb::Error&) {
  }
  try {
    gatedrccb::io::load_camera_info(input_path());
  } catch (const gatedrccb::Error&) {
  }
  try {
    const auto j = gatedrccb::io::load_json(input_path(), "fuzz");
    if (j.is_object() && j.contains("extra") && j["extra"].is_object() && j["extra"].contains("gating"))
      gatedrccb::data::gating_from_json(j["extra"]["gating"], input_path());
    else
      gatedrccb::data::gating_from_json(j, input_path());
  } catch (const gatedrccb::Error&) {
  }
  return 0;
}
