# A consumer project, as a user writes one. CI configures it three ways:
#   -DGATEDRCCB_CONSUME=install  find_package(gatedrccb CONFIG) against an installed prefix (CMAKE_PREFIX_PATH)
#   -DGATEDRCCB_CONSUME=subdir   add_subdirectory(<source>)
#   -DGATEDRCCB_CONSUME=fetch    FetchContent from <source>
cmake_minimum_required(VERSION 3.16)
project(gatedrccb_consumer LANGUAGES CXX)
set(GATEDRCCB_CONSUME "install" CACHE STRING "install | subdir | fetch")
set(GATEDRCCB_SOURCE "${CMAKE_CURRENT_SOURCE_DIR}/../.." CACHE PATH "gatedrccb source tree (subdir, fetch)")

if(GATEDRCCB_CONSUME STREQUAL "install")
  find_package(gatedrccb 0.1 CONFIG REQUIRED)
elseif(GATEDRCCB_CONSUME STREQUAL "subdir")
  add_subdirectory("${GATEDRCCB_SOURCE}" gatedrccb)
elseif(GATEDRCCB_CONSUME STREQUAL "fetch")
  include(FetchContent)
  FetchContent_Declare(gatedrccb SOURCE_DIR "${GATEDRCCB_SOURCE}")
  FetchContent_MakeAvailable(gatedrccb)
else()
  message(FATAL_ERROR "GATEDRCCB_CONSUME must be install, subdir or fetch")
endif()
# As a subproject, gatedrccb must not build its tests, examples or benchmarks.
if(TARGET test_core OR TARGET gatedrccb_cli OR TARGET bench_matmul)
  message(FATAL_ERROR "gatedrccb built its tests/examples/benchmarks as a subproject")
endif()

add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE gatedrccb::gatedrccb)
enable_testing()
add_test(NAME consumer COMMAND consumer)
