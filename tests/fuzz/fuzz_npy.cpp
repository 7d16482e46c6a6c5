// libFuzzer target for io::load_npy: every input is written to a file and read as float and as double. The reader
// may only throw gatedrccb::Error; a crash, a sanitizer report, any other exception, an allocation the file cannot
// back (ASan's malloc limit) or a tensor whose size disagrees with its shape is a finding. See README.md.
#include <cstdint>
#include <string>

#include <gatedrccb/io/npy.hpp>

#include "fuzz_util.hpp"

namespace {
const std::string& input_path() {
  static const std::string p = fuzz::scratch_path("npy", ".npy");
  return p;
}
template <class T>
void read_as() {
  try {
    fuzz::check_tensor(gatedrccb::io::load_npy<T>(input_path()));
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
