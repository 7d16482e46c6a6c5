// .pfm: round trips (bitwise, with inf and NaN), the writer's bytes, files written byte by byte (big-endian,
// bottom-to-top rows, the whitespace real files have) and every size and header error at its boundary.
#include <doctest/doctest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include <gatedrccb/core.hpp>
#include <gatedrccb/io/atomic_file.hpp>
#include <gatedrccb/io/pfm.hpp>

#include "../io_files/io_test_util.hpp"
#include "gradcheck.hpp"

using gatedrccb::Shape;
using gatedrccb::Tensor;
namespace io = gatedrccb::io;
using namespace iotest;

namespace {

std::string be_f32(float v) {
  std::string s = f32(v);
  return std::string{s[3], s[2], s[1], s[0]};
}

std::vector<uint32_t> bits(const Tensor<float>& t) {
  std::vector<uint32_t> out;
  for (float v : t.to_vector()) {
    uint32_t u;
    std::memcpy(&u, &v, 4);
    out.push_back(u);
  }
  return out;
}

std::string floats(int n, float start = 0) {
  std::string s;
  for (int i = 0; i < n; ++i) s += f32(start + float(i));
  return s;
}

}  // namespace

TEST_CASE("pfm round trip: 1 and 3 channels, bitwise, with inf, NaN and -0") {
  gatedrccb::Generator gen(3);
  const float inf = std::numeric_limits<float>::infinity(), nan = std::numeric_limits<float>::quiet_NaN();
  for (Shape s : {Shape{1, 5, 7}, Shape{3, 4, 6}, Shape{1, 1, 1}, Shape{3, 1, 9}, Shape{1, 9, 1}}) {
    CAPTURE(gatedrccb::shape_str(s));
    Tensor<float> a = Tensor<float>::randn(s, gen);
    a.data()[0] = inf;
    if (a.numel() > 2) a.data()[1] = -inf, a.data()[2] = nan;
    if (a.numel() > 3) a.data()[3] = -0.0f;
    io::save_pfm(tmp_path("rt.pfm"), a);
    const Tensor<float> b = io::load_pfm<float>(tmp_path("rt.pfm"));
    CHECK(b.shape() == s);
    CHECK(bits(b) == bits(a));
    CHECK(read_bytes(tmp_path("rt.pfm")).substr(0, 2) == (s[0] == 3 ? "PF" : "Pf"));
  }
  // H×W writes "Pf" and reads back as 1×H×W; a double tensor is written as float32 and read back as double.
  const Tensor<float> hw = Tensor<float>::randn({3, 5}, gen);
  io::save_pfm(tmp_path("hw.pfm"), hw);
  const Tensor<float> hw1 = io::load_pfm<float>(tmp_path("hw.pfm"));
  CHECK(hw1.shape() == Shape{1, 3, 5});
  CHECK(hw1.to_vector() == hw.to_vector());
  io::save_pfm(tmp_path("d.pfm"), Tensor<double>::from_vector({1, 1, 2}, {0.1, 2.5}));
  const Tensor<double> d = io::load_pfm<double>(tmp_path("d.pfm"));
  CHECK(d.to_vector() == std::vector<double>{double(0.1f), 2.5});
  // A non-contiguous view is written in its logical order.
  const auto m = Tensor<float>::from_vector({2, 3}, {1, 2, 3, 4, 5, 6});
  io::save_pfm(tmp_path("t.pfm"), Tensor<float>::make_view(m, {3, 2}, {1, 3}, 0));
  CHECK(io::load_pfm<float>(tmp_path("t.pfm")).to_vector() == std::vector<float>{1, 4, 2, 5, 3, 6});
}

TEST_CASE("pfm: the writer's bytes (little-endian, scale -1.0, bottom row first)") {
  io::save_pfm(tmp_path("w1.pfm"), Tensor<float>::from_vector({1, 2, 3}, {1, 2, 3, 4, 5, 6}));
  CHECK(read_bytes(tmp_path("w1.pfm")) ==
        "Pf\n3 2\n-1.0\n" + f32(4) + f32(5) + f32(6) + f32(1) + f32(2) + f32(3));
  // 3 channels are interleaved per pixel: R G B of pixel (x=0), then of pixel (x=1).
  io::save_pfm(tmp_path("w3.pfm"), Tensor<float>::from_vector({3, 1, 2}, {1, 2, 10, 20, 100, 200}));
  CHECK(read_bytes(tmp_path("w3.pfm")) ==
        "PF\n2 1\n-1.0\n" + f32(1) + f32(10) + f32(100) + f32(2) + f32(20) + f32(200));
}

