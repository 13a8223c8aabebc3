#!/usr/bin/env bash
# ctest install.consumer: installs the build tree into a temporary prefix and checks what a user
# of it gets: the tools run, the man page renders, every installed header compiles on its own,
# and the consumer program builds and runs with find_package(Binocle) and with pkg-config.
#   test_install.sh BUILD_DIR CXX MANPAGES(ON|OFF) [TOOLCHAIN_FILE SYSROOT EMULATOR...]
# With a toolchain (cross build) the programs run under EMULATOR and the pkg-config build is left
# out (pkg-config's sysroot rewriting would also apply to the temporary prefix).
set -euo pipefail
build=$1 cxx=$2 manpages=$3
toolchain=${4:-} sysroot=${5:-}
emulator=("${@:6}")
here=$(cd "$(dirname "$0")" && pwd)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fail() { echo "test_install: FAIL: $*" >&2; exit 1; }
prefix=$tmp/prefix

cmake --install "$build" --prefix "$prefix" >/dev/null
libdir=""
for d in "$prefix"/lib "$prefix"/lib/*-linux-gnu "$prefix"/lib64; do
  [ -e "$d/libbinocle.a" ] && { libdir=${d#"$prefix"/}; break; }
done
[ -n "$libdir" ] || fail "no libbinocle.a under $prefix/lib*"
for f in bin/binocle-disparity bin/binocle-avoid include/binocle/run_context.hpp include/binocle/depth_model.hpp \
         "$libdir/cmake/Binocle/BinocleConfig.cmake" "$libdir/cmake/Binocle/BinocleConfigVersion.cmake" \
         "$libdir/pkgconfig/binocle.pc"; do
  [ -e "$prefix/$f" ] || fail "$f not installed"
done
[ ! -e "$prefix/include/binocle/disparity_census_kernels.hpp" ] || fail "an internal header was installed"

version=$("${emulator[@]}" "$prefix/bin/binocle-disparity" --version)
[[ $version =~ ^binocle-disparity\ [0-9]+\.[0-9]+\.[0-9]+$ ]] || fail "--version printed '$version'"
echo "installed tool: $version"

if [ "$manpages" = ON ]; then
  page=$prefix/share/man/man1/binocle-disparity.1
  [ -e "$page" ] || fail "man page $page not installed"
  text=$(MANWIDTH=100 MANPAGER=cat man -l "$page" 2>&1) || fail "man -l $page: $text"
  grep -q '^NAME' <<<"$text" && grep -q 'binocle-disparity - dense disparity' <<<"$text" \
    || fail "man page NAME section: $(head -5 <<<"$text")"
  grep -q -- '--max-disp' <<<"$text" || fail "man page lists no --max-disp option"
  grep -q '^EXAMPLES' <<<"$text" || fail "man page has no EXAMPLES section"
  MANPAGER=cat man -l "$prefix/share/man/man1/binocle-avoid.1" 2>/dev/null | grep -q 'binocle-avoid live' \
    || fail "binocle-avoid.1 has no 'binocle-avoid live' subcommand section"
  echo "man pages: $(ls "$prefix/share/man/man1" | wc -l) pages, binocle-disparity.1 renders"
fi

# 1. CMake: find_package(Binocle) -> Binocle::binocle
cmake_args=(-DCMAKE_PREFIX_PATH="$prefix" -DCMAKE_BUILD_TYPE=Release)
# (cross: Binocle_DIR, since the prefix lies outside the sysroot that find_package searches)
[ -n "$toolchain" ] && cmake_args+=(-DCMAKE_TOOLCHAIN_FILE="$toolchain" -DBINOCLE_ARM64_SYSROOT="$sysroot"
                                    -DBinocle_DIR="$prefix/$libdir/cmake/Binocle")
cmake -S "$here/consumer" -B "$tmp/consumer-cmake" -DCMAKE_CXX_COMPILER="$cxx" "${cmake_args[@]}" \
  >"$tmp/configure.log" 2>&1 || { cat "$tmp/configure.log" >&2; fail "consumer: cmake configure"; }
cmake --build "$tmp/consumer-cmake" >"$tmp/build.log" 2>&1 || { cat "$tmp/build.log" >&2; fail "consumer: cmake build"; }
out=$("${emulator[@]}" "$tmp/consumer-cmake/consumer") || fail "consumer (CMake) exited with $?: $out"
echo "consumer (find_package): $out"

[ -n "$toolchain" ] && { echo "pkg-config build: not in a cross build"; exit 0; }
# 2. pkg-config: binocle.pc
export PKG_CONFIG_PATH=$prefix/$libdir/pkgconfig
flags=$(pkg-config --cflags --libs binocle) || fail "pkg-config --cflags --libs binocle"
# shellcheck disable=SC2086
"$cxx" -std=c++20 -O1 "$here/consumer/main.cpp" -o "$tmp/consumer-pc" $flags >"$tmp/pc.log" 2>&1 \
  || { cat "$tmp/pc.log" >&2; fail "consumer: pkg-config build"; }
out=$("$tmp/consumer-pc") || fail "consumer (pkg-config) exited with $?: $out"
echo "consumer (pkg-config): $out"

# 3. every installed header compiles on its own
export CXX_FLAGS="-std=c++20 -fsyntax-only $(pkg-config --cflags binocle)" CXX_BIN=$cxx TMP_DIR=$tmp
check_header() {
  printf '#include <binocle/%s>\n' "$1" >"$TMP_DIR/$1.cpp"
  # shellcheck disable=SC2086
  "$CXX_BIN" $CXX_FLAGS "$TMP_DIR/$1.cpp" >"$TMP_DIR/$1.log" 2>&1 ||
    { cat "$TMP_DIR/$1.log" >&2; echo "test_install: FAIL: installed header binocle/$1 does not compile on its own" >&2; exit 1; }
}
export -f check_header
(cd "$prefix/include/binocle" && ls ./*.hpp | sed 's|^\./||') | xargs -P "$(nproc)" -I{} bash -c 'check_header {}' \
  || fail "an installed header does not compile on its own"
echo "headers: $(ls "$prefix"/include/binocle/*.hpp | wc -l) compile on their own"
