#pragma once
// A shared, 64-byte-aligned buffer of n elements. Views share one Storage; it is freed with its last view.
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <new>
#if defined(__linux__)
#include <sys/mman.h>
#endif

#include "error.hpp"

namespace gatedrccb {

template <class T>
class Storage {
 public:
  static constexpr size_t alignment = 64;

  explicit Storage(int64_t n) : n_(n) {
    check(n >= 0, "Storage", "negative element count ", n);
    if (n == 0) return;
    size_t bytes = size_t(n) * sizeof(T);
    bytes = (bytes + alignment - 1) / alignment * alignment;  // aligned_alloc needs a multiple of the alignment
    size_t align = alignment;
#if defined(__linux__) && defined(MADV_HUGEPAGE)
    // glibc serves blocks above its largest mmap threshold (32 MiB) with a fresh mmap each time and unmaps them on
    // free, so every such tensor page-faults all its 4 KiB pages again; on this project's VMs a fault costs ~50 us
    // (a 64 MiB add ran at 0.3 GB/s instead of 8). On 2 MiB boundaries with transparent huge pages it faults 512×
    // less often (bench_elementwise).
    constexpr size_t huge = size_t(2) << 20;
    if (bytes >= size_t(32) << 20) {
      align = huge;
      bytes = (bytes + huge - 1) / huge * huge;
    }
#endif
    data_ = static_cast<T*>(std::aligned_alloc(align, bytes));
    if (!data_) throw std::bad_alloc();
#if defined(__linux__) && defined(MADV_HUGEPAGE)
    if (align == huge) (void)madvise(data_, bytes, MADV_HUGEPAGE);  // advice only: failure changes nothing
#endif
  }
  ~Storage() { std::free(data_); }
  Storage(const Storage&) = delete;
  Storage& operator=(const Storage&) = delete;

  T* data() { return data_; }
  const T* data() const { return data_; }
  int64_t size() const { return n_; }

 private:
  T* data_ = nullptr;
  int64_t n_ = 0;
};

}  // namespace gatedrccb
