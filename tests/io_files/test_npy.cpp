// .npy: round trips, files written byte by byte here (v1, v2, u1, u2, Fortran order), corrupt and truncated files.
#include <doctest/doctest.h>

#include <cstring>
#include <filesystem>
#include <limits>

#include <gatedrccb/core.hpp>
#include <gatedrccb/io/npy.hpp>

#include "gradcheck.hpp"
#include "io_test_util.hpp"

using gatedrccb::Shape;
using gatedrccb::Tensor;
namespace io = gatedrccb::io;
using namespace iotest;

TEST_CASE("npy round trip: float, double, 0-dim, empty dims, non-contiguous views") {
  gatedrccb::Generator gen(7);
  for (Shape s : {Shape{2, 3}, Shape{}, Shape{0}, Shape{2, 0, 3}, Shape{5}, Shape{1, 1, 4, 3}}) {
    CAPTURE(gatedrccb::shape_str(s));
    auto a = Tensor<float>::randn(s, gen);
    io::save_npy(tmp_path("a.npy"), a);
    auto b = io::load_npy<float>(tmp_path("a.npy"));
    CHECK(b.shape() == s);
    CHECK(b.to_vector() == a.to_vector());
    auto d = Tensor<double>::randn(s, gen);
    io::save_npy(tmp_path("d.npy"), d);
    auto e = io::load_npy<double>(tmp_path("d.npy"));
    CHECK(e.shape() == s);
    CHECK(e.to_vector() == d.to_vector());
    // the header is padded so the data starts at a multiple of 64
    const std::string bytes = read_bytes(tmp_path("d.npy"));
    CHECK((bytes.size() - size_t(d.numel()) * 8) % 64 == 0);
  }
  // A transposed view is written in its logical (row-major) order.
  auto m = Tensor<double>::from_vector({2, 3}, {1, 2, 3, 4, 5, 6});
  auto t = Tensor<double>::make_view(m, {3, 2}, {1, 3}, 0);
  io::save_npy(tmp_path("t.npy"), t);
  CHECK(io::load_npy<double>(tmp_path("t.npy")).to_vector() == std::vector<double>{1, 4, 2, 5, 3, 6});
  // A double file read as float is rounded.
  io::save_npy(tmp_path("pi.npy"), Tensor<double>::scalar(3.141592653589793));
  CHECK(io::load_npy<float>(tmp_path("pi.npy")).item() == 3.1415927f);
}

TEST_CASE("npy: the writer's bytes are NumPy's") {
  io::save_npy(tmp_path("w.npy"), Tensor<float>::from_vector({3}, {1, 2, 3}));
  std::string h = "{'descr': '<f4', 'fortran_order': False, 'shape': (3,), }";
  h.append((10 + h.size() + 1 + 63) / 64 * 64 - 10 - h.size() - 1, ' ');
  h += '\n';
  CHECK(read_bytes(tmp_path("w.npy")) == npy(h, f32(1) + f32(2) + f32(3)));
}

TEST_CASE("npy: files written byte by byte") {
  SUBCASE("v1 <f4, 2x2") {
    write_bytes(tmp_path("v1.npy"), npy("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 2), }\n",
                                        f32(1.5f) + f32(-2) + f32(0.25f) + f32(1e30f)));
    auto t = io::load_npy<float>(tmp_path("v1.npy"));
    CHECK(t.shape() == Shape{2, 2});
    CHECK(t.to_vector() == std::vector<float>{1.5f, -2, 0.25f, 1e30f});
  }
  SUBCASE("v2 header (4-byte length), <f8, double quotes, no trailing comma, Python 2 long") {
    write_bytes(tmp_path("v2.npy"),
                npy("{\"descr\":\"<f8\",\"fortran_order\":False,\"shape\":(3L,)}   \n", f64(1) + f64(-0.5) + f64(7), 2));
    auto t = io::load_npy<double>(tmp_path("v2.npy"));
    CHECK(t.shape() == Shape{3});
    CHECK(t.to_vector() == std::vector<double>{1, -0.5, 7});
  }
  SUBCASE("|u1 and <u2 read as T") {
    write_bytes(tmp_path("u1.npy"),
                npy("{'descr': '|u1', 'fortran_order': False, 'shape': (1, 4), }\n", std::string("\x00\x01\x7f\xff", 4)));
    CHECK(io::load_npy<float>(tmp_path("u1.npy")).to_vector() == std::vector<float>{0, 1, 127, 255});
    write_bytes(tmp_path("u2.npy"), npy("{'descr': '<u2', 'fortran_order': False, 'shape': (3,), }\n",
                                        le(uint16_t(0)) + le(uint16_t(1000)) + le(uint16_t(65535))));
    CHECK(io::load_npy<double>(tmp_path("u2.npy")).to_vector() == std::vector<double>{0, 1000, 65535});
  }
  SUBCASE("Fortran order comes back row-major") {
    // [[1, 2, 3], [4, 5, 6]] in column-major order is 1 4 2 5 3 6.
    std::string d;
    for (float v : {1, 4, 2, 5, 3, 6}) d += f32(v);
    write_bytes(tmp_path("f.npy"), npy("{'descr': '<f4', 'fortran_order': True, 'shape': (2, 3), }\n", d));
    auto t = io::load_npy<float>(tmp_path("f.npy"));
    CHECK(t.shape() == Shape{2, 3});
    CHECK(t.to_vector() == std::vector<float>{1, 2, 3, 4, 5, 6});
    // 3-d: element (i, j, k) at i + 2j + 4k
    std::string d3;
    for (int o = 0; o < 8; ++o) d3 += f32(float(o));
    write_bytes(tmp_path("f3.npy"), npy("{'descr': '<f4', 'fortran_order': True, 'shape': (2, 2, 2), }\n", d3));
    CHECK(io::load_npy<float>(tmp_path("f3.npy")).to_vector() == std::vector<float>{0, 4, 2, 6, 1, 5, 3, 7});
  }
  SUBCASE("0-dim") {
    write_bytes(tmp_path("s.npy"), npy("{'descr': '<f8', 'fortran_order': False, 'shape': (), }\n", f64(42)));
    auto t = io::load_npy<double>(tmp_path("s.npy"));
    CHECK(t.dim() == 0);
    CHECK(t.item() == 42);
  }
}

