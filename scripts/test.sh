#!/usr/bin/env bash
# Builds dermis and runs the whole test suite with ctest (Release build, then an ASan+UBSan build
# of the fast tests unless DERMIS_NO_SANITIZE=1), then every fuzz target for
# DERMIS_FUZZ_SECONDS (default 30) each, unless DERMIS_NO_FUZZ=1 (scripts/fuzz.sh).
# Usage: scripts/test.sh
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
"$here/scripts/setup.sh" --deps-only
jobs=$(nproc)
cmake -S "$here" -B "$here/build" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$here/build" -j"$jobs"
(cd "$here/build" && ctest --output-on-failure -j"$jobs")
if [ "${DERMIS_NO_SANITIZE:-0}" != 1 ]; then
  cmake -S "$here" -B "$here/build-asan" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DDERMIS_SANITIZE=ON -DDERMIS_BUILD_BENCH=OFF >/dev/null
  cmake --build "$here/build-asan" -j"$jobs"
  # The sanitized run skips the real-scan round trips ([slow]) and the full hierarchies with their
  # 3D skins ([skins]) and the report built on one, and the machine-fault tests on generated
  # multi-million-triangle scans (process behaviour: kills, vanished folders, truncated inputs);
  # everything else runs under ASan+UBSan.
  (cd "$here/build-asan" && ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
     ctest --output-on-failure -j"$jobs" -E "round trips on real scans|hierarchy with 3D skins|report: a hierarchy folder|faults: SIGKILL|faults: an output folder|faults: an input truncated")
fi
if [ "${DERMIS_NO_FUZZ:-0}" != 1 ]; then
  DERMIS_FUZZ_SEED=${DERMIS_FUZZ_SEED:-1} "$here/scripts/fuzz.sh" all "${DERMIS_FUZZ_SECONDS:-30}"
fi
