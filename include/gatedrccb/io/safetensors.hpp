#pragma once
// safetensors files (the Hugging Face format PyTorch's ecosystem writes weights in):
//   N (uint64 LE) | N bytes of JSON header (UTF-8, may be padded with spaces) | byte buffer
// The header maps each tensor name to {"dtype": "F32", "shape": [2, 3], "data_offsets": [begin, end]} with offsets
// into the byte buffer (row-major, little-endian data), plus an optional "__metadata__" object of string -> string.
//
// TensorMap<T> (std::vector<std::pair<std::string, Tensor<T>>>, the same type as nn::NamedTensors and
// optim::NamedTensors): an ordered name -> tensor map. load_safetensors returns the tensors in the order of the
// file's JSON header; save_safetensors writes them (header and data) in the map's order.
//
// Reading converts F32, F64, F16 and BF16 (and the integer/bool dtypes I64, I32, I16, I8, U8, U16, U32, U64, BOOL,
// which PyTorch uses for buffers such as BatchNorm's num_batches_tracked) to T. Before anything is allocated the
// reader checks: the header length against the file and a 100 MB limit, the JSON (syntax, nesting depth, duplicate
// names, types of every field), each dtype, each shape (non-negative integers), each tensor's byte size against its
// offsets, and that the tensors tile the byte buffer exactly (sorted by offset, no overlap, no hole, nothing left
// over), as the reference implementation requires. Errors name the file, the tensor and the problem.
// Writing: F32 for float, F64 for double; the header is padded with spaces so the data starts 8-byte aligned;
// written atomically (temporary file + rename).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "../core/tensor.hpp"
#include "binary_file.hpp"

