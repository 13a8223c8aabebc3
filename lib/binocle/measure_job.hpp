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
  laser::JambImageOptions jamb;  // jamb thickness from an image (--image)
  std::string depth_model;       // a binocle.depth_model/1 file instead of the rig's Q; "" = Q
  std::string right_image;       // laser path: the right image of the --image pose ("" = none)
  bool no_scanner = false;       // mono records like stereo ones
};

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
