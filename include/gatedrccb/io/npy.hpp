#pragma once
// NumPy .npy files (format versions 1.0, 2.0 and 3.0):
//   "\x93NUMPY" | major | minor | header length (uint16 LE in v1, uint32 LE in v2/v3) | header | data
// The header is a Python dict literal {'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), } padded with
// spaces to a multiple of 64 bytes and ended by '\n'.
//
// load_npy<T>(path): dtypes '<f4', '<f8' (also '=' native order: this host is little-endian) and the unsigned
// integers u1 ('|u1') and '<u2', converted to T; C or Fortran order (a Fortran-order array is returned in
// row-major order with the same shape). The header (magic, version, its length, every key, the dtype, each dim)
// and the data size are validated against the file before the tensor is allocated; the data must fill the file
// exactly. NaN and Inf are loaded as they are unless allow_nonfinite is false (then they throw).
// save_npy(path, tensor): '<f4' for float, '<f8' for double, version 1.0 (2.0 only if the header needs it),
// written atomically (temporary file + rename).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>
#include <utility>
#include <vector>

#include "../core/tensor.hpp"
#include "binary_file.hpp"

namespace gatedrccb::io {

namespace detail {

struct NpyHeader {
  char kind = 0;  // 'f' or 'u'
  int itemsize = 0;
  bool fortran = false;
  std::vector<int64_t> shape;
  uint64_t data_offset = 0;
};

// Parses the dict literal of a .npy header (np.lib.format's three keys, each exactly once, nothing else).
class NpyHeaderParser {
 public:
  // `where` names the file in errors as the caller's other errors do: "'<path>'" for load_npy, "'<path>' member
  // '<name>'" for load_npz (whose errors then start with its own name, not load_npy's).
  NpyHeaderParser(const std::string& text, std::string where, const char* op = "load_npy")
      : s_(text), where_(std::move(where)), op_(op) {}

  NpyHeader parse() {
    NpyHeader h;
    bool have_descr = false, have_fortran = false, have_shape = false;
    ws();
    expect('{', "the header does not start with '{'");
    ws();
    while (peek() != '}') {
      const std::string key = string_lit("a key");
      ws();
      expect(':', "expected ':' after a key");
      ws();
      if (key == "descr") {
        if (have_descr) bad("duplicate key 'descr'");
        have_descr = true;
        descr(string_lit("the descr value"), h);
      } else if (key == "fortran_order") {
        if (have_fortran) bad("duplicate key 'fortran_order'");
        have_fortran = true;
        if (s_.compare(i_, 4, "True") == 0) {
          h.fortran = true;
          i_ += 4;
        } else if (s_.compare(i_, 5, "False") == 0) {
          i_ += 5;
        } else {
          bad("fortran_order is neither True nor False");
        }
      } else if (key == "shape") {
        if (have_shape) bad("duplicate key 'shape'");
        have_shape = true;
        h.shape = shape();
      } else {
        bad("unexpected key '" + key + "'");
      }
      ws();
      if (peek() == ',') {
        ++i_;
        ws();
      } else if (peek() != '}') {
        bad("expected ',' or '}' after a value");
      }
    }
    ++i_;
    for (; i_ < s_.size(); ++i_)
      if (s_[i_] != ' ' && s_[i_] != '\n' && s_[i_] != '\t' && s_[i_] != '\r' && s_[i_] != '\0')
        bad("unexpected text after the closing '}'");
    if (!have_descr || !have_fortran || !have_shape) bad("the header lacks one of 'descr', 'fortran_order', 'shape'");
    return h;
  }

