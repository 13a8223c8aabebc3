// binocle-track: KLT tracking of a moving obstacle fused with stereo depth (docs/formats.md#binocle-track).
#include <cctype>
#include <iostream>

#include <CLI/CLI.hpp>
#include <opencv2/videoio.hpp>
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

bool numeric_name(const std::string& s) {
  return !s.empty() && std::all_of(s.begin(), s.end(), [](unsigned char c) { return std::isdigit(c); });
}

// Rectifies a raw pair with the rig's maps (built on first use).
struct Rectifier {
  std::optional<RectifyMaps> maps;
  void operator()(const Rig& rig, const cv::Mat& l, const cv::Mat& r, const std::string& name, cv::Mat& lr,
                  cv::Mat& rr) {
    check_size(l.size(), rig.image_size, name, "the rig says");
    if (!maps) maps = make_rectify_maps(rig);
    rectify_pair(*maps, l, r, lr, rr);
  }
};

Rig load_stereo_rig(const fs::path& path) {
  Rig rig = load_rig(path);
  if (!rig.is_stereo()) throw_bad_input(path.string(), "is a mono rig; stereo tracking needs K2, D2, R, T");
  if (!rig.has_rectification()) rig.compute_rectification(0.0);
  return rig;
}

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

    std::unique_ptr<Tracker> tracker;
    auto make_tracker = [&](std::optional<StereoGeometry> g) -> std::unique_ptr<Tracker> {
      if (auto_targets) return std::make_unique<MovingObjectTracker>(opt, g);
      return std::make_unique<TargetTracker>(opt, g, roi);
    };
    std::vector<Feature> previous;
    auto emit = [&](const FrameInput& in, json base) {
      const FrameResult r = tracker->process(in);
      json rec = frame_record(r, tracker->features(), with_points, meta);
      for (auto& [k, v] : rec.items()) base[k] = v;
      out.write(base);
      if (!overlay_dir.empty())
        write_image(fs::path(overlay_dir) / (in.name + ".png"), draw_overlay(in.left, r, tracker->features(), previous));
      previous = tracker->features();
    };
    auto load_disparity = [&](const std::string& name) -> cv::Mat {
      if (disparity_dir.empty()) return {};
      for (const char* ext : {".pfm", ".png"}) {
        const fs::path p = fs::path(disparity_dir) / (name + ext);
        if (fs::exists(p)) return read_disparity(p);
      }
      throw_bad_input(disparity_dir, "has no disparity map " + name + ".pfm or .png");
    };

    if (!video.empty()) {
      if (!fs::is_regular_file(video)) throw_bad_input(video, "no such video file");
      cv::VideoCapture cap(video);
      if (!cap.isOpened()) throw_bad_input(video, "cannot open the video");
      double fps = cap.get(cv::CAP_PROP_FPS);
      if (app.count("--fps") || !(fps > 0)) fps = opt.fps;
      opt.fps = fps;
      tracker = make_tracker(std::nullopt);
      const int count = int(cap.get(cv::CAP_PROP_FRAME_COUNT));
      Progress progress("track", size_t(std::max(count, 0)));
      cv::Mat frame;
      int i = 0;
      for (; !interrupted() && cap.read(frame); ++i) {
        FrameInput in;
        in.name = cv::format("%06d", i);
        in.t_s = i / fps;
        in.left = frame;
        emit(in, json::object());
        progress.tick();
      }
      if (i == 0) throw_bad_input(video, "no frames could be read");
    } else {
      InputOptions io;
      io.rig = rig_path;
      Inputs frames = open_inputs({input}, io);
      const bool dataset = frames.kind() == Inputs::Kind::dataset;
      std::optional<Rig> rig;
      std::string rig_loaded;
      if (dataset && frames.dataset()->stereo) {
        const std::string rp = rig_for(rig_path, frames.dataset()->rig_path.value_or(fs::path()).string());
        if (rp.empty()) throw_bad_input(input, "stereo dataset without rig.yaml: give --rig");
        rig = load_stereo_rig(rp);
        rig_loaded = rp;
        if (inputs.size() == 1) inputs.push_back(rp);
      }
      if (dataset) tracker = make_tracker(rig ? std::optional(StereoGeometry::from_rig(*rig)) : std::nullopt);
      Rectifier rectify;
      Progress progress("track", frames.size());
      long last_number = -1;
      cv::Size first_size;
      while (auto f = frames.next()) {
        if (interrupted()) break;
        FrameInput in;
        in.name = f->name;
        if (f->record.contains("t") && f->record["t"].is_number()) in.t_s = f->record["t"].get<double>();
        const cv::Mat left = read_image(f->left, 1);
        const PipelineRecord pr{f->record};
        if (dataset) {
          if (numeric_name(f->name)) {
            const long n = std::stol(f->name);
            if (last_number >= 0 && n > last_number + 1) {
              in.gap = true;
              spdlog::warn("{}: {} frame(s) missing before this one", f->name, n - last_number - 1);
            }
            last_number = n;
            if (in.t_s < 0) in.t_s = double(n) / opt.fps;
          }
          if (first_size.empty()) first_size = left.size();
          check_size(left.size(), first_size, f->left.string(), "earlier frames are",
                     "frames of one sequence must not change size");
        }
        const bool have_right = !f->right.empty();
        const bool stereo = dataset ? bool(rig) : !f->rig.empty() && (have_right || !pr.str("disparity").empty());
        if (stereo) {
          if (!dataset && f->rig.string() != rig_loaded) {
            rig = load_stereo_rig(f->rig);
            rig_loaded = f->rig.string();
            rectify.maps.reset();
          }
          if (!tracker) tracker = make_tracker(StereoGeometry::from_rig(*rig));
          rectify(*rig, left, have_right ? read_image(f->right, 1) : left, dataset ? f->left.string() : in.name,
                  in.left, in.right);
          if (!have_right) in.right.release();
          if (dataset) in.disparity = load_disparity(f->name);
          else if (!pr.str("disparity").empty()) in.disparity = read_disparity(pr.str("disparity"));
        } else {
          if (!tracker) tracker = make_tracker(std::nullopt);
          in.left = left;
        }
        emit(in, dataset ? json::object() : f->record);
        if (dataset) progress.tick();
      }
      if (!tracker) throw_bad_input("stdin", "no records");
    }
    if (interrupted()) return int(ExitCode::interrupted);  // the output file is discarded
    out.close();
    return 0;
  });
}
