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
# OpenCV's imported targets carry its include directory for consumers of the installed library.
target_include_directories(binocle PUBLIC "$<BUILD_INTERFACE:${CMAKE_SOURCE_DIR}/lib;${OpenCV_INCLUDE_DIRS}>"
                           $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_definitions(binocle PUBLIC $<BUILD_INTERFACE:BINOCLE_VERSION="${PROJECT_VERSION}">)
target_link_libraries(binocle PUBLIC ${OpenCV_LIBS} Eigen3::Eigen Ceres::ceres nlohmann_json::nlohmann_json
                      spdlog::spdlog Threads::Threads)

# The tools: each tools/<name>/ becomes binocle-<name>.
file(GLOB BINOCLE_TOOL_DIRS LIST_DIRECTORIES true CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/tools/*)
foreach(dir ${BINOCLE_TOOL_DIRS})
  if(IS_DIRECTORY ${dir})
    get_filename_component(name ${dir} NAME)
    file(GLOB tool_sources CONFIGURE_DEPENDS ${dir}/*.cpp)
    if(tool_sources)
      add_executable(binocle-${name} ${tool_sources})
      target_link_libraries(binocle-${name} PRIVATE binocle CLI11::CLI11)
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
