#pragma once
// The progress bar of the tool's long-running commands (simulate, infer), on stderr:
//   "\r<label> [#########                     ] 3/10 <unit>, 12.3 s, ETA 28.7 s"
// redrawn in place; the ETA (elapsed / done · remaining) is shown while 0 < done < total; a newline follows the
// last update (done == total). message() prints a line above the bar (per-item timings) and the next update()
// redraws the bar. Quiet: prints nothing.
#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <string>

namespace gatedrccb_cli {

// "0.4 s", "12.3 s", "4 min 05 s", "2 h 03 min".
inline std::string format_duration(double secs) {
  char buf[64];
  if (!(secs >= 0)) secs = 0;
  if (secs < 60) {
    std::snprintf(buf, sizeof(buf), "%.1f s", secs);
  } else if (secs < 3600) {
    const long long t = static_cast<long long>(secs + 0.5);
    std::snprintf(buf, sizeof(buf), "%lld min %02lld s", t / 60, t % 60);
  } else {
    const long long t = static_cast<long long>(secs / 60 + 0.5);
    std::snprintf(buf, sizeof(buf), "%lld h %02lld min", t / 60, t % 60);
  }
  return buf;
}

// The text of the bar after done of total items, `elapsed` seconds in (no leading "\r").
inline std::string progress_line(const std::string& label, int64_t done, int64_t total, const std::string& unit,
                                 double elapsed, int width = 30) {
  const int64_t d = std::max<int64_t>(0, std::min(done, total));
  const int fill = total > 0 ? int(int64_t(width) * d / total) : width;
  std::string s = label + " [" + std::string(size_t(fill), '#') + std::string(size_t(width - fill), ' ') + "] " +
                  std::to_string(done) + "/" + std::to_string(total) + " " + unit + ", " + format_duration(elapsed);
  if (d > 0 && d < total) s += ", ETA " + format_duration(elapsed / double(d) * double(total - d));
  return s;
}

class Progress {
 public:
  Progress(std::string label, int64_t total, std::string unit, bool quiet)
      : label_(std::move(label)), unit_(std::move(unit)), total_(total), quiet_(quiet),
        t0_(std::chrono::steady_clock::now()) {}

  // A bar left unfinished (an error unwinds past it) gets its line end, so that the error starts on a line of its own.
  ~Progress() {
    if (shown_ > 0) std::fprintf(stderr, "\n");
  }
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  double elapsed() const { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0_).count(); }

  void update(int64_t done) {
    done_ = done;
    if (quiet_) return;
    draw();
    if (done >= total_) {
      std::fprintf(stderr, "\n");
      shown_ = 0;
    }
    std::fflush(stderr);
  }

  // A line above the bar: the bar is cleared and the line printed; the next update() draws the bar again.
  void message(const std::string& line) {
    if (quiet_) return;
    std::fprintf(stderr, "\r%s%s\n", line.c_str(),
                 std::string(shown_ > line.size() ? shown_ - line.size() : 0, ' ').c_str());
    shown_ = 0;
    std::fflush(stderr);
  }

 private:
  void draw() {
    const std::string s = progress_line(label_, done_, total_, unit_, elapsed());
    // Spaces over what is left of a longer previous line (the ETA can shrink).
    std::fprintf(stderr, "\r%s%s", s.c_str(), std::string(shown_ > s.size() ? shown_ - s.size() : 0, ' ').c_str());
    shown_ = s.size();
  }

  std::string label_, unit_;
  int64_t total_ = 0, done_ = 0;
  bool quiet_ = false;
  size_t shown_ = 0;
  std::chrono::steady_clock::time_point t0_;
};

}  // namespace gatedrccb_cli
