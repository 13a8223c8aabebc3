// binocle-stripes: sub-pixel laser centre lines, stereo matching and laser triangulation.
#include <iostream>

#include <CLI/CLI.hpp>

#include "common/tool.hpp"
#include "binocle/error.hpp"
#include "binocle/stripes_job.hpp"

using namespace binocle;

namespace {

const char* kDescription = R"(Finds laser stripes to a fraction of a pixel and turns them into 3D points.

Input: a mono image (rig with laser_planes), a stereo pair (raw + rig with rectification, or
--rectified), optionally the same frame with lasers off; a dataset directory (left/ right/
left_off/ right_off/ rig.yaml frames.jsonl); or '-' for JSON Lines records on stdin
({"frame", "left", "right", "left_off", "right_off", "rig", "lasers"}).
Output: one JSON line per frame on stdout (or -o), format binocle.stripes/1 with stripes,
crossings, pairs (stereo) and points3d in mm; --ply and --overlay write the points and a picture
(files for one frame, directories for sequences). No stripe is a valid, empty result.

Examples:
  binocle-stripes --rig rig.yaml left.png right.png --ply pts.ply --overlay lines.png
  binocle-stripes --rig mono.yaml --segmentation red --grid 9 scan.jpg
  binocle-stripes data/corridor_door --ply out/ply --overlay out/png -o stripes.jsonl
  binocle-rectify --rig rig.yaml data/door -o rect | binocle-stripes - | binocle-measure -
Exit codes: 0 ok, 2 usage, 3 bad input (unreadable image, size mismatch, rig without
rectification for raw stereo, mono without a laser plane).)";

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{kDescription, "binocle-stripes"};
  add_common_flags(app);
  StripesPaths p;
  std::string method, segmentation, orientation, channel;
  ConfigFlags cfg;
  StripesJobOptions o;
  app.add_option("inputs", p.inputs, "LEFT [RIGHT] images, a dataset directory, or - (records on stdin)");
  app.add_option("--rig", p.rig, "Rig YAML (rectification for stereo, laser_planes for mono)");
  app.add_option("--left-off", p.left_off, "Left (or mono) image with the lasers off (difference segmentation)");
  app.add_option("--right-off", p.right_off, "Right image with the lasers off");
  app.add_flag("--rectified", o.rectified, "The stereo images are already rectified with the rig");
  app.add_option("-o,--output", p.output, "JSON Lines output file (- = stdout)")->capture_default_str();
  app.add_option("--ply", p.ply, "PLY of the 3D points (a directory for sequences)");
  app.add_option("--overlay", p.overlay, "PNG with the centre lines drawn (a directory for sequences)");
  add_config_flags(app, cfg);
  app.add_option("--method", method, "Centre line: centroid, gaussian (default) or steger");
  app.add_option("--segmentation", segmentation, "auto (default: the laser-off difference/ratio, else the laser colour estimated from a colour image, else brightness), brightness, red, green (HSV), chroma, difference or ratio (on-off over off: albedo-free)");
  app.add_option("--orientation", orientation, "horizontal, vertical or both (default)");
  app.add_option("--channel", channel, "Channel of a colour image: max (default), gray, red, green, blue");
  app.add_option("--threshold", o.stripes.threshold, "Stripe threshold, grey levels (0 = automatic)");
  app.add_option("--grid", o.stripes.grid_k, "Seed 004's k x k grid segmentation (1 = full resolution)");
  app.add_option("--median", o.stripes.median_ksize, "Median filter aperture (0, 3, 5)");
  app.add_flag("--clahe", o.stripes.clahe, "CLAHE on the response");
  app.add_option("--tophat", o.stripes.tophat_px, "Background subtraction: top-hat size, px (0 = off)");
  app.add_option("--max-width", o.stripes.max_width_px, "Widest stripe, px");
  app.add_option("--min-disparity", o.stereo.min_disparity_px, "Smallest disparity, px");
  app.add_option("--max-disparity", o.stereo.max_disparity_px, "Largest disparity, px");
  app.add_option("--min-range", o.mono.min_range_mm, "Mono: nearest depth, mm");
  app.add_option("--max-range", o.mono.max_range_mm, "Mono: farthest depth, mm");

  return tool_main(app, argc, argv, [&]() -> int {
    apply_config(app, cfg, to_json(o), [&](const json& j) { from_json(j, o, cfg.path); });
    if (!method.empty()) o.stripes.method = centre_method_from_string(method);
    if (!segmentation.empty()) o.stripes.segmentation = segmentation_from_string(segmentation);
    if (!orientation.empty()) o.stripes.orientation = stripe_orientation_from_string(orientation);
    if (!channel.empty()) o.stripes.channel = channel;
    std::string why;
    if (!o.validate(&why)) throw option_error(app, cfg, why);
    if (cfg.dump) {
      std::cout << to_json(o).dump(2) << "\n";
      return 0;
    }
    if (p.inputs.empty()) throw Error(ExitCode::usage, "no input (an image, a pair, a dataset directory or -)");
    if (p.inputs.size() > 2) throw Error(ExitCode::usage, "at most two images (LEFT RIGHT)");

    run_stripes(o, p);
    return 0;
  });
}
