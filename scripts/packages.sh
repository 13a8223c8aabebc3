# The Debian packages Binocle needs (sourced by setup.sh and test-arm64.sh).
# Build tools and data, for the host only:
binocle_host_packages=(
  build-essential cmake ninja-build ccache pkg-config help2man man-db opencv-doc
  clang-14 libclang-rt-14-dev python3                           # scripts/fuzz.sh (libFuzzer), soak.py
  parallel                                                      # scripts/batch.sh
  python3-rosbag python3-sensor-msgs                            # test_import: ROS 1 bags written by rosbag
)
# Libraries (-dev): the host's, and the arm64 sysroot's of test-arm64.sh.
binocle_lib_packages=(
  libopencv-dev libopencv-contrib-dev
  libeigen3-dev libceres-dev libcli11-dev nlohmann-json3-dev libspdlog-dev
  zlib1g-dev libturbojpeg0-dev libhwy-dev                       # PNG chunk CRCs, JPEG checks, SIMD
  libsqlite3-dev libzstd-dev liblz4-dev                         # binocle-import: ROS 2 bags (sqlite3, MCAP)
  librosbag-dev libsensor-msgs-dev                              # binocle-import: ROS 1 bags
  libgtest-dev libgmock-dev libbenchmark-dev
)
binocle_arm64_extra_packages=()
# The host's tools for test-arm64.sh: sysroot, cross compiler, emulator.
binocle_arm64_host_packages=(
  debootstrap qemu-user-static binfmt-support g++-aarch64-linux-gnu
)
