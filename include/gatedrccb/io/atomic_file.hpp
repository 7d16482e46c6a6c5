#pragma once
// Whole-file reading and atomic writing for the io/ layer (ARCHITECTURE.md: a bad or interrupted write never
// leaves a partial file in place of a good one). write_file_atomic writes "<path>.tmp-<pid>-<n>" in the same
// folder, flushes and closes it, then renames it over `path` (rename is atomic on POSIX within one filesystem).
#include <atomic>
#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#if defined(__unix__) || defined(__APPLE__)
#include <unistd.h>
#endif

#include "../core/error.hpp"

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

// Writes `size` bytes to `path` atomically (temporary file + rename).
inline void write_file_atomic(const std::string& path, const void* data, size_t size,
                              const char* op = "write_file_atomic") {
  static std::atomic<uint64_t> counter{0};
#if defined(__unix__) || defined(__APPLE__)
  const long pid = long(::getpid());
#else
  const long pid = 0;
#endif
  const std::string tmp = path + ".tmp-" + std::to_string(pid) + "-" + std::to_string(counter.fetch_add(1));
  std::FILE* f = std::fopen(tmp.c_str(), "wb");
  if (!f) fail(op, path, ": cannot create temporary file ", tmp, " (", std::strerror(errno), ")");
  const size_t n = size ? std::fwrite(data, 1, size, f) : 0;
  const bool ok = n == size && std::fflush(f) == 0;
  const bool closed = std::fclose(f) == 0;
  if (!ok || !closed) {
    std::remove(tmp.c_str());
    fail(op, path, ": write failed (", std::strerror(errno), ")");
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    const int e = errno;
    std::remove(tmp.c_str());
    fail(op, path, ": cannot rename temporary file into place (", std::strerror(e), ")");
  }
}

inline void write_file_atomic(const std::string& path, const std::string& text, const char* op = "write_file_atomic") {
  write_file_atomic(path, text.data(), text.size(), op);
}

}  // namespace gatedrccb::io
