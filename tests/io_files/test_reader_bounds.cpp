// Every bounds, size and format check of the file readers at its exact boundary (.npy, safetensors, .npz, PNG,
// TIFF, calibration JSON, depth files): the file one byte short fails with *that* check's message (the fragment
// that names the real problem, with the sizes), the exactly complete file loads, one byte over fails where the
// format needs an exact size; header fields at their limits (the largest accepted value and the next one, sizes
// that overflow, zero dims, offsets one past the end). Every file is written byte by byte here (the writers in
// io_test_util.hpp and data_gated/npz_writer.hpp, plus a ZIP, PNG and TIFF writer below), and every expected size
// is computed from the format, not taken from a run. Mutations: tests/mutations/io_data.mut.
#include <doctest/doctest.h>

#include <zlib.h>

#include <cstdio>
#include <optional>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include <sys/stat.h>

#include <gatedrccb/data/gated_stereo.hpp>
#include <gatedrccb/io/npz.hpp>
#include <gatedrccb/eval/depth_files.hpp>
#include <gatedrccb/io/calibration.hpp>
#include <gatedrccb/io/image.hpp>
#include <gatedrccb/io/npy.hpp>
#include <gatedrccb/io/safetensors.hpp>

#include "../data_gated/npz_writer.hpp"
#include "io_test_util.hpp"

using gatedrccb::Shape;
using gatedrccb::Tensor;
namespace io = gatedrccb::io;
namespace gd = gatedrccb::data;
using namespace iotest;
using npz_test::Bytes;

namespace {

std::string P(const std::string& name) { return tmp_path("rb_" + name); }
std::string S(uint64_t v) { return std::to_string(v); }

// The message of the gatedrccb::Error that fn(ctx) throws; a marker when it throws none. One non-template copy of
// the try/catch for every check (a template per lambda cost seconds of compile time).
std::string error_of_call(void (*fn)(void*), void* ctx) {
  try {
    fn(ctx);
  } catch (const gatedrccb::Error& e) {
    return e.what();
  }
  return "<no gatedrccb::Error thrown>";
}
template <class F>
void call_it(void* f) {
  (*static_cast<F*>(f))();
}
template <class F>
std::string error_of(F&& f) {
  return error_of_call(&call_it<std::remove_reference_t<F>>, &f);
}
void check_fragments(const std::string& msg, std::initializer_list<std::string_view> frags, int line) {
  for (std::string_view f : frags)
    CHECK_MESSAGE(msg.find(f) != std::string::npos, "line " << line << ": message '" << msg << "' lacks '" << f << "'");
}
// CHECK_ERR(expr, fragments...): expr throws gatedrccb::Error with every fragment in its message.
#define CHECK_ERR(expr, ...) check_fragments(error_of([&] { (void)(expr); }), {__VA_ARGS__}, __LINE__)

Bytes bytes_of(const std::string& s) { return Bytes(s.begin(), s.end()); }
void write(const std::string& path, const Bytes& b) { write_bytes(path, std::string(b.begin(), b.end())); }
void set16(Bytes& b, size_t at, uint32_t v) {
  b[at] = uint8_t(v);
  b[at + 1] = uint8_t(v >> 8);
}
void set32(Bytes& b, size_t at, uint32_t v) {
  set16(b, at, v & 0xFFFF);
  set16(b, at + 2, v >> 16);
}
uint32_t get32(const Bytes& b, size_t at) {
  return uint32_t(b[at]) | uint32_t(b[at + 1]) << 8 | uint32_t(b[at + 2]) << 16 | uint32_t(b[at + 3]) << 24;
}
std::string be32(uint32_t v) {
  return {char(v >> 24), char((v >> 16) & 0xFF), char((v >> 8) & 0xFF), char(v & 0xFF)};
}
std::string zlib_of(const std::string& raw) {
  uLongf n = compressBound(uLong(raw.size()));
  std::string out(n, '\0');
  REQUIRE(compress2(reinterpret_cast<Bytef*>(out.data()), &n, reinterpret_cast<const Bytef*>(raw.data()),
                    uLong(raw.size()), 9) == Z_OK);
  out.resize(n);
  return out;
}

const std::string kNpyH2 = "{'descr': '<f4', 'fortran_order': False, 'shape': (2,), }\n";  // 8 bytes of data
const std::string kNpyH0 = "{'descr': '<f4', 'fortran_order': False, 'shape': (0,), }\n";  // no data
std::string npy_shape(const std::string& shape, const char* descr = "<f4", const char* fortran = "False") {
  return std::string("{'descr': '") + descr + "', 'fortran_order': " + fortran + ", 'shape': " + shape + ", }\n";
}
std::string ones_tuple(int n, const char* open, const char* close) {
  std::string s = open;
  for (int i = 0; i < n; ++i) s += i ? ",1" : "1";
  return s + (n == 1 && std::string(open) == "(" ? "," : "") + close;
}

}  // namespace

// ---------------------------------------------------------------------------------------------------------------
// .npy: "\x93NUMPY" major minor | header length (2 bytes in v1, 4 in v2/v3) | header | data filling the file.

TEST_CASE("reader bounds, npy: the prefix, the version and the header length at their exact boundaries") {
  const std::string p = P("prefix.npy");
  auto load = [&](const std::string& bytes) {
    write_bytes(p, bytes);
    return io::load_npy<float>(p);
  };
  const std::string full = npy(kNpyH2, f32(1) + f32(2));
  CHECK(load(full).to_vector() == std::vector<float>{1, 2});
  // The 10-byte prefix: 9 bytes are too short; exactly 10 (header length 0) pass it and fail on the empty header.
  CHECK_ERR(load(full.substr(0, 9)), "load_npy:", "rb_prefix.npy", "file too short for a .npy header (9 bytes)");
  CHECK_ERR(load(npy("", "")), "load_npy:", "bad header: the header does not start with '{'");
  // Version 2 and 3: a 12-byte prefix.
  CHECK(load(npy(kNpyH2, f32(3) + f32(4), 2)).to_vector() == std::vector<float>{3, 4});
  CHECK(load(npy(kNpyH2, f32(5) + f32(6), 3)).to_vector() == std::vector<float>{5, 6});
  CHECK_ERR(load(npy("", "", 2).substr(0, 11)), "file too short for a version 2 header (11 bytes)");
  CHECK_ERR(load(npy("", "", 2)), "bad header: the header does not start with '{'");
  for (int v : {0, 4}) {
    std::string b = full;
    b[6] = char(v);
    CHECK_ERR(load(b), "unsupported format version " + S(v) + ".0");
  }
  // The header ending exactly at the end of the file (an empty array) loads; one byte less and its length runs past.
  for (int version : {1, 2}) {
    CAPTURE(version);
    const std::string b = npy(kNpyH0, "", version);
    CHECK(load(b).shape() == Shape{0});
    CHECK_ERR(load(b.substr(0, b.size() - 1)), "header length " + S(kNpyH0.size()) +
                                                   " runs past the end of the file (" + S(b.size() - 1) + " bytes)");
  }
}

