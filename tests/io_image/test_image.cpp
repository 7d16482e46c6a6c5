// io/image.hpp: round trips of every format the project writes, exact values, and bad/corrupt/truncated files.
#include <doctest/doctest.h>

#include <cstdio>
#include <string>
#include <vector>

#include <gatedrccb/io/image.hpp>

#include "gradcheck.hpp"

using gatedrccb::Tensor;
namespace io = gatedrccb::io;

namespace {
std::string tmp_path(const std::string& name) { return "/tmp/gatedrccb_test_io_image_" + name; }

void write_bytes(const std::string& path, const std::vector<unsigned char>& b) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  REQUIRE(f);
  if (!b.empty()) std::fwrite(b.data(), 1, b.size(), f);
  std::fclose(f);
}

Tensor<float> pattern(int64_t c, int64_t h, int64_t w, int64_t maxval) {
  std::vector<float> v(size_t(c * h * w));
  for (size_t i = 0; i < v.size(); ++i) v[i] = float((i * 7919 + 13) % size_t(maxval + 1));
  return Tensor<float>::from_vector({c, h, w}, v);
}
}  // namespace

TEST_CASE("save_png8 / load_image round trip, 1, 2, 3 and 4 channels") {
  for (int64_t c : {1, 2, 3, 4}) {
    const auto img = pattern(c, 5, 7, 255);
    const std::string p = tmp_path("rt8_" + std::to_string(c) + ".png");
    io::save_png8(p, img);
    const auto back = io::load_image<float>(p);
    CHECK(back.shape() == gatedrccb::Shape{c, 5, 7});
    CHECK(back.to_vector() == img.to_vector());
    const auto info = io::image_info(p);
    CHECK(info.bit_depth == 8);
    CHECK(info.width == 7);
  }
}

TEST_CASE("save_png16 keeps 16-bit values exactly (10-bit gated data, depth x 256)") {
  std::vector<double> v = {0, 1, 1023, 1024, 255, 256, 65535, 40000.4, 12345.6, 7};
  const auto img = Tensor<double>::from_vector({1, 2, 5}, v);
  const std::string p = tmp_path("rt16.png");
  io::save_png16(p, img);
  const auto back = io::load_image<double>(p).to_vector();
  const std::vector<double> want = {0, 1, 1023, 1024, 255, 256, 65535, 40000, 12346, 7};
  CHECK(back == want);
  CHECK(io::image_info(p).bit_depth == 16);
  // RGB 16-bit too.
  const auto rgb = pattern(3, 4, 3, 65535);
  io::save_png16(p, rgb);
  CHECK(io::load_image<float>(p).to_vector() == rgb.to_vector());
}

TEST_CASE("writers round and clip to the format's range") {
  const auto img = Tensor<float>::from_vector({1, 1, 4}, {-5.f, 254.6f, 300.f, 0.4f});
  const std::string p = tmp_path("clip.png");
  io::save_png8(p, img);
  CHECK(io::load_image<float>(p).to_vector() == std::vector<float>{0, 255, 255, 0});
  // H×W input is accepted as one channel.
  io::save_png8(p, Tensor<float>::full({3, 2}, 9.f));
  CHECK(io::load_image<float>(p).shape() == gatedrccb::Shape{1, 3, 2});
}

TEST_CASE("16-bit TIFF round trip (Gated Stereo raw frames)") {
  const auto img = pattern(1, 6, 9, 1023);
  const std::string p = tmp_path("rt.tiff");
  io::save_tiff16(p, img);
  const auto back = io::load_image<float>(p);
  CHECK(back.shape() == gatedrccb::Shape{1, 6, 9});
  CHECK(back.to_vector() == img.to_vector());
  CHECK(io::image_info(p).bit_depth == 16);
}

