#!/usr/bin/env bash
# Builds the .deb packages of a build tree with CPack and checks them (Debian 12):
#   scripts/test-packages.sh [BUILD_DIR]            contents, control fields, and that apt can
#                                                   resolve their Depends here (apt-get install -s)
#   scripts/test-packages.sh --install [BUILD_DIR]  also dpkg -i both, run the demo pipeline from
#                                                   /usr/bin, man binocle-disparity, build the
#                                                   consumer against /usr, then dpkg -r (root)
#   scripts/test-packages.sh --chroot DIR [BUILD_DIR]  the same in a fresh Debian 12 minbase root
#                                                   made by debootstrap in DIR (reused when there;
#                                                   removed with rm -rf DIR), dependencies from
#                                                   Debian's archive: what a robot's install does
# The packages are written to BUILD_DIR (binocle_<version>-1_<arch>.deb, binocle-dev_...).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
install=0 chroot_dir=""
[ "${1:-}" = --install ] && { install=1; shift; }
[ "${1:-}" = --chroot ] && { chroot_dir=$(realpath -m "$2"); shift 2; }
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
for f in include/binocle/run_context.hpp lib/libbinocle.a lib/cmake/Binocle/BinocleConfig.cmake \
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

if [ -n "$chroot_dir" ]; then
  [ "$(id -u)" -eq 0 ] || fail "--chroot needs root"
  if [ ! -e "$chroot_dir/.binocle-base" ]; then
    rm -rf "$chroot_dir"
    debootstrap --variant=minbase bookworm "$chroot_dir" "${BINOCLE_MIRROR:-http://deb.debian.org/debian}" >/dev/null
    touch "$chroot_dir/.binocle-base"
  fi
  cp /etc/resolv.conf "$chroot_dir/etc/resolv.conf"
  mkdir -p "$chroot_dir/src" "$chroot_dir/debs"
  rm -f "$chroot_dir"/debs/*.deb
  cp "$tools_deb" "$dev_deb" "$chroot_dir/debs/"
  mount -t proc proc "$chroot_dir/proc"
  mount --bind "$root" "$chroot_dir/src"
  mount -o remount,bind,ro "$chroot_dir/src" || true
  trap 'umount "$chroot_dir/src" "$chroot_dir/proc" 2>/dev/null || true' EXIT
  # The packages, their Depends from the archive, and what the checks themselves use (python3 for
  # the demo's summary, man-db, a compiler and cmake for the consumer).
  chroot "$chroot_dir" /usr/bin/env DEBIAN_FRONTEND=noninteractive sh -c '
    apt-get update -qq && apt-get install -y -qq --no-install-recommends python3 man-db g++ cmake make pkg-config >/dev/null &&
    apt-get install -y -qq --no-install-recommends /debs/binocle_*.deb /debs/binocle-dev_*.deb >/dev/null' ||
    fail "apt-get install of the packages in the fresh root"
  say "fresh root $chroot_dir: installed $(chroot "$chroot_dir" dpkg-query -W -f='${Package} ${Version}, ' binocle binocle-dev)"
  chroot "$chroot_dir" /usr/bin/env -i PATH=/usr/bin:/bin HOME=/root sh -ec '
    export BINOCLE_DEMO_BIN=/usr/bin BINOCLE_DEMO_OUT=/tmp/demo
    /src/scripts/demo.sh 2>/tmp/demo.log || { tail -20 /tmp/demo.log; exit 1; }
    MANPAGER=cat MANWIDTH=100 man binocle-disparity | grep -q "binocle-disparity - dense disparity"
    echo "man binocle-disparity: renders"
    rm -rf /tmp/consumer && cp -r /src/tests/install/consumer /tmp/consumer
    cmake -S /tmp/consumer -B /tmp/consumer/build >/dev/null && cmake --build /tmp/consumer/build >/dev/null
    echo "consumer (find_package): $(/tmp/consumer/build/consumer)"
    c++ -std=c++20 /tmp/consumer/main.cpp -o /tmp/consumer/pc $(pkg-config --cflags --libs binocle) 2>/dev/null
    echo "consumer (pkg-config): $(/tmp/consumer/pc)"' | sed 's/^/  /' >&2 ||
    fail "the checks in the fresh root"
  say "fresh root: demo from /usr/bin, man page and consumer passed"
  exit 0
fi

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
