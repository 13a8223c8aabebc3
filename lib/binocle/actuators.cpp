#include "binocle/actuators.hpp"

namespace binocle {

SerialActuators::SerialActuators(std::unique_ptr<MotorDriver> motors, std::unique_ptr<ServoController> servos,
                                 std::vector<int> laser_channels)
    : motors_(std::move(motors)), servos_(std::move(servos)), channels_(std::move(laser_channels)) {}

void SerialActuators::stop() {
  if (!motors_) return;
  try {
    motors_->stop();
  } catch (const std::exception&) {
    // Nothing more can be done from here; the caller has logged the event.
  }
}

void SerialActuators::drive(double speed, double turn_percent) {
  if (motors_) motors_->drive(speed, turn_percent);
}

void SerialActuators::park_lasers() {
  if (!servos_) return;
  std::vector<int> chans = channels_;
  if (chans.empty())
    for (int c = 0; c < 2 * aimed_lasers_; ++c) chans.push_back(c);
  for (int c : chans) {
    try {
      servos_->set_angle(c, 0.0);
    } catch (const std::exception&) {
    }
  }
}

void SerialActuators::aim_lasers(const std::vector<LaserAim>& aims) {
  if (!servos_) return;
  for (size_t k = 0; k < aims.size(); ++k) {
    const size_t pan = 2 * k, tilt = 2 * k + 1;
    if (!channels_.empty() && tilt >= channels_.size()) break;  // lasers without channels are not driven
    servos_->set_angle(channels_.empty() ? int(pan) : channels_[pan], aims[k].pan_deg);
    servos_->set_angle(channels_.empty() ? int(tilt) : channels_[tilt], aims[k].tilt_deg);
  }
  if (channels_.empty()) aimed_lasers_ = std::max(aimed_lasers_, int(aims.size()));
}

}  // namespace binocle
