// binocle-synth: a physically honest scene simulator for ground truth (docs/formats.md#simulator).
// Scenes are YAML (cv::FileStorage) files in data/scenes/. The renderer ray-casts every pixel
// through the true (distorted) camera model with supersampling, lights surfaces with ambient
// light and line lasers (with shadows), adds shot + Gaussian noise, and writes the truth.
//
// World frame: X right, Y up, Z forward, the floor is Y = 0. The rig pose places the left camera
// in the world (position in mm, yaw/pitch/roll in degrees; pitch > 0 looks down).
// All truth in JSON is in the left camera frame (x right, y down, z forward, mm) unless a key
// says `_world`.
#pragma once
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/core/affine.hpp>

#include "binocle/io.hpp"
#include "binocle/rig.hpp"

namespace binocle::synth {

struct Scene;  // defined in synth_scene.hpp, the simulator's private part; opaque to users

// Per-laser state of one frame (servo-steered lasers of seed 000; fixed lasers ignore pan/tilt).
struct LaserState {
  double pan_deg = 0;
  double tilt_deg = 0;
  bool on = true;
};

// What may change from frame to frame; default_state() gives the scene's own script.
struct FrameState {
  int index = 0;
  double t_s = 0;
  std::vector<LaserState> lasers;               // one per scene laser
  std::optional<cv::Affine3d> rig_pose_world;   // world_from_left_camera; nullopt = scripted
};

struct RenderedFrame {
  std::string name;                   // "000000"
  cv::Mat left, right;                // CV_8UC3 BGR (right empty for a mono scene)
  cv::Mat left_off, right_off;        // the same frame with lasers off (empty without lasers)
  cv::Mat depth_left;                 // CV_32F, Z in mm in the raw left image, +inf = no surface
  cv::Mat disparity_rect;             // CV_32F, true disparity on the rectified left grid, +inf = none
  cv::Mat visible_rect;               // CV_8U, 255 = rectified-left pixel also visible in the right camera
  cv::Mat material_rect;              // CV_8U, 0 none, 1 textured, 2 textureless, 3 repetitive
  json truth;                         // truth/<name>.json (format "binocle.truth/1")
  json record;                        // the frames.jsonl record
};

// Run-time options of the simulator (binocle-synth flags); the scene file holds the rest.
struct SimOptions {
  uint64_t seed = 0;        // noise seed: same seed -> identical images (any thread count)
  int supersample = 0;      // samples per pixel side (K x K); 0 = the scene's render.supersample
  bool noise_free = false;  // true: no shot or read noise (exact 8-bit rounding of the radiance)
  bool validate(std::string* why) const;
  json to_json() const;  // the field list below
};
// The one field list of SimOptions (--dump-config, --config).
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(SimOptions, seed, supersample, noise_free)

class Simulator {
 public:
  // Throws bad_input naming the file and the offending key.
  static Simulator from_file(const fs::path& scene_yaml, uint64_t seed = 0);
  static Simulator from_file(const fs::path& scene_yaml, const SimOptions& options);
  Simulator(Simulator&&) noexcept;
  Simulator& operator=(Simulator&&) noexcept;
  ~Simulator();

  const Rig& rig() const;             // the true calibration, with rectification (alpha 0)
  int frame_count() const;            // the scene's default number of frames
  bool has_lasers() const;
  FrameState default_state(int index) const;
  RenderedFrame render(const FrameState& state) const;

  // Renders frames [0, frames) (frames < 0: the scene's count) into a dataset directory:
  // left/ right/ [left_off/ right_off/] rig.yaml frames.jsonl truth/. Atomic per file. Returns the
  // frames written: fewer than asked when interrupted() stopped it.
  int write_dataset(const fs::path& outdir, int frames = -1) const;
  // As above; `on_frame(frame, record)` runs after each frame is on disk, with the frames.jsonl
  // record whose paths are relative to outdir.
  int write_dataset(const fs::path& outdir, int frames,
                     const std::function<void(const RenderedFrame&, const json& record)>& on_frame) const;

  const std::string& scene_name() const;
  int supersample() const;
  double fps() const;
  // Projects left-camera-frame points (mm) into the raw image of a camera with the simulator's
  // own distortion model (the one it renders with); camera 0 = left, 1 = right.
  std::vector<cv::Point2d> project(int camera, const std::vector<cv::Point3d>& points_left) const;
  // Largest reprojection error (px) of the precomputed per-sample ray tables: every stored ray is
  // projected back and compared with its sample position (a self-check; should be < 1e-4 px).
  double ray_table_error_px() const;

 private:
  struct Impl;
  explicit Simulator(std::unique_ptr<Scene> scene, uint64_t seed);
  std::unique_ptr<Scene> scene_;
  uint64_t seed_ = 0;
  std::unique_ptr<Impl> impl_;  // ray tables and other precomputed state
};

}  // namespace binocle::synth
