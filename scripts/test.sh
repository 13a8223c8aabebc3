#!/usr/bin/env bash
# Setup, build and run every test: the normal build, then the AddressSanitizer + UBSan build (the
# bad-input matrix, tests/test_bad_input.cpp, runs in both), then a fuzz smoke run of every parser
# harness (BINOCLE_FUZZ_RUNS inputs each from seed 1, default 1000, the same inputs on every machine;
# BINOCLE_SKIP_FUZZ=1 skips it).
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup.sh
jobs=$(nproc)
./scripts/build.sh build
(cd build && ctest --output-on-failure -j "$jobs")
./scripts/test-packages.sh build  # the .deb packages: contents, Depends, apt resolution
if [ "${BINOCLE_SKIP_SANITIZE:-0}" != 1 ]; then
  ./scripts/build.sh build-asan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DBINOCLE_SANITIZE=ON -DBINOCLE_BENCH=OFF
  export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
  (cd build-asan && BINOCLE_SANITIZED=1 ctest --output-on-failure -j "$jobs")
fi
if [ "${BINOCLE_SKIP_FUZZ:-0}" != 1 ]; then
  FUZZ_RUNS="${BINOCLE_FUZZ_RUNS:-1000}" ./scripts/fuzz.sh
fi
