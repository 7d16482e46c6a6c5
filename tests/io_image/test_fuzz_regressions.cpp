// Regression tests for what the fuzz targets (tests/fuzz/fuzz_calibration.cpp, fuzz_splits.cpp) found: each input
// must now be refused with a gatedrccb::Error naming the reader and the file, instead of UB, a foreign exception,
// a stack overflow or a silently accepted empty id.
#include <doctest/doctest.h>

#include <cstdio>
#include <string>
#include <sys/stat.h>

#include <gatedrccb/data/own_layout.hpp>
#include <gatedrccb/io/calibration.hpp>
#include <gatedrccb/io/image.hpp>

#include "gradcheck.hpp"

using namespace gatedrccb;

namespace {
void write_bytes(const std::string& p, const std::string& s) {
  std::FILE* f = std::fopen(p.c_str(), "wb");
  REQUIRE(f);
  std::fwrite(s.data(), 1, s.size(), f);
  std::fclose(f);
}
const char* kSlices =
    "\"slices\":[{\"amplitude\":1,\"delay_m\":3,\"gate_m\":30,\"pulse_m\":10,\"dark_level\":0.01},"
    "{\"amplitude\":1,\"delay_m\":20,\"gate_m\":40,\"pulse_m\":10,\"dark_level\":0.01},"
    "{\"amplitude\":1,\"delay_m\":45,\"gate_m\":60,\"pulse_m\":10,\"dark_level\":0.01}]";
}  // namespace

TEST_CASE("fuzz regression: a camera size beyond int64 is refused before the conversion (was UB)") {
  const std::string p = "/tmp/gatedrccb_fuzzreg_size.json";
  write_bytes(p, "{\"cameras\":{\"a\":{\"width\":1e300,\"height\":5}}}");
  CHECK_GR_ERROR(io::load_calibration(p), "load_calibration:", "fuzzreg_size");
  CHECK_GR_ERROR(io::load_calibration(p), "load_calibration:", "bad image size");
  write_bytes(p, "{\"width\":-1e300,\"height\":5}");
  CHECK_GR_ERROR(io::load_camera_info(p), "load_calibration:", "bad image size");
  std::remove(p.c_str());
}

TEST_CASE("fuzz regression: deeply nested JSON is refused, not a stack overflow") {
  const std::string p = "/tmp/gatedrccb_fuzzreg_deep.json";
  write_bytes(p, "{\"cameras\":{},\"extra\":" + std::string(30000, '[') + std::string(30000, ']') + "}");
  CHECK_GR_ERROR(io::load_calibration(p), "load_calibration:", "nested deeper than 64");
  CHECK_GR_ERROR(io::load_json(p), "load_json:", "fuzzreg_deep");
  // 64 levels are still fine.
  write_bytes(p, "{\"cameras\":{},\"extra\":" + std::string(62, '[') + std::string(62, ']') + "}");
  CHECK(io::load_calibration(p).cameras.empty());
  std::remove(p.c_str());
}

TEST_CASE("fuzz regression: a non-number Chebyshev coefficient throws gatedrccb::Error (was nlohmann::type_error)") {
  const std::string p = "/tmp/gatedrccb_fuzzreg_cheb.json";
  write_bytes(p, std::string("{") + kSlices +
                     ",\"chebyshev\":[[1,0,0,0,0,0,\"x\"],[1,0,0,0,0,0,0],[1,0,0,0,0,0,0]]}");
  const auto j = io::load_json(p);
  CHECK_GR_ERROR(data::gating_from_json(j, p), "load_calibration:", "chebyshev[0][6]");
  CHECK_GR_ERROR(data::gating_from_json(j, p), "load_calibration:", "fuzzreg_cheb");
  std::remove(p.c_str());
}

