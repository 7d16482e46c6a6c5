// safetensors: round trips, files written byte by byte here (F16, BF16, I64, __metadata__), corrupt and truncated
// files.
#include <doctest/doctest.h>

#include <cmath>
#include <limits>

#include <gatedrccb/core.hpp>
#include <gatedrccb/io/safetensors.hpp>

#include "gradcheck.hpp"
#include "io_test_util.hpp"

using gatedrccb::Shape;
using gatedrccb::Tensor;
namespace io = gatedrccb::io;
using namespace iotest;

TEST_CASE("safetensors round trip keeps names, order, shapes, values and metadata") {
  gatedrccb::Generator gen(3);
  io::TensorMap<float> m = {{"z.weight", Tensor<float>::randn({3, 2, 2}, gen)},
                            {"a.bias", Tensor<float>::randn({3}, gen)},
                            {"scalar", Tensor<float>::scalar(-1.25f)},
                            {"empty", Tensor<float>::zeros({0, 4})},
                            {"m.0.k", Tensor<float>::randn({1, 5}, gen)}};
  io::save_safetensors(tmp_path("m.safetensors"), m, {{"format", "pt"}, {"note", "ä ü"}});
  auto r = io::read_safetensors<float>(tmp_path("m.safetensors"));
  REQUIRE(r.tensors.size() == m.size());
  for (size_t i = 0; i < m.size(); ++i) {
    CHECK(r.tensors[i].first == m[i].first);
    CHECK(r.tensors[i].second.shape() == m[i].second.shape());
    CHECK(r.tensors[i].second.to_vector() == m[i].second.to_vector());
  }
  CHECK(r.metadata == io::Metadata{{"format", "pt"}, {"note", "ä ü"}});
  // Data starts 8-byte aligned.
  const std::string b = read_bytes(tmp_path("m.safetensors"));
  uint64_t n = 0;
  std::memcpy(&n, b.data(), 8);
  CHECK(n % 8 == 0);
  CHECK(b.substr(8, 30) == "{\"__metadata__\":{\"format\":\"pt\"");

  io::TensorMap<double> d = {{"x", Tensor<double>::from_vector({2}, {0.1, -1e300})}};
  io::save_safetensors(tmp_path("d.safetensors"), d);
  auto rd = io::load_safetensors<double>(tmp_path("d.safetensors"));
  CHECK(rd[0].second.to_vector() == std::vector<double>{0.1, -1e300});
  auto rf = io::load_safetensors<float>(tmp_path("d.safetensors"));  // F64 read as float
  CHECK(rf[0].second.to_vector()[0] == 0.1f);
  CHECK(std::isinf(rf[0].second.to_vector()[1]));

  CHECK_GR_ERROR(io::save_safetensors<float>(tmp_path("dup.safetensors"), {{"a", Tensor<float>::ones({1})}, {"a", Tensor<float>::ones({1})}}),
                 "save_safetensors:", "'a' appears twice");
  CHECK_GR_ERROR(io::save_safetensors<float>(tmp_path("u.safetensors"), {{"a", Tensor<float>()}}), "save_safetensors:",
                 "undefined");
}

