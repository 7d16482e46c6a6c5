#pragma once
// NumPy .npz archives (the LiDAR depth maps of Gated2Depth, Gated2Gated, SeeingThroughFog and Gated Stereo:
// key "arr_0", float32 720×1280 metres; docs/GATED.md). An .npz is a ZIP file of .npy members, stored
// (method 0) or deflated (method 8, np.savez_compressed). The reader trusts only the central directory for sizes
// and methods (np.savez writes ZIP64 local headers with 0xFFFFFFFF sizes), validates every offset and length
// against the file before reading, bounds the decompressed size (2 GiB, and deflate's 1032:1 ratio, before any
// allocation), checks the CRC-32, then parses the member as a
// .npy (io/npy.hpp's header parser; C order, dtypes f4 f8 u1 u2). Errors: gatedrccb::Error "load_npz: '<path>': ...".
#include <zlib.h>

#include <cstring>
#include <string>
#include <vector>

#include "npy.hpp"

namespace gatedrccb::io {

namespace detail {

constexpr uint64_t kNpzMaxMember = uint64_t(1) << 31;  // 2 GiB decompressed: far above any depth map

struct ZipEntry {
  std::string name;
  uint16_t method = 0;
  uint32_t crc = 0;
  uint64_t csize = 0, usize = 0, local_offset = 0;
  uint64_t cd_offset = 0;  // where the central directory starts: every member's data ends at or before it
};

inline std::vector<ZipEntry> zip_directory(detail::FileReader& f) {
  const char* op = "load_npz";
  const uint64_t size = f.size();
  if (size < 22) detail::file_fail(op, f.path(), "file too short for a ZIP archive (", size, " bytes)");
  // The end-of-central-directory record: the last 22 bytes plus a comment of at most 65535 bytes.
  const uint64_t tail = std::min<uint64_t>(size, 22 + 65535);
  std::vector<unsigned char> t(static_cast<size_t>(tail));
  f.read(size - tail, t.data(), tail, "the end of central directory");
  int64_t eocd = -1;
  for (int64_t i = int64_t(tail) - 22; i >= 0; --i)
    if (detail::le32(&t[size_t(i)]) == 0x06054b50u) {
      eocd = i;
      break;
    }
  if (eocd < 0) {
    // The record's signature within the last 21 bytes: the file was cut short, not something other than a ZIP.
    for (int64_t i = int64_t(tail) - 4; i >= 0 && i > int64_t(tail) - 22; --i)
      if (detail::le32(&t[size_t(i)]) == 0x06054b50u)
        detail::file_fail(op, f.path(), "truncated ZIP end-of-central-directory record (", int64_t(tail) - i,
                              " of 22 bytes at the end of the file)");
    detail::file_fail(op, f.path(), "no ZIP end-of-central-directory record (not an .npz file)");
  }
  const unsigned char* e = &t[size_t(eocd)];
  const uint64_t eocd_at = size - tail + uint64_t(eocd);  // the record's offset in the file
  const uint64_t entries = detail::le16(e + 10), cd_size = detail::le32(e + 12),
                 cd_off = detail::le32(e + 16);
  if (entries == 0xFFFF || cd_size == 0xFFFFFFFFu || cd_off == 0xFFFFFFFFu)
    detail::file_fail(op, f.path(), "ZIP64 central directory is not supported (archive > 4 GiB?)");
  // The directory ends where the end record starts (a bound by the file size let a size one too large pass).
  if (cd_off > eocd_at || cd_size > eocd_at - cd_off)
    detail::file_fail(op, f.path(), "central directory (offset ", cd_off, ", ", cd_size,
                          " bytes) runs past the end-of-central-directory record at byte ", eocd_at, " (file of ",
                          size, " bytes)");
  std::vector<unsigned char> cd(static_cast<size_t>(cd_size));
  f.read(cd_off, cd.data(), cd_size, "the central directory");
  std::vector<ZipEntry> out;
  uint64_t p = 0;
  for (uint64_t k = 0; k < entries; ++k) {
    if (cd_size - p < 46)
      detail::file_fail(op, f.path(), "central directory entry ", k, " is truncated (", cd_size - p,
                            " of 46 bytes left in the directory)");
    if (detail::le32(&cd[size_t(p)]) != 0x02014b50u)
      detail::file_fail(op, f.path(), "central directory entry ", k, " has a bad signature");
    const unsigned char* h = &cd[size_t(p)];
    ZipEntry z;
    z.method = detail::le16(h + 10);
    z.crc = detail::le32(h + 16);
    z.csize = detail::le32(h + 20);
    z.usize = detail::le32(h + 24);
    const uint64_t nlen = detail::le16(h + 28), xlen = detail::le16(h + 30), clen = detail::le16(h + 32);
    z.local_offset = detail::le32(h + 42);
    z.cd_offset = cd_off;
    if (cd_size - p - 46 < nlen + xlen + clen)
      detail::file_fail(op, f.path(), "central directory entry ", k, " names run past the directory");
    z.name.assign(reinterpret_cast<const char*>(h + 46), size_t(nlen));
    // ZIP64 extra field (id 1): the 64-bit values of the fields that read 0xFFFFFFFF, in this order.
    const unsigned char* x = h + 46 + nlen;
    for (uint64_t q = 0; q + 4 <= xlen;) {
      const uint16_t id = detail::le16(x + q), len = detail::le16(x + q + 2);
      if (q + 4 + len > xlen) detail::file_fail(op, f.path(), "entry '", z.name, "': bad extra field");
      if (id == 1) {
        uint64_t r = q + 4;
        auto take = [&](uint64_t& v) {
          if (v != 0xFFFFFFFFu) return;
          if (r + 8 > q + 4 + len) detail::file_fail(op, f.path(), "entry '", z.name, "': short ZIP64 field");
          v = detail::le64(x + r);
          r += 8;
        };
        take(z.usize);
        take(z.csize);
        take(z.local_offset);
      }
      q += 4 + len;
    }
    out.push_back(z);
    p += 46 + nlen + xlen + clen;
  }
  return out;
}

// The decompressed bytes of one member.
inline std::vector<unsigned char> zip_read(detail::FileReader& f, const ZipEntry& z) {
  const char* op = "load_npz";
  const std::string& path = f.path();
  if (z.usize > kNpzMaxMember)
    detail::file_fail(op, path, "member '", z.name, "' claims ", z.usize, " bytes (limit ", kNpzMaxMember, ")");
  // Deflate cannot expand data more than 1032:1, so a size claim beyond that is a lie: refuse it before allocating.
  if (z.method == 8 && z.usize > z.csize * 1032 + 1024)
    detail::file_fail(op, path, "member '", z.name, "' claims ", z.usize, " bytes from ", z.csize,
                          " compressed bytes (more than deflate's 1032:1)");
  if (z.method != 0 && z.method != 8)
    detail::file_fail(op, path, "member '", z.name, "' uses compression method ", z.method,
                          " (only stored and deflate are supported)");
  unsigned char lh[30];
  f.read(z.local_offset, lh, 30, "a local file header");
  if (detail::le32(lh) != 0x04034b50u)
    detail::file_fail(op, path, "member '", z.name, "': bad local header signature");
  const uint64_t data = z.local_offset + 30 + detail::le16(lh + 26) + detail::le16(lh + 28);
  // Members precede the central directory: a size one too large must not read into it (that read ended in a
  // CRC mismatch for a stored member, and passed for a deflated one whose stream ends early).
  if (data > z.cd_offset || z.csize > z.cd_offset - data)
    detail::file_fail(op, path, "member '", z.name, "' data (", z.csize, " bytes at ", data,
                          ") runs past the start of the central directory (byte ", z.cd_offset, ")");
  std::vector<unsigned char> comp(static_cast<size_t>(z.csize));
  f.read(data, comp.data(), z.csize, "member data");
  std::vector<unsigned char> out;
  if (z.method == 0) {
    if (z.csize != z.usize)
      detail::file_fail(op, path, "stored member '", z.name, "' has sizes ", z.csize, " != ", z.usize);
    out = std::move(comp);
  } else {
    out.resize(size_t(z.usize));
    z_stream s;
    std::memset(&s, 0, sizeof(s));
    if (inflateInit2(&s, -MAX_WBITS) != Z_OK) detail::file_fail(op, path, "zlib initialisation failed");
    s.next_in = comp.data();
    s.avail_in = uInt(comp.size());
    s.next_out = out.data();
    s.avail_out = uInt(out.size());
    const int rc = inflate(&s, Z_FINISH);
    const uint64_t produced = s.total_out;
    inflateEnd(&s);
    if (rc != Z_STREAM_END || produced != z.usize)
      detail::file_fail(op, path, "member '", z.name, "': corrupt deflate data (zlib ", rc, ", ", produced,
                            " of ", z.usize, " bytes)");
  }
  const uint32_t crc = uint32_t(crc32(0L, out.data(), uInt(out.size())));
  if (crc != z.crc) detail::file_fail(op, path, "member '", z.name, "': CRC-32 mismatch (corrupt file)");
  return out;
}

template <class T>
Tensor<T> npy_from_bytes(const std::vector<unsigned char>& b, const std::string& where) {
  const char* op = "load_npz";
  if (b.size() < 10) fail(op, where, ": member of ", b.size(), " bytes is too short for a .npy header (10 bytes)");
  if (std::memcmp(b.data(), "\x93NUMPY", 6) != 0) fail(op, where, ": member is not a .npy array (bad magic)");
  const int major = b[6];
  if (major < 1 || major > 3) fail(op, where, ": unsupported .npy version ", major);
  uint64_t hlen, hstart;
  if (major == 1) {
    hlen = detail::le16(&b[8]);
    hstart = 10;
  } else {
    if (b.size() < 12) fail(op, where, ": truncated .npy header (", b.size(), " bytes, version ", major, " needs 12)");
    hlen = detail::le32(&b[8]);
    hstart = 12;
  }
  if (hlen > b.size() - hstart)
    fail(op, where, ": .npy header length ", hlen, " runs past the member (", b.size(), " bytes)");
  const std::string text(reinterpret_cast<const char*>(&b[size_t(hstart)]), size_t(hlen));
  const detail::NpyHeader h = detail::NpyHeaderParser(text, where, op).parse();
  if (h.fortran && h.shape.size() > 1) fail(op, where, ": Fortran-order arrays are not supported in .npz");
  const uint64_t avail = b.size() - hstart - hlen;
  uint64_t nbytes = 0;
  if (!detail::checked_nbytes(h.shape, uint64_t(h.itemsize), kNpzMaxMember, nbytes) || nbytes != avail)
    fail(op, where, ": shape ", h.shape, " of ", h.itemsize, "-byte elements does not match the ", avail,
         " data bytes");
  Tensor<T> t = Tensor<T>::empty(h.shape);
  detail::npy_convert(&b[size_t(hstart + hlen)], t.data(), t.numel(), h);
  return t;
}

}  // namespace detail

// Names of the arrays in an .npz (member names without ".npy").
inline std::vector<std::string> npz_keys(const std::string& path) {
  detail::FileReader f("load_npz", path);
  std::vector<std::string> keys;
  for (const auto& z : detail::zip_directory(f))
    keys.push_back(z.name.size() > 4 && z.name.compare(z.name.size() - 4, 4, ".npy") == 0
                       ? z.name.substr(0, z.name.size() - 4)
                       : z.name);
  return keys;
}

// The array `key` (default "arr_0", np.savez's name for its first positional argument).
template <class T>
Tensor<T> load_npz(const std::string& path, const std::string& key = "arr_0") {
  detail::FileReader f("load_npz", path);
  for (const auto& z : detail::zip_directory(f))
    if (z.name == key + ".npy" || z.name == key)
      return detail::npy_from_bytes<T>(detail::zip_read(f, z), "'" + path + "' member '" + z.name + "'");
  fail("load_npz", "'", path, "': no array '", key, "'");
}

}  // namespace gatedrccb::io
