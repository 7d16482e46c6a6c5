#pragma once
// The run's logs (docs/TRAINING.md, "Files of a run"):
//   CsvLog(path, header): a CSV file with one header line; append(values) adds one line and flushes it.
//     truncate_after(step): keeps the header and the lines whose first column (the step) is <= step (a resumed run
//     drops what followed its checkpoint), rewriting the file atomically; a file with another header is an error.
//   plot_loss_curves(path, names, rows): the columns `names` of `rows` (step first) as a line plot PNG, log10 of
//     each positive value against the step, one colour per series, a legend swatch per series in the corner order
//     of `names` (docs/TRAINING.md lists the colours); written with io::save_png8 (atomic).
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "../core/error.hpp"
#include "../core/tensor.hpp"
#include "../io/atomic_file.hpp"
#include "../io/image.hpp"

namespace gatedrccb::train {

inline std::string csv_number(double v) {
  char b[40];
  std::snprintf(b, sizeof(b), "%.9g", v);
  return b;
}

class CsvLog {
 public:
  CsvLog(std::string path, std::vector<std::string> header) : path_(std::move(path)), header_(std::move(header)) {}
  std::string header_line() const {
    std::string s;
    for (const auto& h : header_) s += (s.empty() ? "" : ",") + h;
    return s;
  }
  // Creates the file with its header when it does not exist; checks the header otherwise.
  void open() {
    if (!io::file_exists(path_)) {
      io::write_file_atomic(path_, header_line() + "\n", "CsvLog");
      return;
    }
    const auto lines = io::read_text_lines(path_, "CsvLog");
    check(!lines.empty() && lines[0] == header_line(), "train", path_, ": its header is not '", header_line(),
          "' (a log of another model or version): use another --out");
  }
  void append(const std::vector<std::string>& values) {
    std::string s;
    for (const auto& v : values) s += (s.empty() ? "" : ",") + v;
    s += "\n";
    std::FILE* f = std::fopen(path_.c_str(), "ab");
    check(f != nullptr, "train", path_, ": cannot open for appending");
    const size_t n = std::fwrite(s.data(), 1, s.size(), f);
    std::fflush(f);
    std::fclose(f);
    check(n == s.size(), "train", path_, ": short write");
  }
  void truncate_after(int64_t step) {
    if (!io::file_exists(path_)) return open();
    open();
    const auto lines = io::read_text_lines(path_, "CsvLog");
    std::string out = header_line() + "\n";
    for (size_t i = 1; i < lines.size(); ++i) {
      if (lines[i].empty()) continue;
      if (std::strtoll(lines[i].c_str(), nullptr, 10) <= step) out += lines[i] + "\n";
    }
    io::write_file_atomic(path_, out, "CsvLog");
  }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  std::vector<std::string> header_;
};

namespace detail {
inline std::array<float, 3> series_colour(size_t i) {
  static const std::array<std::array<float, 3>, 8> c = {{{0, 0, 0},
                                                         {31, 119, 180},
                                                         {255, 127, 14},
                                                         {44, 160, 44},
                                                         {214, 39, 40},
                                                         {148, 103, 189},
                                                         {140, 86, 75},
                                                         {227, 119, 194}}};
  return c[i % c.size()];
}
}  // namespace detail

// rows[i][0] is the step, rows[i][k] the value of names[k - 1].
inline void plot_loss_curves(const std::string& path, const std::vector<std::string>& names,
                             const std::vector<std::vector<double>>& rows, int64_t width = 640, int64_t height = 360) {
  Tensor<float> img = Tensor<float>::full({3, height, width}, 255.f);
  float* d = img.data();
  auto put = [&](int64_t x, int64_t y, const std::array<float, 3>& c) {
    if (x < 0 || y < 0 || x >= width || y >= height) return;
    for (int k = 0; k < 3; ++k) d[(k * height + y) * width + x] = c[size_t(k)];
  };
  const int64_t L = 50, R = width - 10, T = 10, B = height - 30;
  double x0 = 0, x1 = 1, y0 = 1e300, y1 = -1e300;
  if (!rows.empty()) x0 = rows.front()[0], x1 = std::max(rows.back()[0], x0 + 1);
  for (const auto& r : rows)
    for (size_t k = 1; k < r.size(); ++k)
      if (r[k] > 0 && std::isfinite(r[k])) y0 = std::min(y0, std::log10(r[k])), y1 = std::max(y1, std::log10(r[k]));
  if (y0 > y1) y0 = -1, y1 = 1;
  if (y1 - y0 < 1e-6) y0 -= 0.5, y1 += 0.5;
  const std::array<float, 3> grey{160, 160, 160};
  for (int64_t x = L; x <= R; ++x) put(x, B, grey), put(x, T, grey);
  for (int64_t y = T; y <= B; ++y) put(L, y, grey), put(R, y, grey);
  // A tick per decade on the y axis.
  for (double e = std::ceil(y0); e <= y1; e += 1) {
    const int64_t y = B - int64_t(std::lround((e - y0) / (y1 - y0) * double(B - T)));
    for (int64_t x = L - 5; x < L; ++x) put(x, y, grey);
  }
  auto px = [&](double s) { return L + int64_t(std::lround((s - x0) / (x1 - x0) * double(R - L))); };
  auto py = [&](double v) { return B - int64_t(std::lround((std::log10(v) - y0) / (y1 - y0) * double(B - T))); };
  for (size_t k = 1; k <= names.size(); ++k) {
    const auto c = detail::series_colour(k - 1);
    bool have = false;
    int64_t lx = 0, ly = 0;
    for (const auto& r : rows) {
      if (k >= r.size() || !(r[k] > 0) || !std::isfinite(r[k])) {
        have = false;
        continue;
      }
      const int64_t x = px(r[0]), y = py(r[k]);
      if (have) {
        const int64_t n = std::max(std::abs(x - lx), std::abs(y - ly));
        for (int64_t i = 0; i <= n; ++i)
          put(lx + (n ? (x - lx) * i / n : 0), ly + (n ? (y - ly) * i / n : 0), c);
      } else {
        put(x, y, c);
      }
      have = true, lx = x, ly = y;
    }
    // Legend swatch: a 12×6 block per series along the bottom.
    for (int64_t y = B + 12; y < B + 18; ++y)
      for (int64_t x = L + int64_t(k - 1) * 20; x < L + int64_t(k - 1) * 20 + 12; ++x) put(x, y, c);
  }
  io::save_png8(path, img);
}

}  // namespace gatedrccb::train
