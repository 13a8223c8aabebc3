// One frame of binocle-stripes: segmentation and centre lines in one or both images, then
// stereo matching and triangulation, or mono ray-plane triangulation; the JSON record
// (format "binocle.stripes/1", docs/formats.md#binocle-stripes), the point cloud and the overlay.
#pragma once
#include <optional>
#include <string>
#include <vector>

#include "binocle/io.hpp"
#include "binocle/rig.hpp"
#include "binocle/stripes.hpp"
#include "binocle/triangulation.hpp"

namespace binocle {

struct StripesJobOptions {
  StripeOptions stripes;
  StereoMatchOptions stereo;
  MonoOptions mono;
  bool rectified = false;  // stereo input images are already rectified with the rig
  bool validate(std::string* why) const;
};
json to_json(const StripesJobOptions& o);
void from_json(const json& j, StripesJobOptions& o, const std::string& name_for_errors);

struct StripesFrame {
  std::string name;
  cv::Mat left, right;           // right empty: mono
  cv::Mat left_off, right_off;   // optional laser-off frames
  std::vector<cv::Vec4d> planes; // laser planes of this frame (empty: the rig's laser_planes)
  std::string left_path = "left", right_path = "right";  // for error messages
};

struct StripesFrameResult {
  StripeSet left, right;  // in the input images' pixel frames
  StereoResult stereo;
  MonoResult mono;
  bool is_stereo = false;
  json record;            // the per-frame JSON object (without meta)
  PointCloud cloud;
  cv::Mat overlay;        // left (and right, side by side) with the centre lines drawn
};

// Throws bad_input for a stereo pair of different sizes, a raw stereo pair and a rig without
// rectification, a mono frame without a laser plane, or a missing rig.
StripesFrameResult run_stripes_frame(const Rig* rig, const StripesFrame& frame, const StripesJobOptions& o);

// What one binocle-stripes run reads and writes.
struct StripesPaths {
  std::vector<std::string> inputs;  // LEFT [RIGHT] | DATASET_DIR | - (docs/formats.md "Inputs")
  std::string rig;                  // --rig: wins over the records' and the dataset's
  std::string left_off, right_off;  // laser-off images of a single LEFT [RIGHT] frame
  std::string output = "-";         // JSON Lines
  std::string ply, overlay;         // files for one frame, directories for sequences; "" = none
};

// Every frame of the input through run_stripes_frame: one record per frame (with meta) written to
// `output` as it comes, its PLY and overlay beside it; stops between frames when interrupted.
void run_stripes(const StripesJobOptions& o, const StripesPaths& p);

// Laser planes of the lasers that are on in a frames.jsonl record ({"lasers": [{"on", "plane"}]}).
// A plane that is not four finite numbers or has a zero normal is bad_input naming `where`.
std::vector<cv::Vec4d> planes_from_record(const json& record, const std::string& where = "record");

}  // namespace binocle