TEST_CASE("fuzz regression: a split line without a frame id is refused (was an entry with an empty id)") {
  const std::string root = "/tmp/gatedrccb_fuzzreg_split";
  ::mkdir(root.c_str(), 0755);
  ::mkdir((root + "/splits").c_str(), 0755);
  write_bytes(root + "/splits/all.txt", "000001 day\n day\n000002 night\n");
  CHECK_GR_ERROR(data::read_split(root, "all"), "read_split:", "has no frame id");
  CHECK_GR_ERROR(data::read_split(root, "all"), "read_split:", "splits/all.txt");
  write_bytes(root + "/splits/all.txt", "000001 day\n000002 night\n");
  CHECK(data::read_split(root, "all").size() == 2);
  std::remove((root + "/splits/all.txt").c_str());
}

TEST_CASE("fuzz regression: a PNG whose deflate stream never ends is refused before stb inflates it") {
  // fuzz_image's find: a 3×2 16-bit grey PNG with a 22-byte IDAT whose stream does not terminate; the system stb
  // read zero bits past its end and asked for 1 GiB.
  const std::string png(
      "\x89\x50\x4e\x47\x0d\x0a\x1a\x0a\x00\x00\x00\x0d\x49\x48\x44\x52\x00\x00\x00\x03\x00\x00\x00\x02"
      "\x10\x00\x00\x00\x00\xe8\x8f\xe5\x85\x41\x00\x00\x16\x49\x44\x41\x54\x78\x9c\x63\x60\x60\x60\x48"
      "\x61\x38\xc1\xc0\xa8\xc3\x38\x81\xf1\x0b\x00\x0d\xc2\x02\xe0\x7f\xb6\x0f\xa4\x00\x00\x00\x00\x49"
      "\x45\x4e\x44\xae\x42\x60\x82",
      79);
  const std::string p = "/tmp/gatedrccb_fuzzreg_endless.png";
  write_bytes(p, png);
  CHECK_GR_ERROR(io::load_image<float>(p), "load_image:", "deflate stream does not end");
  CHECK_GR_ERROR(io::load_image<float>(p), "load_image:", "fuzzreg_endless.png");
  // A well-formed PNG of the same size still loads.
  Tensor<float> img = Tensor<float>::zeros({1, 2, 3});
  io::save_png16(p, img);
  CHECK(io::load_image<float>(p).shape() == Shape{1, 2, 3});
  std::remove(p.c_str());
}

TEST_CASE("fuzz regression: a TIFF header claiming 32768x4096 samples does not allocate them before decoding") {
  // 130 bytes: an uncompressed 8-bit strip of 4 bytes for a 32768×4096 image; the reader allocated 512 MiB first.
  const std::string tif(
      "\x49\x49\x2a\x00\x0c\x00\x00\x00\x00\x00\x00\x00\x09\x00\x00\x01\x04\x00\x01\x00\x00\x00\x00\x80"
      "\x00\x00\x01\x01\x04\x00\x01\x00\x00\x00\x00\x10\x00\x00\x02\x01\x03\x00\x01\x00\x00\x00\x08\x00"
      "\x00\x00\x03\x01\x03\x00\x01\x00\x00\x00\x01\x00\x00\x00\x06\x01\x03\x00\x01\x00\x00\x00\x01\x00"
      "\x00\x00\x11\x01\x04\x00\x01\x00\x00\x00\x08\x00\x00\x00\x15\x01\x03\x00\x01\x00\x00\x00\x01\x00"
      "\x00\x00\x16\x01\x04\x00\x01\x00\x00\x00\x00\x10\x00\x00\x17\x01\x04\x00\x01\x00\x00\x00\x04\x00"
      "\x00\x00\x00\x00\x00\x00",
      126);
  const std::string p = "/tmp/gatedrccb_fuzzreg_huge.tif";
  write_bytes(p, tif);
  CHECK_GR_ERROR(io::load_image<float>(p), "load_image:", "truncated TIFF at row 0");
  CHECK_GR_ERROR(io::load_image<float>(p), "load_image:", "fuzzreg_huge.tif");
  std::remove(p.c_str());
}
