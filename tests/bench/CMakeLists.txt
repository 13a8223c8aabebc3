find_package(benchmark REQUIRED)
# Each tests/bench/bench_*.cpp becomes build/bin/bench_*: Google Benchmark executables, and plain programs
# with their own main (bench_realdata: the real pairs with ground truth, docs/notes/stereo-realdata.md).
file(GLOB BINOCLE_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cpp)
foreach(src ${BINOCLE_BENCH_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE binocle_testing benchmark::benchmark)
endforeach()
# The robustness benchmark: a program of its own (no Google Benchmark), runs the tools on drawn scenes.
add_executable(bench_robustness ${CMAKE_CURRENT_SOURCE_DIR}/robustness.cpp)
target_link_libraries(bench_robustness PRIVATE binocle_testing CLI11::CLI11)
if(BINOCLE_TOOLS)
  add_dependencies(bench_robustness ${BINOCLE_TOOLS})
endif()
# OpenCV's own stereo_calib.cpp sample (opencv-doc), built as it ships, so calibrate_processes.sh can
# time it beside binocle-calibrate as whole processes.
set(BINOCLE_STEREO_CALIB_SAMPLE /usr/share/doc/opencv-doc/examples/cpp/stereo_calib.cpp)
if(EXISTS ${BINOCLE_STEREO_CALIB_SAMPLE})
  add_executable(opencv_stereo_calib_sample ${BINOCLE_STEREO_CALIB_SAMPLE})
  target_link_libraries(opencv_stereo_calib_sample PRIVATE ${OpenCV_LIBS} opencv_highgui)
  target_compile_options(opencv_stereo_calib_sample PRIVATE -w)
endif()
