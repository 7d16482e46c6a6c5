#pragma once
// Shared plumbing of the binary array/weight readers and writers (npy.hpp, safetensors.hpp): a bounds-checked file
// reader, atomic writes (temporary name + rename, so a failed or interrupted write never leaves a partial file in
// place of a good one), little-endian decoding, and IEEE half / bfloat16 -> float conversion.
// Errors are gatedrccb::Error "<op>: '<path>': <problem>".
#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include <unistd.h>

#include "../core/error.hpp"

#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ != __ORDER_LITTLE_ENDIAN__
#error "gatedrccb io: the .npy/safetensors readers assume a little-endian host"
#endif

namespace gatedrccb::io::detail {

template <class... Parts>
[[noreturn]] void file_fail(const char* op, const std::string& path, const Parts&... parts) {
  fail(op, "'", path, "': ", parts...);
}

// A read-only file whose size is known up front; every read is checked against it before it happens.
class FileReader {
 public:
  FileReader(const char* op, std::string path) : op_(op), path_(std::move(path)) {
    f_ = std::fopen(path_.c_str(), "rb");
    if (!f_) file_fail(op_, path_, "cannot open for reading (", std::strerror(errno), ")");
    if (std::fseek(f_, 0, SEEK_END) != 0) {
      std::fclose(f_);
      file_fail(op_, path_, "cannot seek (not a regular file?)");
    }
    const long s = std::ftell(f_);
    if (s < 0) {
      std::fclose(f_);
      file_fail(op_, path_, "cannot determine the file size (not a regular file?)");
    }
    size_ = uint64_t(s);
    std::rewind(f_);
  }
  ~FileReader() {
    if (f_) std::fclose(f_);
  }
  FileReader(const FileReader&) = delete;
  FileReader& operator=(const FileReader&) = delete;

  uint64_t size() const { return size_; }
  const std::string& path() const { return path_; }
  const char* op() const { return op_; }

  // Reads n bytes at `offset`; `what` names the part of the file in the error.
  void read(uint64_t offset, void* dst, uint64_t n, const char* what) {
    if (offset > size_ || n > size_ - offset)
      file_fail(op_, path_, what, " (bytes ", offset, "..", offset + n, ") runs past the end of the file (", size_,
                " bytes)");
    if (n == 0) return;
    if (std::fseek(f_, long(offset), SEEK_SET) != 0 || std::fread(dst, 1, size_t(n), f_) != size_t(n))
      file_fail(op_, path_, "read error in ", what);
  }

 private:
  const char* op_;
  std::string path_;
  std::FILE* f_ = nullptr;
  uint64_t size_ = 0;
};

inline uint16_t le16(const unsigned char* p) { return uint16_t(p[0] | (p[1] << 8)); }
inline uint32_t le32(const unsigned char* p) {
  return uint32_t(p[0]) | (uint32_t(p[1]) << 8) | (uint32_t(p[2]) << 16) | (uint32_t(p[3]) << 24);
}
inline uint64_t le64(const unsigned char* p) { return uint64_t(le32(p)) | (uint64_t(le32(p + 4)) << 32); }

// IEEE 754 binary16 -> float (exact: every half is a float).
inline float half_to_float(uint16_t h) {
  const uint32_t sign = uint32_t(h & 0x8000u) << 16;
  const uint32_t exp = (h >> 10) & 0x1fu, mant = h & 0x3ffu;
  if (exp == 0) {  // zero or subnormal: mant · 2^-24
    const float v = std::ldexp(float(mant), -24);
    return sign ? -v : v;
  }
  uint32_t bits;
  if (exp == 31)
    bits = sign | 0x7f800000u | (mant << 13);  // Inf / NaN (payload kept)
  else
    bits = sign | ((exp + 112u) << 23) | (mant << 13);
  float f;
  std::memcpy(&f, &bits, 4);
  return f;
}
// bfloat16 -> float: the upper 16 bits of a float.
inline float bf16_to_float(uint16_t h) {
  const uint32_t bits = uint32_t(h) << 16;
  float f;
  std::memcpy(&f, &bits, 4);
  return f;
}

// Byte size of a shape with overflow checks: false when it exceeds `max_bytes` (callers bound each dim first).
inline bool checked_nbytes(const std::vector<int64_t>& shape, uint64_t itemsize, uint64_t max_bytes, uint64_t& out) {
  for (int64_t d : shape) {
    if (d < 0) return false;
    if (d == 0) {
      out = 0;
      return true;
    }
  }
  uint64_t n = 1;
  for (int64_t d : shape) {
    if (n > max_bytes / uint64_t(d)) return false;
    n *= uint64_t(d);
  }
  if (n > max_bytes / itemsize) return false;
  out = n * itemsize;
  return true;
}

// Writes a file atomically: `body` fills the FILE* of a temporary file next to `path`, which replaces `path` by
// rename only after everything was written and flushed. On any error the temporary file is removed and `path`
// is untouched.
inline void atomic_write(const char* op, const std::string& path, const std::function<void(std::FILE*)>& body) {
  static std::atomic<uint64_t> counter{0};
  const std::string tmp = path + ".tmp." + std::to_string(uint64_t(::getpid())) + "." + std::to_string(counter++);
  std::FILE* f = std::fopen(tmp.c_str(), "wb");
  if (!f) file_fail(op, path, "cannot create '", tmp, "' (", std::strerror(errno), ")");
  try {
    body(f);
    if (std::fflush(f) != 0 || std::ferror(f)) file_fail(op, path, "write error (", std::strerror(errno), ")");
  } catch (...) {
    std::fclose(f);
    std::remove(tmp.c_str());
    throw;
  }
  if (std::fclose(f) != 0) {
    std::remove(tmp.c_str());
    file_fail(op, path, "write error on close (", std::strerror(errno), ")");
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    const int e = errno;
    std::remove(tmp.c_str());
    file_fail(op, path, "cannot rename '", tmp, "' into place (", std::strerror(e), ")");
  }
}

inline void write_all(std::FILE* f, const void* p, size_t n, const char* op, const std::string& path) {
  if (n && std::fwrite(p, 1, n, f) != n) file_fail(op, path, "write error (", std::strerror(errno), ")");
}

}  // namespace gatedrccb::io::detail