 private:
  [[noreturn]] void bad(const std::string& what) const {
    fail(op_, where_, ": bad header: ", what, " (at byte ", i_, " of the header)");
  }
  char peek() const { return i_ < s_.size() ? s_[i_] : '\0'; }
  void ws() {
    while (i_ < s_.size() && (s_[i_] == ' ' || s_[i_] == '\t' || s_[i_] == '\n' || s_[i_] == '\r')) ++i_;
  }
  void expect(char c, const char* what) {
    if (peek() != c) bad(what);
    ++i_;
  }
  std::string string_lit(const char* what) {
    const char q = peek();
    if (q != '\'' && q != '"') bad(std::string("expected a quoted string for ") + what);
    const size_t b = ++i_;
    while (i_ < s_.size() && s_[i_] != q) {
      if (s_[i_] == '\\') bad("escape sequences are not supported");
      ++i_;
    }
    if (i_ >= s_.size()) bad("unterminated string");
    return s_.substr(b, i_++ - b);
  }
  void descr(const std::string& d, NpyHeader& h) {
    if (d.size() != 3) bad("unsupported dtype '" + d + "' (supported: <f4, <f8, |u1, <u2)");
    const char order = d[0], kind = d[1], size = d[2];
    if ((kind != 'f' && kind != 'u') || (size != '1' && size != '2' && size != '4' && size != '8'))
      bad("unsupported dtype '" + d + "' (supported: <f4, <f8, |u1, <u2)");
    const int n = size - '0';
    if (!((kind == 'f' && (n == 4 || n == 8)) || (kind == 'u' && (n == 1 || n == 2))))
      bad("unsupported dtype '" + d + "' (supported: <f4, <f8, |u1, <u2)");
    if (order == '>' && n > 1) bad("big-endian dtype '" + d + "' is not supported");
    if (order != '<' && order != '=' && order != '|' && !(order == '>' && n == 1)) bad("bad byte order in '" + d + "'");
    if (order == '|' && n > 1) bad("dtype '" + d + "' has no byte order");
    h.kind = kind;
    h.itemsize = n;
  }
  std::vector<int64_t> shape() {
    expect('(', "shape is not a tuple");
    std::vector<int64_t> dims;
    ws();
    while (peek() != ')') {
      if (peek() < '0' || peek() > '9') bad("shape holds something that is not a non-negative integer");
      uint64_t v = 0;
      while (peek() >= '0' && peek() <= '9') {
        v = v * 10 + uint64_t(peek() - '0');
        if (v > (uint64_t(1) << 53)) bad("a dim of the shape is too large");
        ++i_;
      }
      if (peek() == 'L') ++i_;  // Python 2 longs
      dims.push_back(int64_t(v));
      if (dims.size() > 64) bad("shape has more than 64 dims");
      ws();
      if (peek() == ',') {
        ++i_;
        ws();
      } else if (peek() != ')') {
        bad("expected ',' or ')' in the shape");
      }
    }
    ++i_;
    return dims;
  }

