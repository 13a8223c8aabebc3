// binocle-track: KLT tracking of a moving obstacle fused with stereo depth (docs/formats.md#binocle-track).
#include <iostream>

#include <CLI/CLI.hpp>
#include <spdlog/spdlog.h>

#include "common/tool.hpp"
#include "binocle/error.hpp"
#include "binocle/inputs.hpp"
#include "binocle/rig.hpp"
#include "binocle/tracking.hpp"

using namespace binocle;
using namespace binocle::tracking;

namespace {

const char* kDescription = R"(Tracks a moving obstacle with pyramidal KLT features (forward-backward check), fuses
the features' stereo depth into a 3D position per frame, filters it with a constant-velocity
Kalman filter and prints one JSON Lines record per frame: position_mm, velocity_mm_s, ttc_s.

Inputs (one of):
  DATASET          a dataset directory (left/ right/ raw images, rig.yaml, frames.jsonl with t)
  -                pipeline records on stdin: {"frame", "left", "right", "rig", "disparity", "t"}
  --video FILE     a mono video: 2D tracks only

Examples:
  $ binocle-track run/moving_target --roi 270,190,100,100 -o tracks.jsonl --overlay run/overlay
  $ binocle-track --video /usr/share/doc/opencv-doc/examples/data/vtest.avi --max-points 200 -o vtest.jsonl
  $ binocle-track --video clip.avi --roi 300,200,60,120 | jq -c '.targets[0].position_px'
  $ binocle-track --video /usr/share/doc/opencv-doc/examples/data/vtest.avi --auto --max-points 600 | jq -c '[.targets[].id]'

Without --roi the whole image is tracked as a scene (point tracks, no target motion); with --auto
the targets are the clusters of features that move against the scene (several, with ids).
Exit codes: 0 ok, 2 usage (also an ROI outside the image), 3 bad input (unreadable image, frames
of changing size, stereo without a rig), 130 interrupted.)";

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{kDescription, "binocle-track"};
  add_common_flags(app);
  TrackOptions opt;
  std::string input, video, rig_path, roi_text, output = "-", overlay_dir, disparity_dir;
  bool with_points = false, auto_targets = false;
  ConfigFlags cfg;
  app.add_option("input", input, "Dataset directory, or - for pipeline records on stdin");
  app.add_option("--video", video, "Mono video file (2D tracks only)");
  app.add_option("--rig", rig_path, "Stereo rig YAML (default: DATASET/rig.yaml)");
  app.add_option("--roi", roi_text, "Initial target region in the first (rectified) left image: x,y,w,h px");
  app.add_option("-o,--output", output, "Output JSON Lines (- = stdout)")->capture_default_str();
  app.add_option("--overlay", overlay_dir, "Write <frame>.png images with the tracks drawn here");
  app.add_option("--disparity", disparity_dir, "Use <frame>.pfm/.png disparity maps from this directory "
                                               "instead of a left-right KLT match");
  app.add_flag("--auto", auto_targets, "Find the targets: obstacles that move against the scene (no --roi)");
  app.add_flag("--points", with_points, "Add each target's feature tracks [[id, x, y, Z|null], ...]");
  app.add_option("--max-points", opt.max_points, "Features per target")->capture_default_str();
  app.add_option("--fb-max", opt.fb_max_px, "Forward-backward error limit, px")->capture_default_str();
  app.add_option("--reacquire-every", opt.reacquire_every, "Frames between feature re-acquisitions")
      ->capture_default_str();
  app.add_option("--fps", opt.fps, "Frame rate when frames carry no time stamp, Hz")->capture_default_str();
  app.add_option("--collision-range", opt.collision_range_mm, "ttc counts to this range (robot radius), mm")
      ->capture_default_str();
  app.add_option("--accel", opt.process_accel_mm_s2, "Kalman white-acceleration noise, mm/s^2")
      ->capture_default_str();
  add_config_flags(app, cfg);

  return tool_main(app, argc, argv, [&]() -> int {
    apply_config(app, cfg, opt.to_json(), [&](const json& j) { opt = j.get<TrackOptions>(); });
    std::string why;
    if (!opt.validate(&why)) throw Error(ExitCode::usage, why);
    if (cfg.dump) {
      std::cout << opt.to_json().dump(2) << "\n";
      return 0;
    }
    if (input.empty() == video.empty())
      throw Error(ExitCode::usage, "give exactly one input: a DATASET directory, - (records on stdin) or --video FILE");
    std::optional<cv::Rect2f> roi;
    if (!roi_text.empty()) roi = parse_roi(roi_text);
    if (roi && auto_targets) throw Error(ExitCode::usage, "--roi and --auto exclude each other");

    std::vector<std::string> inputs{video.empty() ? input : video};
    if (!rig_path.empty()) inputs.push_back(rig_path);
    const json meta = meta_json(inputs);
    JsonLinesWriter out(output);
    if (!overlay_dir.empty()) fs::create_directories(overlay_dir);

    RunOptions ro;
    ro.track = opt;
    ro.roi = roi;
    ro.auto_targets = auto_targets;
    ro.disparity_dir = disparity_dir;
    std::vector<Feature> previous;
    const FrameSink emit = [&](const Tracker& tracker, const FrameInput& in, const FrameResult& r, json base) {
      json rec = frame_record(r, tracker.features(), with_points, meta);
      for (auto& [k, v] : rec.items()) base[k] = v;
      out.write(base);
      if (!overlay_dir.empty())
        write_image(fs::path(overlay_dir) / (in.name + ".png"), draw_overlay(in.left, r, tracker.features(), previous));
      previous = tracker.features();
    };
    if (!video.empty()) {
      track_video(video, ro, app.count("--fps") > 0, emit);
    } else {
      InputOptions io;
      io.rig = rig_path;
      Inputs frames = open_inputs({input}, io);
      track_frames(frames, ro, emit);
    }
    if (interrupted()) return int(ExitCode::interrupted);  // the output file is discarded
    out.close();
    return 0;
  });
}
