// libFuzzer harness: pipeline records read as binocle-disparity, binocle-stripes and
// binocle-heading read them (open_inputs on a records file → InputFrame → what the tool uses):
// the frame's paths and rig (an explicit --rig must win over the record's), the images, a
// stripes record's laser planes and the mono/stereo stripes run on them, and the output names a
// frame's name makes (file_in_dir). Nothing is written outside the temp dir. Bad input must be
// binocle::Error; anything else (a crash, another exception, a sanitizer report, a broken rig
// precedence) is a finding.
#include <cstdlib>

#include "binocle/inputs.hpp"
#include "binocle/stripes_job.hpp"
#include "fuzz_records.hpp"

using namespace binocle;

namespace {

// Every frame of `file` read with `io`; `use` gets each (its own errors bad input too).
template <class Use>
void each_frame(const std::string& file, const InputOptions& io, Use&& use) {
  fuzz::bad_input_ok([&] {
    Inputs in = open_inputs({file}, io);
    while (auto f = in.next()) {
      if (!io.rig.empty() && f->rig != io.rig) std::abort();  // the precedence rule broke
      fuzz::bad_input_ok([&] { use(*f); });
    }
  });
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string file = fuzz::records_file(data, size);
  const std::string out_dir = std::string(fuzz::kFixtureDir) + "/out";

  // binocle-disparity: a pair a frame, the rig cached by path, one output name per map.
  InputOptions disparity;
  disparity.need_right = true;
  RigCache rigs;
  each_frame(file, disparity, [&](const InputFrame& f) {
    if (!f.rig.empty()) (void)rigs.get(f.rig);
    (void)read_image(f.left);
    (void)read_image(f.right);
    (void)file_in_dir(out_dir, f.name, "_disp.pfm", "frame " + f.name);
  });

  // binocle-stripes: images (and laser-off frames), the record's planes, one frame's run.
  for (const std::string& rig : {std::string(), std::string(fuzz::kFixtureDir) + "/mono.yaml"}) {
    InputOptions stripes;
    stripes.rig = rig;
    RigCache stripe_rigs;
    each_frame(file, stripes, [&](const InputFrame& f) {
      StripesFrame s;
      s.name = f.name;
      s.left_path = f.left.string();
      s.right_path = f.right.string();
      s.planes = planes_from_record(f.record, "record of frame " + f.name);
      s.left = read_image(f.left, 1);
      if (!f.right.empty()) s.right = read_image(f.right, 1);
      if (!f.left_off.empty()) s.left_off = read_image(f.left_off, 1);
      if (!f.right_off.empty()) s.right_off = read_image(f.right_off, 1);
      StripesJobOptions o;
      o.rectified = PipelineRecord{f.record}.has("left_raw") && !f.right.empty();
      (void)run_stripes_frame(stripe_rigs.find(f.rig), s, o).record.dump();
      (void)file_in_dir(out_dir, f.name, ".ply", "frame " + f.name);
    });
  }

  // binocle-heading: a grey image a frame and its overlay's name.
  each_frame(file, InputOptions{}, [&](const InputFrame& f) {
    (void)read_image(f.left, 0);
    (void)file_in_dir(out_dir, f.name, "_heading.png", f.left.string());
  });
  return 0;
}
