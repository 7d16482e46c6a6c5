#pragma once
// Portable float maps (.pfm), the format of the Middlebury and Scene Flow disparities:
//   "PF" (3 channels, RGB interleaved) or "Pf" (1 channel) | whitespace | width | whitespace | height | whitespace |
//   scale | one whitespace character | width·height·channels float32 values, rows stored bottom to top.
// The sign of the scale gives the byte order of the floats (negative: little-endian, positive: big-endian); its
// magnitude is ignored, as Middlebury's, OpenCV's and the Scene Flow readers ignore it.
//
// load_pfm<T>(path) -> C×H×W (C = 3 for "PF", 1 for "Pf"), rows top to bottom, channels in the file's order (R, G,
// B), converted to T. Tolerant of the whitespace real files have (any run of spaces, tabs, CR and LF between the
// header tokens; the single character that ends the header may be CR LF), strict on sizes: W and H must be
// positive decimal integers, the scale a finite non-zero number, and W·H·C·4 must be exactly the number of bytes
// after the header, all checked before anything is allocated. Non-finite values are read as they are: Middlebury
// marks invalid disparities with +inf.
// save_pfm(path, tensor): 1×H×W or H×W -> "Pf", 3×H×W -> "PF"; little-endian (scale "-1.0"), bottom-to-top rows,
// values as float32 (non-finite values written as they are), written atomically (temporary file + rename).
// Errors are gatedrccb::Error "load_pfm: '<path>': <problem>" / "save_pfm: '<path>': <problem>".
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "../core/tensor.hpp"
#include "binary_file.hpp"