TEST_CASE("reader bounds, npy: the data fills the file exactly (one byte short, complete, one byte over)") {
  const std::string p = P("data.npy");
  auto load = [&](const std::string& bytes) {
    write_bytes(p, bytes);
    return io::load_npy<float>(p);
  };
  struct Case {
    std::string header, data;
    int itemsize;
    std::vector<float> want;
  };
  std::string fdata;
  for (float v : {1, 4, 2, 5, 3, 6}) fdata += f32(v);
  const std::vector<Case> cases = {
      {kNpyH2, f32(1) + f32(2), 4, {1, 2}},
      {npy_shape("(3,)", "<u2"), le(uint16_t(7)) + le(uint16_t(0)) + le(uint16_t(65535)), 2, {7, 0, 65535}},
      {npy_shape("(1,)", "<f8"), f64(-0.5), 8, {-0.5}},
      {npy_shape("(2, 3)", "<f4", "True"), fdata, 4, {1, 2, 3, 4, 5, 6}},  // Fortran order comes back row-major
  };
  for (const Case& c : cases) {
    CAPTURE(c.header);
    const size_t n = c.data.size();
    CHECK(load(npy(c.header, c.data)).to_vector() == c.want);
    const std::string needs = "-byte elements needs " + S(n) + " bytes of data but the file holds ";
    CHECK_ERR(load(npy(c.header, c.data.substr(0, n - 1))), S(c.itemsize) + needs + S(n - 1) + " after the header");
    CHECK_ERR(load(npy(c.header, c.data + "x")), S(c.itemsize) + needs + S(n + 1) + " after the header");
  }
  // An empty array holds no data: one trailing byte is already too much.
  CHECK(load(npy(npy_shape("(0, 2)"), "")).shape() == Shape{0, 2});
  CHECK_ERR(load(npy(npy_shape("(0, 2)"), "x")), "needs 0 bytes of data but the file holds 1 after the header");
}

TEST_CASE("reader bounds, npy: header fields at their limits (dim size, dim count, byte size, zero dims)") {
  const std::string p = P("fields.npy");
  const std::string d2 = f32(1) + f32(2);
  auto load = [&](const std::string& header, const std::string& data) {
    write_bytes(p, npy(header, data));
    return io::load_npy<float>(p);
  };
  // A dim may be up to 2^53 (then the data is what is missing), 2^53 + 1 is refused by the parser.
  CHECK_ERR(load(npy_shape("(9007199254740992,)"), d2),
            "shape [9007199254740992] of 4-byte elements needs 36028797018963968 bytes of data but the file holds 8");
  CHECK_ERR(load(npy_shape("(9007199254740993,)"), d2), "bad header: a dim of the shape is too large");
  // The declared byte size may be up to 2^62 (2^30 · 2^30 floats); 4 · 2^30 · (2^30 + 1) bytes exceed it.
  CHECK_ERR(load(npy_shape("(1073741824, 1073741824)"), d2),
            "needs 4611686018427387904 bytes of data but the file holds 8 after the header");
  CHECK_ERR(load(npy_shape("(1073741824, 1073741825)"), d2),
            "shape [1073741824,1073741825] needs more data than the file holds (8 bytes after the header)");
  // Negative dims are no integers the parser takes; a product that overflows 64 bits is over the cap.
  CHECK_ERR(load(npy_shape("(-1,)"), d2), "bad header: shape holds something that is not a non-negative integer");
  CHECK_ERR(load(npy_shape("(4294967296, 4294967296)"), d2), "needs more data than the file holds (8 bytes after the header)");
  // A zero dim makes any other dims empty (2^31 · 2^31 floats would be over the cap).
  CHECK(load(npy_shape("(0, 2147483648, 2147483648)"), "").shape() == Shape{0, 2147483648, 2147483648});
  // 64 dims are the most a shape may have.
  const Tensor<float> t64 = load(npy_shape(ones_tuple(64, "(", ")")), f32(9));
  CHECK(t64.dim() == 64);
  CHECK(t64.to_vector() == std::vector<float>{9});
  CHECK_ERR(load(npy_shape(ones_tuple(65, "(", ")")), f32(9)), "bad header: shape has more than 64 dims");
}

// ---------------------------------------------------------------------------------------------------------------
// safetensors: N (uint64 LE) | N bytes of JSON | the byte buffer, tiled exactly by the tensors' data_offsets.

TEST_CASE("reader bounds, safetensors: the length prefix, the 100 MB limit and the header length") {
  const std::string p = P("prefix.safetensors");
  auto load = [&](const std::string& bytes) {
    write_bytes(p, bytes);
    return io::load_safetensors<float>(p);
  };
  CHECK_ERR(load(le(uint64_t(2)).substr(0, 7)), "load_safetensors:", "rb_prefix.safetensors",
            "file too short for a safetensors header (7 bytes)");
  CHECK_ERR(load(le(uint64_t(0))), "the header does not start with '{'");  // exactly the prefix: an empty header
  // The limit is 100 000 000 bytes: that length passes it (and runs past this 8-byte file), one more does not.
  CHECK_ERR(load(le(uint64_t(100000000))), "header length 100000000 runs past the end of the file (8 bytes)");
  CHECK_ERR(load(le(uint64_t(100000001))), "header length 100000001 exceeds the limit of 100 MB");
  // A header ending exactly at the end of the file loads (no tensors); one byte longer runs past it.
  CHECK(load(safetensors("{}", "")).empty());
  CHECK_ERR(load(le(uint64_t(3)) + "{}"), "header length 3 runs past the end of the file (10 bytes)");
}

