# A consumer project, as a user writes one. CI configures it three ways:
#   -DGATEDRCCB_CONSUME=install  find_package(gatedrccb CONFIG) against an installed prefix (CMAKE_PREFIX_PATH)
#   -DGATEDRCCB_CONSUME=subdir   add_subdirectory(<source>)
#   -DGATEDRCCB_CONSUME=fetch    FetchContent from <source>
cmake_minimum_required(VERSION 3.16)
project(gatedrccb_consumer LANGUAGES CXX)
set(GATEDRCCB_CONSUME "install" CACHE STRING "install | subdir | fetch")
set(GATEDRCCB_SOURCE "${CMAKE_CURRENT_SOURCE_DIR}/../.." CACHE PATH "gatedrccb source tree (subdir, fetch)")

# The Gated-RCCB consumer below asks for the io component (the package's config then needs its libraries), as the
# README documents: REQUIRED COMPONENTS io.
option(GATEDRCCB_CONSUMER_MODEL "Build and run the Gated-RCCB consumer (install mode, needs gatedrccb::io)" ON)
if(GATEDRCCB_CONSUME STREQUAL "install" AND GATEDRCCB_CONSUMER_MODEL)
  find_package(gatedrccb 0.1 CONFIG REQUIRED COMPONENTS io)
elseif(GATEDRCCB_CONSUME STREQUAL "install")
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

# The Gated-RCCB inference path (gated_rccb.cpp: a tiny model's weights + config JSON saved, loaded back, one eval
# forward) needs the io component. Built in the install mode only (the mode that tests the installed headers; one
# more header-only compile of the network instead of three), and run right after it is built, so that building the
# consumer checks it ("ok" or the build fails). -DGATEDRCCB_CONSUMER_MODEL=OFF leaves it out.
if(GATEDRCCB_CONSUMER_MODEL AND GATEDRCCB_CONSUME STREQUAL "install" AND TARGET gatedrccb::io)
  add_executable(consumer_gated_rccb gated_rccb.cpp)
  target_link_libraries(consumer_gated_rccb PRIVATE gatedrccb::gatedrccb gatedrccb::io)
  add_custom_command(TARGET consumer_gated_rccb POST_BUILD COMMAND consumer_gated_rccb
                     COMMENT "running consumer_gated_rccb" VERBATIM)
  add_test(NAME consumer_gated_rccb COMMAND consumer_gated_rccb)
endif()
