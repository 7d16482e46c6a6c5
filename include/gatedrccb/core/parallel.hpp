#pragma once
// The library's one threading primitive. Work [begin, end) is cut into blocks of `grain` elements whose
// boundaries depend only on the problem size, never on the thread count; each block is processed by one call of
// the body, serially. So every element takes the same code path with 1 or N threads, and per-block partial
// results (sums, weight gradients) are combined by the caller in block order: bitwise-identical results for any
// thread count. Eigen's own threading stays off (EIGEN_DONT_PARALLELIZE): its blocking depends on the thread count.
#include <algorithm>
#include <atomic>
#include <cstdint>
#include <exception>

#include "error.hpp"

// Threads switch on with the compiler's own OpenMP (`-fopenmp` defines _OPENMP), so a program compiled by hand
// with -fopenmp is threaded without a further define; GATEDRCCB_USE_OPENMP (what the CMake target defines) is now
// redundant but harmless, and GATEDRCCB_NO_OPENMP keeps the library serial in an OpenMP program.
#if defined(_OPENMP) && !defined(GATEDRCCB_NO_OPENMP)
#include <omp.h>
#define GATEDRCCB_HAS_OPENMP 1
#else
#define GATEDRCCB_HAS_OPENMP 0
#endif

namespace gatedrccb {

namespace detail {
inline std::atomic<int>& thread_count_storage() {
  static std::atomic<int> n{[] {
#if GATEDRCCB_HAS_OPENMP
    return std::max(1, omp_get_max_threads());
#else
    return 1;
#endif
  }()};
  return n;
}
// Counts the blocks of the last parallel_for that split its range into more than one block (tests use it to prove
// that a determinism test really exercised several blocks).
inline std::atomic<int64_t>& multi_block_calls() {
  static std::atomic<int64_t> n{0};
  return n;
}
inline bool& serial_thread_flag() {
  thread_local bool serial = false;
  return serial;
}
}  // namespace detail

// While alive, parallel_for on the constructing thread runs serially (other threads are unaffected). For helper
// threads beside the computing one, such as the trainer's data loader (train/prefetch.hpp): their OpenMP teams
// would otherwise compete with the training thread's for the same cores (and spin while they wait).
class SerialThreadScope {
 public:
  SerialThreadScope() : was_(detail::serial_thread_flag()) { detail::serial_thread_flag() = true; }
  ~SerialThreadScope() { detail::serial_thread_flag() = was_; }
  SerialThreadScope(const SerialThreadScope&) = delete;
  SerialThreadScope& operator=(const SerialThreadScope&) = delete;

 private:
  bool was_;
};

// Threads the library uses from now on (>= 1). Without OpenMP the library runs serially whatever is set.
inline void set_num_threads(int n) {
  check(n >= 1, "set_num_threads", "thread count must be >= 1, got ", n);
  detail::thread_count_storage() = n;
}
inline int get_num_threads() { return detail::thread_count_storage().load(); }

// True when the library was built with OpenMP.
inline constexpr bool has_openmp() { return GATEDRCCB_HAS_OPENMP != 0; }

inline int64_t num_blocks(int64_t begin, int64_t end, int64_t grain) {
  if (end <= begin) return 0;
  grain = std::max<int64_t>(grain, 1);
  return (end - begin + grain - 1) / grain;
}

// Calls body(block_begin, block_end) for each block [begin + i*grain, min(end, begin + (i+1)*grain)).
// Blocks run concurrently when threads > 1; body must only write to memory owned by its block.
template <class F>
void parallel_for(int64_t begin, int64_t end, int64_t grain, const F& body) {
  const int64_t nb = num_blocks(begin, end, grain);
  if (nb == 0) return;
  grain = std::max<int64_t>(grain, 1);
  if (nb == 1) {
    body(begin, end);
    return;
  }
  detail::multi_block_calls().fetch_add(1, std::memory_order_relaxed);
#if GATEDRCCB_HAS_OPENMP
  const int nt = static_cast<int>(std::min<int64_t>(get_num_threads(), nb));
  if (nt > 1 && !omp_in_parallel() && !detail::serial_thread_flag()) {
    // Exceptions must not escape an OpenMP region: keep the first and rethrow it after the loop.
    std::exception_ptr err;
    std::atomic<bool> failed{false};
#pragma omp parallel for schedule(static) num_threads(nt)
    for (int64_t b = 0; b < nb; ++b) {
      if (failed.load(std::memory_order_relaxed)) continue;
      try {
        const int64_t s = begin + b * grain;
        body(s, std::min(end, s + grain));
      } catch (...) {
#pragma omp critical(gatedrccb_parallel_error)
        if (!err) err = std::current_exception();
        failed = true;
      }
    }
    if (err) std::rethrow_exception(err);
    return;
  }
#endif
  for (int64_t b = 0; b < nb; ++b) {
    const int64_t s = begin + b * grain;
    body(s, std::min(end, s + grain));
  }
}

// A grain that makes blocks of about `target` units of work when each index costs `cost_per_index` units,
// rounded to a multiple of `multiple` (the SIMD width) so every block takes the same vector path.
inline int64_t grain_for(int64_t cost_per_index, int64_t target = 32768, int64_t multiple = 16) {
  int64_t g = std::max<int64_t>(1, target / std::max<int64_t>(cost_per_index, 1));
  if (g > multiple) g = g / multiple * multiple;
  return g;
}

}  // namespace gatedrccb