TEST_CASE("reader bounds, safetensors: data_offsets against the buffer, each other and the dtype's size") {
  const std::string p = P("offsets.safetensors");
  auto load = [&](const std::string& json, const std::string& data) {
    write_bytes(p, safetensors(json, data));
    return io::load_safetensors<float>(p);
  };
  auto one = [](const std::string& shape, uint64_t b, uint64_t e) {
    return "{\"t\":{\"dtype\":\"F32\",\"shape\":" + shape + ",\"data_offsets\":[" + S(b) + "," + S(e) + "]}}";
  };
  auto two = [](uint64_t b0, uint64_t e0, const std::string& shape1, uint64_t b1, uint64_t e1) {
    return "{\"a\":{\"dtype\":\"F32\",\"shape\":[" + S((e0 - b0) / 4) + "],\"data_offsets\":[" + S(b0) + "," + S(e0) +
           "]},\"z\":{\"dtype\":\"F32\",\"shape\":" + shape1 + ",\"data_offsets\":[" + S(b1) + "," + S(e1) + "]}}";
  };
  const std::string d8 = f32(1) + f32(2);
  CHECK(load(one("[2]", 0, 8), d8)[0].second.to_vector() == std::vector<float>{1, 2});
  // Data one byte short: the offsets run past the data (not a dtype/shape mismatch); one byte over: trailing bytes.
  CHECK_ERR(load(one("[2]", 0, 8), d8.substr(0, 7)),
            "tensor 't': data_offsets [0, 8] run past the end of the data (7 bytes)");
  CHECK_ERR(load(one("[2]", 0, 8), d8 + "x"),
            "the tensors cover 8 bytes of data but the file holds 9 (truncated or trailing bytes)");
  // Offsets one byte short of or over what the dtype and shape need.
  CHECK_ERR(load(one("[2]", 0, 7), d8.substr(0, 7)), "shape [2] of F32 needs 8 bytes but data_offsets [0, 7] hold 7");
  CHECK_ERR(load(one("[2]", 0, 9), d8 + "x"), "shape [2] of F32 needs 8 bytes but data_offsets [0, 9] hold 9");
  // begin == end is a zero-size tensor; begin = end + 1 is reversed.
  const auto z = load(two(0, 8, "[0]", 8, 8), d8);
  REQUIRE(z.size() == 2);
  CHECK(z[1].second.shape() == Shape{0});
  CHECK_ERR(load(two(0, 8, "[0]", 9, 8), d8), "tensor 'z': data_offsets [9, 8] are reversed");
  // Adjacent tensors load; one byte of overlap, or a one-byte hole, is named as such.
  const auto adj = load(two(0, 4, "[1]", 4, 8), d8);
  CHECK(adj[1].second.to_vector() == std::vector<float>{2});
  CHECK_ERR(load(two(0, 4, "[1]", 3, 7), d8), "tensor 'z': data_offsets [3, 7] overlap the previous tensor (which ends at 4)");
  CHECK_ERR(load(two(0, 4, "[1]", 5, 9), d8 + "x"), "tensor 'z': data_offsets [5, 9] leave a hole after byte 4");
  // Offsets one past the end of the buffer.
  CHECK_ERR(load(two(0, 4, "[1]", 5, 9), d8), "tensor 'z': data_offsets [5, 9] run past the end of the data (8 bytes)");
}

TEST_CASE("reader bounds, safetensors: shapes and JSON nesting at their limits") {
  const std::string p = P("fields.safetensors");
  auto load = [&](const std::string& json, const std::string& data) {
    write_bytes(p, safetensors(json, data));
    return io::load_safetensors<float>(p);
  };
  auto entry = [](const std::string& name, const std::string& shape, uint64_t end, const std::string& more = "") {
    return "{\"" + name + "\":{\"dtype\":\"F32\",\"shape\":" + shape + ",\"data_offsets\":[0," + S(end) + "]" + more +
           "}}";
  };
  const std::string d8 = f32(1) + f32(2);
  // 64 dims load, 65 do not.
  const auto t64 = load(entry("t", ones_tuple(64, "[", "]"), 4), f32(3));
  CHECK(t64[0].second.dim() == 64);
  CHECK_ERR(load(entry("t", ones_tuple(65, "[", "]"), 4), f32(3)), "tensor 't': shape has more than 64 dims");
  CHECK_ERR(load(entry("t", "[-1]", 8), d8), "tensor 't': shape holds -1, not a non-negative integer");
  CHECK(load(entry("t", "[0,9007199254740992]", 0), "")[0].second.shape() == Shape{0, 9007199254740992});
  // A dim of 2^53 passes (its size is then the mismatch), 2^53 + 1 is too large.
  CHECK_ERR(load(entry("t", "[9007199254740992]", 8), d8),
            "tensor 't': shape [9007199254740992] of F32 needs 36028797018963968 bytes but data_offsets [0, 8] hold 8");
  CHECK_ERR(load(entry("t", "[9007199254740993]", 8), d8), "tensor 't': dim 9007199254740993 is too large");
  // Nesting: the header object (1), a tensor's entry (2) and an extra key's 6 nested arrays make 8, the limit.
  CHECK(load(entry("t", "[2]", 8, ",\"x\":[[[[[[0]]]]]]"), d8).size() == 1);
  CHECK_ERR(load(entry("t", "[2]", 8, ",\"x\":[[[[[[[0]]]]]]]"), d8), "the JSON header is nested too deeply");
  // Brackets inside strings do not nest, also after an escaped quote.
  CHECK(load(entry("[[[[[[[[[[", "[2]", 8), d8)[0].first == "[[[[[[[[[[");
  CHECK(load(entry("q\\\"[[[[[[[[[[", "[2]", 8), d8)[0].first == "q\"[[[[[[[[[[");
}

