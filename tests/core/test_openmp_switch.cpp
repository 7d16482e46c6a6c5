// Threads follow the compiler's own OpenMP switch (-fopenmp defines _OPENMP), not a project define: a program
// compiled by hand with -fopenmp is threaded. This TU undefines the define the CMake target passes.
#undef GATEDRCCB_USE_OPENMP
#include <gatedrccb/core/parallel.hpp>

#include <doctest/doctest.h>

TEST_CASE("parallel: threading follows _OPENMP without GATEDRCCB_USE_OPENMP") {
#if defined(_OPENMP)
  CHECK(gatedrccb::has_openmp());
#else
  CHECK_FALSE(gatedrccb::has_openmp());
#endif
}
