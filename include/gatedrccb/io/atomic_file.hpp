#pragma once
// Whole-file reading and atomic writing for the io/ layer (docs/ARCHITECTURE.md: a bad or interrupted write never
// leaves a partial file in place of a good one). write_file_atomic writes a temporary file in the same folder,
// flushes and closes it, then renames it over `path` (rename is atomic on POSIX within one filesystem).
#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>
#include <sys/stat.h>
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

// Whether `path` is a regular file (a folder of that name is not: opening one for reading succeeds on Linux).
inline bool file_exists(const std::string& path) {
  struct stat st;
  return ::stat(path.c_str(), &st) == 0 && S_ISREG(st.st_mode);
}

// The lines of a text file (split lists, id files): LF or CR LF line ends, trailing blanks (space, tab, CR)
// removed, empty lines skipped. Throws "<op>: <path>: ..." when the file cannot be read.
inline std::vector<std::string> read_text_lines(const std::string& path, const char* op = "read_text_lines") {
  const auto b = read_file_bytes(path, op);
  std::vector<std::string> out;
  std::string line;
  auto flush = [&]() {
    while (!line.empty() && (line.back() == '\r' || line.back() == ' ' || line.back() == '\t')) line.pop_back();
    if (!line.empty()) out.push_back(line);
    line.clear();
  };
  for (unsigned char c : b) {
    if (c == '\n') flush();
    else line += char(c);
  }
  flush();
  return out;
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
