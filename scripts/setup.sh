#!/usr/bin/env bash
# Installs dermis's build dependencies from Debian packages and builds the project.
# Usage: scripts/setup.sh [--deps-only] [BUILD_DIR]
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
deps_only=0
if [ "${1:-}" = "--deps-only" ]; then deps_only=1; shift; fi
build=${1:-"$here/build"}
pkgs=(build-essential cmake pkg-config libembree-dev libtbb-dev libdraco-dev libzstd-dev
      libeigen3-dev catch2 libmeshoptimizer-dev libcli11-dev nlohmann-json3-dev libstb-dev
      chromium fonts-dejavu-core   # chromium: the report's browser test (headless)
      clang libclang-rt-14-dev     # libFuzzer for the fuzz targets (scripts/fuzz.sh)
      draco                        # draco_encoder: the size anchor of the compact skin (bench --datasets codec)
      libarchive-dev libxxhash-dev zstd zlib1g-dev  # batch: archives read in place, input identities; zstd for the bench's .tar.zst
      slurm-wlm munge slurmctld slurmd slurm-client  # batch --slurm's tests (../shared/tools/slurm-local)
      time)                        # /usr/bin/time: the tests' peak-RSS measurements
missing=()
for p in "${pkgs[@]}"; do dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "ok installed" || missing+=("$p"); done
if [ ${#missing[@]} -gt 0 ]; then
  sudo_cmd=""; [ "$(id -u)" = 0 ] || sudo_cmd="sudo"
  $sudo_cmd apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
[ $deps_only = 1 ] && exit 0
cmake -S "$here" -B "$build" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$build" -j"$(nproc)"
