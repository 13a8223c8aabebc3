// libFuzzer harness: records read as `binocle-measure -` reads them (open_inputs without a
// required `left`, with and without an explicit rig): a record with `points3d` goes to run_points
// (seed 004's scanner for a mono stripes record, and the same record as stereo points; an empty one
// also as a `--points` file, bad input), one with `disparity` to run_disparity with the frame's rig
// and images. No overlay or grid is written. Bad input must be binocle::Error; anything else (a
// crash, another exception, a sanitizer report) is a finding.
#include "binocle/inputs.hpp"
#include "binocle/measure_job.hpp"
#include "fuzz_records.hpp"

using namespace binocle;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string file = fuzz::records_file(data, size);
  measure::Options stereo_points;
  stereo_points.no_scanner = true;
  for (const std::string& rig : {std::string(), std::string(fuzz::kFixtureDir) + "/rig.yaml"}) {
    InputOptions io;
    io.rig = rig;
    io.need_left = false;
    fuzz::bad_input_ok([&] {
      Inputs in = open_inputs({file}, io);
      while (auto f = in.next()) {
        const PipelineRecord r{f->record};
        fuzz::bad_input_ok([&] {
          if (r.has("points3d")) {
            (void)measure::run_points({}, r.j, f->where, f->rig.string(), "", true).dump();
            (void)measure::run_points(stereo_points, r.j, f->where, f->rig.string(), "", true).dump();
            if (r.j["points3d"].empty())  // as a --points file: bad input
              (void)measure::run_points({}, r.j, f->where, f->rig.string(), "", false).dump();
          } else if (r.has("disparity")) {
            const bool rectified = r.has("left") && r.has("left_raw");
            (void)measure::run_disparity({}, r.str("disparity"), f->rig.string(), r.str("left"),
                                         rectified && r.has("right") ? r.str("right") : "", "", "", rectified)
                .dump();
          }
        });
      }
    });
  }
  return 0;
}
