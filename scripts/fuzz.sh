#!/bin/sh
# Builds the libFuzzer harnesses (tests/fuzz, clang-14, ASan + UBSan) in build-fuzz/ and runs each
# for SECONDS (default 60). Working corpora live in build-fuzz/corpus/<harness>/, seeded from
# tests/fuzz/corpus/<harness>/; a crash, timeout or sanitizer report stops the script (exit 1)
# with the input saved as build-fuzz/artifacts/<harness>-*.
# FUZZ_RUNS=N instead runs exactly N inputs per harness from seed 1: the same inputs on every
# machine, so a run that passed here passes in CI (scripts/test.sh uses it).
# Usage: scripts/fuzz.sh [SECONDS] [HARNESS...]
set -eu
cd "$(dirname "$0")/.."
export CCACHE_BASEDIR="$PWD" CCACHE_NOHASHDIR=1
seconds=${1:-60}
[ $# -gt 0 ] && shift
harnesses=${*:-"fuzz_json_lines fuzz_rig fuzz_scene fuzz_pfm fuzz_png16 fuzz_ply fuzz_depth_model fuzz_depth_samples fuzz_mcap fuzz_cdr fuzz_camera_info fuzz_records_frames fuzz_records_measure fuzz_records_avoid fuzz_records_track"}
# -O1 with line tables only: a third quicker to build than -O2 -g, and still symbolized reports.
cmake -S . -B build-fuzz -G Ninja -DCMAKE_CXX_COMPILER=clang++-14 -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -gline-tables-only" -DBINOCLE_FUZZ=ON -DBINOCLE_TESTS=OFF \
  -DBINOCLE_BENCH=OFF -DBINOCLE_ROS1=OFF > /dev/null
# shellcheck disable=SC2086
nice cmake --build build-fuzz --target $harnesses
mkdir -p build-fuzz/artifacts
for h in $harnesses; do
  if [ -n "${FUZZ_RUNS:-}" ]; then  # a fresh corpus: the same start everywhere
    corpus=build-fuzz/smoke/$h bound="-runs=$FUZZ_RUNS -seed=1" what="$FUZZ_RUNS runs from seed 1"
    rm -rf "$corpus"
  else
    corpus=build-fuzz/corpus/$h bound="-max_total_time=$seconds" what="$seconds s"
  fi
  mkdir -p "$corpus"
  cp tests/fuzz/corpus/"$h"/* "$corpus"/
  echo "fuzz: $h, $what" >&2
  # shellcheck disable=SC2086
  nice "build-fuzz/bin/$h" "$corpus" $bound -max_len=65536 -timeout=10 -rss_limit_mb=2048 \
    -artifact_prefix="build-fuzz/artifacts/$h-" -print_final_stats=1 2> "build-fuzz/$h.log" || {
    tail -40 "build-fuzz/$h.log" >&2
    echo "fuzz: $h FAILED (log build-fuzz/$h.log)" >&2
    exit 1
  }
  runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "build-fuzz/$h.log")
  echo "fuzz: $h ok, $runs runs, 0 crashes / timeouts / sanitizer reports" >&2
done
