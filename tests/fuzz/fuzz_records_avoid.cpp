// libFuzzer harness: obstacle records read as `binocle-avoid decide` reads them, one planner over
// all lines (its state — hysteresis, time to collision — carries from record to record):
// parse_json → parse_obstacle_frame → ManeuverPlanner::decide → the decision record. Bad input
// must be binocle::Error; anything else (a crash, another exception, a sanitizer report) is a
// finding.
#include "binocle/maneuver.hpp"
#include "fuzz_records.hpp"

using namespace binocle;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string file = fuzz::records_file(data, size);
  for (const bool profile : {true, false}) {
    ManeuverOptions o;
    o.use_profile = profile;
    ManeuverPlanner planner(o);
    fuzz::bad_input_ok([&] {
      JsonLinesReader in(file);
      int n = 0;
      while (auto rec = in.next()) {
        const ObstacleFrame fr = parse_obstacle_frame(*rec, in.name() + ": line " + std::to_string(in.line_number()));
        (void)planner.decide(fr).to_json(fr.frame.empty() ? std::to_string(n) : fr.frame).dump();
        ++n;
      }
    });
  }
  return 0;
}
