# Cross build for arm64 (aarch64) Debian against a sysroot made by scripts/test-arm64.sh:
#   cmake -DCMAKE_TOOLCHAIN_FILE=cmake/toolchain-arm64.cmake -DBINOCLE_ARM64_SYSROOT=/var/tmp/binocle-arm64 ...
# The compiler is the host's aarch64-linux-gnu-g++ (Debian g++-aarch64-linux-gnu); the libraries
# and headers come from the sysroot; tests (and man page generation) run under qemu-aarch64-static.
set(CMAKE_SYSTEM_NAME Linux)
set(CMAKE_SYSTEM_PROCESSOR aarch64)
set(CMAKE_LIBRARY_ARCHITECTURE aarch64-linux-gnu)

if(NOT BINOCLE_ARM64_SYSROOT)
  if(DEFINED ENV{BINOCLE_ARM64_SYSROOT})
    set(BINOCLE_ARM64_SYSROOT "$ENV{BINOCLE_ARM64_SYSROOT}")
  else()
    set(BINOCLE_ARM64_SYSROOT /var/tmp/binocle-arm64)
  endif()
endif()
set(BINOCLE_ARM64_SYSROOT "${BINOCLE_ARM64_SYSROOT}" CACHE PATH "arm64 Debian sysroot")
# try_compile projects re-read this file: hand them the sysroot too.
list(APPEND CMAKE_TRY_COMPILE_PLATFORM_VARIABLES BINOCLE_ARM64_SYSROOT)
set(CMAKE_SYSROOT "${BINOCLE_ARM64_SYSROOT}")

set(CMAKE_C_COMPILER aarch64-linux-gnu-gcc)
set(CMAKE_CXX_COMPILER aarch64-linux-gnu-g++)
set(CMAKE_FIND_ROOT_PATH "${CMAKE_SYSROOT}")
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE ONLY)

set(ENV{PKG_CONFIG_SYSROOT_DIR} "${CMAKE_SYSROOT}")
set(ENV{PKG_CONFIG_LIBDIR} "${CMAKE_SYSROOT}/usr/lib/aarch64-linux-gnu/pkgconfig:${CMAKE_SYSROOT}/usr/share/pkgconfig")

set(CMAKE_CROSSCOMPILING_EMULATOR qemu-aarch64-static -L "${CMAKE_SYSROOT}")
