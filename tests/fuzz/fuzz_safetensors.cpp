// libFuzzer target for io::read_safetensors: every input is written to a file and read as float and as double. The
// reader may only throw gatedrccb::Error; a crash, a sanitizer report, any other exception (e.g. from the JSON
// library), an allocation the file cannot back (ASan's malloc limit) or a tensor whose size disagrees with its shape
// is a finding. See README.md.
#include <cstdint>
#include <string>

#include <gatedrccb/io/safetensors.hpp>

#include "fuzz_util.hpp"

namespace {
const std::string& input_path() {
  static const std::string p = fuzz::scratch_path("safetensors", ".safetensors");
  return p;
}
template <class T>
void read_as() {
  try {
    for (auto& kv : gatedrccb::io::read_safetensors<T>(input_path()).tensors) fuzz::check_tensor(kv.second);
  } catch (const gatedrccb::Error&) {
  }
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (!fuzz::write_file(input_path(), data, size)) return 0;
  read_as<float>();
  read_as<double>();
  return 0;
}