namespace gatedrccb::io {

namespace detail {

struct PfmHeader {
  int64_t channels = 0, width = 0, height = 0;
  bool little_endian = true;
  uint64_t data_offset = 0;
};

inline bool pfm_space(unsigned char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r'; }

// Parses the header from the first bytes of the file; `file_size` decides a CR LF header end (below).
inline PfmHeader parse_pfm_header(const std::vector<unsigned char>& b, uint64_t file_size, const std::string& path) {
  const char* op = "load_pfm";
  if (b.size() < 3) file_fail(op, path, "file too short for a PFM header (", file_size, " bytes)");
  if (b[0] != 'P' || (b[1] != 'F' && b[1] != 'f') || !pfm_space(b[2]))
    file_fail(op, path, "bad magic (expected 'PF' or 'Pf' and a line end: not a PFM file)");
  PfmHeader h;
  h.channels = b[1] == 'F' ? 3 : 1;
  size_t i = 2;
  auto ended = [&](const std::string& before) {
    if (b.size() < file_size)
      file_fail(op, path, "bad header: no ", before, " within the first ", b.size(), " bytes");
    file_fail(op, path, "the file (", file_size, " bytes) ends in the header, before ", before);
  };
  auto skip_space = [&](const std::string& before) {
    if (i >= b.size()) ended(before);
    if (!pfm_space(b[i])) file_fail(op, path, "bad header: expected whitespace before ", before, " (at byte ", i, ")");
    while (i < b.size() && pfm_space(b[i])) ++i;
    if (i >= b.size()) ended(before);
  };
  auto token = [&]() {
    const size_t s = i;
    while (i < b.size() && !pfm_space(b[i])) ++i;
    return std::string(b.begin() + long(s), b.begin() + long(i));
  };
  auto dim = [&](const char* name) {
    skip_space(std::string("the ") + name);
    const std::string t = token();
    bool digits = !t.empty();
    for (char c : t) digits = digits && c >= '0' && c <= '9';
    if (!digits) file_fail(op, path, "bad header: the ", name, " '", t, "' is not a positive integer");
    if (t.size() > 15) file_fail(op, path, "bad header: the ", name, " ", t, " is too large");
    const int64_t v = std::strtoll(t.c_str(), nullptr, 10);
    if (v <= 0) file_fail(op, path, "bad header: the ", name, " is ", v, " (must be positive)");
    return v;
  };
  h.width = dim("width");
  h.height = dim("height");
  skip_space("the scale");
  const std::string st = token();
  char* end = nullptr;
  const double scale = std::strtod(st.c_str(), &end);
  if (st.empty() || end != st.c_str() + st.size() || !std::isfinite(scale) || scale == 0)
    file_fail(op, path, "bad header: the scale '", st, "' is not a finite non-zero number");
  h.little_endian = scale < 0;
  if (i >= b.size()) ended("the line end after the scale");
  h.data_offset = i + 1;  // exactly one whitespace character (the data may start with bytes that look like space)
  uint64_t nbytes = 0;
  if (!checked_nbytes({h.height, h.width, h.channels}, 4, uint64_t(1) << 62, nbytes))
    file_fail(op, path, "width ", h.width, " x height ", h.height, " x ", h.channels,
              " channels overflows (the file holds ", file_size, " bytes)");
  // A header written with CR LF line ends: accept the LF after the CR when exactly the data follows it.
  if (b[i] == '\r' && i + 1 < b.size() && b[i + 1] == '\n' && file_size >= i + 2 && file_size - (i + 2) == nbytes)
    h.data_offset = i + 2;
  const uint64_t avail = file_size - h.data_offset;
  if (nbytes != avail)
    file_fail(op, path, h.width, "x", h.height, " with ", h.channels, h.channels == 1 ? " channel" : " channels",
              " needs ", nbytes, " bytes of float32 data after the ", h.data_offset, "-byte header but the file holds ",
              avail);
  return h;
}

inline PfmHeader read_pfm_header(FileReader& f) {
  // The longest header this reader accepts (two 15-digit sizes, a scale and generous whitespace) fits in 256 bytes.
  const uint64_t n = f.size() < 256 ? f.size() : 256;
  std::vector<unsigned char> b(static_cast<size_t>(n));
  f.read(0, b.data(), n, "the header");
  return parse_pfm_header(b, f.size(), f.path());
}

}  // namespace detail

template <class T>
Tensor<T> load_pfm(const std::string& path) {
  detail::FileReader f("load_pfm", path);
  const detail::PfmHeader h = detail::read_pfm_header(f);
  const int64_t c = h.channels, H = h.height, W = h.width;
  const uint64_t row_bytes = uint64_t(W) * uint64_t(c) * 4;
  Tensor<T> out = Tensor<T>::empty({c, H, W});
  T* o = out.data();
  std::vector<unsigned char> row(static_cast<size_t>(row_bytes));
  for (int64_t r = 0; r < H; ++r) {
    f.read(h.data_offset + uint64_t(r) * row_bytes, row.data(), row_bytes, "the data");
    const int64_t y = H - 1 - r;  // bottom-to-top rows
    for (int64_t x = 0; x < W; ++x)
      for (int64_t k = 0; k < c; ++k) {
        unsigned char* p = row.data() + size_t((x * c + k) * 4);
        if (!h.little_endian) {
          std::swap(p[0], p[3]);
          std::swap(p[1], p[2]);
        }
        float v;
        std::memcpy(&v, p, 4);
        o[(k * H + y) * W + x] = T(v);
      }
  }
  return out;
}

template <class T>
void save_pfm(const std::string& path, const Tensor<T>& tensor) {
  const char* op = "save_pfm";
  check(tensor.defined(), op, "'", path, "': the tensor is undefined");
  check(tensor.dim() == 2 || (tensor.dim() == 3 && (tensor.size(0) == 1 || tensor.size(0) == 3)), op, "'", path,
        "': expected a 1×H×W, H×W or 3×H×W tensor, got ", tensor.shape());
  const int64_t c = tensor.dim() == 3 ? tensor.size(0) : 1;
  const int64_t H = tensor.size(tensor.dim() - 2), W = tensor.size(tensor.dim() - 1);
  check(H > 0 && W > 0, op, "'", path, "': the image is empty (", tensor.shape(), ")");
  const std::vector<T> v = tensor.to_vector();
  const std::string head = std::string(c == 3 ? "PF" : "Pf") + "\n" + std::to_string(W) + " " + std::to_string(H) +
                           "\n-1.0\n";
  std::vector<float> rows(size_t(W * H * c));
  for (int64_t r = 0; r < H; ++r) {
    const int64_t y = H - 1 - r;
    for (int64_t x = 0; x < W; ++x)
      for (int64_t k = 0; k < c; ++k) rows[size_t((r * W + x) * c + k)] = float(v[size_t((k * H + y) * W + x)]);
  }
  detail::atomic_write(op, path, [&](std::FILE* f) {
    detail::write_all(f, head.data(), head.size(), op, path);
    detail::write_all(f, rows.data(), rows.size() * sizeof(float), op, path);
  });
}

}  // namespace gatedrccb::io
