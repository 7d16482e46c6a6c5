#pragma once
// Helpers for the file tests: a private temporary folder and byte-exact file writers.
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <unistd.h>

namespace iotest {

inline std::string tmp_dir() {
  static const std::string d = [] {
    auto p = std::filesystem::temp_directory_path() / ("gatedrccb_io_test_" + std::to_string(::getpid()));
    std::filesystem::create_directories(p);
    return p.string();
  }();
  return d;
}
inline std::string tmp_path(const std::string& name) { return tmp_dir() + "/" + name; }

inline void write_bytes(const std::string& path, const std::string& bytes) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f.write(bytes.data(), std::streamsize(bytes.size()));
}
inline std::string read_bytes(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
}

template <class V>
std::string le(V v, int n = sizeof(V)) {
  std::string s;
  const uint64_t u = uint64_t(v);
  for (int i = 0; i < n; ++i) s += char((u >> (8 * i)) & 0xff);
  return s;
}
inline std::string f32(float v) {
  std::string s(4, '\0');
  std::memcpy(s.data(), &v, 4);
  return s;
}
inline std::string f64(double v) {
  std::string s(8, '\0');
  std::memcpy(s.data(), &v, 8);
  return s;
}

// A .npy file: magic, version, header length (2 bytes for v1, 4 for v2), the header text as given, data.
inline std::string npy(const std::string& header, const std::string& data, int version = 1) {
  std::string s = "\x93NUMPY";
  s += char(version);
  s += char(0);
  s += version == 1 ? le(uint16_t(header.size())) : le(uint32_t(header.size()));
  return s + header + data;
}
// A safetensors file: 8-byte header length, the JSON text as given, data.
inline std::string safetensors(const std::string& json, const std::string& data) {
  return le(uint64_t(json.size())) + json + data;
}

}  // namespace iotest
