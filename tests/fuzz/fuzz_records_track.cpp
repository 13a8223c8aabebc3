// libFuzzer harness: pipeline records read as `binocle-track -` reads them: track_frames on a
// records file (a record's `t`, its image, its rig and disparity make the frame; stereo when a
// rig comes with a right image or a disparity), the whole-image tracker and the moving-object
// tracker, each frame's output record. Bad input must be binocle::Error; anything else (a
// crash, another exception, a sanitizer report) is a finding.
#include "binocle/tracking.hpp"
#include "fuzz_records.hpp"

using namespace binocle;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string file = fuzz::records_file(data, size);
  for (const bool auto_targets : {false, true}) {
    tracking::RunOptions ro;
    ro.auto_targets = auto_targets;
    fuzz::bad_input_ok([&] {
      Inputs frames = open_inputs({file}, InputOptions{});
      tracking::track_frames(frames, ro, [](const tracking::Tracker& t, const tracking::FrameInput&,
                                            const tracking::FrameResult& r, json base) {
        json rec = tracking::frame_record(r, t.features(), true, json::object());
        for (auto& [k, v] : rec.items()) base[k] = v;
        (void)base.dump();
      });
    });
  }
  return 0;
}
