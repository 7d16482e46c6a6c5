#pragma once
// Per-thread scratch buffers for kernels: grown on demand, never shrunk, kept for the next call. Fresh pages are
// expensive on this project's VMs (a first touch of 1 MiB cost ~10 ms; the correlation forward spent half its
// time in page faults before its temporaries moved here), so kernels keep their temporaries in these instead of
// allocating per call. Kernels write what they read; still, growing keeps the earlier bytes and zeroes the new ones
// (as std::vector::resize did in the per-kernel versions this replaces).
//
// Each (Tag, T, slot) names one buffer of the calling thread: a kernel family passes its own tag type, and uses
// distinct slots for buffers that are alive at the same time. 64-byte aligned; T must be trivial (floats, ints,
// pointers, small PODs of them). A pointer stays valid until the same (Tag, T, slot) is asked for more elements on
// that thread; other threads may use it meanwhile (a parallel_for body reading the caller's buffer).
#include <cstddef>
#include <cstdlib>
#include <cstring>
#include <new>
#include <type_traits>

#include "error.hpp"

namespace gatedrccb {
namespace detail {

template <class Tag, class T>
T* thread_scratch(int slot, size_t n) {
  static_assert(std::is_trivially_copyable<T>::value && std::is_trivially_destructible<T>::value,
                "thread_scratch holds trivial types only");
  constexpr int kSlots = 16;
  struct Buf {
    void* p = nullptr;
    size_t bytes = 0;
    ~Buf() { std::free(p); }
  };
  thread_local Buf bufs[kSlots];
  check(slot >= 0 && slot < kSlots, "thread_scratch", "slot ", slot, " outside [0, ", kSlots, ")");
  Buf& b = bufs[slot];
  const size_t want = (n * sizeof(T) + 63) / 64 * 64;
  if (b.bytes < want || !b.p) {
    const size_t bytes = want ? want : 64;
    void* p = std::aligned_alloc(64, bytes);
    if (!p) throw std::bad_alloc();
    if (b.p) std::memcpy(p, b.p, b.bytes);
    std::memset(static_cast<char*>(p) + b.bytes, 0, bytes - b.bytes);
    std::free(b.p);
    b.p = p, b.bytes = bytes;
  }
  return static_cast<T*>(b.p);
}

}  // namespace detail
}  // namespace gatedrccb
