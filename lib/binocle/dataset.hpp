// Dataset directories (docs/formats.md#dataset-directory):
//   left/ right/     images; left and right pair by identical file name (mono: left/ only)
//   rig.yaml         optional calibration
//   frames.jsonl     optional per-frame records ({"frame": name, "t": seconds, "servo_deg": [...], ...})
//   truth/           simulator ground truth: <frame>.json, <frame>_depth.pfm, <frame>_disp.pfm
// and the pipeline record that tools exchange on stdin/stdout.
#pragma once
#include <optional>
#include <string>
#include <vector>

#include "binocle/io.hpp"

namespace binocle {

struct Frame {
  int index = 0;
  std::string name;  // file stem, e.g. "000012"
  fs::path left, right;  // right empty for mono
  json record = json::object();  // the frames.jsonl record of this frame, if any
};

struct Dataset {
  fs::path root;
  std::optional<fs::path> rig_path;
  std::vector<Frame> frames;
  bool stereo = false;
  fs::path truth_dir() const { return root / "truth"; }
};

// Lists image files (png, jpg, jpeg, bmp, tif, tiff, pgm, ppm) in a directory, or matching a
// glob pattern, sorted by name. Throws bad_input when nothing matches.
std::vector<fs::path> list_images(const std::string& dir_or_glob);

// Opens a dataset directory; throws bad_input on an empty or unpaired one (naming the file
// without a partner).
Dataset open_dataset(const fs::path& root);

// Pairs two image lists by file name; unpaired names -> bad_input naming the first of them.
std::vector<std::pair<fs::path, fs::path>> pair_by_name(const std::vector<fs::path>& left,
                                                        const std::vector<fs::path>& right);

// The pipeline record a tool prints per frame on stdout and the next tool reads on stdin.
// Known fields (all optional, paths absolute or relative to the working directory):
//   frame, left, right, rig, disparity, depth, obstacles, stripes, ...
struct PipelineRecord {
  json j = json::object();
  std::string str(const std::string& key) const;  // "" when missing
  bool has(const std::string& key) const { return j.contains(key) && !j[key].is_null(); }
};

}  // namespace binocle
