#pragma once
// Whole-file reading and atomic writing for the io/ layer (docs/ARCHITECTURE.md: a bad or interrupted write never
// leaves a partial file in place of a good one). write_file_atomic writes a temporary file in the same folder,
// flushes and closes it, then renames it over `path` (rename is atomic on POSIX within one filesystem).
#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "../core/error.hpp"
#include "binary_file.hpp"

namespace gatedrccb::io {

// Reads the whole file; throws "<op>: <path>: ..." when it cannot be opened or read.
inline std::vector<unsigned char> read_file_bytes(const std::string& path, const char* op = "read_file_bytes") {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) fail(op, path, ": cannot open (", std::strerror(errno), ")");
  std::vector<unsigned char> buf;
  unsigned char chunk[1 << 16];
  for (;;) {
    const size_t n = std::fread(chunk, 1, sizeof(chunk), f);
    buf.insert(buf.end(), chunk, chunk + n);
    if (n < sizeof(chunk)) break;
  }
  const bool err = std::ferror(f) != 0;
  std::fclose(f);
  if (err) fail(op, path, ": read error");
  return buf;
}

inline bool file_exists(const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) return false;
  std::fclose(f);
  return true;
}

// Writes `size` bytes to `path` atomically (temporary file + rename; the one implementation is
// detail::atomic_write in binary_file.hpp).
inline void write_file_atomic(const std::string& path, const void* data, size_t size,
                              const char* op = "write_file_atomic") {
  detail::atomic_write(op, path, [&](std::FILE* f) { detail::write_all(f, data, size, op, path); });
}

inline void write_file_atomic(const std::string& path, const std::string& text, const char* op = "write_file_atomic") {
  write_file_atomic(path, text.data(), text.size(), op);
}

}  // namespace gatedrccb::io
