cmake_minimum_required(VERSION 3.20)
project(binocle VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(BINOCLE_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(BINOCLE_TESTS "Build the tests" ON)
option(BINOCLE_BENCH "Build the benchmarks" ON)
option(BINOCLE_NATIVE "Tune for the build machine (-march=native)" OFF)
option(BINOCLE_FUZZ "libFuzzer harnesses in tests/fuzz (clang; scripts/fuzz.sh)" OFF)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

add_compile_options(-Wall -Wextra)
if(BINOCLE_NATIVE)
  add_compile_options(-march=native)
else()
  # Every x86-64 robot computer of the last decade has AVX2; keep a portable build otherwise.
  include(CheckCXXCompilerFlag)
  check_cxx_compiler_flag(-mavx2 BINOCLE_HAS_AVX2)
  if(BINOCLE_HAS_AVX2)
    add_compile_options(-mavx2 -mfma -mbmi2 -mpopcnt)
  endif()
endif()
if(BINOCLE_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

set(BINOCLE_OPENCV_COMPONENTS core imgproc imgcodecs calib3d features2d video videoio ximgproc aruco)
find_package(OpenCV 4 REQUIRED COMPONENTS ${BINOCLE_OPENCV_COMPONENTS})
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(Ceres REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(spdlog REQUIRED)
find_package(Threads REQUIRED)
find_package(ZLIB REQUIRED)  # CRC-32 of PNG chunks, checked before decoding
# TurboJPEG (libjpeg-turbo's own API): reports corrupt JPEG data that libjpeg would print and decode.
find_path(TURBOJPEG_INCLUDE_DIR turbojpeg.h REQUIRED)
find_library(TURBOJPEG_LIBRARY turbojpeg REQUIRED)
# Bag storage (lib/binocle/bag.cpp): ROS 2's sqlite3 and MCAP with zstd/lz4 chunks.
find_package(PkgConfig REQUIRED)
pkg_check_modules(BAGLIBS REQUIRED IMPORTED_TARGET sqlite3 libzstd liblz4 zlib)
# Google Highway (libhwy-dev): the portable SIMD layer of the vector kernels.
find_package(hwy CONFIG QUIET)
if(TARGET hwy::hwy)
  set(BINOCLE_HWY hwy::hwy)
else()
  find_package(PkgConfig REQUIRED)
  pkg_check_modules(HWY REQUIRED IMPORTED_TARGET libhwy)
  set(BINOCLE_HWY PkgConfig::HWY)
endif()

include(GNUInstallDirs)
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

# The library: every lib/binocle/*.cpp, one header per concept.
file(GLOB BINOCLE_LIB_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/lib/binocle/*.cpp)
add_library(binocle STATIC ${BINOCLE_LIB_SOURCES})
# census-sgm's AVX-512 kernels: only this file gets the flags; it is called after a run-time CPU
# check, so the library still runs on AVX2-only machines.
include(CheckCXXCompilerFlag)
check_cxx_compiler_flag("-mavx512f -mavx512bw -mavx512vl -mavx512vpopcntdq" BINOCLE_HAS_AVX512)
if(BINOCLE_HAS_AVX512)
  set_source_files_properties(${CMAKE_SOURCE_DIR}/lib/binocle/disparity_census_avx512.cpp PROPERTIES
                              COMPILE_OPTIONS "-mavx512f;-mavx512bw;-mavx512vl;-mavx512vpopcntdq")
endif()
# The Highway kernels (foreach_target): compiled from the x86-64 baseline, each target adding its
# own instructions, so the SSE4 and SCALAR targets hold no AVX2 code (the rest of the library is
# built with -mavx2 above).
file(GLOB BINOCLE_HWY_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/lib/binocle/*_hwy.cpp)
if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64|i.86")
  set_source_files_properties(${BINOCLE_HWY_SOURCES} PROPERTIES COMPILE_OPTIONS "-mno-avx;-mno-bmi2")
endif()
# OpenCV's imported targets carry its include directory for consumers of the installed library.
target_include_directories(binocle PUBLIC "$<BUILD_INTERFACE:${CMAKE_SOURCE_DIR}/lib;${OpenCV_INCLUDE_DIRS}>"
                           $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_definitions(binocle PUBLIC $<BUILD_INTERFACE:BINOCLE_VERSION="${PROJECT_VERSION}">)
target_include_directories(binocle PRIVATE ${TURBOJPEG_INCLUDE_DIR})
target_link_libraries(binocle PUBLIC ${OpenCV_LIBS} Eigen3::Eigen Ceres::ceres nlohmann_json::nlohmann_json
                      spdlog::spdlog Threads::Threads ZLIB::ZLIB ${TURBOJPEG_LIBRARY}
                      PkgConfig::BAGLIBS ${BINOCLE_HWY})

# ROS 1 bags through Debian's rosbag_storage (librosbag-dev, libsensor-msgs-dev). Its CMake
# config drags in pluginlib/ament (which needs the system python's ament_package) and its .pc
# files are broken (a literal "\${prefix}", a missing pluginlib.pc), so the few libraries the
# reader needs are found directly. The reader is C++17: ROS 1's generated messages do not
# compile as C++20.
option(BINOCLE_ROS1 "Read ROS 1 .bag files (librosbag-dev, libsensor-msgs-dev)" ON)
if(BINOCLE_ROS1)
  find_path(ROS1_BAG_INCLUDE rosbag/bag.h)
  find_path(ROS1_SENSOR_MSGS_INCLUDE sensor_msgs/Image.h)
  find_path(ROS1_PLUGINLIB_INCLUDE pluginlib/class_loader.hpp PATH_SUFFIXES pluginlib)
  find_path(ROS1_CLASS_LOADER_INCLUDE class_loader/class_loader.hpp PATH_SUFFIXES class_loader)
  find_path(ROS1_RCUTILS_INCLUDE rcutils/types.h PATH_SUFFIXES rcutils)
  find_path(ROS1_RCPPUTILS_INCLUDE rcpputils/shared_library.hpp PATH_SUFFIXES rcpputils)
  find_path(ROS1_AMENT_INDEX_INCLUDE ament_index_cpp/get_resource.hpp PATH_SUFFIXES ament_index_cpp)
  set(ROS1_LIB_NAMES rosbag_storage roscpp_serialization rostime cpp_common console_bridge roslz4 boost_filesystem)
  set(ROS1_LIBS "")
  set(ROS1_OK ON)
  foreach(l ${ROS1_LIB_NAMES})
    find_library(ROS1_LIB_${l} ${l})
    if(ROS1_LIB_${l})
      list(APPEND ROS1_LIBS ${ROS1_LIB_${l}})
    else()
      set(ROS1_OK OFF)
    endif()
  endforeach()
  foreach(v ROS1_BAG_INCLUDE ROS1_SENSOR_MSGS_INCLUDE ROS1_PLUGINLIB_INCLUDE ROS1_CLASS_LOADER_INCLUDE
            ROS1_RCUTILS_INCLUDE ROS1_RCPPUTILS_INCLUDE ROS1_AMENT_INDEX_INCLUDE)
    if(NOT ${v})
      set(ROS1_OK OFF)
    endif()
  endforeach()
  if(ROS1_OK)
    add_library(binocle_ros1 OBJECT ${CMAKE_SOURCE_DIR}/lib/binocle/ros1/ros1_bag.cpp)
    set_target_properties(binocle_ros1 PROPERTIES CXX_STANDARD 17)
    target_include_directories(binocle_ros1 PRIVATE ${CMAKE_SOURCE_DIR}/lib)
    target_include_directories(binocle_ros1 SYSTEM PRIVATE ${ROS1_BAG_INCLUDE} ${ROS1_SENSOR_MSGS_INCLUDE}
      ${ROS1_PLUGINLIB_INCLUDE} ${ROS1_CLASS_LOADER_INCLUDE} ${ROS1_RCUTILS_INCLUDE} ${ROS1_RCPPUTILS_INCLUDE}
      ${ROS1_AMENT_INDEX_INCLUDE})
    target_sources(binocle PRIVATE $<TARGET_OBJECTS:binocle_ros1>)
    target_link_libraries(binocle PUBLIC ${ROS1_LIBS})
    list(TRANSFORM ROS1_LIB_NAMES PREPEND "-l" OUTPUT_VARIABLE BINOCLE_PC_ROS1_LIBS)
    list(JOIN BINOCLE_PC_ROS1_LIBS " " BINOCLE_PC_ROS1_LIBS)
    target_compile_definitions(binocle PRIVATE BINOCLE_HAVE_ROS1)
    message(STATUS "ROS 1 bags: on")
  else()
    message(WARNING "ROS 1 bags: off (librosbag-dev / libsensor-msgs-dev not found)")
  endif()
endif()

# The tool boundary (tools/common: CLI11 parsing, logger, exit codes), shared by the tools and
# not part of the installed library.
add_library(binocle_tool STATIC ${CMAKE_SOURCE_DIR}/tools/common/tool.cpp)
target_include_directories(binocle_tool PUBLIC ${CMAKE_SOURCE_DIR}/tools)
target_link_libraries(binocle_tool PUBLIC binocle CLI11::CLI11)

# The tools: each tools/<name>/ (but common/) becomes binocle-<name>.
file(GLOB BINOCLE_TOOL_DIRS LIST_DIRECTORIES true CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/tools/*)
foreach(dir ${BINOCLE_TOOL_DIRS})
  if(IS_DIRECTORY ${dir} AND NOT dir MATCHES "/common$")
    get_filename_component(name ${dir} NAME)
    file(GLOB tool_sources CONFIGURE_DEPENDS ${dir}/*.cpp)
    if(tool_sources)
      add_executable(binocle-${name} ${tool_sources})
      target_link_libraries(binocle-${name} PRIVATE binocle_tool)
      install(TARGETS binocle-${name} RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT tools)
      list(APPEND BINOCLE_TOOLS binocle-${name})
    endif()
  endif()
endforeach()

include(cmake/BinocleInstall.cmake)

if(BINOCLE_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(BINOCLE_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