TEST_CASE("pfm: files written byte by byte") {
  SUBCASE("2x3 Pf: rows are stored bottom to top") {
    // width 3, height 2: the file's first row (1 2 3) is the image's bottom row.
    write_bytes(tmp_path("r.pfm"), "Pf\n3 2\n-1.0\n" + f32(1) + f32(2) + f32(3) + f32(4) + f32(5) + f32(6));
    const auto t = io::load_pfm<float>(tmp_path("r.pfm"));
    CHECK(t.shape() == Shape{1, 2, 3});
    CHECK(t.to_vector() == std::vector<float>{4, 5, 6, 1, 2, 3});
  }
  SUBCASE("big-endian PF (positive scale), known bytes") {
    // 2x1, pixel 0 = (1.5, -2, 0.25), pixel 1 = (inf, 3, 1e30); bytes of 1.5f big-endian are 3F C0 00 00.
    const std::string data = be_f32(1.5f) + be_f32(-2) + be_f32(0.25f) +
                             be_f32(std::numeric_limits<float>::infinity()) + be_f32(3) + be_f32(1e30f);
    CHECK(data.substr(0, 4) == std::string("\x3F\xC0\x00\x00", 4));
    write_bytes(tmp_path("be.pfm"), "PF\n2 1\n1.0\n" + data);
    const auto t = io::load_pfm<float>(tmp_path("be.pfm"));
    CHECK(t.shape() == Shape{3, 1, 2});
    CHECK(t.to_vector() ==
          std::vector<float>{1.5f, std::numeric_limits<float>::infinity(), -2, 3, 0.25f, 1e30f});
  }
  SUBCASE("scale magnitude is ignored; -0.5 is little-endian") {
    write_bytes(tmp_path("s.pfm"), "Pf\n1 1\n-0.5\n" + f32(7));
    CHECK(io::load_pfm<float>(tmp_path("s.pfm")).item() == 7);
    write_bytes(tmp_path("s2.pfm"), "Pf\n1 1\n2e0\n" + be_f32(7));
    CHECK(io::load_pfm<float>(tmp_path("s2.pfm")).item() == 7);
  }
  SUBCASE("whitespace of real files") {
    for (std::string head : {"Pf\n2 2\n-1\n", "Pf\n2  2\n-1.000000\n", "Pf 2 2 -1 ", "Pf\n2\n2\n-1\n",
                             "Pf\r\n2 2\r\n-1.0\r\n", "Pf\n\t2 2 \n  -1\n"}) {
      CAPTURE(head);
      write_bytes(tmp_path("ws.pfm"), head + floats(4, 1));
      CHECK(io::load_pfm<float>(tmp_path("ws.pfm")).to_vector() == std::vector<float>{3, 4, 1, 2});
    }
    // The single character after the scale ends the header: data that starts with a byte 0x20 is data.
    float v;
    std::memcpy(&v, "\x20\x20\x20\x20", 4);
    write_bytes(tmp_path("sp.pfm"), "Pf\n1 1\n-1\n" + f32(v));
    CHECK(io::load_pfm<float>(tmp_path("sp.pfm")).item() == v);
    // CR LF after the scale only when the data then fills the file exactly; otherwise the LF is data.
    std::memcpy(&v, "\x0a\x00\x00\x00", 4);
    write_bytes(tmp_path("lf.pfm"), "Pf\n1 1\n-1\r" + f32(v));
    CHECK(io::load_pfm<float>(tmp_path("lf.pfm")).item() == v);
  }
}

TEST_CASE("pfm: data size errors at the exact boundaries name the file and both byte counts") {
  const std::string head = "Pf\n3 2\n-1.0\n";  // 12 bytes, then 24 of data
  write_bytes(tmp_path("ok.pfm"), head + floats(6));
  CHECK(io::load_pfm<float>(tmp_path("ok.pfm")).numel() == 6);
  const std::string p_short = tmp_path("short.pfm"), p_over = tmp_path("over.pfm");
  write_bytes(p_short, head + floats(6).substr(0, 23));
  CHECK_GR_ERROR(io::load_pfm<float>(p_short), "load_pfm", p_short, "needs 24 bytes", "12-byte header",
                 "holds 23");
  write_bytes(p_over, head + floats(6) + "x");
  CHECK_GR_ERROR(io::load_pfm<float>(p_over), "load_pfm", p_over, "needs 24 bytes", "holds 25");
  const std::string p3 = tmp_path("short3.pfm");
  write_bytes(p3, "PF\n3 2\n-1.0\n" + floats(18).substr(0, 71));
  CHECK_GR_ERROR(io::load_pfm<float>(p3), p3, "3 channels", "needs 72 bytes", "holds 71");
  const std::string p0 = tmp_path("nodata.pfm");
  write_bytes(p0, head);
  CHECK_GR_ERROR(io::load_pfm<float>(p0), p0, "needs 24 bytes", "holds 0");
}