  const std::string& s_;
  const std::string where_;
  const char* op_;
  size_t i_ = 0;
};

inline NpyHeader read_npy_header(FileReader& f) {
  unsigned char pre[12];
  if (f.size() < 10) file_fail("load_npy", f.path(), "file too short for a .npy header (", f.size(), " bytes)");
  f.read(0, pre, 10, "the magic and header length");
  if (std::memcmp(pre, "\x93NUMPY", 6) != 0) file_fail("load_npy", f.path(), "bad magic (not a .npy file)");
  const int major = pre[6];
  if (major < 1 || major > 3) file_fail("load_npy", f.path(), "unsupported format version ", major, ".", int(pre[7]));
  uint64_t hlen, hstart;
  if (major == 1) {
    hlen = le16(pre + 8);
    hstart = 10;
  } else {
    if (f.size() < 12)
      file_fail("load_npy", f.path(), "file too short for a version ", major, " header (", f.size(), " bytes)");
    f.read(8, pre + 8, 4, "the header length");
    hlen = le32(pre + 8);
    hstart = 12;
  }
  if (hlen > f.size() - hstart)
    file_fail("load_npy", f.path(), "header length ", hlen, " runs past the end of the file (", f.size(), " bytes)");
  std::string text(size_t(hlen), '\0');
  f.read(hstart, text.data(), hlen, "the header");
  NpyHeader h = NpyHeaderParser(text, "'" + f.path() + "'").parse();
  h.data_offset = hstart + hlen;
  return h;
}

template <class T>
void npy_convert(const unsigned char* src, T* dst, int64_t n, const NpyHeader& h) {
  for (int64_t i = 0; i < n; ++i) {
    const unsigned char* p = src + i * h.itemsize;
    if (h.kind == 'u') {
      dst[i] = h.itemsize == 1 ? T(p[0]) : T(le16(p));
    } else if (h.itemsize == 4) {
      float v;
      std::memcpy(&v, p, 4);
      dst[i] = T(v);
    } else {
      double v;
      std::memcpy(&v, p, 8);
      dst[i] = T(v);
    }
  }
}

}  // namespace detail

template <class T>
Tensor<T> load_npy(const std::string& path, bool allow_nonfinite = true) {
  detail::FileReader f("load_npy", path);
  const detail::NpyHeader h = detail::read_npy_header(f);
  const uint64_t avail = f.size() - h.data_offset;
  uint64_t nbytes = 0;
  if (!detail::checked_nbytes(h.shape, uint64_t(h.itemsize), uint64_t(1) << 62, nbytes))
    detail::file_fail("load_npy", path, "shape ", h.shape, " needs more data than the file holds (", avail,
                      " bytes after the header)");
  if (nbytes != avail)
    detail::file_fail("load_npy", path, "shape ", h.shape, " of ", h.itemsize, "-byte elements needs ", nbytes,
                      " bytes of data but the file holds ", avail, " after the header");
  const int64_t n = int64_t(nbytes / uint64_t(h.itemsize));
  // Fortran order: the data is the row-major layout of the reversed shape.
  Shape file_shape = h.shape;
  if (h.fortran) std::reverse(file_shape.begin(), file_shape.end());
  Tensor<T> raw = Tensor<T>::empty(file_shape);
  T* out = raw.data();
  const int64_t chunk = 1 << 16;
  std::vector<unsigned char> buf(size_t(std::min<int64_t>(n, chunk)) * size_t(h.itemsize));
  for (int64_t i = 0; i < n; i += chunk) {
    const int64_t m = std::min(chunk, n - i);
    f.read(h.data_offset + uint64_t(i) * uint64_t(h.itemsize), buf.data(), uint64_t(m) * uint64_t(h.itemsize),
           "the data");
    detail::npy_convert(buf.data(), out + i, m, h);
  }
  if (!allow_nonfinite)
    for (int64_t i = 0; i < n; ++i)
      if (!std::isfinite(out[i])) detail::file_fail("load_npy", path, "element ", i, " is not finite (", out[i], ")");
  if (!h.fortran || h.shape.size() < 2) return raw;  // 0 or 1 dims: both orders are the same
  // Reorder: element (i0, ..., ik) sits at sum_j i_j · prod_{l<j} shape_l in the file.
  Tensor<T> res = Tensor<T>::empty(h.shape);
  T* r = res.data();
  const size_t nd = h.shape.size();
  std::vector<int64_t> fstride(nd), idx(nd, 0);
  int64_t acc = 1;
  for (size_t j = 0; j < nd; ++j) {
    fstride[j] = acc;
    acc *= h.shape[j];
  }
  int64_t off = 0;
  for (int64_t i = 0; i < n; ++i) {
    r[i] = out[off];
    for (size_t j = nd; j-- > 0;) {  // odometer over the row-major index
      off += fstride[j];
      if (++idx[j] < h.shape[j]) break;
      off -= fstride[j] * h.shape[j];
      idx[j] = 0;
    }
  }
  return res;
}

template <class T>
void save_npy(const std::string& path, const Tensor<T>& tensor) {
  check(tensor.defined(), "save_npy", "'", path, "': the tensor is undefined");
  const Tensor<T> c = tensor.detached_contiguous();
  std::string dims;
  for (size_t i = 0; i < c.shape().size(); ++i) dims += (i ? ", " : "") + std::to_string(c.shape()[i]);
  if (c.dim() == 1) dims += ",";  // "(3,)", as Python writes a 1-tuple
  std::string dict = std::string("{'descr': '") + (sizeof(T) == 4 ? "<f4" : "<f8") +
                     "', 'fortran_order': False, 'shape': (" + dims;
  dict += "), }";
  const bool v2 = dict.size() + 1 + 10 > 65535;
  const size_t pre = v2 ? 12 : 10;
  const size_t total = (pre + dict.size() + 1 + 63) / 64 * 64;
  dict.append(total - pre - dict.size() - 1, ' ');
  dict += '\n';
  const uint64_t hl = dict.size();
  unsigned char head[12] = {0x93, 'N', 'U', 'M', 'P', 'Y', static_cast<unsigned char>(v2 ? 2 : 1), 0,
                            static_cast<unsigned char>(hl & 0xff), static_cast<unsigned char>((hl >> 8) & 0xff),
                            static_cast<unsigned char>((hl >> 16) & 0xff), static_cast<unsigned char>((hl >> 24) & 0xff)};
  detail::atomic_write("save_npy", path, [&](std::FILE* f) {
    detail::write_all(f, head, pre, "save_npy", path);
    detail::write_all(f, dict.data(), dict.size(), "save_npy", path);
    detail::write_all(f, c.data(), size_t(c.numel()) * sizeof(T), "save_npy", path);
  });
}

}  // namespace gatedrccb::io
