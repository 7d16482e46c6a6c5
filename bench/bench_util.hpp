#pragma once
// Shared helpers of the benchmark programs: median-of-N timing after warm-up, a results table on stdout and a
// JSON file. Absolute times move by +-30 % on the shared 2-core machine: compare implementations measured in the
// same run (ratios), never across runs.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>
#include <vector>

namespace bench {

// A "Vm...:" line of /proc/self/status in MiB (VmHWM: the peak resident set), -1 when absent.
inline double vm_mib(const char* key) {
  std::ifstream f("/proc/self/status");
  for (std::string line; std::getline(f, line);)
    if (line.rfind(key, 0) == 0) return std::atof(line.c_str() + std::strlen(key) + 1) / 1024.0;
  return -1;
}

// "a,b,c" -> {a, b, c} (empty items dropped).
inline std::vector<std::string> split_list(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  for (std::string x; std::getline(ss, x, ',');)
    if (!x.empty()) out.push_back(x);
  return out;
}

struct Timing {
  double median_ms = 0, min_ms = 0;
  int reps = 0;
};

// Runs f `warmup` times, then until `reps` samples or `budget_s` seconds (at least 3 samples); median and min.
inline Timing time_it(const std::function<void()>& f, int reps = 15, double budget_s = 2.0, int warmup = 2) {
  using clk = std::chrono::steady_clock;
  for (int i = 0; i < warmup; ++i) f();
  std::vector<double> ms;
  const auto start = clk::now();
  while (int(ms.size()) < reps) {
    const auto t0 = clk::now();
    f();
    ms.push_back(std::chrono::duration<double, std::milli>(clk::now() - t0).count());
    if (ms.size() >= 3 && std::chrono::duration<double>(clk::now() - start).count() > budget_s) break;
  }
  std::sort(ms.begin(), ms.end());
  return {ms[ms.size() / 2], ms.front(), int(ms.size())};
}

struct Row {
  std::string name;    // case
  std::string shape;   // the shapes it ran on
  int threads = 1;
  Timing t;
  double gflops = 0;   // 0: not applicable
  double gbytes = 0;   // GB/s; 0: not applicable
  double ratio = 0;    // reference time / this time, measured in the same run; 0: no reference
  std::string ref;     // what the ratio compares against
};

class Report {
 public:
  explicit Report(std::string title) : title_(std::move(title)) {}
  void add(const Row& r) {
    rows_.push_back(r);
    std::printf("%-34s %-30s %2d thr  median %9.3f ms  min %9.3f ms", r.name.c_str(), r.shape.c_str(), r.threads,
                r.t.median_ms, r.t.min_ms);
    if (r.gflops > 0) std::printf("  %7.1f GFLOP/s", r.gflops);
    if (r.gbytes > 0) std::printf("  %6.2f GB/s", r.gbytes);
    if (r.ratio > 0) std::printf("  x%.2f vs %s", r.ratio, r.ref.c_str());
    std::printf("\n");
    std::fflush(stdout);
  }
  void header() const { std::printf("== %s ==\n", title_.c_str()); }
  // Writes every row as a JSON array of objects, to path + ".tmp" renamed over path once complete (an interrupted
  // run leaves the previous file whole).
  void write_json(const std::string& path) const {
    const std::string tmp = path + ".tmp";
    std::ofstream f(tmp);
    write_rows(f);
    f.close();
    if (!f) {
      std::fprintf(stderr, "bench: could not write %s\n", tmp.c_str());
      return;
    }
    if (std::rename(tmp.c_str(), path.c_str()) != 0) std::fprintf(stderr, "bench: could not rename %s\n", tmp.c_str());
  }

 private:
  void write_rows(std::ofstream& f) const {
    f << "{\"title\": \"" << title_ << "\", \"rows\": [\n";
    for (size_t i = 0; i < rows_.size(); ++i) {
      const Row& r = rows_[i];
      f << "  {\"name\": \"" << r.name << "\", \"shape\": \"" << r.shape << "\", \"threads\": " << r.threads
        << ", \"median_ms\": " << r.t.median_ms << ", \"min_ms\": " << r.t.min_ms << ", \"reps\": " << r.t.reps
        << ", \"gflops\": " << r.gflops << ", \"gbytes_per_s\": " << r.gbytes << ", \"ratio\": " << r.ratio
        << ", \"ref\": \"" << r.ref << "\"}" << (i + 1 < rows_.size() ? ",\n" : "\n");
    }
    f << "]}\n";
  }

  std::string title_;
  std::vector<Row> rows_;
};

// Keeps the optimiser from deleting a computation whose result is otherwise unused.
template <class T>
inline void do_not_optimize(const T& v) {
  asm volatile("" : : "g"(&v) : "memory");
}

}  // namespace bench
