#!/usr/bin/env bash
# Builds the .deb packages of a build tree with CPack and checks them (Debian 12):
#   scripts/test-packages.sh [BUILD_DIR]            contents, control fields, and that apt can
#                                                   resolve their Depends here (apt-get install -s)
#   scripts/test-packages.sh --install [BUILD_DIR]  also dpkg -i both, run the demo pipeline from
#                                                   /usr/bin, man binocle-disparity, build the
#                                                   consumer against /usr, then dpkg -r (root)
# The packages are written to BUILD_DIR (binocle_<version>-1_<arch>.deb, binocle-dev_...).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
install=0
[ "${1:-}" = --install ] && { install=1; shift; }
build=$(realpath "${1:-build}")
say() { printf 'test-packages: %s\n' "$*" >&2; }
fail() { say "FAIL: $*"; exit 1; }

[ -e "$build/CPackConfig.cmake" ] || fail "$build is not a configured build tree"
cmake --build "$build" >/dev/null
(cd "$build" && rm -f ./binocle*.deb && cpack -G DEB >/dev/null)
tools_deb=$(ls "$build"/binocle_*.deb)
dev_deb=$(ls "$build"/binocle-dev_*.deb)
say "built $(basename "$tools_deb") $(basename "$dev_deb")"

# Contents: what each package must and must not hold.
tools_files=$(dpkg-deb -c "$tools_deb" | awk '{print $6}')
dev_files=$(dpkg-deb -c "$dev_deb" | awk '{print $6}')
for t in "$build"/bin/binocle-*; do
  name=$(basename "$t")
  grep -qx "./usr/bin/$name" <<<"$tools_files" || fail "binocle lacks /usr/bin/$name"
  grep -qx "./usr/share/man/man1/$name.1" <<<"$tools_files" || fail "binocle lacks the man page of $name"
done
for f in include/binocle/cli.hpp lib/libbinocle.a lib/cmake/Binocle/BinocleConfig.cmake \
         lib/cmake/Binocle/BinocleTargets.cmake lib/pkgconfig/binocle.pc; do
  grep -qx "./usr/$f" <<<"$dev_files" || fail "binocle-dev lacks /usr/$f"
done
! grep -q '^./usr/bin/.' <<<"$dev_files" || fail "binocle-dev holds programs"
! grep -q '^./usr/include/.' <<<"$tools_files" || fail "binocle holds headers"
say "contents: $(grep -c '^./usr/bin/.' <<<"$tools_files") tools and $(grep -c 'man1/.' <<<"$tools_files") man pages; $(grep -c 'include/binocle/.' <<<"$dev_files") headers, library, CMake config, binocle.pc"

# Control fields.
for deb in "$tools_deb" "$dev_deb"; do
  for field in Package Version Architecture Maintainer Depends Description; do
    [ -n "$(dpkg-deb -f "$deb" "$field")" ] || fail "$(basename "$deb") has no $field"
  done
done
grep -q 'libopencv-core' <<<"$(dpkg-deb -f "$tools_deb" Depends)" || fail "binocle's Depends lack OpenCV (dpkg-shlibdeps)"
say "binocle Depends: $(dpkg-deb -f "$tools_deb" Depends)"
say "binocle-dev Depends: $(dpkg-deb -f "$dev_deb" Depends)"

# Every dependency resolves from this machine's apt sources, nothing would be removed.
sim=$(apt-get install -s --no-install-recommends "$tools_deb" "$dev_deb" 2>&1) || { echo "$sim" >&2; fail "apt cannot install the packages"; }
! grep -q '^Remv' <<<"$sim" || { grep '^Remv' <<<"$sim" >&2; fail "installing the packages would remove packages"; }
say "apt-get install -s: resolves; would install $(grep -c '^Inst' <<<"$sim") packages: $(grep '^Inst' <<<"$sim" | awk '{print $2}' | tr '\n' ' ')"

[ $install = 1 ] || exit 0
[ "$(id -u)" -eq 0 ] || fail "--install needs root"
dpkg -s binocle >/dev/null 2>&1 && fail "binocle is already installed here; remove it first (dpkg -r binocle binocle-dev)"
trap 'dpkg -r binocle-dev binocle >/dev/null 2>&1 || true' EXIT
dpkg -i "$tools_deb" "$dev_deb" >/dev/null || fail "dpkg -i"
say "dpkg -i: installed $(dpkg-query -W -f='${Package} ${Version}, ' binocle binocle-dev)"
[ "$(command -v binocle-disparity)" = /usr/bin/binocle-disparity ] || fail "binocle-disparity is not /usr/bin's"
out=$(mktemp -d)
BINOCLE_DEMO_BIN=/usr/bin BINOCLE_DEMO_OUT="$out/demo" ./scripts/demo.sh >"$out/demo.txt" 2>"$out/demo.log" ||
  { tail -20 "$out/demo.log" >&2; fail "the demo pipeline with /usr/bin's tools"; }
say "demo from /usr/bin:"; sed 's/^/  /' "$out/demo.txt" >&2
MANPAGER=cat MANWIDTH=100 man binocle-disparity >"$out/man.txt" 2>&1 || fail "man binocle-disparity: $(head -3 "$out/man.txt")"
grep -q 'binocle-disparity - dense disparity' "$out/man.txt" || fail "man binocle-disparity: unexpected page"
say "man binocle-disparity: $(wc -l <"$out/man.txt") lines, $(grep -c '^[A-Z]' "$out/man.txt") sections"
# The consumer against /usr: find_package and pkg-config without any prefix.
cmake -S tests/install/consumer -B "$out/consumer" >/dev/null && cmake --build "$out/consumer" >/dev/null ||
  fail "consumer build against /usr"
say "consumer against /usr (find_package): $("$out/consumer/consumer")"
# shellcheck disable=SC2046
c++ -std=c++20 tests/install/consumer/main.cpp -o "$out/consumer-pc" $(pkg-config --cflags --libs binocle) 2>/dev/null ||
  fail "consumer build against /usr with pkg-config"
say "consumer against /usr (pkg-config): $("$out/consumer-pc")"
dpkg -r binocle-dev binocle >/dev/null || fail "dpkg -r"
trap - EXIT
dpkg -s binocle >/dev/null 2>&1 && fail "binocle still installed"
[ ! -e /usr/bin/binocle-disparity ] && [ ! -e /usr/include/binocle ] || fail "files left after dpkg -r"
rm -rf "$out"
say "dpkg -r: removed, no files left"
