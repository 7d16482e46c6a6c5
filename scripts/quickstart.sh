#!/usr/bin/env bash
# Quick start: installs what is missing (Debian 12), builds in Release, and runs the main job on its built-in
# default: `gatedrccb demo`, which simulates a small day and night scene of the gated + RCCB rig and writes
# pictures and a metrics table to ./gatedrccb-demo/.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
build=${BUILD_DIR:-build}
generator=()
command -v ninja >/dev/null 2>&1 && [ ! -f "$build/Makefile" ] && generator=(-G Ninja)
cmake -S . -B "$build" "${generator[@]}" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$build" --parallel "$(nproc)" --target gatedrccb_cli
"$build/examples/gatedrccb" demo "$@"
