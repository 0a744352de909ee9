#!/usr/bin/env bash
# Builds the libFuzzer targets (clang, ASan + UBSan) into build-fuzz/ and runs them.
# Usage: scripts/fuzz.sh [TARGET|all] [SECONDS]      e.g. scripts/fuzz.sh skin 600
#   DERMIS_FUZZ_SEED=N fixes libFuzzer's seed (scripts/test.sh sets 1, so that CI's short runs
#   explore the same mutations each time; a local run without it draws a fresh seed).
#   TARGET: ply obj stl drc skin detail landmarks manifest ledger (default all); SECONDS per target (default 30).
# Each target starts from a corpus seeded with tests/data (and the regression inputs of
# tests/data/fuzz/TARGET) and kept in build-fuzz/corpus/TARGET between runs. A crash, a sanitizer
# report, an allocation past 512 MB, a run past 10 s on one input or an exception other than the
# project's input error stops the target with its input saved under build-fuzz/crashes/TARGET/;
# the script then exits 1. Copy such an input to tests/data/fuzz/TARGET/ (with the fix): the
# normal test suite replays that folder.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
which=${1:-all}
seconds=${2:-30}
out="$here/build-fuzz"
targets=(ply obj stl drc skin detail landmarks manifest ledger)
[ "$which" = all ] || targets=("$which")
cxx=$(command -v clang++ || command -v clang++-14 || true)
[ -n "$cxx" ] || { echo "fuzz.sh: clang++ not found (scripts/setup.sh installs clang)" >&2; exit 2; }
CXX="$cxx" cmake -S "$here" -B "$out" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DDERMIS_FUZZ=ON -DDERMIS_BUILD_TESTS=OFF \
  -DDERMIS_BUILD_BENCH=OFF >/dev/null
cmake --build "$out" -j"$(nproc)" --target $(printf 'fuzz_%s ' "${targets[@]}") >/dev/null

# Seeds: the test inputs whose format the target reads.
seeds() {
  local d="$here/tests/data"
  case "$1" in
    ply) ls "$d"/golden/*.ply "$d"/bad/*.ply "$d"/zoo/*.ply ;;
    obj) ls "$d"/bad/*.obj ;;
    stl) ls "$d"/bad/*.stl ;;
    drc) ls "$d"/bad/*.drc ;;
    skin) ls "$d"/golden/*.skin "$d"/bad/*.skin ;;
    detail) ls "$d"/fuzz/detail/seed* 2>/dev/null || true ;;
    landmarks) ls "$d"/landmarks/*.csv "$d"/bad_landmarks/* ;;
  esac
  ls "$d/fuzz/$1/"* 2>/dev/null || true
}
dict() { [ -f "$here/tests/fuzz/$1.dict" ] && echo "-dict=$here/tests/fuzz/$1.dict" || true; }

status=0
for t in "${targets[@]}"; do
  corpus="$out/corpus/$t" crashes="$out/crashes/$t"
  mkdir -p "$corpus" "$crashes"
  while read -r f; do [ -f "$f" ] && cp -n "$f" "$corpus/" 2>/dev/null || true; done < <(seeds "$t")
  d=$(dict "$t")
  echo "fuzz_$t: ${seconds} s from $(ls "$corpus" | wc -l) inputs"
  seed=""; [ -n "${DERMIS_FUZZ_SEED:-}" ] && seed="-seed=$DERMIS_FUZZ_SEED"
  if ! "$out/tests/fuzz/fuzz_$t" "$corpus" $d $seed -max_total_time="$seconds" -malloc_limit_mb=512 -rss_limit_mb=2048 \
        -timeout=10 -max_len=65536 -artifact_prefix="$crashes/" -print_final_stats=1 > "$out/fuzz_$t.log" 2>&1; then
    echo "fuzz_$t FAILED: $(ls -t "$crashes" | head -1) (log: $out/fuzz_$t.log)" >&2
    grep -E "ERROR|SUMMARY|==[0-9]+==" "$out/fuzz_$t.log" | head -5 >&2 || true
    status=1
  else
    grep -E "stat::number_of_executed_units|cov:" "$out/fuzz_$t.log" | tail -2 | tr '\n' ' '; echo
  fi
done
exit $status
