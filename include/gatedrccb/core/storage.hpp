#pragma once
// A shared, 64-byte-aligned buffer of n elements. Views share one Storage; it is freed with its last view.
//
// Buffers of 256 KiB and more are rounded up (to 64 KiB, and from 4 MiB on to 2 MiB, placed on 2 MiB boundaries
// with transparent huge pages advised), and recently freed ones are kept in a bounded cache for the next buffer of
// the same rounded size. Both are about this
// project's VMs, where touching a fresh page is expensive: glibc serves large blocks with a fresh mmap and unmaps
// them on free, so every such tensor page-faults all its 4 KiB pages again; huge pages fault 512× less often but
// the kernel still zeroes 2 MiB per fault, and below 4 MiB glibc's heap trimming makes blocks fault again every
// call (the measurements: bench/reduce_elementwise.md, "Notes moved from the headers"). A training loop
// allocates the same sizes every step, so reuse removes both costs. The cache holds at
// most set_large_block_cache_limit() bytes (default 256 MiB, 0 under AddressSanitizer; 0 turns it off) and is
// shared by all threads.
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <mutex>
#include <new>
#include <vector>
#if defined(__linux__)
#include <sys/mman.h>
#endif

#include "error.hpp"

namespace gatedrccb {

namespace detail {

constexpr size_t kCachedBlock = size_t(256) << 10;  // from here on: rounded to 64 KiB, cached when freed
constexpr size_t kLargeBlock = size_t(4) << 20;     // from here on: rounded to and aligned on 2 MiB, huge pages
constexpr size_t kHugePage = size_t(2) << 20;

// Freed blocks by exact (rounded) size, oldest first. Never destroyed: a tensor that outlives static
// destruction may still return its block.
class BlockCache {
 public:
  static BlockCache& get() {
    static BlockCache* c = new BlockCache();
    return *c;
  }
  void* take(size_t bytes) {
    std::lock_guard<std::mutex> lock(m_);
    for (size_t i = blocks_.size(); i-- > 0;)
      if (blocks_[i].bytes == bytes) {
        void* p = blocks_[i].p;
        blocks_.erase(blocks_.begin() + std::ptrdiff_t(i));
        held_ -= bytes;
        return p;
      }
    return nullptr;
  }
  // Keeps p (evicting the oldest blocks to stay within the limit) or frees it.
  void give(void* p, size_t bytes) {
    std::vector<void*> drop;
    {
      std::lock_guard<std::mutex> lock(m_);
      if (bytes > limit_) {
        drop.push_back(p);
      } else {
        while (held_ + bytes > limit_) {
          drop.push_back(blocks_.front().p);
          held_ -= blocks_.front().bytes;
          blocks_.erase(blocks_.begin());
        }
        blocks_.push_back({p, bytes});
        held_ += bytes;
      }
    }
    for (void* d : drop) std::free(d);
  }
  void set_limit(size_t bytes) {
    {
      std::lock_guard<std::mutex> lock(m_);
      limit_ = bytes;
    }
    trim();
  }
  size_t limit() {
    std::lock_guard<std::mutex> lock(m_);
    return limit_;
  }
  size_t held() {
    std::lock_guard<std::mutex> lock(m_);
    return held_;
  }
  // Frees cached blocks until at most the limit is held.
  void trim() {
    std::vector<void*> drop;
    {
      std::lock_guard<std::mutex> lock(m_);
      while (held_ > limit_) {
        drop.push_back(blocks_.front().p);
        held_ -= blocks_.front().bytes;
        blocks_.erase(blocks_.begin());
      }
    }
    for (void* d : drop) std::free(d);
  }

 private:
  struct Block {
    void* p;
    size_t bytes;
  };
  std::mutex m_;
  std::vector<Block> blocks_;
  size_t held_ = 0, limit_ = default_limit();
  // Off under AddressSanitizer, so that it sees every free (a cached block would hide a use after free).
  static size_t default_limit() {
#if defined(__SANITIZE_ADDRESS__)
    return 0;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
    return 0;
#else
    return size_t(256) << 20;
#endif
#else
    return size_t(256) << 20;
#endif
  }
};

}  // namespace detail

// Bytes of freed buffers (of 256 KiB and more) the library may keep for reuse (default 256 MiB; 0: free every buffer
// at once).
inline void set_large_block_cache_limit(size_t bytes) { detail::BlockCache::get().set_limit(bytes); }
inline size_t large_block_cache_limit() { return detail::BlockCache::get().limit(); }
// Bytes currently held by that cache.
inline size_t large_block_cache_held() { return detail::BlockCache::get().held(); }
// Frees everything the cache holds.
inline void release_large_block_cache() {
  const size_t l = large_block_cache_limit();
  set_large_block_cache_limit(0);
  set_large_block_cache_limit(l);
}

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
    if (bytes >= detail::kCachedBlock) {
      const size_t unit = bytes >= detail::kLargeBlock ? detail::kHugePage : size_t(64) << 10;
      if (unit == detail::kHugePage) align = detail::kHugePage;
      bytes = (bytes + unit - 1) / unit * unit;
      cached_ = bytes;
      data_ = static_cast<T*>(detail::BlockCache::get().take(bytes));
      if (data_) return;
    }
    data_ = static_cast<T*>(std::aligned_alloc(align, bytes));
    if (!data_) throw std::bad_alloc();
#if defined(__linux__) && defined(MADV_HUGEPAGE)
    if (align == detail::kHugePage) (void)madvise(data_, bytes, MADV_HUGEPAGE);  // advice only: failure changes nothing
#endif
  }
  ~Storage() {
    if (cached_ && data_)
      detail::BlockCache::get().give(data_, cached_);
    else
      std::free(data_);
  }
  Storage(const Storage&) = delete;
  Storage& operator=(const Storage&) = delete;

  T* data() { return data_; }
  const T* data() const { return data_; }
  int64_t size() const { return n_; }

  // PyTorch's version counter, one per storage so every view of it shares it: each in-place writer of the library
  // bumps it once per write, and autograd compares it with the value a node saved (autograd.hpp, save_versions).
  uint64_t version() const { return version_; }
  void bump_version() { ++version_; }

 private:
  T* data_ = nullptr;
  int64_t n_ = 0;
  uint64_t version_ = 0;
  size_t cached_ = 0;  // rounded byte size of a block that goes back to the cache, else 0
};

}  // namespace gatedrccb
