#!/bin/sh
# Builds the libFuzzer harnesses with clang in build-fuzz/ and runs each for SECONDS (default 60),
# corpus in build-fuzz/corpus/<harness>/ (seeded from a few records and tests/fuzz/seeds/).
# Usage: scripts/fuzz.sh [SECONDS]
set -eu
cd "$(dirname "$0")/.."
seconds=${1:-60}
cmake -S . -B build-fuzz -G Ninja -DCMAKE_CXX_COMPILER=clang++-14 -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DBINOCLE_FUZZ=ON -DBINOCLE_TESTS=OFF -DBINOCLE_BENCH=OFF > /dev/null
for h in fuzz_json_lines fuzz_mcap fuzz_cdr; do
  nice cmake --build build-fuzz --target "$h"
  corpus=build-fuzz/corpus/$h
  mkdir -p "$corpus"
  case $h in
    fuzz_json_lines)
      printf '{"frame":"000000","left":"l.png","right":"r.png","t":0.5}\n' > "$corpus/record"
      printf '{"points3d":[[1,2,3,0],[4,5,6,1]],"mode":"mono"}\n{"t":1e400}\n' > "$corpus/points" ;;
    *) cp tests/fuzz/seeds/"${h#fuzz_}"/* "$corpus/" ;;  # small files from tests/support/bag_writer
  esac
  nice "build-fuzz/bin/$h" "$corpus" -max_total_time="$seconds" -max_len=65536 -timeout=10 -rss_limit_mb=2048 \
    -print_final_stats=1
done
