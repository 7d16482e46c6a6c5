// libFuzzer target for the dataset list readers: the first byte picks the parser, the rest is the file.
//   0: data::read_split (this project's splits/<name>.txt, "<id> day|night" lines)
//   1: data::read_gated2depth_split (one 5-digit id per line)
//   2: data::read_gated_stereo_split ("<recording>,<index>" lines); the bytes after the first NUL, if any, become
//      ROOT/recording_info_gatedstereo.json (per-recording "daytime").
// Only gatedrccb::Error may come out; every accepted entry must be a well-formed id.
#include <sys/stat.h>
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include <gatedrccb/data/gated2depth.hpp>
#include <gatedrccb/data/gated_stereo.hpp>
#include <gatedrccb/data/own_layout.hpp>

#include "fuzz_util.hpp"

namespace {
const std::string& root() {
  static const std::string r = [] {
    std::string p = fuzz::scratch_path("splits", "");
    ::mkdir(p.c_str(), 0755);
    ::mkdir((p + "/splits").c_str(), 0755);
    return p;
  }();
  return r;
}
void write(const std::string& path, const uint8_t* d, size_t n) {
  if (!fuzz::write_file(path, d, n)) std::abort();
}
bool digits(const std::string& s) {
  if (s.empty()) return false;
  for (char c : s)
    if (c < '0' || c > '9') return false;
  return true;
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const int kind = data[0] % 3;
  ++data, --size;
  const std::string split = root() + "/splits/s_night.txt";
  const std::string info = root() + "/recording_info_gatedstereo.json";
  std::remove(info.c_str());
  try {
    if (kind == 0) {
      write(split, data, size);
      for (const auto& e : gatedrccb::data::read_split(root(), "s_night"))
        if (!digits(e.id)) std::abort();
    } else if (kind == 1) {
      write(split, data, size);
      for (const auto& e : gatedrccb::data::read_gated2depth_split(gatedrccb::data::Gated2DepthLayout{root()}, "s_night"))
        if (!digits(e.id)) std::abort();
    } else {
      const void* nul = size ? std::memchr(data, 0, size) : nullptr;
      const size_t n = nul ? size_t(static_cast<const uint8_t*>(nul) - data) : size;
      write(split, data, n);
      if (nul) write(info, data + n + 1, size - n - 1);
      for (const auto& e : gatedrccb::data::read_gated_stereo_split(gatedrccb::data::GatedStereoLayout{root()}, "s_night"))
        if (e.recording.empty() || !digits(e.idx) || e.recording.find('/') != std::string::npos) std::abort();
    }
  } catch (const gatedrccb::Error&) {
  }
  return 0;
}
