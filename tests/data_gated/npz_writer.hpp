#pragma once
// A minimal .npz writer for the tests (our own bytes, independent of the reader): one or more .npy members in a
// ZIP archive, stored or deflated, optionally with np.savez's ZIP64 local headers (sizes 0xFFFFFFFF + extra).
#include <zlib.h>

#include <cstdint>
#include <cstdio>
#include <string>
#include <utility>
#include <vector>

namespace npz_test {

using Bytes = std::vector<unsigned char>;

inline void put16(Bytes& b, uint32_t v) {
  b.push_back(uint8_t(v));
  b.push_back(uint8_t(v >> 8));
}
inline void put32(Bytes& b, uint32_t v) {
  put16(b, v & 0xFFFF);
  put16(b, v >> 16);
}
inline void put64(Bytes& b, uint64_t v) {
  put32(b, uint32_t(v));
  put32(b, uint32_t(v >> 32));
}

// A version-1.0 .npy of float32 values with the given shape.
inline Bytes npy_f32(const std::vector<int64_t>& shape, const std::vector<float>& v) {
  std::string dims;
  for (size_t i = 0; i < shape.size(); ++i) dims += std::to_string(shape[i]) + (shape.size() == 1 || i + 1 < shape.size() ? "," : "");
  std::string h = "{'descr': '<f4', 'fortran_order': False, 'shape': (" + dims + "), }";
  while ((10 + h.size() + 1) % 64) h += ' ';
  h += '\n';
  Bytes b = {0x93, 'N', 'U', 'M', 'P', 'Y', 1, 0};
  put16(b, uint32_t(h.size()));
  b.insert(b.end(), h.begin(), h.end());
  const unsigned char* p = reinterpret_cast<const unsigned char*>(v.data());
  b.insert(b.end(), p, p + v.size() * 4);
  return b;
}

struct Member {
  std::string name;  // e.g. "arr_0.npy"
  Bytes data;
};

inline Bytes zip(const std::vector<Member>& members, bool use_deflate, bool zip64_local) {
  Bytes out, cd;
  for (const auto& m : members) {
    Bytes comp = m.data;
    if (use_deflate) {
      z_stream s{};
      deflateInit2(&s, Z_BEST_COMPRESSION, Z_DEFLATED, -MAX_WBITS, 8, Z_DEFAULT_STRATEGY);
      comp.resize(deflateBound(&s, uLong(m.data.size())));
      s.next_in = const_cast<unsigned char*>(m.data.data());
      s.avail_in = uInt(m.data.size());
      s.next_out = comp.data();
      s.avail_out = uInt(comp.size());
      ::deflate(&s, Z_FINISH);
      comp.resize(s.total_out);
      deflateEnd(&s);
    }
    const uint32_t crc = uint32_t(crc32(0L, m.data.data(), uInt(m.data.size())));
    const uint32_t off = uint32_t(out.size());
    put32(out, 0x04034b50);
    put16(out, 45);
    put16(out, 0);
    put16(out, use_deflate ? 8 : 0);
    put16(out, 0);
    put16(out, 0x21);
    put32(out, crc);
    put32(out, zip64_local ? 0xFFFFFFFFu : uint32_t(comp.size()));
    put32(out, zip64_local ? 0xFFFFFFFFu : uint32_t(m.data.size()));
    put16(out, uint32_t(m.name.size()));
    put16(out, zip64_local ? 20 : 0);
    out.insert(out.end(), m.name.begin(), m.name.end());
    if (zip64_local) {
      put16(out, 1);
      put16(out, 16);
      put64(out, m.data.size());
      put64(out, comp.size());
    }
    out.insert(out.end(), comp.begin(), comp.end());
    put32(cd, 0x02014b50);
    put16(cd, 45);
    put16(cd, 45);
    put16(cd, 0);
    put16(cd, use_deflate ? 8 : 0);
    put16(cd, 0);
    put16(cd, 0x21);
    put32(cd, crc);
    put32(cd, uint32_t(comp.size()));
    put32(cd, uint32_t(m.data.size()));
    put16(cd, uint32_t(m.name.size()));
    put16(cd, 0);
    put16(cd, 0);
    put16(cd, 0);
    put16(cd, 0);
    put32(cd, 0);
    put32(cd, off);
    cd.insert(cd.end(), m.name.begin(), m.name.end());
  }
  const uint32_t cd_off = uint32_t(out.size());
  out.insert(out.end(), cd.begin(), cd.end());
  put32(out, 0x06054b50);
  put16(out, 0);
  put16(out, 0);
  put16(out, uint32_t(members.size()));
  put16(out, uint32_t(members.size()));
  put32(out, uint32_t(cd.size()));
  put32(out, cd_off);
  put16(out, 0);
  return out;
}

inline void write(const std::string& path, const Bytes& b) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  std::fwrite(b.data(), 1, b.size(), f);
  std::fclose(f);
}

}  // namespace npz_test
