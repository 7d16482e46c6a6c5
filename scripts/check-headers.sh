#!/usr/bin/env bash
# Every header under include/ compiles on its own with only the library's include path and its Debian
# dependencies (Eigen, stb, and the other I/O libraries' system headers), portable and with -march=native -fopenmp
# and the compiled component's extern declarations. A tool for people (about 2 minutes per mode on 2 cores).
#   scripts/check-headers.sh            # both modes
#   CXX=clang++ scripts/check-headers.sh
set -euo pipefail
cd "$(dirname "$0")/.."
cxx=${CXX:-g++}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fails=0
n=0
for mode in "" "-march=native -fopenmp -DGATEDRCCB_COMPILED_INSTANCES"; do
  for h in $(cd include && find gatedrccb -name '*.hpp' | sort); do
    echo "#include <$h>" > "$tmp/one.cpp"
    # shellcheck disable=SC2086
    if ! "$cxx" -std=c++17 -fsyntax-only -Wall -Wextra -Werror $mode -Iinclude -isystem /usr/include/eigen3 \
         -isystem /usr/include/stb "$tmp/one.cpp" > "$tmp/err" 2>&1; then
      echo "FAIL ${mode:-portable}: $h"
      head -5 "$tmp/err"
      fails=$((fails + 1))
    fi
    n=$((n + 1))
  done
done
echo "check-headers: $n compilations, $fails failed"
[ "$fails" -eq 0 ]