// ---------------------------------------------------------------------------------------------------------------
// .npz (ZIP): local header (30 + name) | data ... | central directory (46 + name + extra + comment per entry) |
// end record (22 + comment). The reader trusts only the central directory for sizes, methods and offsets.

namespace {

// One stored member: local header without ZIP64, central directory entry with the given 32-bit size and offset
// fields (the true values unless given), extra field and comment; an archive comment after the end record.
struct ZipSpec {
  Bytes member;
  std::optional<uint32_t> csize, usize, local;
  Bytes extra, entry_comment;
  Bytes comment;
};
Bytes zip_stored(const ZipSpec& s) {
  using npz_test::put16, npz_test::put32;
  const std::string name = "arr_0.npy";
  const uint32_t crc = uint32_t(crc32(0L, s.member.data(), uInt(s.member.size())));
  const uint32_t n = uint32_t(s.member.size());
  Bytes out;
  put32(out, 0x04034b50), put16(out, 20), put16(out, 0), put16(out, 0), put16(out, 0), put16(out, 0x21);
  put32(out, crc), put32(out, n), put32(out, n), put16(out, uint32_t(name.size())), put16(out, 0);
  out.insert(out.end(), name.begin(), name.end());
  out.insert(out.end(), s.member.begin(), s.member.end());
  const uint32_t cd_off = uint32_t(out.size());
  put32(out, 0x02014b50), put16(out, 20), put16(out, 20), put16(out, 0), put16(out, 0), put16(out, 0);
  put16(out, 0x21), put32(out, crc), put32(out, s.csize.value_or(n)), put32(out, s.usize.value_or(n));
  put16(out, uint32_t(name.size())), put16(out, uint32_t(s.extra.size())), put16(out, uint32_t(s.entry_comment.size()));
  put16(out, 0), put16(out, 0), put32(out, 0), put32(out, s.local.value_or(0));
  out.insert(out.end(), name.begin(), name.end());
  out.insert(out.end(), s.extra.begin(), s.extra.end());
  out.insert(out.end(), s.entry_comment.begin(), s.entry_comment.end());
  const uint32_t cd_size = uint32_t(out.size()) - cd_off;
  put32(out, 0x06054b50), put16(out, 0), put16(out, 0), put16(out, 1), put16(out, 1), put32(out, cd_size);
  put32(out, cd_off), put16(out, uint32_t(std::min<size_t>(s.comment.size(), 0xFFFF)));
  out.insert(out.end(), s.comment.begin(), s.comment.end());
  return out;
}
ZipSpec spec(const Bytes& member) {
  ZipSpec s;
  s.member = member;
  return s;
}
Bytes zip64_extra(std::initializer_list<uint64_t> values, uint16_t len_field) {
  Bytes x;
  npz_test::put16(x, 1), npz_test::put16(x, len_field);
  for (uint64_t v : values) npz_test::put64(x, v);
  return x;
}
const std::vector<float> k4 = {1, 2, 3, 4};
// Offsets in a one-member archive without comments: the end record is the last 22 bytes.
size_t eocd_of(const Bytes& z) { return z.size() - 22; }
size_t cd_of(const Bytes& z) { return get32(z, eocd_of(z) + 16); }

}  // namespace

TEST_CASE("reader bounds, npz: the archive's size and its end record (cut short, complete, comments)") {
  const std::string p = P("eocd.npz");
  auto load = [&](const Bytes& b) {
    write(p, b);
    return io::load_npz<float>(p);
  };
  const Bytes good = zip_stored(spec(npz_test::npy_f32({2, 2}, k4)));
  CHECK(load(good).to_vector() == k4);
  // 22 bytes is the smallest archive (an end record, no members); 21 are too short for one.
  Bytes empty = {0x50, 0x4b, 0x05, 0x06};
  empty.resize(22, 0);
  write(p, empty);
  CHECK(io::npz_keys(p).empty());
  CHECK_ERR(load(empty), "load_npz:", "rb_eocd.npz", "no array 'arr_0'");
  CHECK_ERR(load(Bytes(empty.begin(), empty.end() - 1)), "file too short for a ZIP archive (21 bytes)");
  // The end record cut short is named truncated (with how much of it is left), not "not an .npz file".
  for (size_t cut : {size_t(1), size_t(18)}) {
    CAPTURE(cut);
    CHECK_ERR(load(Bytes(good.begin(), good.end() - long(cut))),
              "truncated ZIP end-of-central-directory record (" + S(22 - cut) + " of 22 bytes at the end of the file)");
  }
  // Without its whole signature nothing is left to recognise.
  CHECK_ERR(load(Bytes(good.begin(), good.end() - 19)), "no ZIP end-of-central-directory record (not an .npz file)");
  // Bytes after the end record (a comment or appended data) are allowed, up to the longest comment (65535 bytes).
  Bytes extra_byte = good;
  extra_byte.push_back('x');
  CHECK(load(extra_byte).to_vector() == k4);
  ZipSpec longest = spec(npz_test::npy_f32({2, 2}, k4));
  longest.comment.assign(65535, 'c');
  CHECK(load(zip_stored(longest)).to_vector() == k4);
  longest.comment.push_back('c');  // 65536 bytes: the record is out of the search window
  CHECK_ERR(load(zip_stored(longest)), "no ZIP end-of-central-directory record");
}

