#pragma once
// A shared, 64-byte-aligned buffer of n elements. Views share one Storage; it is freed with its last view.
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <new>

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
    data_ = static_cast<T*>(std::aligned_alloc(alignment, bytes));
    if (!data_) throw std::bad_alloc();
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
