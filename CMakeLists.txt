cmake_minimum_required(VERSION 3.16)
project(gatedrccb VERSION 0.1.0 LANGUAGES CXX
        DESCRIPTION "Cross-spectral gated-RGB stereo depth estimation on a header-only C++ tensor/autodiff engine")

# Top level: tests, examples and benchmarks on by default; as a subproject (add_subdirectory / FetchContent) off.
if(CMAKE_SOURCE_DIR STREQUAL PROJECT_SOURCE_DIR)
  set(GATEDRCCB_TOP_LEVEL ON)
else()
  set(GATEDRCCB_TOP_LEVEL OFF)
endif()

option(GATEDRCCB_BUILD_TESTS "Build the doctest suites" ${GATEDRCCB_TOP_LEVEL})
option(GATEDRCCB_BUILD_EXAMPLES "Build the gatedrccb command-line tool and examples" ${GATEDRCCB_TOP_LEVEL})
option(GATEDRCCB_BUILD_BENCH "Build the benchmarks" ${GATEDRCCB_TOP_LEVEL})
option(GATEDRCCB_USE_OPENMP "Use OpenMP threads (off: everything runs serially)" ON)
option(GATEDRCCB_INSTALL "Generate the install and package-config rules" ${GATEDRCCB_TOP_LEVEL})
option(GATEDRCCB_WERROR "Treat warnings as errors in tests, tools and benchmarks" OFF)
option(GATEDRCCB_NATIVE "Compile tests, tools and benchmarks with -march=native" ${GATEDRCCB_TOP_LEVEL})

