#!/usr/bin/env bash
# Builds the test suites and runs them with CTest: the README's test command.
#   scripts/test.sh                    # build dir ./build (Release), all suites
#   BUILD_DIR=b CMAKE_ARGS="-DGATEDRCCB_USE_OPENMP=OFF" scripts/test.sh
#   scripts/test.sh -R ops_            # extra arguments go to ctest
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
build=${BUILD_DIR:-build}
jobs=${JOBS:-$(nproc)}
generator=()
command -v ninja >/dev/null 2>&1 && [ ! -f "$build/Makefile" ] && generator=(-G Ninja)
# shellcheck disable=SC2086
cmake -S . -B "$build" "${generator[@]}" -DGATEDRCCB_BUILD_TESTS=ON ${CMAKE_ARGS:-} >/dev/null
cmake --build "$build" --parallel "$jobs"
ctest --test-dir "$build" --output-on-failure --timeout 600 "$@"