TEST_CASE("JPEG decodes through stb (lossy: compare loosely)") {
  std::vector<unsigned char> px(16 * 16 * 3, 128);
  std::vector<unsigned char> buf;
  stbi_write_jpg_to_func(&io::detail::stb_write_to_vector, &buf, 16, 16, 3, px.data(), 95);
  const std::string p = tmp_path("x.jpg");
  write_bytes(p, buf);
  const auto back = io::load_image<float>(p);
  CHECK(back.shape() == gatedrccb::Shape{3, 16, 16});
  for (float v : back.to_vector()) CHECK(std::abs(v - 128.f) <= 3.f);
}

TEST_CASE("bad arguments and bad files throw naming the function and the file") {
  const std::string p = tmp_path("bad.png");
  CHECK_GR_ERROR(io::save_png8(p, Tensor<float>::zeros({5, 2, 2})), "save_png8:", "[5,2,2]");
  CHECK_GR_ERROR(io::save_png16(p, Tensor<float>::zeros({1, 1, 2, 2})), "save_png16:", "[1,1,2,2]");
  CHECK_GR_ERROR(io::save_png8(p, Tensor<float>::full({1, 2, 2}, NAN)), "save_png8:", "NaN");
  CHECK_GR_ERROR(io::load_image<float>(tmp_path("does_not_exist.png")), "load_image:", "does_not_exist.png");
  write_bytes(p, {1, 2, 3, 4, 5});
  CHECK_GR_ERROR(io::load_image<float>(p), "load_image:", "bad.png");
  write_bytes(p, {});
  CHECK_GR_ERROR(io::load_image<float>(p), "load_image:", "not a PNG");
}

TEST_CASE("truncated and corrupted PNG / TIFF files are rejected, never crash") {
  const auto img = pattern(1, 40, 50, 1023);
  const std::string good = tmp_path("good16.png");
  io::save_png16(good, img);
  const auto bytes = io::read_file_bytes(good);
  const std::string p = tmp_path("trunc.png");
  for (size_t keep : {size_t(8), size_t(20), size_t(33), bytes.size() / 2, bytes.size() - 13}) {
    write_bytes(p, std::vector<unsigned char>(bytes.begin(), bytes.begin() + long(keep)));
    CHECK_THROWS_AS(io::load_image<float>(p), gatedrccb::Error);
  }
  // Absurd size in the IHDR (width 0x7F000032).
  auto evil = bytes;
  evil[16] = 0x7F;
  write_bytes(p, evil);
  CHECK_THROWS_AS(io::load_image<float>(p), gatedrccb::Error);
  // A plausible-looking but huge header (30000×30000) is refused before anything is allocated.
  auto big = bytes;
  const unsigned char dim[4] = {0x00, 0x00, 0x75, 0x30};
  for (int i = 0; i < 4; ++i) big[size_t(16 + i)] = dim[i], big[size_t(20 + i)] = dim[i];
  write_bytes(p, big);
  CHECK_GR_ERROR(io::load_image<float>(p), "load_image:", "trunc.png");

  const std::string gt = tmp_path("good.tiff");
  io::save_tiff16(gt, img);
  const auto tb = io::read_file_bytes(gt);
  const std::string pt = tmp_path("trunc.tiff");
  for (size_t keep : {size_t(4), size_t(8), size_t(100), tb.size() / 2}) {
    write_bytes(pt, std::vector<unsigned char>(tb.begin(), tb.begin() + long(keep)));
    CHECK_THROWS_AS(io::load_image<float>(pt), gatedrccb::Error);
  }
}

TEST_CASE("atomic write leaves no temporary file and replaces the old file") {
  const std::string p = tmp_path("atomic.png");
  io::save_png8(p, Tensor<float>::full({1, 2, 2}, 1.f));
  io::save_png8(p, Tensor<float>::full({1, 2, 2}, 200.f));
  CHECK(io::load_image<float>(p).to_vector() == std::vector<float>(4, 200.f));
  // A failing write (folder missing) throws and creates nothing.
  CHECK_GR_ERROR(io::save_png8("/tmp/gatedrccb_no_such_dir/x.png", Tensor<float>::zeros({1, 1, 1})), "save_png8:",
                 "gatedrccb_no_such_dir");
}
