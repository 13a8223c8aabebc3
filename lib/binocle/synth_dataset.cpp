// A simulated dataset written: left/, right/, the laser-off frames, the truth, frames.jsonl.
#include <string>
#include <system_error>

#include "binocle/error.hpp"
#include "binocle/interrupt.hpp"
#include "binocle/io.hpp"
#include "binocle/run_context.hpp"
#include "binocle/synth.hpp"
#include "binocle/synth_scene.hpp"

namespace binocle::synth {

int Simulator::write_dataset(const fs::path& outdir, int frames) const { return write_dataset(outdir, frames, {}); }

int Simulator::write_dataset(const fs::path& outdir, int frames,
                              const std::function<void(const RenderedFrame&, const json&)>& on_frame) const {
  const Scene& s = *scene_;
  const int n = frames < 0 ? s.frames : frames;
  std::error_code ec;
  for (const char* d : {"left", "right", "left_off", "right_off", "truth"}) {
    const std::string dir = d;
    if ((dir == "right" || dir == "right_off") && !s.rig.is_stereo()) continue;
    if ((dir == "left_off" || dir == "right_off") && s.lasers.empty()) continue;
    fs::create_directories(outdir / dir, ec);
    if (ec) throw_bad_input((outdir / dir).string(), "cannot create directory: " + ec.message());
  }
  save_rig(outdir / "rig.yaml", s.rig, provenance().to_line() + " (true calibration of scene " + s.name + ")");
  JsonLinesWriter frames_out((outdir / "frames.jsonl").string());
  Progress progress("binocle-synth", size_t(n));
  int written = 0;
  for (int i = 0; i < n; ++i) {
    if (interrupted()) break;
    const RenderedFrame f = render(default_state(i));
    write_image(outdir / "left" / (f.name + ".png"), f.left);
    if (!f.right.empty()) write_image(outdir / "right" / (f.name + ".png"), f.right);
    if (!f.left_off.empty()) write_image(outdir / "left_off" / (f.name + ".png"), f.left_off);
    if (!f.right_off.empty()) write_image(outdir / "right_off" / (f.name + ".png"), f.right_off);
    write_pfm(outdir / "truth" / (f.name + "_depth.pfm"), f.depth_left);
    if (!f.disparity_rect.empty()) {
      write_pfm(outdir / "truth" / (f.name + "_disp.pfm"), f.disparity_rect);
      write_image(outdir / "truth" / (f.name + "_visible.png"), f.visible_rect);
      write_image(outdir / "truth" / (f.name + "_material.png"), f.material_rect);
    }
    json truth = f.truth;
    truth["meta"] = meta_json({s.file});
    write_json(outdir / "truth" / (f.name + ".json"), truth, 1);
    frames_out.write(f.record);
    if (on_frame) on_frame(f, f.record);
    progress.tick();
    ++written;
  }
  frames_out.close();
  return written;
}

}  // namespace binocle::synth
