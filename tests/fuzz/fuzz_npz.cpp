// libFuzzer target for io::load_npz (ZIP directory, stored/deflate members, CRC, the .npy member): every input
// is written to a file and read as float and as double, by key arr_0 and by listing its keys. The reader may only
// throw gatedrccb::Error; anything else is a finding (see README.md). Needs zlib: link with -lz.
#include <cstdint>
#include <string>

#include <gatedrccb/io/npz.hpp>

#include "fuzz_util.hpp"

namespace {
const std::string& input_path() {
  static const std::string p = fuzz::scratch_path("npz", ".npz");
  return p;
}
template <class T>
void read_as() {
  try {
    for (const auto& k : gatedrccb::io::npz_keys(input_path())) {
      fuzz::check_tensor(gatedrccb::io::load_npz<T>(input_path(), k.size() > 64 ? "arr_0" : k));
    }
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
