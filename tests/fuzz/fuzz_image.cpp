// libFuzzer target for io::load_image and io::image_info (PNG 8/16-bit and JPEG through stb, TIFF through libtiff).
// The first input byte picks the file name's extension (.png / .tif / .jpg; the readers sniff the magic bytes, so
// the name only matters to error messages), the rest is the file. Only gatedrccb::Error may come out; a crash, a
// sanitizer report, another exception or an allocation the file cannot back (-malloc_limit_mb) is a finding.
#include <cstdint>
#include <cstdlib>
#include <string>

#include <gatedrccb/io/image.hpp>

#include "fuzz_util.hpp"

namespace {
std::string input_path(int kind) {
  static const char* ext[3] = {".png", ".tif", ".jpg"};
  return fuzz::scratch_path("image", ext[kind]);
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const std::string path = input_path(data[0] % 3);
  if (!fuzz::write_file(path, data + 1, size - 1)) return 0;
  try {
    const gatedrccb::io::ImageInfo info = gatedrccb::io::image_info(path);
    if (info.width < 1 || info.height < 1 || info.channels < 1) std::abort();
  } catch (const gatedrccb::Error&) {
  }
  try {
    auto t = gatedrccb::io::load_image<float>(path);
    if (t.dim() != 3 || t.numel() != gatedrccb::shape_numel(t.shape())) std::abort();
    volatile float sink = 0;
    const float* p = t.data();
    for (int64_t i = 0; i < t.numel(); ++i) sink = sink + p[i];
  } catch (const gatedrccb::Error&) {
  }
  std::remove(path.c_str());
  return 0;
}
