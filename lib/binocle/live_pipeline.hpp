// What `binocle-avoid live` runs on each synchronised pair: rectify -> disparity -> obstacles ->
// maneuver, and the simulator standing in for cameras and motors (closed loop: commanded speed
// and turn move the simulated rig).
#pragma once
#include <memory>
#include <mutex>
#include <optional>

#include <opencv2/core/affine.hpp>

#include "binocle/devices.hpp"
#include "binocle/disparity.hpp"
#include "binocle/live.hpp"
#include "binocle/maneuver.hpp"
#include "binocle/obstacles.hpp"
#include "binocle/rig.hpp"
#include "binocle/scanning.hpp"

namespace binocle {

namespace synth { class Simulator; }

struct LivePipelineOptions {
  DisparityOptions disparity = realtime_preset();
  obstacles::Options obstacles;   // step_px 2 by default in live
  ManeuverOptions maneuver;
  bool rectify = true;            // false when the sources deliver rectified images
  LivePipelineOptions() { obstacles.step_px = 2; }
  bool validate(std::string* why) const;
};

// The per-pair stage. Thread-compatible (one loop thread).
class LivePipeline {
 public:
  LivePipeline(const Rig& rig, LivePipelineOptions options);
  json process(const StereoPair& pair, int64_t frame);

 private:
  Rig rig_;
  LivePipelineOptions options_;
  std::optional<RectifyMaps> maps_;
  ManeuverPlanner planner_;
};

// Actuators over serial ports: motors (line protocol) and optional laser servos (parked at 0 deg).
class SerialActuators : public Actuators {
 public:
  SerialActuators(std::unique_ptr<MotorDriver> motors, std::unique_ptr<ServoController> servos,
                  std::vector<int> laser_channels);
  void stop() override;
  void drive(double speed, double turn_percent) override;
  void park_lasers() override;

 private:
  std::unique_ptr<MotorDriver> motors_;
  std::unique_ptr<ServoController> servos_;
  std::vector<int> channels_;
};

// Drives nothing; remembers the last command (for --dry-run and records).
class DryRunActuators : public Actuators {
 public:
  void stop() override { speed_ = 0, turn_ = 0; }
  void drive(double speed, double turn_percent) override { speed_ = speed, turn_ = turn_percent; }
  void park_lasers() override {}
  double speed() const { return speed_; }
  double turn_percent() const { return turn_; }

 private:
  double speed_ = 0, turn_ = 0;
};

// The simulator as both cameras and the robot: each pair is rendered at the current rig pose;
// drive() integrates the pose (unicycle model) over the frame interval.
class SimulatedRobot {
 public:
  SimulatedRobot(const fs::path& scene, uint64_t seed, double max_speed_mm_s = 300, double max_turn_deg_s = 45);
  ~SimulatedRobot();
  const Rig& rig() const;
  std::unique_ptr<CameraSource> left_source();
  std::unique_ptr<CameraSource> right_source();
  Actuators& actuators();
  cv::Affine3d pose() const;  // world_from_left_camera
  double render_ms_total() const;

  struct Impl;

 private:
  std::shared_ptr<Impl> impl_;
};

}  // namespace binocle
