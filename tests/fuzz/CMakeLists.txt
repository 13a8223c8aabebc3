# libFuzzer harnesses (BINOCLE_FUZZ=ON, clang only). Each links the few library sources its
# parser needs, instrumented, so the fuzz tree builds in seconds: see scripts/fuzz.sh.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "BINOCLE_FUZZ needs clang (configure with -DCMAKE_CXX_COMPILER=clang++-14)")
endif()
set(BINOCLE_FUZZ_FLAGS -fsanitize=fuzzer,address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
foreach(name fuzz_json_lines fuzz_mcap fuzz_cdr)
  add_executable(${name} ${CMAKE_CURRENT_SOURCE_DIR}/${name}.cpp ${CMAKE_SOURCE_DIR}/lib/binocle/io.cpp
                 ${CMAKE_SOURCE_DIR}/lib/binocle/error.cpp ${CMAKE_SOURCE_DIR}/lib/binocle/interrupt.cpp)
  target_include_directories(${name} PRIVATE ${CMAKE_SOURCE_DIR}/lib)
  target_compile_options(${name} PRIVATE ${BINOCLE_FUZZ_FLAGS})
  target_link_options(${name} PRIVATE ${BINOCLE_FUZZ_FLAGS})
  target_link_libraries(${name} PRIVATE opencv_core opencv_imgcodecs nlohmann_json::nlohmann_json)
  target_include_directories(${name} SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
endforeach()
# The bag parsers: MCAP records and chunk codecs, CDR.
foreach(name fuzz_mcap fuzz_cdr)
  target_sources(${name} PRIVATE ${CMAKE_SOURCE_DIR}/lib/binocle/bag.cpp ${CMAKE_SOURCE_DIR}/lib/binocle/ros_msgs.cpp)
  target_link_libraries(${name} PRIVATE PkgConfig::BAGLIBS)
endforeach()
