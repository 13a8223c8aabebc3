find_package(GTest REQUIRED)
include(GoogleTest)

# Each tests/test_*.cpp is its own executable, discovered test by test.
file(GLOB BINOCLE_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
add_library(binocle_testing STATIC ${CMAKE_CURRENT_SOURCE_DIR}/support/testing.cpp
            ${CMAKE_CURRENT_SOURCE_DIR}/support/bag_writer.cpp
            ${CMAKE_CURRENT_SOURCE_DIR}/support/schema.cpp)
target_include_directories(binocle_testing PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/support)
target_link_libraries(binocle_testing PUBLIC binocle GTest::gtest GTest::gmock)
target_compile_definitions(binocle_testing PUBLIC
  BINOCLE_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
  BINOCLE_BIN_DIR="${CMAKE_BINARY_DIR}/bin"
  BINOCLE_OPENCV_DATA="/usr/share/doc/opencv-doc/examples/data")

# Per-test limit, s; an emulated (qemu) run needs several times the native one.
set(BINOCLE_TEST_TIMEOUT 600 CACHE STRING "ctest timeout of each test, s")
foreach(src ${BINOCLE_TEST_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE binocle_testing GTest::gtest_main)
  # Tools are run by the CLI tests, so build them first.
  if(BINOCLE_TOOLS)
    add_dependencies(${name} ${BINOCLE_TOOLS})
  endif()
  gtest_discover_tests(${name} DISCOVERY_MODE PRE_TEST DISCOVERY_TIMEOUT 60
                       WORKING_DIRECTORY ${CMAKE_BINARY_DIR} PROPERTIES TIMEOUT ${BINOCLE_TEST_TIMEOUT})
endforeach()

if(BINOCLE_BENCH)
  add_subdirectory(bench)
endif()

# The installed tree as a user gets it (cmake --install into a temporary prefix, a consumer built
# with find_package and pkg-config, the man pages); tests/install/test_install.sh.
set(install_test_args ${CMAKE_BINARY_DIR} ${CMAKE_CXX_COMPILER} $<IF:$<BOOL:${BINOCLE_MANPAGES}>,ON,OFF>)
if(CMAKE_CROSSCOMPILING)
  list(APPEND install_test_args ${CMAKE_TOOLCHAIN_FILE} ${CMAKE_SYSROOT} ${CMAKE_CROSSCOMPILING_EMULATOR})
endif()
# (Not in the sanitizer tree: a consumer would need the sanitizer's link flags.)
if(NOT BINOCLE_SANITIZE)
  add_test(NAME install.consumer COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/install/test_install.sh ${install_test_args})
  set_tests_properties(install.consumer PROPERTIES TIMEOUT ${BINOCLE_TEST_TIMEOUT} LABELS "install;slow")
endif()

# scripts/batch.sh with GNU parallel on 20 small simulator datasets (about 50 s of CPU; 54-190 s on a shared 2-core machine).
find_program(BINOCLE_PARALLEL parallel)
if(BINOCLE_PARALLEL)
  add_test(NAME batch_sh COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/test_batch.sh ${CMAKE_SOURCE_DIR} ${CMAKE_BINARY_DIR}/bin)
  set_tests_properties(batch_sh PROPERTIES TIMEOUT 900 LABELS slow)
endif()

# The floors of lib/binocle (docs/architecture.md) against the includes.
find_package(Python3 COMPONENTS Interpreter)
if(Python3_Interpreter_FOUND)
  add_test(NAME layers COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/check_layers.py ${CMAKE_SOURCE_DIR})
endif()

# "slow" labels (tests/slow_tests.txt) once the discovered tests exist: ctest -LE slow skips them.
configure_file(${CMAKE_CURRENT_SOURCE_DIR}/slow_labels.cmake.in ${CMAKE_CURRENT_BINARY_DIR}/slow_labels.cmake @ONLY)
set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES ${CMAKE_CURRENT_BINARY_DIR}/slow_labels.cmake)
