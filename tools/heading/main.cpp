// binocle-heading: corridor heading from the vanishing point, per image or per frame.
#include <iostream>

#include <CLI/CLI.hpp>
#include <opencv2/imgcodecs.hpp>
#include <spdlog/spdlog.h>

#include "common/tool.hpp"
#include "binocle/error.hpp"
#include "binocle/heading.hpp"
#include "binocle/inputs.hpp"
#include "binocle/rig.hpp"

using namespace binocle;

int main(int argc, char** argv) {
  CLI::App app{
      "Corridor heading from the dominant vanishing point of one image, the left images of a dataset,\n"
      "or pipeline records on stdin (-). Prints one JSON record per image on stdout.\n\n"
      "Example:\n"
      "  binocle-synth data/scenes/corridor.yaml -o /tmp/c && binocle-heading /tmp/c --rig /tmp/c/rig.yaml",
      "binocle-heading"};
  add_common_flags(app);
  std::string input, rig_path, overlay_dir;
  double fov_deg = 60;
  HeadingOptions opt;
  ConfigFlags cfg;
  app.add_option("input", input, "IMAGE, DATASET directory, or - for records on stdin")->required();
  app.add_option("--rig", rig_path, "Rig YAML (left camera intrinsics, distortion, mount pitch)");
  app.add_option("--fov", fov_deg, "Without a rig: horizontal field of view, deg")->check(CLI::Range(10.0, 170.0));
  app.add_option("--overlay", overlay_dir, "Write <frame>_heading.png overlays into this directory");
  app.add_option("--min-confidence", opt.min_confidence, "Below this the heading is not to be used (found=false)");
  app.add_option("--inlier-angle", opt.inlier_angle_deg, "RANSAC inlier angle, deg");
  app.add_option("--seed", opt.seed, "RANSAC seed");
  add_config_flags(app, cfg);

  return tool_main(app, argc, argv, [&]() -> int {
    const auto options_json = [&] {
      json j = opt;
      j["fov_deg"] = fov_deg;
      return j;
    };
    apply_config(app, cfg, options_json(), [&](const json& j) {
      opt = j.get<HeadingOptions>();
      fov_deg = j["fov_deg"].get<double>();
    });
    std::string why;
    if (!opt.validate(&why)) throw Error(ExitCode::usage, why);
    if (cfg.dump) {
      write_json("-", options_json());
      return 0;
    }
    InputOptions io;
    io.rig = rig_path;
    Inputs frames = open_inputs({input}, io);
    std::optional<Rig> rig;
    std::unique_ptr<HeadingEstimator> est;
    cv::Size size;
    auto estimator_for = [&](const cv::Mat& img, const std::string& name, const fs::path& rig_file) -> HeadingEstimator& {
      if (!est) {
        size = img.size();
        if (!rig_file.empty()) rig = load_rig(rig_file);
        Camera cam;
        double pitch = 0;
        if (rig) {
          check_size(size, rig->image_size, name, "the rig says");
          cam = rig->left;
          pitch = rig->mount_pitch_deg.value_or(0);
        } else {
          const double f = size.width / 2.0 / std::tan(fov_deg * M_PI / 360);
          cam.K = cv::Matx33d(f, 0, size.width / 2.0, 0, f, size.height / 2.0, 0, 0, 1);
        }
        try {
          est = std::make_unique<HeadingEstimator>(cam, rig ? rig->model : DistortionModel::plumb_bob, size, opt, pitch);
        } catch (const Error& e) {
          if (e.code() != ExitCode::bad_input) throw;
          throw_bad_input(name, e.what());
        }
      } else {
        check_size(img.size(), size, name, "earlier frames are");
      }
      return *est;
    };
    auto process = [&](json record, const std::string& frame, const fs::path& path, const fs::path& rig_file) {
      const cv::Mat img = read_image(path, cv::IMREAD_GRAYSCALE);
      HeadingEstimator& e = estimator_for(img, path.string(), rig_file);
      const HeadingResult r = e.estimate(img);
      record["format"] = "binocle.heading/1";
      record["frame"] = frame;
      record["heading"] = r.to_json();
      if (!overlay_dir.empty()) {
        const fs::path out = file_in_dir(overlay_dir, frame, "_heading.png", path.string());
        write_image(out, draw_heading(e.undistort(img), r));
        record["heading_overlay"] = out.string();
      }
      record["meta"] = meta_json({path.string()});
      write_stdout(record.dump() + "\n");
    };
    while (auto f = frames.next())
      process(frames.kind() == Inputs::Kind::records ? f->record : json::object(), f->name, f->left, f->rig);
    return 0;
  });
}