TEST_CASE("reader bounds, npz: the central directory's offset, size and entries against the end record") {
  const std::string p = P("cd.npz");
  auto load = [&](const Bytes& b) {
    write(p, b);
    return io::load_npz<float>(p);
  };
  const Bytes good = zip_stored(spec(npz_test::npy_f32({2, 2}, k4)));
  const size_t e = eocd_of(good), cd = cd_of(good), cd_size = e - cd;  // the directory ends where the record starts
  REQUIRE(cd_size == 46 + 9);
  auto with = [&](size_t at, uint32_t v, bool wide = true) {
    Bytes b = good;
    if (wide) set32(b, at, v);
    else set16(b, at, v);
    return b;
  };
  const std::string past = " runs past the end-of-central-directory record at byte " + S(e) + " (file of " +
                           S(good.size()) + " bytes)";
  // Size one byte over (into the end record) or offset one byte late: past the record. Offset one byte early: the
  // signature is off. Size one byte short: the entry's name is cut.
  CHECK_ERR(load(with(e + 12, uint32_t(cd_size + 1))), "central directory (offset " + S(cd) + ", " + S(cd_size + 1) + " bytes)" + past);
  CHECK_ERR(load(with(e + 16, uint32_t(cd + 1))), "central directory (offset " + S(cd + 1) + ", " + S(cd_size) + " bytes)" + past);
  CHECK_ERR(load(with(e + 16, uint32_t(cd - 1))), "central directory entry 0 has a bad signature");
  CHECK_ERR(load(with(e + 12, uint32_t(cd_size - 1))), "central directory entry 0 names run past the directory");
  // An entry needs 46 bytes before its names.
  CHECK_ERR(load(with(e + 12, 45)), "central directory entry 0 is truncated (45 of 46 bytes left in the directory)");
  CHECK_ERR(load(with(e + 12, 46)), "central directory entry 0 names run past the directory");
  // More entries counted than the directory holds; the ZIP64 markers (0xFFFF entries, 0xFFFFFFFF size or offset).
  CHECK_ERR(load(with(e + 10, 2, false)), "central directory entry 1 is truncated (0 of 46 bytes left in the directory)");
  CHECK_ERR(load(with(e + 10, 0xFFFE, false)), "central directory entry 1 is truncated");
  CHECK_ERR(load(with(e + 10, 0xFFFF, false)), "ZIP64 central directory is not supported");
  CHECK_ERR(load(with(e + 12, 0xFFFFFFFFu)), "ZIP64 central directory is not supported");
  CHECK_ERR(load(with(e + 16, 0xFFFFFFFFu)), "ZIP64 central directory is not supported");
  CHECK_ERR(load(with(e + 16, 0xFFFFFFFEu)), "central directory (offset 4294967294, " + S(cd_size) + " bytes)" + past);
  // An entry comment counts towards the entry's length.
  ZipSpec commented = spec(npz_test::npy_f32({2, 2}, k4));
  commented.entry_comment = bytes_of("abc");
  const Bytes c = zip_stored(commented);
  CHECK(load(c).to_vector() == k4);
  Bytes c_short = c;
  set32(c_short, eocd_of(c) + 12, uint32_t(eocd_of(c) - cd_of(c) - 1));
  CHECK_ERR(load(c_short), "central directory entry 0 names run past the directory");
}

TEST_CASE("reader bounds, npz: ZIP64 extra fields in the central directory at their exact lengths") {
  const std::string p = P("zip64.npz");
  auto load = [&](const ZipSpec& s) {
    write(p, zip_stored(s));
    return io::load_npz<float>(p);
  };
  const Bytes m = npz_test::npy_f32({2, 2}, k4);
  const uint64_t n = m.size();
  ZipSpec s = spec(m);
  s.csize = s.usize = 0xFFFFFFFFu;  // both sizes in the ZIP64 field: uncompressed first, then compressed
  s.extra = zip64_extra({n, n}, 16);
  s.entry_comment = bytes_of("abcdefgh");  // the directory goes on after the extra field
  CHECK(load(s).to_vector() == k4);
  // After another extra field (id 0x5455, 5 bytes).
  ZipSpec after = s;
  after.extra = {0x55, 0x54, 5, 0, 1, 2, 3, 4, 5};
  after.extra.insert(after.extra.end(), s.extra.begin(), s.extra.end());
  CHECK(load(after).to_vector() == k4);
  // The local header offset from the field too (a 24-byte field).
  ZipSpec off = s;
  off.local = 0xFFFFFFFFu;
  off.extra = zip64_extra({n, n, 0}, 24);
  CHECK(load(off).to_vector() == k4);
  // A field one byte too short for the second size; a field whose length runs one byte past the extra data.
  ZipSpec shrt = s;
  shrt.extra = zip64_extra({n, n}, 15);
  shrt.extra.pop_back();
  CHECK_ERR(load(shrt), "load_npz:", "entry 'arr_0.npy': short ZIP64 field");
  ZipSpec over = s;
  over.extra = zip64_extra({n, n}, 17);
  CHECK_ERR(load(over), "load_npz:", "entry 'arr_0.npy': bad extra field");
}

TEST_CASE("reader bounds, npz: a member's sizes and offset (limits, the central directory, one past the end)") {
  const std::string p = P("member.npz");
  auto load = [&](const Bytes& b) {
    write(p, b);
    return io::load_npz<float>(p);
  };
  const Bytes m = npz_test::npy_f32({2, 2}, k4);
  const uint32_t n = uint32_t(m.size());
  const Bytes good = zip_stored(spec(m));
  const size_t cd = cd_of(good), data_at = 30 + 9;
  auto stored = [&](uint32_t csize, uint32_t usize) {
    ZipSpec s = spec(m);
    s.csize = csize, s.usize = usize;
    return zip_stored(s);
  };
  const std::string into_cd = " runs past the start of the central directory (byte " + S(cd) + ")";
  // One byte more than the member holds reads into the central directory: named so (it was a CRC mismatch).
  CHECK_ERR(load(stored(n + 1, n + 1)), "member 'arr_0.npy' data (" + S(n + 1) + " bytes at " + S(data_at) + ")" + into_cd);
  CHECK_ERR(load(stored(n, n + 1)), "stored member 'arr_0.npy' has sizes " + S(n) + " != " + S(n + 1));
  // The 2 GiB limit: exactly 2^31 bytes pass it (and run into the directory), one more is refused up front.
  CHECK_ERR(load(stored(0x80000000u, 0x80000000u)), "member 'arr_0.npy' data (2147483648 bytes at " + S(data_at) + ")" + into_cd);
  CHECK_ERR(load(stored(0x80000001u, 0x80000001u)), "member 'arr_0.npy' claims 2147483649 bytes (limit 2147483648)");
  // The local header offset: 30 bytes before the end is the last place a header fits; one later runs past.
  ZipSpec late = spec(m);
  late.local = uint32_t(good.size() - 30);
  CHECK_ERR(load(zip_stored(late)), "member 'arr_0.npy': bad local header signature");
  late.local = uint32_t(good.size() - 29);
  CHECK_ERR(load(zip_stored(late)), "a local file header (bytes " + S(good.size() - 29) + ".." + S(good.size() + 1) +
                                        ") runs past the end of the file (" + S(good.size()) + " bytes)");
  late.local = uint32_t(good.size());
  CHECK_ERR(load(zip_stored(late)), "a local file header (bytes " + S(good.size()) + "..");
  // Compression methods other than 0 and 8.
  Bytes m9 = good;
  set16(m9, cd + 10, 9);
  CHECK_ERR(load(m9), "member 'arr_0.npy' uses compression method 9");

  // Deflated: the claimed size may be up to 1032 · csize + 1024 (then inflating shows the lie); one more is refused.
  const Bytes dz = npz_test::zip({{"arr_0.npy", m}}, true, false);
  CHECK(load(dz).to_vector() == k4);
  const size_t dcd = cd_of(dz);
  const uint32_t csize = get32(dz, dcd + 20);
  Bytes lie = dz;
  set32(lie, dcd + 24, csize * 1032 + 1024);
  CHECK_ERR(load(lie), "member 'arr_0.npy': corrupt deflate data (zlib 1, " + S(n) + " of " + S(csize * 1032 + 1024) + " bytes)");
  set32(lie, dcd + 24, csize * 1032 + 1025);
  CHECK_ERR(load(lie), "member 'arr_0.npy' claims " + S(csize * 1032 + 1025) + " bytes from " + S(csize) +
                           " compressed bytes (more than deflate's 1032:1)");
  // A compressed size one byte over reads into the directory (it passed: the stream ends before that byte).
  Bytes dover = dz;
  set32(dover, dcd + 20, csize + 1);
  CHECK_ERR(load(dover), "member 'arr_0.npy' data (" + S(csize + 1) + " bytes at " + S(data_at) +
                             ") runs past the start of the central directory (byte " + S(dcd) + ")");
}

