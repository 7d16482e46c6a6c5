# Each folder tests/<group>/ with .cpp files becomes one doctest executable test_<group>, registered with CTest.
# Several small executables keep rebuilds local and let the 2 cores build in parallel; every test TU includes only
# the layer headers it tests. tests/common/ holds the shared doctest main and the gradient-check harness.
set(GATEDRCCB_TEST_FILTER "" CACHE STRING "Regex: build only the test groups (folders) whose name matches")
# Tests are optimised, but at -O1: the suites run in seconds either way, and -O1 halves the compile time of the
# template-heavy test files (51 s -> 25 s of CPU for tests/nn/test_layers.cpp), which dominates CI on 2 cores.
set(GATEDRCCB_TEST_OPT "-O1" CACHE STRING "Optimisation flag of the test executables")

# Tests fill every freshly allocated tensor with NaN, so an op that leaves an element unwritten fails its test. The
# compiled op instances the suites link are built with the same definition (and optimisation) as the tests.
gatedrccb_add_kernels(gatedrccb_test_kernels GATEDRCCB_POISON_EMPTY)
if(GATEDRCCB_COMPILED)
  target_compile_options(gatedrccb_test_kernels PRIVATE ${GATEDRCCB_TEST_OPT})
endif()
add_library(gatedrccb_test_main OBJECT common/doctest_main.cpp)
target_link_libraries(gatedrccb_test_main PUBLIC doctest::doctest gatedrccb_test_kernels)
target_compile_options(gatedrccb_test_main PUBLIC ${GATEDRCCB_TEST_OPT})

file(GLOB gatedrccb_test_groups LIST_DIRECTORIES true CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/*")
foreach(dir IN LISTS gatedrccb_test_groups)
  if(NOT IS_DIRECTORY "${dir}")
    continue()
  endif()
  get_filename_component(group "${dir}" NAME)
  if(GATEDRCCB_TEST_FILTER AND NOT group MATCHES "${GATEDRCCB_TEST_FILTER}")
    continue()
  endif()
  if(group STREQUAL "common" OR group STREQUAL "package" OR group STREQUAL "fuzz")
    continue()
  endif()
  file(GLOB srcs CONFIGURE_DEPENDS "${dir}/*.cpp")
  if(NOT srcs)
    continue()
  endif()
  add_executable(test_${group} ${srcs})
  target_link_libraries(test_${group} PRIVATE gatedrccb_test_main doctest::doctest gatedrccb gatedrccb_dev_flags)
  if(TARGET gatedrccb_io)
    target_link_libraries(test_${group} PRIVATE gatedrccb_io)
  endif()
  target_include_directories(test_${group} PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}/common")
  # Fixture files (tests/<group>/fixtures/) are read from the source tree.
  target_compile_definitions(test_${group} PRIVATE GATEDRCCB_TESTS_DIR="${CMAKE_CURRENT_SOURCE_DIR}")
  add_test(NAME ${group} COMMAND test_${group})
  # Passive waiting: spinning OpenMP threads cost ~10x wall time when other processes share the 2 cores.
  set_tests_properties(${group} PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=2;OMP_WAIT_POLICY=passive")
endforeach()

# libFuzzer targets (tests/fuzz/*.cpp), built when configured with clang and -DGATEDRCCB_BUILD_FUZZ=ON:
#   CXX=clang++ cmake -S . -B build-fuzz -DGATEDRCCB_BUILD_FUZZ=ON && cmake --build build-fuzz --target fuzz_npy
option(GATEDRCCB_BUILD_FUZZ "Build the libFuzzer targets (needs clang)" OFF)
if(GATEDRCCB_BUILD_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "GATEDRCCB_BUILD_FUZZ needs clang (CXX=clang++)")
  endif()
  file(GLOB fuzz_srcs CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/fuzz/*.cpp")
  foreach(src IN LISTS fuzz_srcs)
    get_filename_component(name "${src}" NAME_WE)
    add_executable(${name} "${src}")
    target_link_libraries(${name} PRIVATE gatedrccb)
    if(TARGET gatedrccb_io)
      target_link_libraries(${name} PRIVATE gatedrccb_io)
    endif()
    target_compile_options(${name} PRIVATE -g -O1 -fsanitize=fuzzer,address,undefined)
    target_link_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  endforeach()
endif()