namespace gatedrccb::io {

template <class T>
using TensorMap = std::vector<std::pair<std::string, Tensor<T>>>;
using Metadata = std::vector<std::pair<std::string, std::string>>;

template <class T>
struct SafetensorsContent {
  TensorMap<T> tensors;
  Metadata metadata;  // the "__metadata__" entries, in file order
};

namespace detail {

constexpr uint64_t safetensors_max_header = 100'000'000;  // the reference implementation's limit

struct StDtype {
  const char* name;
  int size;
};
inline const StDtype* st_dtype(const std::string& s) {
  static const StDtype table[] = {{"F64", 8}, {"F32", 4}, {"F16", 2}, {"BF16", 2}, {"I64", 8}, {"I32", 4},
                                  {"I16", 2}, {"I8", 1},  {"U8", 1},  {"U16", 2},  {"U32", 4}, {"U64", 8},
                                  {"BOOL", 1}};
  for (auto& d : table)
    if (s == d.name) return &d;
  return nullptr;
}

template <class T>
T st_element(const unsigned char* p, const std::string& dt) {
  auto get = [p](auto v) {
    std::memcpy(&v, p, sizeof(v));
    return v;
  };
  switch (dt[0]) {
    case 'F':
      if (dt == "F32") return T(get(float()));
      if (dt == "F64") return T(get(double()));
      return T(half_to_float(le16(p)));
    case 'B':
      return dt == "BF16" ? T(bf16_to_float(le16(p))) : T(p[0] != 0);
    case 'I':
      if (dt == "I64") return T(get(int64_t()));
      if (dt == "I32") return T(get(int32_t()));
      if (dt == "I16") return T(get(int16_t()));
      return T(get(int8_t()));
    default:  // 'U'
      if (dt == "U8") return T(p[0]);
      if (dt == "U16") return T(get(uint16_t()));
      if (dt == "U32") return T(get(uint32_t()));
      return T(get(uint64_t()));
  }
}

struct StEntry {
  std::string name, dtype;
  int itemsize = 0;
  Shape shape;
  uint64_t begin = 0, end = 0;
};

// JSON nesting depth outside strings: a corrupt header of "[[[[..." must not exhaust the parser's stack.
inline size_t json_depth(const std::string& s) {
  size_t depth = 0, best = 0;
  bool in_str = false;
  for (size_t i = 0; i < s.size(); ++i) {
    const char c = s[i];
    if (in_str) {
      if (c == '\\')
        ++i;
      else if (c == '"')
        in_str = false;
    } else if (c == '"') {
      in_str = true;
    } else if (c == '{' || c == '[') {
      best = std::max(best, ++depth);
    } else if ((c == '}' || c == ']') && depth > 0) {
      --depth;
    }
  }
  return best;
}

inline uint64_t st_uint(const nlohmann::ordered_json& j, const char* op, const std::string& path,
                        const std::string& name, const char* field) {
  if (!j.is_number_unsigned())
    file_fail(op, path, "tensor '", name, "': ", field, " holds ", j.dump(), ", not a non-negative integer");
  return j.get<uint64_t>();
}

// Parses and validates the header; returns the entries in header order.
inline std::vector<StEntry> read_safetensors_header(FileReader& f, Metadata& meta, uint64_t& data_start) {
  const char* op = f.op();
  const std::string& path = f.path();
  if (f.size() < 8) file_fail(op, path, "file too short for a safetensors header (", f.size(), " bytes)");
  unsigned char nb[8];
  f.read(0, nb, 8, "the header length");
  const uint64_t n = le64(nb);
  if (n > safetensors_max_header) file_fail(op, path, "header length ", n, " exceeds the limit of 100 MB");
  if (n > f.size() - 8)
    file_fail(op, path, "header length ", n, " runs past the end of the file (", f.size(), " bytes)");
  std::string text(size_t(n), '\0');
  f.read(8, text.data(), n, "the header");
  if (n == 0 || text[0] != '{') file_fail(op, path, "the header does not start with '{' (not a safetensors file?)");
  if (json_depth(text) > 8) file_fail(op, path, "the JSON header is nested too deeply");

  // Duplicate names would silently replace each other in a JSON object: reject them.
  std::set<std::string> seen;
  std::string dup;
  nlohmann::ordered_json::parser_callback_t cb = [&](int depth, nlohmann::ordered_json::parse_event_t ev,
                                                     nlohmann::ordered_json& parsed) {
    if (ev == nlohmann::ordered_json::parse_event_t::key && depth == 1 && parsed.is_string() &&
        !seen.insert(parsed.get<std::string>()).second && dup.empty())
      dup = parsed.get<std::string>();
    return true;
  };
  nlohmann::ordered_json h;
  try {
    h = nlohmann::ordered_json::parse(text, cb);
  } catch (const nlohmann::json::exception& e) {
    file_fail(op, path, "bad JSON header: ", e.what());
  }
  if (!dup.empty()) file_fail(op, path, "the header names '", dup, "' more than once");
  if (!h.is_object()) file_fail(op, path, "the header is not a JSON object");

  std::vector<StEntry> entries;
  for (auto it = h.begin(); it != h.end(); ++it) {
    const std::string& name = it.key();
    const auto& v = it.value();
    if (name == "__metadata__") {
      if (!v.is_object()) file_fail(op, path, "__metadata__ is not an object");
      for (auto m = v.begin(); m != v.end(); ++m) {
        if (!m.value().is_string()) file_fail(op, path, "__metadata__ entry '", m.key(), "' is not a string");
        meta.emplace_back(m.key(), m.value().get<std::string>());
      }
      continue;
    }
    if (!v.is_object()) file_fail(op, path, "tensor '", name, "': its entry is not an object");
    StEntry e;
    e.name = name;
    const auto dt = v.find("dtype"), sh = v.find("shape"), off = v.find("data_offsets");
    if (dt == v.end() || !dt->is_string()) file_fail(op, path, "tensor '", name, "': missing or non-string dtype");
    e.dtype = dt->get<std::string>();
    const StDtype* d = st_dtype(e.dtype);
    if (!d) file_fail(op, path, "tensor '", name, "': unsupported dtype '", e.dtype, "'");
    e.itemsize = d->size;
    if (sh == v.end() || !sh->is_array()) file_fail(op, path, "tensor '", name, "': missing or non-array shape");
    if (sh->size() > 64) file_fail(op, path, "tensor '", name, "': shape has more than 64 dims");
    for (auto& x : *sh) {
      const uint64_t dim = st_uint(x, op, path, name, "shape");
      if (dim > (uint64_t(1) << 53)) file_fail(op, path, "tensor '", name, "': dim ", dim, " is too large");
      e.shape.push_back(int64_t(dim));
    }
    if (off == v.end() || !off->is_array() || off->size() != 2)
      file_fail(op, path, "tensor '", name, "': data_offsets is not an array of two integers");
    e.begin = st_uint((*off)[0], op, path, name, "data_offsets");
    e.end = st_uint((*off)[1], op, path, name, "data_offsets");
    entries.push_back(std::move(e));
  }

  data_start = 8 + n;
  const uint64_t buf = f.size() - data_start;
  for (auto& e : entries) {
    if (e.begin > e.end)
      file_fail(op, path, "tensor '", e.name, "': data_offsets [", e.begin, ", ", e.end, "] are reversed");
    if (e.end > buf)
      file_fail(op, path, "tensor '", e.name, "': data_offsets [", e.begin, ", ", e.end,
                "] run past the end of the data (", buf, " bytes)");
    uint64_t nbytes = 0;
    if (!checked_nbytes(e.shape, uint64_t(e.itemsize), buf, nbytes) || nbytes != e.end - e.begin)
      file_fail(op, path, "tensor '", e.name, "': shape ", e.shape, " of ", e.dtype, " needs ",
                checked_nbytes(e.shape, uint64_t(e.itemsize), ~uint64_t(0) / 2, nbytes) ? std::to_string(nbytes)
                                                                                       : std::string("too many"),
                " bytes but data_offsets [", e.begin, ", ", e.end, "] hold ", e.end - e.begin);
  }
  // The tensors must tile the buffer: sorted by offset, each starts where the previous one ended.
  std::vector<const StEntry*> order;
  for (auto& e : entries) order.push_back(&e);
  std::stable_sort(order.begin(), order.end(), [](const StEntry* a, const StEntry* b) {
    return a->begin != b->begin ? a->begin < b->begin : a->end < b->end;
  });
  uint64_t pos = 0;
  for (const StEntry* e : order) {
    if (e->begin < pos)
      file_fail(op, path, "tensor '", e->name, "': data_offsets [", e->begin, ", ", e->end,
                "] overlap the previous tensor (which ends at ", pos, ")");
    if (e->begin > pos)
      file_fail(op, path, "tensor '", e->name, "': data_offsets [", e->begin, ", ", e->end,
                "] leave a hole after byte ", pos, " (offsets misaligned)");
    pos = e->end;
  }
  if (pos != buf)
    file_fail(op, path, "the tensors cover ", pos, " bytes of data but the file holds ", buf,
              " (truncated or trailing bytes)");
  return entries;
}

}  // namespace detail

template <class T>
SafetensorsContent<T> read_safetensors(const std::string& path, bool allow_nonfinite = true) {
  detail::FileReader f("load_safetensors", path);
  SafetensorsContent<T> out;
  uint64_t start = 0;
  const auto entries = detail::read_safetensors_header(f, out.metadata, start);
  std::vector<unsigned char> buf;
  for (auto& e : entries) {
    Tensor<T> t = Tensor<T>::empty(e.shape);
    const int64_t n = t.numel();
    T* d = t.data();
    if (e.dtype == (sizeof(T) == 4 ? "F32" : "F64")) {
      f.read(start + e.begin, d, e.end - e.begin, "the tensor data");
    } else {
      const int64_t chunk = 1 << 16;
      for (int64_t i = 0; i < n; i += chunk) {
        const int64_t m = std::min(chunk, n - i);
        buf.resize(size_t(m) * size_t(e.itemsize));
        f.read(start + e.begin + uint64_t(i) * uint64_t(e.itemsize), buf.data(), buf.size(), "the tensor data");
        for (int64_t k = 0; k < m; ++k) d[i + k] = detail::st_element<T>(buf.data() + k * e.itemsize, e.dtype);
      }
    }
    if (!allow_nonfinite)
      for (int64_t i = 0; i < n; ++i)
        if (!std::isfinite(d[i]))
          detail::file_fail("load_safetensors", path, "tensor '", e.name, "': element ", i, " is not finite");
    out.tensors.emplace_back(e.name, std::move(t));
  }
  return out;
}

template <class T>
TensorMap<T> load_safetensors(const std::string& path, bool allow_nonfinite = true) {
  return read_safetensors<T>(path, allow_nonfinite).tensors;
}

template <class T>
void save_safetensors(const std::string& path, const TensorMap<T>& tensors, const Metadata& metadata = {}) {
  const char* op = "save_safetensors";
  nlohmann::ordered_json h = nlohmann::ordered_json::object();
  if (!metadata.empty()) {
    nlohmann::ordered_json m = nlohmann::ordered_json::object();
    for (auto& kv : metadata) m[kv.first] = kv.second;
    h["__metadata__"] = m;
  }
  std::set<std::string> names;
  std::vector<Tensor<T>> data;
  uint64_t pos = 0;
  for (auto& kv : tensors) {
    if (!kv.second.defined()) detail::file_fail(op, path, "tensor '", kv.first, "' is undefined");
    if (kv.first == "__metadata__") detail::file_fail(op, path, "'__metadata__' cannot name a tensor");
    if (!names.insert(kv.first).second) detail::file_fail(op, path, "the name '", kv.first, "' appears twice");
    data.push_back(kv.second.detached_contiguous());
    const uint64_t nb = uint64_t(kv.second.numel()) * sizeof(T);
    nlohmann::ordered_json e;
    e["dtype"] = sizeof(T) == 4 ? "F32" : "F64";
    e["shape"] = kv.second.shape();
    e["data_offsets"] = {pos, pos + nb};
    h[kv.first] = e;
    pos += nb;
  }
  std::string text;
  try {
    text = h.dump();
  } catch (const nlohmann::json::exception& e) {
    detail::file_fail(op, path, "cannot encode the header: ", e.what());
  }
  text.append((8 - text.size() % 8) % 8, ' ');
  unsigned char nb[8];
  for (int i = 0; i < 8; ++i) nb[i] = static_cast<unsigned char>((uint64_t(text.size()) >> (8 * i)) & 0xff);
  detail::atomic_write(op, path, [&](std::FILE* f) {
    detail::write_all(f, nb, 8, op, path);
    detail::write_all(f, text.data(), text.size(), op, path);
    for (auto& t : data) detail::write_all(f, t.data(), size_t(t.numel()) * sizeof(T), op, path);
  });
}

}  // namespace gatedrccb::io