TEST_CASE("reader bounds, npz: the .npy inside a member (its prefix, header length and data size)") {
  const std::string p = P("npy_member.npz");
  auto load = [&](const std::string& member) {
    write(p, zip_stored(spec(bytes_of(member))));
    return io::load_npz<float>(p);
  };
  const std::string where = "load_npz: '" + p + "' member 'arr_0.npy': ";
  const std::string d16 = f32(1) + f32(2) + f32(3) + f32(4);
  const std::string h22 = npy_shape("(2, 2)");
  CHECK(load(npy(h22, d16)).to_vector() == k4);
  // The 10-byte prefix: 9 bytes are too short (not "bad magic"); exactly 10 reach the header, named by load_npz.
  CHECK_ERR(load(npy(h22, d16).substr(0, 9)), where + "member of 9 bytes is too short for a .npy header (10 bytes)");
  CHECK_ERR(load(npy("", "")), where + "bad header: the header does not start with '{'");
  CHECK_ERR(load(npy("", "", 2).substr(0, 11)), where + "truncated .npy header (11 bytes, version 2 needs 12)");
  CHECK_ERR(load("\x93NUMPZ" + npy(h22, d16).substr(6)), where + "member is not a .npy array (bad magic)");
  // The header ends exactly at the end of the member (an empty array); one byte less and it runs past.
  const std::string h0 = npy(kNpyH0, "");
  CHECK(load(h0).shape() == Shape{0});
  CHECK_ERR(load(h0.substr(0, h0.size() - 1)), where + ".npy header length " + S(kNpyH0.size()) +
                                                   " runs past the member (" + S(h0.size() - 1) + " bytes)");
  // The data fills the member exactly.
  CHECK_ERR(load(npy(h22, d16.substr(0, 15))), where + "shape [2,2] of 4-byte elements does not match the 15 data bytes");
  CHECK_ERR(load(npy(h22, d16 + "x")), where + "shape [2,2] of 4-byte elements does not match the 17 data bytes");
  // Fortran order: 1-d arrays are the same bytes either way; 2-d ones are refused.
  CHECK(load(npy(npy_shape("(2,)", "<f4", "True"), f32(5) + f32(6))).to_vector() == std::vector<float>{5, 6});
  CHECK_ERR(load(npy(npy_shape("(2, 1)", "<f4", "True"), f32(5) + f32(6))), where + "Fortran-order arrays are not supported");
}

// ---------------------------------------------------------------------------------------------------------------
// Images: the size and channel limits (PNG headers written here; nothing is allocated before they are checked),
// the PNG deflate pre-check's bound and chunk walk, the format sniffing, TIFF strips.

namespace {

std::string png_chunk(const char* type, const std::string& data) {
  std::string c = std::string(type, 4) + data;
  const uint32_t crc = uint32_t(crc32(0L, reinterpret_cast<const Bytef*>(c.data()), uInt(c.size())));
  return be32(uint32_t(data.size())) + c + be32(crc);
}
// An 8-bit PNG of colour type `ct` (0 gray, 4 gray+alpha); no IDAT when `zdata` is empty.
std::string png_file(uint32_t w, uint32_t h, int ct, const std::string& zdata) {
  const std::string ihdr = be32(w) + be32(h) + std::string{8, char(ct), 0, 0, 0};
  std::string s = std::string("\x89PNG\r\n\x1a\n", 8) + png_chunk("IHDR", ihdr);
  if (!zdata.empty()) s += png_chunk("IDAT", zdata);
  return s + png_chunk("IEND", "");
}

// A little-endian uncompressed TIFF, one strip per row, the strips last in the file; `sample_format` 0 leaves the
// tag out (unsigned integers).
std::string tiff_file(uint32_t w, uint32_t h, uint16_t bps, const std::string& pixels, uint16_t spp = 1,
                      uint16_t planar = 1, uint16_t sample_format = 0) {
  const uint32_t row = w * spp * bps / 8;
  const uint16_t n = sample_format ? 11 : 10;
  const uint32_t arrays = 8 + 2 + 12 * n + 4, data = arrays + (h > 1 ? 8 * h : 0);
  std::string s = std::string("II*\0", 4) + le(uint32_t(8)) + le(n);
  auto entry = [&](uint16_t tag, uint16_t type, uint32_t count, uint32_t value) {
    s += le(tag) + le(type) + le(count) + (type == 3 && count == 1 ? le(uint16_t(value)) + le(uint16_t(0)) : le(value));
  };
  entry(256, 4, 1, w);
  entry(257, 4, 1, h);
  entry(258, 3, 1, bps);
  entry(259, 3, 1, 1);                                     // no compression
  entry(262, 3, 1, 1);                                     // min-is-black
  entry(273, 4, h, h > 1 ? arrays : data);                 // strip offsets
  entry(277, 3, 1, spp);                                   // samples per pixel
  entry(278, 4, 1, 1);                                     // rows per strip
  entry(279, 4, h, h > 1 ? arrays + 4 * h : row);          // strip byte counts
  entry(284, 3, 1, planar);                                // 1 contiguous, 2 separate planes
  if (sample_format) entry(339, 3, 1, sample_format);
  s += le(uint32_t(0));
  if (h > 1) {
    for (uint32_t y = 0; y < h; ++y) s += le(uint32_t(data + y * row));
    for (uint32_t y = 0; y < h; ++y) s += le(row);
  }
  REQUIRE(s.size() == data);
  return s + pixels;
}

}  // namespace

