# libFuzzer harnesses (BINOCLE_FUZZ=ON, clang only): one per parser, each linking the whole library
# instrumented (fuzzer coverage, ASan, UBSan). scripts/fuzz.sh builds and runs them.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "BINOCLE_FUZZ needs clang (configure with -DCMAKE_CXX_COMPILER=clang++-14)")
endif()
set(BINOCLE_SANITIZER_FLAGS -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
target_compile_options(binocle PRIVATE -fsanitize=fuzzer-no-link ${BINOCLE_SANITIZER_FLAGS})
set(BINOCLE_FUZZ_HARNESSES fuzz_json_lines fuzz_rig fuzz_scene fuzz_pfm fuzz_png16 fuzz_ply fuzz_depth_model
    fuzz_depth_samples fuzz_mcap fuzz_cdr fuzz_camera_info fuzz_records_frames fuzz_records_measure fuzz_records_avoid
    fuzz_records_track)
foreach(name ${BINOCLE_FUZZ_HARNESSES})
  add_executable(${name} ${CMAKE_CURRENT_SOURCE_DIR}/${name}.cpp)
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer ${BINOCLE_SANITIZER_FLAGS})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer ${BINOCLE_SANITIZER_FLAGS})
  target_link_libraries(${name} PRIVATE binocle)
endforeach()
add_custom_target(fuzz_harnesses DEPENDS ${BINOCLE_FUZZ_HARNESSES})
