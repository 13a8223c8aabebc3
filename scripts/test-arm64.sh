#!/usr/bin/env bash
# Cross-builds Binocle for arm64 and runs the ctest suite under qemu-user (fresh Debian 12, root).
#
#   scripts/test-arm64.sh [ctest arguments...]     e.g. -R 'Stats|Triangulation' or -j 2
#
# 1. host packages: scripts/setup.sh --arm64 (cross g++, debootstrap, qemu-user-static, binfmt-support)
# 2. binfmt_misc: qemu-aarch64 registered, so arm64 programs run like host ones (debootstrap's
#    second stage, apt in the sysroot, tools started by the tests)
# 3. an arm64 Debian 12 sysroot in a folder ($BINOCLE_ARM64_SYSROOT, default /var/tmp/binocle-arm64),
#    debootstrap + apt inside it for the libraries of scripts/packages.sh. Nothing :arm64 is
#    installed on the host.
# 4. cross build into build-arm64/ ($BINOCLE_ARM64_BUILD) with cmake/toolchain-arm64.cmake
# 5. ctest with CMAKE_CROSSCOMPILING_EMULATOR = qemu-aarch64-static -L SYSROOT
# Each step prints its wall time on stderr. Steps already done (sysroot, build) are reused.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
sysroot=${BINOCLE_ARM64_SYSROOT:-/var/tmp/binocle-arm64}
build=${BINOCLE_ARM64_BUILD:-$root/build-arm64}
mirror=${BINOCLE_ARM64_MIRROR:-http://deb.debian.org/debian}
# shellcheck source=packages.sh
source scripts/packages.sh

say() { printf 'test-arm64: %s\n' "$*" >&2; }
die() { say "error: $*"; exit 1; }
step_start=0
step() { step_start=$(date +%s); say "$*"; }
step_done() { say "  done in $(( $(date +%s) - step_start )) s"; }

[ "$(id -u)" -eq 0 ] || die "run as root (debootstrap, binfmt_misc and chroot need it)"

step "1/5 host packages"
./scripts/setup.sh --arm64
step_done

step "2/5 binfmt_misc: qemu-aarch64"
if [ ! -e /proc/sys/fs/binfmt_misc/register ]; then
  mount -t binfmt_misc binfmt_misc /proc/sys/fs/binfmt_misc ||
    die "cannot mount binfmt_misc (a container needs --privileged or a host with binfmt_misc)"
fi
[ -e /proc/sys/fs/binfmt_misc/qemu-aarch64 ] || update-binfmts --enable qemu-aarch64 ||
  die "cannot register qemu-aarch64 with binfmt_misc"
grep -q '^enabled' /proc/sys/fs/binfmt_misc/qemu-aarch64 || die "binfmt qemu-aarch64 is disabled"
step_done

step "3/5 arm64 sysroot in $sysroot"
packages=("${binocle_lib_packages[@]}" "${binocle_arm64_extra_packages[@]}")
if [ ! -e "$sysroot/.binocle-base" ]; then
  rm -rf "$sysroot"
  debootstrap --arch=arm64 --variant=minbase bookworm "$sysroot" "$mirror" >&2
  touch "$sysroot/.binocle-base"
fi
if [ "$(cat "$sysroot/.binocle-packages" 2>/dev/null)" != "${packages[*]}" ]; then
  cp /etc/resolv.conf "$sysroot/etc/resolv.conf"
  mountpoint -q "$sysroot/proc" || mount -t proc proc "$sysroot/proc"
  trap 'umount "$sysroot/proc" 2>/dev/null || true' EXIT
  chroot "$sysroot" /usr/bin/env DEBIAN_FRONTEND=noninteractive sh -c \
    "apt-get update -qq && apt-get install -y -qq --no-install-recommends ${packages[*]}" >&2
  chroot "$sysroot" apt-get clean
  umount "$sysroot/proc"
  trap - EXIT
  # Absolute symlinks (the alternatives of libblas/liblapack, some -dev links) would point into
  # the host when the cross linker or qemu follows them: make them relative to the sysroot.
  find "$sysroot/usr/lib" "$sysroot/usr/include" -type l -lname '/*' -print0 |
    while IFS= read -r -d '' link; do
      target=$link
      for _ in 1 2 3 4 5 6 7 8; do  # resolve the chain inside the sysroot
        [ -L "$target" ] || break
        next=$(readlink "$target")
        if [[ $next == /* ]]; then target=$sysroot$next; else target=$(dirname "$target")/$next; fi
      done
      [ -e "$target" ] && [ ! -L "$target" ] || continue
      ln -sfn "$(realpath --relative-to="$(dirname "$link")" "$target")" "$link"
    done
  echo "${packages[*]}" >"$sysroot/.binocle-packages"
fi
# Debian's CeresTargets.cmake names BLAS/LAPACK by absolute path (/usr/lib/<arch>/liblapack.so),
# which a cross build takes as the host's file: name them as libraries (-llapack), found in the sysroot.
{ grep -rlE '/usr/lib/aarch64-linux-gnu/lib[A-Za-z0-9_]+\.so' "$sysroot/usr/lib/aarch64-linux-gnu/cmake" || true; } |
  xargs -r sed -i -E 's#/usr/lib/aarch64-linux-gnu/lib([A-Za-z0-9_]+)\.so([";])#\1\2#g'
step_done

step "4/5 cross build in $build"
export CCACHE_BASEDIR=$root CCACHE_NOHASHDIR=1
cmake -S . -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_TOOLCHAIN_FILE="$root/cmake/toolchain-arm64.cmake" -DBINOCLE_ARM64_SYSROOT="$sysroot" \
  -DBINOCLE_BENCH=OFF -DBINOCLE_TEST_TIMEOUT="${BINOCLE_ARM64_TIMEOUT:-6000}" >/dev/null
cmake --build "$build" -j "$(nproc)"
readelf -h "$build/bin/binocle-disparity" | grep -q AArch64 || die "$build/bin/binocle-disparity is not an arm64 program"
step_done

step "5/5 ctest under qemu-aarch64"
# Programs the tests start themselves (the tools) run through binfmt; this tells that qemu where
# the arm64 libraries are.
export QEMU_LD_PREFIX=$sysroot
# qemu -L looks a path up in the sysroot first: its /dev (debootstrap's few nodes, /dev/ptmx a
# dangling link to pts/ptmx) would hide the host's, and the pseudo-terminal tests need /dev/ptmx.
if ! mountpoint -q "$sysroot/dev"; then
  mount --rbind /dev "$sysroot/dev"
  mount --make-rslave "$sysroot/dev"
  trap 'umount -R "$sysroot/dev" 2>/dev/null || true' EXIT
fi
qemu-aarch64-static -L "$sysroot" "$build/bin/binocle-disparity" --version >&2
rc=0
(cd "$build" && ctest --output-on-failure "$@") || rc=$?
step_done
exit $rc