if(GATEDRCCB_TOP_LEVEL AND NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

list(APPEND CMAKE_MODULE_PATH "${PROJECT_SOURCE_DIR}/cmake")
include(GatedrccbDependencies)

# ---- the header-only library ------------------------------------------------------------------------------------
add_library(gatedrccb INTERFACE)
add_library(gatedrccb::gatedrccb ALIAS gatedrccb)
target_compile_features(gatedrccb INTERFACE cxx_std_17)
target_include_directories(gatedrccb INTERFACE
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(gatedrccb INTERFACE Eigen3::Eigen)
# Eigen's own threading would make GEMM results depend on the thread count (docs/ARCHITECTURE.md).
target_compile_definitions(gatedrccb INTERFACE EIGEN_DONT_PARALLELIZE)
if(GATEDRCCB_USE_OPENMP)
  target_link_libraries(gatedrccb INTERFACE OpenMP::OpenMP_CXX)
  target_compile_definitions(gatedrccb INTERFACE GATEDRCCB_USE_OPENMP)
endif()

# Image/array/JSON I/O: a separate component so that the engine alone needs only Eigen.
if(GATEDRCCB_WITH_IO)
  add_library(gatedrccb_io INTERFACE)
  add_library(gatedrccb::io ALIAS gatedrccb_io)
  set_target_properties(gatedrccb_io PROPERTIES EXPORT_NAME io)
  target_link_libraries(gatedrccb_io INTERFACE gatedrccb ${GATEDRCCB_IO_LIBS})
  target_compile_definitions(gatedrccb_io INTERFACE GATEDRCCB_WITH_IO)
endif()

# ---- project-internal targets -----------------------------------------------------------------------------------
if(GATEDRCCB_BUILD_TESTS OR GATEDRCCB_BUILD_EXAMPLES OR GATEDRCCB_BUILD_BENCH)
  add_library(gatedrccb_dev_flags INTERFACE)
  target_compile_options(gatedrccb_dev_flags INTERFACE -Wall -Wextra)
  if(GATEDRCCB_WERROR)
    target_compile_options(gatedrccb_dev_flags INTERFACE -Werror)
  endif()
  if(GATEDRCCB_NATIVE)
    target_compile_options(gatedrccb_dev_flags INTERFACE -march=native)
    # GCC 12's SLP vectoriser miscompiles with AVX-512 enabled (-march=native on an AVX-512 CPU, or x86-64-v4):
    # in a test, `std::vector<double> w{1, 1, 0, 0}` came out as {1, 1, 1, 1} at -O2 and -O3. The library's hot
    # kernels use intrinsics or Eigen, which do not need SLP, so it is switched off for this compiler.
    if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
      target_compile_options(gatedrccb_dev_flags INTERFACE -fno-tree-slp-vectorize)
    endif()
  endif()
  # On a CPU without AVX-512 the fp32 AVX-512 kernels are not compiled at all; this option compiles them anyway,
  # emulated by SIMDe through tests/emulation/immintrin.h, so that their tests run on any x86-64 machine (slowly:
  # CI runs only the fast-path suites this way). Not for tools or benchmarks: emulated kernels are ~10-100x slower.
  option(GATEDRCCB_EMULATE_AVX512 "Tests only: compile the AVX-512 kernels emulated by SIMDe (libsimde-dev)" OFF)
  if(GATEDRCCB_EMULATE_AVX512)
    find_path(GATEDRCCB_SIMDE_DIR simde/x86/avx512.h)
    if(NOT GATEDRCCB_SIMDE_DIR)
      message(FATAL_ERROR "GATEDRCCB_EMULATE_AVX512 needs SIMDe (Debian: apt-get install libsimde-dev)")
    endif()
    target_include_directories(gatedrccb_dev_flags SYSTEM BEFORE INTERFACE
      "${PROJECT_SOURCE_DIR}/tests/emulation" "${GATEDRCCB_SIMDE_DIR}")
    target_compile_definitions(gatedrccb_dev_flags INTERFACE
      __AVX512F__ SIMDE_X86_AVX512F_NO_NATIVE EIGEN_DONT_VECTORIZE)
    # GCC warns that SIMDe's 64-byte vector types change the ABI without AVX-512 (-Wpsabi), reported at the
    # explicit instantiations of src/gemm.cpp, so -Werror stopped the compiled component: no emulated type crosses
    # an ABI boundary here (every TU of the program is built with these flags).
    target_compile_options(gatedrccb_dev_flags INTERFACE -Wno-psabi)
  endif()
  # Tests and tools always run optimised, whatever the build type says (the suite must run in minutes).
  target_compile_options(gatedrccb_dev_flags INTERFACE $<$<NOT:$<CONFIG:Release,RelWithDebInfo>>:-O2>)

  # The compiled component: the heaviest op templates instantiated once (src/, include/gatedrccb/core/instances.hpp)
  # instead of in every test, tool and benchmark TU. OFF builds everything header-only, as a user's program is.
  option(GATEDRCCB_COMPILED "Tests, tools and benchmarks link the op instances compiled once (gatedrccb::kernels)" ON)
  file(GLOB gatedrccb_instance_srcs CONFIGURE_DEPENDS "${PROJECT_SOURCE_DIR}/src/*.cpp")
  # Emulated builds compile every kernel lane by lane, so each src/<op>.cpp costs several times its native time:
  # GATEDRCCB_EMULATED_INSTANCES (a regex on <op>) keeps only the ops the suites built need (CI's emulated ops_conv
  # stage: ^(conv2d|gemm|unfold)$, the op headers its tests reach). An op left out whose extern declarations a test
  # sees fails at link time (undefined gatedrccb::...<float>), never silently.
  if(GATEDRCCB_EMULATE_AVX512)
    set(GATEDRCCB_EMULATED_INSTANCES "" CACHE STRING
      "Emulated builds: regex, compile only the src/<op>.cpp instances whose <op> matches (empty: all)")
    if(GATEDRCCB_EMULATED_INSTANCES)
      set(kept "")
      foreach(src IN LISTS gatedrccb_instance_srcs)
        get_filename_component(op "${src}" NAME_WE)
        if(op MATCHES "${GATEDRCCB_EMULATED_INSTANCES}")
          list(APPEND kept "${src}")
        endif()
      endforeach()
      if(NOT kept)
        message(FATAL_ERROR "GATEDRCCB_EMULATED_INSTANCES '${GATEDRCCB_EMULATED_INSTANCES}' matches no src/<op>.cpp")
      endif()
      set(gatedrccb_instance_srcs ${kept})
    endif()
  endif()
  # gatedrccb_add_kernels(<target> [definitions...]): a static library of the instances, compiled with the flags
  # (and definitions) of the targets that link it; a target linking it gets GATEDRCCB_COMPILED_INSTANCES. The
  # definitions must match theirs: the instances share inline code with every TU of the program.
  function(gatedrccb_add_kernels name)
    if(GATEDRCCB_COMPILED)
      add_library(${name} STATIC ${gatedrccb_instance_srcs})
      target_link_libraries(${name} PUBLIC gatedrccb gatedrccb_dev_flags)
      target_compile_definitions(${name} PUBLIC GATEDRCCB_COMPILED_INSTANCES ${ARGN})
    else()
      add_library(${name} INTERFACE)
      target_link_libraries(${name} INTERFACE gatedrccb gatedrccb_dev_flags)
      target_compile_definitions(${name} INTERFACE ${ARGN})
    endif()
  endfunction()
  # GATEDRCCB_TOOLS_OPT (e.g. -O1; empty: the build type's flags) is appended to the flags of the tools (examples,
  # the CLI) and of these instances, which only the tools and benchmarks link (the tests link their own): CI builds
  # the tools to check that they compile and to run the CLI tests on tiny inputs, at about half the -O3 time.
  set(GATEDRCCB_TOOLS_OPT "" CACHE STRING "Extra optimisation flag of the examples, the CLI and their op instances (CI: -O1)")
  if(GATEDRCCB_BUILD_EXAMPLES OR GATEDRCCB_BUILD_BENCH)
    gatedrccb_add_kernels(gatedrccb_kernels)
    add_library(gatedrccb::kernels ALIAS gatedrccb_kernels)
    if(GATEDRCCB_TOOLS_OPT AND GATEDRCCB_COMPILED)
      target_compile_options(gatedrccb_kernels PRIVATE ${GATEDRCCB_TOOLS_OPT})
    endif()
  endif()
endif()

if(GATEDRCCB_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(GATEDRCCB_BUILD_EXAMPLES)
  add_subdirectory(examples)
endif()
if(GATEDRCCB_BUILD_BENCH)
  add_subdirectory(bench)
endif()

if(GATEDRCCB_INSTALL)
  include(GatedrccbInstall)
endif()
