// The per-op profiler: nothing is recorded while it is off; scopes nest (self = total − children, the self column
// sums to the profiled time); ops and the autograd engine's backward nodes appear under their names.
#include <doctest/doctest.h>

#include <chrono>
#include <thread>

#include <gatedrccb/core.hpp>
#include <gatedrccb/ops/arithmetic.hpp>
#include <gatedrccb/ops/reduce.hpp>

namespace gr = gatedrccb;

namespace {
const gr::profiler::Entry* find(const std::vector<gr::profiler::Entry>& v, const std::string& name) {
  for (auto& e : v)
    if (e.name == name) return &e;
  return nullptr;
}
void sleep_ms(int ms) { std::this_thread::sleep_for(std::chrono::milliseconds(ms)); }
}  // namespace

TEST_CASE("profiler: off records nothing; nested scopes split self and total time") {
  gr::profiler::reset();
  { GATEDRCCB_PROFILE("outer"); }
  CHECK(gr::profiler::table().empty());

  gr::profiler::enable(true);
  {
    GATEDRCCB_PROFILE("outer");
    sleep_ms(20);
    for (int i = 0; i < 2; ++i) {
      GATEDRCCB_PROFILE("inner");
      sleep_ms(15);
    }
  }
  gr::profiler::enable(false);
  const auto t = gr::profiler::table();
  const auto* outer = find(t, "outer");
  const auto* inner = find(t, "inner");
  REQUIRE(outer);
  REQUIRE(inner);
  CHECK(outer->calls == 1);
  CHECK(inner->calls == 2);
  CHECK(inner->total_ms >= 30.0);
  CHECK(inner->self_ms == doctest::Approx(inner->total_ms));
  CHECK(outer->total_ms >= 50.0);
  CHECK(outer->self_ms == doctest::Approx(outer->total_ms - inner->total_ms).epsilon(1e-9));
  CHECK(outer->self_ms >= 20.0);
  CHECK(outer->self_ms < outer->total_ms - 29.0);
  // Sorted by self time: outer (≥ 20 ms of its own) before inner only if its self time is larger.
  CHECK(t[0].self_ms >= t[1].self_ms);
  const std::string rep = gr::profiler::report("case");
  CHECK(rep.find("-- profile: case --") != std::string::npos);
  CHECK(rep.find("inner") != std::string::npos);
  CHECK(rep.find("(sum of self)") != std::string::npos);
}

TEST_CASE("profiler: ops and their backward nodes appear under their names") {
  gr::profiler::reset();
  auto a = gr::Tensor<double>::ones({3, 4}).requires_grad_(true);
  auto b = gr::Tensor<double>::full({3, 4}, 2.0).requires_grad_(true);
  gr::profiler::enable(true);
  auto loss = gr::sum(a * b);
  loss.backward();
  gr::profiler::enable(false);
  const auto t = gr::profiler::table();
  REQUIRE(find(t, "mul"));
  CHECK(find(t, "mul")->calls >= 1);
  CHECK(find(t, "sum"));
  CHECK(find(t, "mulBackward"));
  CHECK(find(t, "sumBackward"));
  gr::profiler::reset();
  CHECK(gr::profiler::table().empty());
}
