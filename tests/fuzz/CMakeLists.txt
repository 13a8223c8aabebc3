# libFuzzer harnesses (BINOCLE_FUZZ=ON, clang only). Each links the few library sources its
# parser needs, instrumented, so the fuzz tree builds in seconds: see scripts/fuzz.sh.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "BINOCLE_FUZZ needs clang (configure with -DCMAKE_CXX_COMPILER=clang++-14)")
endif()
set(BINOCLE_FUZZ_FLAGS -fsanitize=fuzzer,address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
foreach(name fuzz_json_lines)
  add_executable(${name} ${CMAKE_CURRENT_SOURCE_DIR}/${name}.cpp ${CMAKE_SOURCE_DIR}/lib/binocle/io.cpp
                 ${CMAKE_SOURCE_DIR}/lib/binocle/error.cpp ${CMAKE_SOURCE_DIR}/lib/binocle/interrupt.cpp)
  target_include_directories(${name} PRIVATE ${CMAKE_SOURCE_DIR}/lib)
  target_compile_options(${name} PRIVATE ${BINOCLE_FUZZ_FLAGS})
  target_link_options(${name} PRIVATE ${BINOCLE_FUZZ_FLAGS})
  target_link_libraries(${name} PRIVATE opencv_core opencv_imgcodecs nlohmann_json::nlohmann_json)
  target_include_directories(${name} SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
endforeach()

# camera_info YAML (ROS) in: the rig layer and the tool boundary's provenance.
add_executable(fuzz_camera_info ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_camera_info.cpp
               ${CMAKE_SOURCE_DIR}/lib/binocle/camera_info.cpp ${CMAKE_SOURCE_DIR}/lib/binocle/rig.cpp
               ${CMAKE_SOURCE_DIR}/lib/binocle/io.cpp ${CMAKE_SOURCE_DIR}/lib/binocle/error.cpp
               ${CMAKE_SOURCE_DIR}/lib/binocle/interrupt.cpp ${CMAKE_SOURCE_DIR}/lib/binocle/cli.cpp)
target_include_directories(fuzz_camera_info PRIVATE ${CMAKE_SOURCE_DIR}/lib)
target_compile_definitions(fuzz_camera_info PRIVATE BINOCLE_VERSION="${PROJECT_VERSION}")
target_compile_options(fuzz_camera_info PRIVATE ${BINOCLE_FUZZ_FLAGS})
target_link_options(fuzz_camera_info PRIVATE ${BINOCLE_FUZZ_FLAGS})
target_link_libraries(fuzz_camera_info PRIVATE opencv_core opencv_imgcodecs opencv_imgproc opencv_calib3d
                      nlohmann_json::nlohmann_json spdlog::spdlog)
target_include_directories(fuzz_camera_info SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
