// libFuzzer harness: the disparity -> distance model YAML through load_depth_model.
#include "binocle/depth_model.hpp"
#include "fuzz_input.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  return binocle::fuzz::run_on_file(data, size, ".yaml", [](const std::string& path) {
    const binocle::DepthModel model = binocle::load_depth_model(path);
    (void)model;
  });
}
