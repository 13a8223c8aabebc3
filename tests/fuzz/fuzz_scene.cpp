// libFuzzer harness: scene and family YAML, as binocle-synth reads them (a family is drawn once).
#include "binocle/scene_family.hpp"
#include "binocle/synth_scene.hpp"
#include "fuzz_input.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  return binocle::fuzz::run_on_file(data, size, ".yaml", [](const std::string& path) {
    if (binocle::synth::is_family(path)) {
      const binocle::synth::DrawnScene drawn = binocle::synth::draw_scene(path, 0);
      (void)drawn.values.dump();
    } else {
      const binocle::synth::Scene scene = binocle::synth::parse_scene(path);
      (void)scene;
    }
  });
}
