# .deb packages with CPack (cd build && cpack -G DEB): binocle (tools, man pages) and binocle-dev
# (static library, headers, CMake config, binocle.pc).
set(BINOCLE_PACKAGE_CONTACT "Binocle maintainers <binocle@localhost>" CACHE STRING
    "Maintainer field of the .deb packages")
set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME binocle)
set(CPACK_PACKAGE_VENDOR Binocle)
set(CPACK_PACKAGE_CONTACT "${BINOCLE_PACKAGE_CONTACT}")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "stereo and line-laser obstacle perception for mobile robots")
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_DEB_COMPONENT_INSTALL ON)
set(CPACK_COMPONENTS_ALL tools dev)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_RELEASE 1)
if(CMAKE_CROSSCOMPILING AND CMAKE_SYSTEM_PROCESSOR STREQUAL "aarch64")
  set(CPACK_DEBIAN_PACKAGE_ARCHITECTURE arm64)
endif()

set(CPACK_DEBIAN_TOOLS_PACKAGE_NAME binocle)
set(CPACK_DEBIAN_TOOLS_PACKAGE_SECTION science)
# Depends of the tools from their ELF dependencies (dpkg-shlibdeps).
set(CPACK_DEBIAN_TOOLS_PACKAGE_SHLIBDEPS ON)
set(CPACK_COMPONENT_TOOLS_DESCRIPTION
    "Unix-style programs: simulator, calibration, rectification, disparity, laser stripes,\n\
obstacle measurement, depth models, avoidance decisions and the live robot loop, tracking\n\
and corridor heading; one man page per tool.")

set(CPACK_DEBIAN_DEV_PACKAGE_NAME binocle-dev)
set(CPACK_DEBIAN_DEV_PACKAGE_SECTION libdevel)
# What a consumer of the static library needs: the headers include OpenCV and nlohmann-json,
# and linking needs Ceres (with Eigen, its headers' dependency) and spdlog (with fmt). CLI11 is
# the tools' (tools/common), not the library's.
set(CPACK_DEBIAN_DEV_PACKAGE_DEPENDS
    "libopencv-dev (>= 4.5), libopencv-contrib-dev (>= 4.5), libeigen3-dev, libceres-dev, libspdlog-dev, nlohmann-json3-dev, zlib1g-dev, libturbojpeg0-dev, libhwy-dev, libsqlite3-dev, libzstd-dev, liblz4-dev, librosbag-dev, libsensor-msgs-dev")
set(CPACK_COMPONENT_DEV_DESCRIPTION
    "The static library libbinocle.a, its headers (binocle/*.hpp), a CMake package\n\
(find_package(Binocle) -> Binocle::binocle) and a pkg-config file (binocle.pc).")
include(CPack)
