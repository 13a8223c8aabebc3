// libFuzzer harness: 16-bit PNG disparity (KITTI convention) through read_disparity_png16.
#include "binocle/io.hpp"
#include "fuzz_input.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  return binocle::fuzz::run_on_file(data, size, ".png", [](const std::string& path) {
    (void)binocle::read_disparity_png16(path).total();
  });
}
