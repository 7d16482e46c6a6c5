#!/usr/bin/env bash
# The library as a user compiles it: bench_correlation built by hand against include/ (and Eigen), no CMake and no
# project define, at -O2 (CMake's RelWithDebInfo level, a common choice) and at -O3, then the AGCL case
# (C = 256, 96x128, 4 groups, 1x9 Sample with offsets) timed alternately, -O2 -O3 -O2 -O3 ..., so both see the same
# machine load. Threads come from -fopenmp alone (the library follows _OPENMP). See bench/README.md, "Build flags".
#   bench/by_hand.sh                 # 3 rounds, 2 threads
#   ROUNDS=5 THREADS=1,2 CXX=clang++ bench/by_hand.sh
set -euo pipefail
cd "$(dirname "$0")/.."
cxx=${CXX:-g++}
out=${OUT_DIR:-$(mktemp -d)}
rounds=${ROUNDS:-3}
threads=${THREADS:-2}
case_name="C256 96x128 g4 1x9 sample+off"
for o in O2 O3; do
  echo "compiling: $cxx -std=c++17 -$o -march=native -fopenmp -Iinclude -isystem /usr/include/eigen3 bench/bench_correlation.cpp"
  "$cxx" -std=c++17 "-$o" -march=native -fopenmp -Iinclude -isystem /usr/include/eigen3 bench/bench_correlation.cpp \
    -o "$out/bench_correlation_$o" &
done
wait
for r in $(seq "$rounds"); do
  for o in O2 O3; do
    OMP_WAIT_POLICY=passive "$out/bench_correlation_$o" --quick --no-ref --filter "$case_name" --threads "$threads" \
      --json "$out/$o-$r.json" | grep ' thr ' | sed "s/^/-$o round $r  /"
  done
done
