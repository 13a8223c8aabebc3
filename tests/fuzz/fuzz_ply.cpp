// libFuzzer harness: PLY point clouds through read_ply.
#include "binocle/io.hpp"
#include "fuzz_input.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  return binocle::fuzz::run_on_file(data, size, ".ply",
                                    [](const std::string& path) { (void)binocle::read_ply(path); });
}
