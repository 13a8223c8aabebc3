// The robot's actuators behind the live loop's Actuators interface: motors and laser servos over
// serial ports, or nothing (dry run).
#pragma once
#include <memory>
#include <vector>

#include "binocle/devices.hpp"
#include "binocle/live.hpp"

namespace binocle {

// Actuators over serial ports: motors (line protocol) and optional laser servos (parked at 0 deg).
// Channel map: laser k's pan servo is laser_channels[2k], its tilt servo laser_channels[2k+1];
// with no channels given, pan = 2k and tilt = 2k+1.
class SerialActuators : public Actuators {
 public:
  SerialActuators(std::unique_ptr<MotorDriver> motors, std::unique_ptr<ServoController> servos,
                  std::vector<int> laser_channels);
  void stop() override;
  void drive(double speed, double turn_percent) override;
  void park_lasers() override;
  void aim_lasers(const std::vector<LaserAim>& aims) override;  // pan then tilt per laser

 private:
  std::unique_ptr<MotorDriver> motors_;
  std::unique_ptr<ServoController> servos_;
  std::vector<int> channels_;
  int aimed_lasers_ = 0;  // with default channels: how many lasers to park
};

// Drives nothing; remembers the last command (for --dry-run and records).
class DryRunActuators : public Actuators {
 public:
  void stop() override { speed_ = 0, turn_ = 0; }
  void drive(double speed, double turn_percent) override { speed_ = speed, turn_ = turn_percent; }
  void park_lasers() override {
    for (auto& a : aims_) a = LaserAim{};
  }
  void aim_lasers(const std::vector<LaserAim>& aims) override { aims_ = aims; }
  double speed() const { return speed_; }
  double turn_percent() const { return turn_; }
  const std::vector<LaserAim>& aims() const { return aims_; }

 private:
  double speed_ = 0, turn_ = 0;
  std::vector<LaserAim> aims_;
};

}  // namespace binocle
