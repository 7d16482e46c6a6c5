#!/usr/bin/env bash
# Installs the Debian packages gatedrccb needs to build, test and run its tools (Debian 12). Idempotent: only
# missing packages are installed. Runs apt-get as root, or through sudo when not root.
# Optional: GATEDRCCB_WITH_TORCH=1 also installs python3-torch (the benchmark peer; never needed by the tests).
set -euo pipefail

pkgs=(build-essential cmake ninja-build pkg-config
      libeigen3-dev doctest-dev libsimde-dev libstb-dev libpng-dev libtiff-dev zlib1g-dev nlohmann-json3-dev libcli11-dev)
if [ "${GATEDRCCB_WITH_TORCH:-0}" = 1 ]; then pkgs+=(python3-torch python3-numpy); fi

missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#pkgs[@]} packages present"
  exit 0
fi

if [ "$(id -u)" -eq 0 ]; then
  sudo=()
elif command -v sudo >/dev/null 2>&1; then
  sudo=(sudo)
else
  echo "install-deps: need root (or sudo) to install: ${missing[*]}" >&2
  exit 1
fi
echo "install-deps: installing ${missing[*]}"
"${sudo[@]}" apt-get update -qq
DEBIAN_FRONTEND=noninteractive "${sudo[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
