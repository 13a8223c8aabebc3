// Scene families: a scene file in which any value may be a range, a choice or a repeated list
// item, drawn deterministically into a plain scene file (docs/formats.md#scene-families).
// Part of the simulator layer: it knows the scene file's keys, nothing of the stages.
#pragma once
#include <cstdint>
#include <string>

#include "binocle/io.hpp"

namespace binocle::synth {

// One concrete scene drawn from a family.
struct DrawnScene {
  std::string yaml;     // a plain scene file (no draw nodes); parse_scene() reads it
  json values;          // every drawn value by its key path in the family ("objects[3].size_mm[0]")
  int attempts = 1;     // draws tried before the family's constraints held
};

// True when the file holds a draw node, a repeat or a `draw:` block (a family, not a scene).
bool is_family(const fs::path& scene_yaml);

// Draws scene number `index` of the family: the same file and index give the same scene on any
// machine. Validates the family first (every range with min <= max, and the scenes with every
// range at its minimum and at its maximum must parse); throws bad_input naming the file and key.
DrawnScene draw_scene(const fs::path& family_yaml, uint64_t index);

}  // namespace binocle::synth
