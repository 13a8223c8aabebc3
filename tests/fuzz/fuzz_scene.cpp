// libFuzzer harness: scene and family YAML, as binocle-synth reads them (a family is drawn once).
#include "binocle/scene_family.hpp"
#include "binocle/synth_scene.hpp"
#include "fuzz_input.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  return binocle::fuzz::run_on_file(data, size, ".yaml", [](const std::string& path) {
    if (binocle::is_family(path)) {
      const binocle::DrawnScene drawn = binocle::draw_scene(path, 0);
      (void)drawn.yaml.size();
    } else {
      const binocle::Scene scene = binocle::parse_scene(path);
      (void)scene;
    }
  });
}
