#!/usr/bin/env bash
# Installs every Debian package Binocle needs. Idempotent: quick when all is present.
set -euo pipefail
packages=(
  build-essential cmake ninja-build ccache pkg-config
  libopencv-dev libopencv-contrib-dev opencv-doc
  libeigen3-dev libceres-dev libcli11-dev nlohmann-json3-dev libspdlog-dev zlib1g-dev libturbojpeg0-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  clang-14 libclang-rt-14-dev python3 parallel                 # parallel: scripts/batch.sh
  libsqlite3-dev libzstd-dev liblz4-dev                         # binocle-import: ROS 2 bags (sqlite3, MCAP)
  librosbag-dev libsensor-msgs-dev                              # binocle-import: ROS 1 bags
  python3-rosbag python3-sensor-msgs                            # test_import: ROS 1 bags written by rosbag
)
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