TEST_CASE("npy: corrupt and truncated files throw naming the file and the problem") {
  const std::string good_h = "{'descr': '<f4', 'fortran_order': False, 'shape': (2,), }\n";
  const std::string good_d = f32(1) + f32(2);
  const std::string p = tmp_path("bad.npy");
  auto expect = [&](const std::string& bytes, const char* frag) {
    CAPTURE(std::string(frag));
    write_bytes(p, bytes);
    CHECK_GR_ERROR(io::load_npy<float>(p), "load_npy:", "bad.npy", frag);
  };
  expect(npy(good_h, good_d).substr(0, 5), "too short");
  expect("\x93NUMPX" + npy(good_h, good_d).substr(6), "bad magic");
  expect(std::string("PK\x03\x04") + std::string(100, '\0'), "bad magic");
  {
    std::string b = npy(good_h, good_d);
    b[6] = 9;
    expect(b, "unsupported format version 9");
  }
  expect(npy(good_h, good_d).substr(0, 30), "runs past the end");      // header length past EOF
  expect(npy(good_h, good_d.substr(0, 6)), "needs 8 bytes");           // truncated data
  expect(npy(good_h, good_d + "xx"), "needs 8 bytes");                 // trailing bytes
  expect(npy("{'descr': '>f4', 'fortran_order': False, 'shape': (2,), }\n", good_d), "big-endian");
  expect(npy("{'descr': '<i4', 'fortran_order': False, 'shape': (2,), }\n", good_d), "unsupported dtype '<i4'");
  expect(npy("{'descr': '<f4', 'fortran_order': False, 'shape': ('a',), }\n", good_d), "not a non-negative integer");
  expect(npy("{'descr': '<f4', 'fortran_order': False, 'shape': (-2,), }\n", good_d), "not a non-negative integer");
  expect(npy("{'descr': '<f4', 'fortran_order': False, 'shape': (2.0,), }\n", good_d), "expected ',' or ')'");
  expect(npy("{'descr': '<f4', 'fortran_order': False, 'shape': [2], }\n", good_d), "not a tuple");
  expect(npy("{'descr': '<f4', 'fortran_order': 0, 'shape': (2,), }\n", good_d), "fortran_order");
  expect(npy("{'descr': '<f4', 'shape': (2,), }\n", good_d), "lacks");
  expect(npy("{'descr': '<f4', 'descr': '<f4', 'fortran_order': False, 'shape': (2,), }\n", good_d), "duplicate key");
  expect(npy("{'descr': '<f4', 'fortran_order': False, 'shape': (2,), 'x': 1}\n", good_d), "unexpected key 'x'");
  expect(npy("{'descr': '<f4', 'fortran_order': False, 'shape': (2,), } junk\n", good_d), "after the closing");
  expect(npy("{'descr': '<f4', 'fortran_order': False, 'shape': (2,\n", good_d), "bad header");
  expect(npy("{'descr': '<f4", good_d), "unterminated");
  // dims whose product overflows 64 bits
  expect(npy("{'descr': '<f4', 'fortran_order': False, 'shape': (4294967296, 4294967296, 4294967296), }\n", good_d),
         "more data than the file holds");
  CHECK_GR_ERROR(io::load_npy<float>(tmp_path("does_not_exist.npy")), "load_npy:", "does_not_exist.npy", "cannot open");
}

TEST_CASE("npy: non-finite values on request") {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  io::save_npy(tmp_path("nan.npy"), Tensor<float>::from_vector({2}, {1, nan}));
  CHECK(std::isnan(io::load_npy<float>(tmp_path("nan.npy")).to_vector()[1]));
  CHECK_GR_ERROR(io::load_npy<float>(tmp_path("nan.npy"), false), "load_npy:", "nan.npy", "element 1 is not finite");
}

TEST_CASE("npy: writes are atomic") {
  const std::string p = tmp_path("atomic.npy");
  io::save_npy(p, Tensor<float>::ones({4}));
  io::save_npy(p, Tensor<float>::zeros({2}));  // replaces
  CHECK(io::load_npy<float>(p).to_vector() == std::vector<float>{0, 0});
  CHECK_GR_ERROR(io::save_npy(tmp_path("no/such/dir/x.npy"), Tensor<float>::ones({1})), "save_npy:", "x.npy",
                 "cannot create");
  CHECK_GR_ERROR(io::save_npy(p, Tensor<float>()), "save_npy:", "undefined");
  int leftovers = 0;
  for (auto& e : std::filesystem::directory_iterator(tmp_dir()))
    leftovers += e.path().filename().string().find(".tmp.") != std::string::npos;
  CHECK(leftovers == 0);
}