TEST_CASE("safetensors written byte by byte: F16, BF16, F32, I64, BOOL, metadata, in header order") {
  std::string data;
  // F16: 1, -2, 0.5, 65504, 2^-24 (smallest subnormal), +inf
  for (uint16_t h : {0x3C00, 0xC000, 0x3800, 0x7BFF, 0x0001, 0x7C00}) data += le(h);
  // BF16: 1, -2.5, 3.140625
  for (uint16_t h : {0x3F80, 0xC020, 0x4049}) data += le(h);
  data += std::string("\x00\x00", 2);  // 2 bytes so that the F32 tensor starts 4-aligned; they belong to the U8 tensor "pad"
  data += f32(0.75f);
  data += le(int64_t(-3)) + le(int64_t(12345678));
  data += std::string("\x01\x00", 2);
  const std::string json =
      "{\"__metadata__\":{\"format\":\"pt\"},"
      "\"h\":{\"dtype\":\"F16\",\"shape\":[2,3],\"data_offsets\":[0,12]},"
      "\"b\":{\"dtype\":\"BF16\",\"shape\":[3],\"data_offsets\":[12,18]},"
      "\"pad\":{\"dtype\":\"U8\",\"shape\":[2],\"data_offsets\":[18,20]},"
      "\"f\":{\"dtype\":\"F32\",\"shape\":[],\"data_offsets\":[20,24]},"
      "\"i\":{\"dtype\":\"I64\",\"shape\":[2],\"data_offsets\":[24,40]},"
      "\"flag\":{\"dtype\":\"BOOL\",\"shape\":[2,1],\"data_offsets\":[40,42]},"
      "\"none\":{\"dtype\":\"F32\",\"shape\":[0,3],\"data_offsets\":[42,42]}}    ";
  write_bytes(tmp_path("h.safetensors"), safetensors(json, data));
  auto r = io::read_safetensors<float>(tmp_path("h.safetensors"));
  REQUIRE(r.tensors.size() == 7);
  CHECK(r.metadata == io::Metadata{{"format", "pt"}});
  CHECK(r.tensors[0].first == "h");
  CHECK(r.tensors[0].second.shape() == Shape{2, 3});
  auto h = r.tensors[0].second.to_vector();
  CHECK(h[0] == 1.0f);
  CHECK(h[1] == -2.0f);
  CHECK(h[2] == 0.5f);
  CHECK(h[3] == 65504.0f);
  CHECK(h[4] == std::ldexp(1.0f, -24));
  CHECK(std::isinf(h[5]));
  CHECK(r.tensors[1].second.to_vector() == std::vector<float>{1.0f, -2.5f, 3.140625f});
  CHECK(r.tensors[2].second.to_vector() == std::vector<float>{0, 0});
  CHECK(r.tensors[3].second.dim() == 0);
  CHECK(r.tensors[3].second.item() == 0.75f);
  CHECK(r.tensors[4].second.to_vector() == std::vector<float>{-3, 12345678});
  CHECK(r.tensors[5].second.to_vector() == std::vector<float>{1, 0});
  CHECK(r.tensors[6].second.shape() == Shape{0, 3});
  // The same file with the tensors listed in another order than their data: still valid.
  const std::string json2 =
      "{\"b\":{\"dtype\":\"BF16\",\"shape\":[3],\"data_offsets\":[0,6]},"
      "\"a\":{\"dtype\":\"F32\",\"shape\":[1],\"data_offsets\":[6,10]}}";
  write_bytes(tmp_path("o.safetensors"), safetensors(json2, le(uint16_t(0x3F80)) + le(uint16_t(0x3F80)) +
                                                                 le(uint16_t(0x3F80)) + f32(2)));
  auto o = io::load_safetensors<double>(tmp_path("o.safetensors"));
  CHECK(o[0].first == "b");
  CHECK(o[1].second.item() == 2.0);
  // Non-finite values on request.
  CHECK_GR_ERROR(io::load_safetensors<float>(tmp_path("h.safetensors"), false), "load_safetensors:", "tensor 'h'",
                 "element 5 is not finite");
}

