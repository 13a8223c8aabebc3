# Installation: tools (component "tools"), their man pages, and the library with headers, a CMake
# package config and a pkg-config file (component "dev"); then the .deb packages (BinoclePackaging).
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

# The library is static: the tools stay self-contained (no run-time libbinocle, no SONAME to bump
# while the C++ API changes with every release), and a consumer links Binocle::binocle, whose
# interface carries the dependencies.
install(TARGETS binocle EXPORT BinocleTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT dev
        INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
# Public headers: all of lib/binocle except the census kernels' internals.
install(DIRECTORY ${CMAKE_SOURCE_DIR}/lib/binocle/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/binocle
        COMPONENT dev FILES_MATCHING PATTERN "*.hpp"
        PATTERN "disparity_census_kernels.hpp" EXCLUDE PATTERN "disparity_census_rows.hpp" EXCLUDE)

set(BINOCLE_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/Binocle)
install(EXPORT BinocleTargets NAMESPACE Binocle:: DESTINATION ${BINOCLE_CMAKE_DIR} COMPONENT dev)
list(JOIN BINOCLE_OPENCV_COMPONENTS " " BINOCLE_OPENCV_COMPONENTS_SPACED)
configure_package_config_file(${CMAKE_SOURCE_DIR}/cmake/BinocleConfig.cmake.in
                              ${CMAKE_BINARY_DIR}/cmake/BinocleConfig.cmake
                              INSTALL_DESTINATION ${BINOCLE_CMAKE_DIR})
# 0.x: a minor release may change the API, so only the same minor version is compatible.
write_basic_package_version_file(${CMAKE_BINARY_DIR}/cmake/BinocleConfigVersion.cmake
                                 COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_BINARY_DIR}/cmake/BinocleConfig.cmake ${CMAKE_BINARY_DIR}/cmake/BinocleConfigVersion.cmake
        DESTINATION ${BINOCLE_CMAKE_DIR} COMPONENT dev)
# The .pc file is relocatable: its prefix is found from where it lies (${pcfiledir}).
file(RELATIVE_PATH BINOCLE_PC_TO_PREFIX /prefix/${CMAKE_INSTALL_LIBDIR}/pkgconfig /prefix)
configure_file(${CMAKE_SOURCE_DIR}/cmake/binocle.pc.in ${CMAKE_BINARY_DIR}/cmake/binocle.pc @ONLY)
install(FILES ${CMAKE_BINARY_DIR}/cmake/binocle.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig COMPONENT dev)

# Man pages from each tool's --help/--version (help2man runs the built tools; under a cross build
# through the emulator).
find_program(HELP2MAN_PROGRAM help2man)
set(binocle_man_default OFF)
if(HELP2MAN_PROGRAM AND (NOT CMAKE_CROSSCOMPILING OR CMAKE_CROSSCOMPILING_EMULATOR))
  set(binocle_man_default ON)
endif()
option(BINOCLE_MANPAGES "Generate man pages with help2man (part of the default build)" ${binocle_man_default})
if(BINOCLE_MANPAGES)
  if(NOT HELP2MAN_PROGRAM)
    message(FATAL_ERROR "BINOCLE_MANPAGES needs help2man (apt-get install help2man)")
  endif()
  set(man_pages "")
  foreach(tool ${BINOCLE_TOOLS})
    string(REPLACE "binocle-" "" dir ${tool})
    # The page's one-line NAME: the first comment line of the tool's main.cpp, up to its first
    # sentence end ('. ' or '; '), without a docs/ reference.
    file(READ ${CMAKE_SOURCE_DIR}/tools/${dir}/main.cpp head LIMIT 400)
    string(REGEX MATCH "^// ${tool}: ([^\n]*)" _ "${head}")
    string(REGEX REPLACE "[.;] .*$" "" description "${CMAKE_MATCH_1}")
    string(REGEX REPLACE " \\(docs/[^)]*\\)" "" description "${description}")
    string(REGEX REPLACE "[.;]$" "" description "${description}")
    set(page ${CMAKE_BINARY_DIR}/man/${tool}.1)
    add_custom_command(
      OUTPUT ${page}
      COMMAND ${CMAKE_COMMAND} -DTOOL=$<TARGET_FILE:${tool}> -DNAME=${description} -DOUT=${page}
              -DHELP2MAN=${HELP2MAN_PROGRAM} "-DEMULATOR=${CMAKE_CROSSCOMPILING_EMULATOR}"
              -P ${CMAKE_SOURCE_DIR}/cmake/manpage.cmake
      DEPENDS ${tool} ${CMAKE_SOURCE_DIR}/cmake/manpage.cmake
      COMMENT "help2man ${tool}" VERBATIM)
    list(APPEND man_pages ${page})
  endforeach()
  add_custom_target(man ALL DEPENDS ${man_pages})
  install(FILES ${man_pages} DESTINATION ${CMAKE_INSTALL_MANDIR}/man1 COMPONENT tools)
endif()

include(${CMAKE_SOURCE_DIR}/cmake/BinoclePackaging.cmake)
