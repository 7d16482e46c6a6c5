// Storage's cache of freed large blocks: reuse of the same rounded size, the byte limit, turning it off.
#include <doctest/doctest.h>

#include <gatedrccb/core.hpp>

using gatedrccb::Tensor;

namespace {
constexpr int64_t kMiB = int64_t(1) << 20;
}

TEST_CASE("large freed buffers are reused for the same rounded size and small ones are not cached") {
  gatedrccb::release_large_block_cache();
  const size_t limit = gatedrccb::large_block_cache_limit();  // 256 MiB, or 0 under AddressSanitizer
  gatedrccb::set_large_block_cache_limit(size_t(256 * kMiB));
  const float* first = nullptr;
  {
    auto t = Tensor<float>::empty({5 * kMiB / 4});  // 5 MiB: rounded to 6 MiB
    first = t.data();
    CHECK(reinterpret_cast<uintptr_t>(first) % (2 * kMiB) == 0);
    CHECK(gatedrccb::large_block_cache_held() == 0);
  }
  CHECK(gatedrccb::large_block_cache_held() == size_t(6 * kMiB));
  {
    auto small = Tensor<float>::empty({100 * 1024 / 4});  // 100 KiB: below the threshold, not cached
    CHECK(gatedrccb::large_block_cache_held() == size_t(6 * kMiB));
    auto again = Tensor<float>::empty({(5 * kMiB + 4096) / 4});  // 5 MiB + 4 KiB: also 6 MiB
    CHECK(again.data() == first);
    CHECK(gatedrccb::large_block_cache_held() == 0);
    auto bigger = Tensor<double>::empty({7 * kMiB / 8});  // 7 MiB -> 8 MiB: a fresh block
    CHECK(bigger.data() != reinterpret_cast<const double*>(first));
  }
  CHECK(gatedrccb::large_block_cache_held() == size_t(14 * kMiB));  // 6 + 8 MiB back in the cache
  {
    auto mid = Tensor<float>::empty({(kMiB + 1000) / 4});  // 1 MiB + 1000 B: rounded to 64 KiB, not to 2 MiB
    CHECK(gatedrccb::large_block_cache_held() == size_t(14 * kMiB));
    const float* p = mid.data();
    mid = Tensor<float>();
    CHECK(gatedrccb::large_block_cache_held() == size_t(14 * kMiB + kMiB + 64 * 1024));
    auto again = Tensor<float>::empty({(kMiB + 60000) / 4});  // same 64 KiB-rounded size: the same block
    CHECK(again.data() == p);
  }
  gatedrccb::release_large_block_cache();
  CHECK(gatedrccb::large_block_cache_held() == 0);
  CHECK(gatedrccb::large_block_cache_limit() == size_t(256 * kMiB));
  gatedrccb::set_large_block_cache_limit(limit);
}

TEST_CASE("the cache stays within its limit, evicting the oldest blocks, and 0 turns it off") {
  gatedrccb::release_large_block_cache();
  const size_t limit = gatedrccb::large_block_cache_limit();
  gatedrccb::set_large_block_cache_limit(size_t(14 * kMiB));
  {
    auto a = Tensor<float>::empty({6 * kMiB / 4}), b = Tensor<float>::empty({6 * kMiB / 4});
    auto c = Tensor<float>::empty({8 * kMiB / 4});
  }  // freed in reverse order: c (8), b (6) fit; a (6) evicts c, the oldest
  CHECK(gatedrccb::large_block_cache_held() == size_t(12 * kMiB));
  {
    auto t = Tensor<float>::empty({20 * kMiB / 4});  // larger than the limit: freed, not kept
  }
  CHECK(gatedrccb::large_block_cache_held() == size_t(12 * kMiB));
  gatedrccb::set_large_block_cache_limit(0);
  CHECK(gatedrccb::large_block_cache_held() == 0);
  {
    auto t = Tensor<float>::empty({6 * kMiB / 4});
    t.data()[0] = 1.0f;
  }
  CHECK(gatedrccb::large_block_cache_held() == 0);
  gatedrccb::set_large_block_cache_limit(limit);
}

TEST_CASE("a reused block is a working buffer: zeros() and values are written, not inherited") {
  gatedrccb::release_large_block_cache();
  const size_t limit = gatedrccb::large_block_cache_limit();
  gatedrccb::set_large_block_cache_limit(size_t(256 * kMiB));
  {
    auto t = Tensor<float>::full({5 * kMiB / 4}, 7.0f);
    (void)t;
  }
  auto z = Tensor<float>::zeros({5 * kMiB / 4});
  bool all_zero = true;
  for (int64_t i = 0; i < z.numel(); i += 4099) all_zero = all_zero && z.data()[i] == 0.0f;
  CHECK(all_zero);
  CHECK(z.data()[z.numel() - 1] == 0.0f);
  CHECK(gatedrccb::large_block_cache_held() == 0);  // the zeros took the cached block
  gatedrccb::set_large_block_cache_limit(limit);
}
