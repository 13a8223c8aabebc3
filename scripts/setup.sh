#!/usr/bin/env bash
# Installs every Debian package Binocle needs (scripts/packages.sh); --arm64 adds the host tools
# of scripts/test-arm64.sh. Idempotent: quick when all is present.
set -euo pipefail
# shellcheck source=packages.sh
source "$(dirname "$0")/packages.sh"
packages=("${binocle_host_packages[@]}" "${binocle_lib_packages[@]}")
[ "${1:-}" = --arm64 ] && packages+=("${binocle_arm64_host_packages[@]}")
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "setup: all ${#packages[@]} packages present" >&2
  exit 0
fi
echo "setup: installing ${missing[*]}" >&2
SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO="sudo"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
echo "setup: done" >&2