TEST_CASE("reader bounds, images: the largest side and sample count load or pass, one more is refused") {
  const std::string p = P("side.png");
  auto load = [&](const std::string& bytes) {
    write_bytes(p, bytes);
    return io::load_image<float>(p);
  };
  // 32768 is the largest side: a 32768×1 and a 1×32768 image load (rows of filter byte 0 + zero pixels).
  const std::string wide = zlib_of(std::string(1 + 32768, '\0')), tall = zlib_of(std::string(2 * 32768, '\0'));
  CHECK(load(png_file(32768, 1, 0, wide)).shape() == Shape{1, 1, 32768});
  CHECK(load(png_file(1, 32768, 0, tall)).shape() == Shape{1, 32768, 1});
  CHECK_ERR(load(png_file(32769, 1, 0, wide)), "load_image:", "rb_side.png", "bad image size 32769x1");
  CHECK_ERR(load(png_file(1, 32769, 0, tall)), "bad image size 1x32769");
  // 2^27 samples are the most (w·h·c): headers of exactly that many pass the check (and have no image data),
  // one more row is refused; for two channels, half the rows.
  const std::string no_data = "the deflate stream does not end";
  CHECK_ERR(load(png_file(32768, 4096, 0, "")), no_data);
  CHECK_ERR(load(png_file(32768, 4097, 0, "")), "image of 32768x4097x1 samples exceeds the limit of 134217728");
  CHECK_ERR(load(png_file(32768, 2048, 4, "")), no_data);
  CHECK_ERR(load(png_file(32768, 2049, 4, "")), "image of 32768x2049x2 samples exceeds the limit of 134217728");
}

TEST_CASE("reader bounds, images: the PNG deflate pre-check's bound and chunk walk, format sniffing") {
  const std::string p = P("deflate.png");
  auto load = [&](const std::string& bytes) {
    write_bytes(p, bytes);
    return io::load_image<float>(p);
  };
  // A 1×1 grey image may inflate to 2·h·(2·w·c + 1) + 4096 = 4102 bytes (stb ignores what follows the pixels).
  const Tensor<float> one = load(png_file(1, 1, 0, zlib_of(std::string(1, '\0') + std::string(1, char(200)) + std::string(4100, '\0'))));
  CHECK(one.to_vector() == std::vector<float>{200});
  CHECK_ERR(load(png_file(1, 1, 0, zlib_of(std::string(4103, '\0')))), "PNG image data inflates beyond 4102 bytes for 1x1x1");
  // An IDAT chunk ending exactly at the end of the file is inflated (then stb finds no CRC and no IEND); one byte
  // less and its stream cannot end.
  const std::string z = zlib_of(std::string("\0\x07", 2));
  const std::string full = png_file(1, 1, 0, z);
  CHECK(load(full).to_vector() == std::vector<float>{7});
  const size_t idat_end = full.size() - 12 - 4;  // before the IDAT's CRC and the 12-byte IEND chunk
  const std::string cut = full.substr(0, idat_end);
  const std::string msg = error_of([&] { load(cut); });
  CHECK_MESSAGE(msg.find("corrupt or truncated image") != std::string::npos, msg);
  CHECK_ERR(load(full.substr(0, idat_end - 1)), "truncated or corrupt PNG image data (the deflate stream does not end)");
  // Sniffing: a PNG signature needs 8 bytes, JPEG's 3, TIFF's 4; one byte less is no known format.
  CHECK_ERR(load(std::string("\x89PNG\r\n\x1a", 7)), "not a PNG, JPEG or TIFF file (7 bytes)");
  CHECK_ERR(load(std::string("\x89PNG\r\n\x1a\n", 8)), "corrupt or unsupported image");
  CHECK_ERR(load(std::string("\xFF\xD8", 2)), "not a PNG, JPEG or TIFF file (2 bytes)");
  CHECK_ERR(load(std::string("\xFF\xD8\xFF", 3)), "corrupt or unsupported image");
  CHECK_ERR(load(std::string("II*", 3)), "not a PNG, JPEG or TIFF file (3 bytes)");
  CHECK_ERR(load(std::string("II*\0", 4)), "cannot read TIFF");
}

