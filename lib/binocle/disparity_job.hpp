// binocle-disparity's run as a library call (docs/formats.md#binocle-disparity): every frame of the
// input (a pair, a dataset, records) matched, its maps written, one record per frame on stdout.
#pragma once
#include <string>
#include <vector>

#include "binocle/disparity.hpp"

namespace binocle {

struct DisparityPaths {
  std::vector<std::string> inputs;  // LEFT RIGHT | DATASET_DIR | - (docs/formats.md "Inputs")
  std::string rig;                  // --rig: wins over the records' and the dataset's
  bool rectify = false;             // the images are raw: rectify them with the rig first
  // Output files for one pair; directories of <frame>_... files for a sequence. "" = not written
  // (output is required).
  std::string output, png16, color, confidence, depth, ply, fill, fill_mask;
};

// The preset's options: "" or "default", "accurate", "realtime".
DisparityOptions disparity_preset(const std::string& name);

// Usage errors of the paths: no input, no output, --fill-mask without --fill, --depth/--ply of a
// pair without a rig, an image output that is not a PNG.
void check_paths(const DisparityPaths& p);

// Matches every frame and writes one binocle.disparity/1 record per frame to stdout (with meta);
// stops between frames when interrupted.
void run_disparity_frames(const DisparityOptions& o, const DisparityPaths& p);

}  // namespace binocle
