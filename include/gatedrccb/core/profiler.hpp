#pragma once
// A per-op profiler, as the table of PyTorch's profiler: while enabled, every op entry (GATEDRCCB_PROFILE(name) at
// the top of the op), every backward node the autograd engine runs (named "<op>Backward") and every scope a model
// opens (models name their stages, e.g. "CREStereo.update_block") adds its wall time to a table on the calling thread.
// Scopes nest: "total" is the time inside a scope, "self" the total minus the scopes opened inside it, so the self
// column sums to the profiled time and shows where it goes. Disabled (the default), a scope costs one relaxed atomic
// load. The table is per thread (ops are entered from the caller's thread; their parallel loops are inside them).
//   profiler::enable(true); ...; profiler::enable(false); std::puts(profiler::report("title").c_str());
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <string>
#include <unordered_map>
#include <vector>

namespace gatedrccb {
namespace profiler {

struct Entry {
  std::string name;
  double self_ms = 0, total_ms = 0;
  int64_t calls = 0;
};

namespace detail {
inline std::atomic<bool>& enabled_flag() {
  static std::atomic<bool> on{false};
  return on;
}
struct Frame {
  std::chrono::steady_clock::time_point start;
  double child_ms = 0;
};
struct State {
  std::unordered_map<std::string, Entry> table;
  std::vector<Frame> stack;
};
inline State& state() {
  thread_local State s;
  return s;
}
}  // namespace detail

inline bool enabled() { return detail::enabled_flag().load(std::memory_order_relaxed); }
inline void enable(bool on) { detail::enabled_flag().store(on, std::memory_order_relaxed); }
// Clears this thread's table (open scopes keep running and are counted when they close).
inline void reset() { detail::state().table.clear(); }

// Times the enclosing block under `name` (with an optional suffix, e.g. "Backward") when profiling is on at entry.
// The strings must outlive the scope.
class Scope {
 public:
  explicit Scope(const char* name, const char* suffix = nullptr) : name_(name), suffix_(suffix) {
    if (!enabled()) return;
    active_ = true;
    detail::state().stack.push_back({std::chrono::steady_clock::now(), 0.0});
  }
  explicit Scope(const std::string& name, const char* suffix = nullptr) : Scope(name.c_str(), suffix) {}
  ~Scope() {
    if (!active_) return;
    auto& st = detail::state();
    const detail::Frame f = st.stack.back();
    st.stack.pop_back();
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - f.start).count();
    std::string key = suffix_ ? std::string(name_) + suffix_ : std::string(name_);
    Entry& e = st.table[key];
    if (e.name.empty()) e.name = std::move(key);
    e.total_ms += ms;
    e.self_ms += ms - f.child_ms;
    ++e.calls;
    if (!st.stack.empty()) st.stack.back().child_ms += ms;
  }
  Scope(const Scope&) = delete;
  Scope& operator=(const Scope&) = delete;

 private:
  const char* name_;
  const char* suffix_;
  bool active_ = false;
};

// This thread's entries, by self time, largest first.
inline std::vector<Entry> table() {
  std::vector<Entry> v;
  for (auto& kv : detail::state().table) v.push_back(kv.second);
  std::sort(v.begin(), v.end(), [](const Entry& a, const Entry& b) {
    return a.self_ms != b.self_ms ? a.self_ms > b.self_ms : a.name < b.name;
  });
  return v;
}

// The table as text: name, calls, self ms, self %, total ms.
inline std::string report(const std::string& title) {
  const auto v = table();
  double sum = 0;
  for (auto& e : v) sum += e.self_ms;
  std::string out = "-- profile: " + title + " --\n";
  char line[256];
  std::snprintf(line, sizeof line, "%-34s %8s %12s %7s %12s\n", "name", "calls", "self ms", "self %", "total ms");
  out += line;
  for (auto& e : v) {
    std::snprintf(line, sizeof line, "%-34s %8lld %12.2f %6.1f%% %12.2f\n", e.name.c_str(), (long long)e.calls,
                  e.self_ms, sum > 0 ? 100.0 * e.self_ms / sum : 0.0, e.total_ms);
    out += line;
  }
  std::snprintf(line, sizeof line, "%-34s %8s %12.2f\n", "(sum of self)", "", sum);
  return out + line;
}

}  // namespace profiler
}  // namespace gatedrccb

// Profiles the rest of the enclosing block under `name` (a string literal or a string that outlives the block).
#define GATEDRCCB_PROFILE_CAT2(a, b) a##b
#define GATEDRCCB_PROFILE_CAT(a, b) GATEDRCCB_PROFILE_CAT2(a, b)
#define GATEDRCCB_PROFILE(name) ::gatedrccb::profiler::Scope GATEDRCCB_PROFILE_CAT(gatedrccb_profile_, __LINE__)(name)
