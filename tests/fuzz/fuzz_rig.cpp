// libFuzzer harness: rig YAML (OpenCV FileStorage) through load_rig, as every tool's --rig.
#include "binocle/rig.hpp"
#include "fuzz_input.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  return binocle::fuzz::run_on_file(data, size, ".yaml", [](const std::string& path) {
    const binocle::Rig rig = binocle::load_rig(path);
    (void)rig.image_size;
  });
}
