// binocle-measure's two paths as library calls (docs/formats.md#binocle-measure): obstacles from a
// rectified disparity map (seeds 001, 002) or from laser points (seeds 000, 004).
#pragma once
#include <string>

#include "binocle/io.hpp"
#include "binocle/jamb_edges.hpp"
#include "binocle/laser_measure.hpp"
#include "binocle/laser_scanner.hpp"
#include "binocle/obstacles.hpp"

namespace binocle::measure {

struct Options {
  obstacles::Options obstacles;  // disparity path
  laser::Options laser;          // laser points path
  laser::ScannerOptions scanner; // mono records (seed 004's fixed lasers)
  laser::JambImageOptions jamb_image;  // jamb thickness from an image (--image)
  std::string depth_model;       // a binocle.depth_model/1 file instead of the rig's Q; "" = Q
  std::string right_image;       // laser path: the right image of the --image pose ("" = none)
  bool no_scanner = false;       // mono records like stereo ones
  bool validate(std::string* why) const;
};
// The one field list of --dump-config / --config (the files named above are inputs, not options).
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(Options, obstacles, laser, scanner, jamb_image, no_scanner)

// What one binocle-measure run reads and writes (docs/formats.md#binocle-measure).
struct Paths {
  std::string input;          // DISP.pfm | DISP.png | "-" (JSON Lines records on stdin)
  std::string points;         // laser mode: a points JSON
  std::string rig, left, right;  // right: the rectified right image (with left, disparity mode)
  std::string image;          // laser mode: the left image the stripes came from (jamb edges)
  std::string output = "-", overlay, grid;  // with input "-": overlay and grid name directories
};

// The whole run: with input "-" every record gains our fields and is written to `output` as it
// comes; else one binocle.obstacles/1 or binocle.laser_obstacles/1 record (with meta) is written.
void run(const Options& o, const Paths& p);

// Obstacles of one disparity map with its rig; `left`/`right` (rectified) place the widths' edges
// when `left_for_widths`, else `left` is only drawn on; `overlay`/`grid` PNGs written when named.
// The result record's fields (binocle.obstacles/1 without format and meta).
json run_disparity(const Options& a, const std::string& disp_path, const std::string& rig_path,
                   const std::string& left_path, const std::string& right_path, const std::string& overlay,
                   const std::string& grid, bool left_for_widths);

// Obstacles of a laser points record (`name` in errors); `image_path`: jamb edges from that image.
// `allow_empty`: a record with an empty points3d is an empty result (a stream's frame), not bad input.
json run_points(const Options& a, const json& record, const std::string& name, const std::string& rig_path,
                const std::string& image_path, bool allow_empty = false);

}  // namespace binocle::measure
