// detail::thread_scratch: the per-thread kernel buffers (alignment, growth keeps and zeroes, per thread, slots).
#include <doctest/doctest.h>

#include <cstdint>
#include <thread>

#include <gatedrccb/core.hpp>

#include "gradcheck.hpp"

namespace {
struct TagA;
struct TagB;
}  // namespace

TEST_CASE("thread_scratch: 64-byte aligned, the same buffer while it is large enough, growth keeps and zeroes") {
  using gatedrccb::detail::thread_scratch;
  float* p = thread_scratch<TagA, float>(0, 100);
  CHECK(reinterpret_cast<uintptr_t>(p) % 64 == 0);
  for (int i = 0; i < 100; ++i) p[i] = float(i + 1);
  CHECK(thread_scratch<TagA, float>(0, 50) == p);  // smaller request: same buffer, contents untouched
  CHECK(p[99] == 100.0f);
  float* q = thread_scratch<TagA, float>(0, 100000);  // growth: earlier values kept, new ones zero
  CHECK(reinterpret_cast<uintptr_t>(q) % 64 == 0);
  bool kept = true, zero = true;
  for (int i = 0; i < 100; ++i) kept = kept && q[i] == float(i + 1);
  for (int i = 112; i < 100000; ++i) zero = zero && q[i] == 0.0f;  // past the first 64-byte block of the old size
  CHECK(kept);
  CHECK(zero);
  // Other slots, element types and tags are other buffers.
  CHECK(thread_scratch<TagA, float>(1, 10) != q);
  CHECK(static_cast<void*>(thread_scratch<TagA, int64_t>(0, 10)) != static_cast<void*>(q));
  CHECK(thread_scratch<TagB, float>(0, 10) != q);
}

TEST_CASE("thread_scratch: each thread has its own buffers; a bad slot throws") {
  using gatedrccb::detail::thread_scratch;
  float* mine = thread_scratch<TagA, float>(2, 64);
  float* theirs = nullptr;
  std::thread t([&] { theirs = thread_scratch<TagA, float>(2, 64); });
  t.join();
  CHECK(theirs != nullptr);
  CHECK(theirs != mine);
  CHECK_GR_ERROR((thread_scratch<TagA, float>(16, 1)), "thread_scratch", "slot 16");
  CHECK_GR_ERROR((thread_scratch<TagA, float>(-1, 1)), "thread_scratch", "slot -1");
}