TEST_CASE("safetensors: corrupt and truncated files throw naming the file and the problem") {
  const std::string p = tmp_path("bad.safetensors");
  auto expect = [&](const std::string& bytes, const char* frag) {
    CAPTURE(std::string(frag));
    write_bytes(p, bytes);
    CHECK_GR_ERROR(io::load_safetensors<float>(p), "load_safetensors:", "bad.safetensors", frag);
  };
  auto one = [](const std::string& entry) { return "{\"t\":" + entry + "}"; };
  const std::string d8 = f32(1) + f32(2);
  const std::string good = one("{\"dtype\":\"F32\",\"shape\":[2],\"data_offsets\":[0,8]}");
  write_bytes(p, safetensors(good, d8));
  CHECK(io::load_safetensors<float>(p)[0].second.to_vector() == std::vector<float>{1, 2});

  expect(std::string("\x05\x00\x00", 3), "too short");
  expect(safetensors(good, d8).substr(0, 20), "runs past the end");  // truncated header
  expect(le(uint64_t(1) << 40) + good, "exceeds the limit");
  expect(le(uint64_t(200)) + good + d8, "runs past the end");
  expect(safetensors(good, d8.substr(0, 5)), "run past the end of the data");  // truncated data
  expect(safetensors(good, d8 + std::string(4, '\0')), "trailing");
  expect(safetensors("[1,2]", ""), "does not start with '{'");
  expect("\x93NUMPY\x01" + good, "exceeds the limit");  // a .npy file: nonsense length
  expect(safetensors("{\"t\":{\"dtype\":\"F32\",", d8), "bad JSON header");
  expect(safetensors(std::string(50, '{'), ""), "nested too deeply");
  expect(safetensors("{\"t\":1}", ""), "not an object");
  expect(safetensors(one("{\"shape\":[2],\"data_offsets\":[0,8]}"), d8), "dtype");
  expect(safetensors(one("{\"dtype\":\"F8_E4M3\",\"shape\":[2],\"data_offsets\":[0,8]}"), d8),
         "unsupported dtype 'F8_E4M3'");
  expect(safetensors(one("{\"dtype\":\"F32\",\"shape\":[\"a\"],\"data_offsets\":[0,8]}"), d8),
         "not a non-negative integer");
  expect(safetensors(one("{\"dtype\":\"F32\",\"shape\":[2.0],\"data_offsets\":[0,8]}"), d8), "not a non-negative integer");
  expect(safetensors(one("{\"dtype\":\"F32\",\"shape\":[-2],\"data_offsets\":[0,8]}"), d8), "not a non-negative integer");
  expect(safetensors(one("{\"dtype\":\"F32\",\"shape\":2,\"data_offsets\":[0,8]}"), d8), "non-array shape");
  expect(safetensors(one("{\"dtype\":\"F32\",\"shape\":[2],\"data_offsets\":[0]}"), d8), "data_offsets");
  expect(safetensors(one("{\"dtype\":\"F32\",\"shape\":[2],\"data_offsets\":[8,0]}"), d8), "reversed");
  expect(safetensors(one("{\"dtype\":\"F32\",\"shape\":[2],\"data_offsets\":[0,16]}"), d8), "run past the end");
  // dtype/shape vs offsets mismatch
  expect(safetensors(one("{\"dtype\":\"F64\",\"shape\":[2],\"data_offsets\":[0,8]}"), d8), "needs 16 bytes");
  expect(safetensors(one("{\"dtype\":\"F32\",\"shape\":[3],\"data_offsets\":[0,8]}"), d8), "needs 12 bytes");
  expect(safetensors(one("{\"dtype\":\"F32\",\"shape\":[4294967296,4294967296,4294967296],\"data_offsets\":[0,8]}"), d8),
         "too many");
  // overlapping and misaligned (holes between) offsets
  expect(safetensors("{\"a\":{\"dtype\":\"F32\",\"shape\":[1],\"data_offsets\":[0,4]},"
                     "\"b\":{\"dtype\":\"F32\",\"shape\":[1],\"data_offsets\":[2,6]}}",
                     d8),
         "overlap");
  expect(safetensors("{\"a\":{\"dtype\":\"F32\",\"shape\":[1],\"data_offsets\":[0,4]},"
                     "\"b\":{\"dtype\":\"F32\",\"shape\":[1],\"data_offsets\":[0,4]}}",
                     d8),
         "overlap");
  expect(safetensors("{\"a\":{\"dtype\":\"F16\",\"shape\":[1],\"data_offsets\":[1,3]},"
                     "\"b\":{\"dtype\":\"F32\",\"shape\":[1],\"data_offsets\":[4,8]}}",
                     d8),
         "hole");
  expect(safetensors("{\"a\":{\"dtype\":\"F32\",\"shape\":[1],\"data_offsets\":[0,4]},"
                     "\"a\":{\"dtype\":\"F32\",\"shape\":[1],\"data_offsets\":[4,8]}}",
                     d8),
         "more than once");
  expect(safetensors("{\"__metadata__\":{\"k\":1}}", ""), "is not a string");
  expect(safetensors("{\"__metadata__\":[]}", ""), "__metadata__ is not an object");
  CHECK_GR_ERROR(io::load_safetensors<float>(tmp_path("missing.safetensors")), "load_safetensors:", "missing.safetensors",
                 "cannot open");
}
