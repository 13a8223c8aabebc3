// The simulator standing in for the robot in `binocle-avoid live --sim`: both cameras and the
// actuators, in closed loop (the commanded motion moves the rendered rig).
#pragma once
#include <memory>
#include <vector>

#include <opencv2/core/affine.hpp>

#include "binocle/io.hpp"
#include "binocle/laser_geometry.hpp"
#include "binocle/live.hpp"
#include "binocle/rig.hpp"

namespace binocle {

// The simulator as both cameras and the robot: each pair is rendered at the current rig pose;
// drive() integrates the pose (unicycle model) over the frame interval; aim_lasers() sets the
// servo-steered lasers of the next rendered frame (parked: 0 deg; before any aim: the scene's script).
class SimulatedRobot {
 public:
  // supersample 0 = the scene's render.supersample.
  SimulatedRobot(const fs::path& scene, uint64_t seed, double max_speed_mm_s = 300, double max_turn_deg_s = 45,
                 int supersample = 0);
  ~SimulatedRobot();
  const Rig& rig() const;
  std::unique_ptr<CameraSource> left_source();
  std::unique_ptr<CameraSource> right_source();
  Actuators& actuators();
  cv::Affine3d pose() const;  // world_from_left_camera
  double render_ms_total() const;
  double frame_interval_s() const;  // 1 / the scene's fps (what drive() integrates over)
  std::vector<LaserMount> laser_mounts() const;  // the scene's servo-steered lasers
  // True laser planes (left camera frame) of the last rendered frame, lasers that are on.
  std::vector<cv::Vec4d> laser_planes() const;
  json last_record() const;  // frames.jsonl record of the last rendered frame

  struct Impl;

 private:
  std::shared_ptr<Impl> impl_;
};

}  // namespace binocle
