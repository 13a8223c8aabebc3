# The Debian packages Binocle needs (sourced by setup.sh and test-arm64.sh).
# Build tools and data, for the host only:
binocle_host_packages=(
  build-essential cmake ninja-build ccache pkg-config help2man man-db opencv-doc
)
# Libraries (-dev): the host's, and the arm64 sysroot's of test-arm64.sh.
binocle_lib_packages=(
  libopencv-dev libopencv-contrib-dev
  libeigen3-dev libceres-dev libcli11-dev nlohmann-json3-dev libspdlog-dev
  libgtest-dev libgmock-dev libbenchmark-dev
)
# Only in the arm64 sysroot for now: Highway (the simd branch makes it a build dependency).
binocle_arm64_extra_packages=(libhwy-dev)
# The host's tools for test-arm64.sh: sysroot, cross compiler, emulator.
binocle_arm64_host_packages=(
  debootstrap qemu-user-static binfmt-support g++-aarch64-linux-gnu
)