TEST_CASE("reader bounds, images: TIFF strips one byte short, complete and over; bit depth and side limits") {
  const std::string p = P("strips.tiff");
  auto load = [&](const std::string& bytes) {
    write_bytes(p, bytes);
    return io::load_image<float>(p);
  };
  std::string px;
  for (uint16_t v : {1, 2, 1023, 65535, 0, 512}) px += le(v);
  const std::string full = tiff_file(3, 2, 16, px);
  CHECK(load(full).to_vector() == std::vector<float>{1, 2, 1023, 65535, 0, 512});
  CHECK(load(full + "xyz").shape() == Shape{1, 2, 3});  // bytes after the last strip are no part of the image
  // The last strip one byte short fails at its row (1); a strip of row 0 cut fails at row 0.
  CHECK_ERR(load(full.substr(0, full.size() - 1)), "load_image:", "rb_strips.tiff", "corrupt or truncated TIFF at row 1");
  CHECK_ERR(load(full.substr(0, full.size() - 7)), "corrupt or truncated TIFF at row 0");
  CHECK_ERR(load(tiff_file(3, 2, 12, px)), "unsupported TIFF bit depth 12 (expected 8 or 16)");
  // Format: unsigned samples only (3 = IEEE float), interleaved when there are several, at most 4 channels.
  CHECK_ERR(load(tiff_file(3, 2, 16, px, 1, 1, 3)), "unsupported TIFF sample format 3 (expected unsigned)");
  CHECK(load(tiff_file(3, 2, 16, px, 1, 1, 1)).shape() == Shape{1, 2, 3});  // the tag saying unsigned
  CHECK_ERR(load(tiff_file(1, 2, 8, "abcd", 2, 2)), "planar-separate TIFF is not supported");
  const Tensor<float> four = load(tiff_file(1, 1, 8, "\x01\x02\x03\x04", 4));
  CHECK(four.shape() == Shape{4, 1, 1});
  CHECK(four.to_vector() == std::vector<float>{1, 2, 3, 4});
  CHECK_ERR(load(tiff_file(1, 1, 8, "\x01\x02\x03\x04\x05", 5)), "unsupported channel count 5");
  // The largest side loads, one more is refused.
  CHECK(load(tiff_file(32768, 1, 8, std::string(32768, '\x05'))).shape() == Shape{1, 1, 32768});
  CHECK_ERR(load(tiff_file(32769, 1, 8, std::string(32769, '\x05'))), "bad image size 32769x1");
}

// ---------------------------------------------------------------------------------------------------------------
// Calibration JSON, depth files and the Gated Stereo file lookup.

TEST_CASE("reader bounds, calibration: image size, array lengths and JSON nesting at their limits") {
  const std::string p = P("calib.json");
  auto camera = [](const std::string& w, const std::string& h, const std::string& k, const std::string& d) {
    return "{\"width\":" + w + ",\"height\":" + h + ",\"K\":" + k +
           ",\"R\":[1,0,0,0,1,0,0,0,1],\"P\":[1,0,0,0,0,1,0,0,0,0,1,0],\"D\":" + d + "}";
  };
  const std::string k9 = "[1,0,0,0,1,0,0,0,1]", d5 = "[0,0,0,0,0]";
  auto load = [&](const std::string& cam) {
    write_bytes(p, cam);
    return io::load_camera_info(p);
  };
  const io::CameraInfo big = load(camera("65536", "1", k9, d5));
  CHECK(big.width == 65536);
  CHECK(load(camera("1", "65536", k9, "[]")).height == 65536);
  const std::string bad = "CameraInfo has a bad image size ";
  CHECK_ERR(load(camera("65537", "1", k9, d5)), "load_calibration:", "rb_calib.json", bad + "65537x1");
  CHECK_ERR(load(camera("1", "65537", k9, d5)), bad + "1x65537");
  CHECK_ERR(load(camera("0", "1", k9, d5)), bad + "0x1");
  CHECK_ERR(load(camera("640.5", "480", k9, d5)), bad + "640.5x480");  // was truncated to 640
  CHECK_ERR(load(camera("1", "1", "[1,0,0,0,1,0,0,0]", d5)), "CameraInfo.K must be an array of 9 numbers");
  CHECK_ERR(load(camera("1", "1", "[1,0,0,0,1,0,0,0,1,0]", d5)), "CameraInfo.K must be an array of 9 numbers");
  CHECK_ERR(load(camera("1", "1", k9, "[0,0,0,0]")), "CameraInfo.D must be an array of 5 numbers");
  CHECK_ERR(load(camera("1", "1", k9, "[0,0,0,0,0,0]")), "CameraInfo.D must be an array of 5 numbers");
  // Nesting: nlohmann counts the root at depth 0, so 65 nested arrays reach depth 64, the limit; 66 exceed it.
  write_bytes(p, std::string(65, '[') + std::string(65, ']'));
  CHECK(io::load_json(p).is_array());
  write_bytes(p, std::string(66, '[') + std::string(66, ']'));
  CHECK_ERR(io::load_json(p), "load_json:", "JSON nested deeper than 64 levels");
}

TEST_CASE("reader bounds, depth files: shapes and values at their limits; Gated Stereo's exact file name") {
  const std::string p = P("depth.npy");
  auto load = [&](const Shape& s, const std::vector<float>& v) {
    io::save_npy(p, Tensor<float>::from_vector(s, v));
    return gatedrccb::eval::load_depth_map(p);
  };
  CHECK(load({2, 2}, {0, 1, 2, 3}).shape() == Shape{1, 2, 2});
  CHECK(load({1, 1, 2}, {0, 0}).to_vector() == std::vector<float>{0, 0});  // 0 (no value) is a depth
  CHECK_ERR(load({1, 2}, {0, -1e-45f}), "load_depth_map:", "rb_depth.npy", "at element 1 is not a finite depth >= 0");
  CHECK_ERR(load({4}, {1, 2, 3, 4}), "expected an H×W or 1×H×W depth map, got [4]");
  CHECK_ERR(load({1, 1, 1, 2}, {1, 2}), "expected an H×W or 1×H×W depth map, got [1,1,1,2]");

  // Gated Stereo names files <idx><suffix><ext>; the name may also be exactly <idx><ext>.
  const std::string root = tmp_path("rb_stereo");
  gd::GatedStereoLayout l{root};
  const gd::GatedStereoEntry e{"rec", "00042", false};
  const std::string dir = l.lidar_dir("rec");
  for (size_t i = 1; i <= dir.size(); ++i)
    if (i == dir.size() || dir[i] == '/') ::mkdir(dir.substr(0, i).c_str(), 0755);
  write_bytes(dir + "/0004.npz", "");
  CHECK_ERR(gd::gated_stereo_lidar_path(l, e), "read_gated_stereo_frame:", "no file 00042*.npz");
  write_bytes(dir + "/00042.npz", "");
  CHECK(gd::gated_stereo_lidar_path(l, e) == dir + "/00042.npz");
}
