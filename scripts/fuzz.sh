#!/bin/sh
# Builds the libFuzzer harnesses with clang in build-fuzz/ and runs each for SECONDS (default 60),
# corpus in build-fuzz/corpus/<harness>/ (seeded from data/ and a few records).
# Usage: scripts/fuzz.sh [SECONDS]
set -eu
cd "$(dirname "$0")/.."
seconds=${1:-60}
cmake -S . -B build-fuzz -G Ninja -DCMAKE_CXX_COMPILER=clang++-14 -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DBINOCLE_FUZZ=ON -DBINOCLE_TESTS=OFF -DBINOCLE_BENCH=OFF > /dev/null
for h in fuzz_json_lines fuzz_camera_info; do
  nice cmake --build build-fuzz --target "$h"
  corpus=build-fuzz/corpus/$h
  mkdir -p "$corpus"
  case $h in
    fuzz_json_lines)
      printf '{"frame":"000000","left":"l.png","right":"r.png","t":0.5}\n' > "$corpus/record"
      printf '{"points3d":[[1,2,3,0],[4,5,6,1]],"mode":"mono"}\n{"t":1e400}\n' > "$corpus/points" ;;
    fuzz_camera_info)
      # A rectified pair as --export-ros writes it (left NUL right).
      info() {
        printf 'image_width: 640\nimage_height: 480\ncamera_name: %s\ncamera_matrix:\n  rows: 3\n  cols: 3\n' "$1"
        printf '  data: [700, 0, 320, 0, 700, 240, 0, 0, 1]\ndistortion_model: plumb_bob\n'
        printf 'distortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0.1, -0.2, 0, 0, 0]\n'
        printf 'rectification_matrix:\n  rows: 3\n  cols: 3\n  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n'
        printf 'projection_matrix:\n  rows: 3\n  cols: 4\n  data: [700, 0, 320, %s, 0, 700, 240, 0, 0, 0, 1, 0]\n' "$2"
      }
      { info left 0; printf '\0'; info right -84; } > "$corpus/pair" ;;
  esac
  nice "build-fuzz/bin/$h" "$corpus" -max_total_time="$seconds" -max_len=65536 -timeout=10 -rss_limit_mb=2048 \
    -print_final_stats=1
done
