# Every bench/bench_*.cpp is one benchmark program (plain C++ with bench/bench_util.hpp: medians, ratios, JSON).
# GATEDRCCB_BENCH_OPT (e.g. -O0; empty: the build type's flags) is appended to the benchmarks' flags: CI builds them
# only to check that they compile (and never times them); a timing build leaves it empty (Release, -march=native).
set(GATEDRCCB_BENCH_OPT "" CACHE STRING "Extra optimisation flag of the benchmarks (CI: -O0; never for timing)")
file(GLOB gatedrccb_bench_srcs CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cpp")
foreach(src IN LISTS gatedrccb_bench_srcs)
  get_filename_component(name "${src}" NAME_WE)
  add_executable(${name} "${src}")
  if(GATEDRCCB_BENCH_OPT)
    target_compile_options(${name} PRIVATE ${GATEDRCCB_BENCH_OPT})
  endif()
  target_link_libraries(${name} PRIVATE gatedrccb_kernels gatedrccb_dev_flags)
  if(TARGET gatedrccb_io)
    target_link_libraries(${name} PRIVATE gatedrccb_io)
  endif()
  target_include_directories(${name} PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}")
endforeach()
