#pragma once
// What the libFuzzer targets share: a per-process scratch path for the input (in /dev/shm when it is writable,
// so the file never touches a disk), writing the fuzzer's bytes there, and checking a returned tensor. Each target
// then calls its readers and lets only gatedrccb::Error pass (see README.md).
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include <unistd.h>

#include <gatedrccb/core/tensor.hpp>

namespace fuzz {

// <shm or tmp>/gatedrccb_fuzz_<name>_<pid><suffix>
inline std::string scratch_path(const std::string& name, const std::string& suffix) {
  return std::string(access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp") + "/gatedrccb_fuzz_" + name + "_" +
         std::to_string(getpid()) + suffix;
}

// Writes size bytes to path (an empty file for size 0); false when it cannot be opened.
inline bool write_file(const std::string& path, const uint8_t* data, size_t size) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) return false;
  if (size) std::fwrite(data, 1, size, f);
  std::fclose(f);
  return true;
}

// A tensor a reader returned: its element count must match its shape, and every element is read (so ASan sees a
// buffer shorter than the shape claims). A mismatch is a finding.
template <class T>
void check_tensor(const gatedrccb::Tensor<T>& t) {
  if (t.numel() != gatedrccb::shape_numel(t.shape())) std::abort();
  volatile T sink = 0;
  for (T v : t.to_vector()) sink = sink + v;
}

}  // namespace fuzz