TEST_CASE("pfm: header errors") {
  struct Bad {
    std::string name, bytes, fragment;
  };
  const std::string d = floats(6);
  const std::vector<Bad> cases = {
      {"empty", "", "too short"},
      {"magic_P6", "P6\n3 2\n255\n" + d, "bad magic"},
      {"magic_lower", "pf\n3 2\n-1\n" + d, "bad magic"},
      {"magic_nospace", "PFx3 2\n-1\n" + d, "bad magic"},
      {"magic_png", "\x89PNG\r\n\x1a\n" + d, "bad magic"},
      {"w_zero", "Pf\n0 2\n-1\n" + d, "the width is 0"},
      {"h_zero", "Pf\n3 0\n-1\n" + d, "the height is 0"},
      {"w_negative", "Pf\n-3 2\n-1\n" + d, "the width '-3' is not a positive integer"},
      {"h_negative", "Pf\n3 -2\n-1\n" + d, "the height '-2' is not a positive integer"},
      {"w_garbage", "Pf\n3a 2\n-1\n" + d, "the width '3a'"},
      {"h_garbage", "Pf\n3 two\n-1\n" + d, "the height 'two'"},
      {"w_float", "Pf\n3.0 2\n-1\n" + d, "the width '3.0'"},
      {"w_16_digits", "Pf\n1000000000000000 2\n-1\n" + d, "too large"},
      {"overflow", "Pf\n999999999999999 999999999999999\n-1\n" + d, "overflows"},
      {"overflow_2_32", "Pf\n4294967296 4294967296\n-1\n" + d, "overflows"},
      {"huge_but_no_overflow", "Pf\n100000 100000\n-1\n" + d, "needs 40000000000 bytes"},
      {"scale_zero", "Pf\n3 2\n0\n" + d, "the scale '0'"},
      {"scale_nan", "Pf\n3 2\nnan\n" + d, "the scale 'nan'"},
      {"scale_inf", "Pf\n3 2\n-inf\n" + d, "the scale '-inf'"},
      {"scale_garbage", "Pf\n3 2\n-1.0x\n" + d, "the scale '-1.0x'"},
      {"ends_after_magic", "Pf\n", "ends in the header, before the width"},
      {"ends_after_width", "Pf\n3", "ends in the header, before the height"},
      {"ends_after_height", "Pf\n3 2\n", "ends in the header, before the scale"},
      {"ends_after_scale", "Pf\n3 2\n-1", "before the line end after the scale"},
      {"long_header", "Pf\n3 2" + std::string(300, ' ') + "-1\n" + d, "within the first 256 bytes"},
  };
  for (const Bad& c : cases) {
    CAPTURE(c.name);
    const std::string p = tmp_path("bad_" + c.name + ".pfm");
    write_bytes(p, c.bytes);
    CHECK_GR_ERROR(io::load_pfm<float>(p), "load_pfm: '" + p + "'", c.fragment);
  }
  CHECK_GR_ERROR(io::load_pfm<float>(tmp_path("missing.pfm")), "load_pfm", "missing.pfm", "cannot open");
}

TEST_CASE("pfm: writer errors leave nothing behind") {
  const std::string p = tmp_path("werr.pfm");
  CHECK_GR_ERROR(io::save_pfm(p, Tensor<float>::zeros({2, 3, 3})), "save_pfm", p, "[2,3,3]");
  CHECK_GR_ERROR(io::save_pfm(p, Tensor<float>::zeros({1, 1, 3, 3})), "save_pfm", p, "[1,1,3,3]");
  CHECK_GR_ERROR(io::save_pfm(p, Tensor<float>::zeros({1, 0, 3})), "save_pfm", p, "empty");
  CHECK_GR_ERROR(io::save_pfm(p, Tensor<float>()), "save_pfm", p, "undefined");
  CHECK_FALSE(io::file_exists(p));
  // An existing file is replaced whole.
  io::save_pfm(p, Tensor<float>::ones({1, 2, 2}));
  io::save_pfm(p, Tensor<float>::full({3, 1, 1}, 2));
  CHECK(io::load_pfm<float>(p).shape() == Shape{3, 1, 1});
  CHECK_GR_ERROR(io::save_pfm(tmp_path("no/such/dir/x.pfm"), Tensor<float>::ones({1, 1, 1})), "save_pfm",
                 "x.pfm", "cannot create");
}
