#include "binocle/scanning.hpp"

#include <cmath>
#include <map>

#include "binocle/error.hpp"

namespace binocle {

std::string to_string(ScanMode m) {
  switch (m) {
    case ScanMode::patrol: return "patrol";
    case ScanMode::halt: return "halt";
    case ScanMode::focused: return "focused";
    case ScanMode::measured: return "measured";
  }
  return "patrol";
}

bool ScanOptions::validate(std::string* why) const {
  auto fail = [&](const char* w) {
    if (why) *why = w;
    return false;
  };
  if (!(patrol_pan_min_deg < patrol_pan_max_deg)) return fail("patrol_pan_min_deg must be < patrol_pan_max_deg");
  if (!(patrol_step_deg > 0)) return fail("patrol_step_deg must be > 0");
  if (!(discontinuity_mm > 0)) return fail("discontinuity_mm must be > 0");
  if (!(focused_step_deg > 0 && focused_half_width_deg > 0)) return fail("focused raster must have positive size and step");
  if (halt_frames < 0) return fail("halt_frames must be >= 0");
  if (!(min_jump_ratio >= 0)) return fail("min_jump_ratio must be >= 0");
  return true;
}

json ScanCommand::to_json() const {
  return json{{"mode", to_string(mode)}, {"pan_deg", pan_deg}, {"tilt_deg", tilt_deg},
              {"robot_may_move", robot_may_move}, {"measurement_ready", measurement_ready}};
}

Discontinuity find_discontinuity(const std::vector<cv::Vec4f>& pts, const ScanOptions& opt) {
  Discontinuity best;
  for (size_t i = 1; i < pts.size(); ++i) {
    if (pts[i][3] != pts[i - 1][3]) continue;  // different stripes
    const double z0 = pts[i - 1][2], z1 = pts[i][2];
    if (std::min(z0, z1) < opt.min_range_mm || std::max(z0, z1) > opt.max_range_mm) continue;
    const double jump = std::abs(z1 - z0);
    if (jump < opt.discontinuity_mm || jump <= best.jump_mm) continue;
    if (opt.min_jump_ratio > 0) {
      // The steps beside this one on the same stripe; a lone pair says nothing about an edge.
      double local = -1;
      if (i >= 2 && pts[i - 2][3] == pts[i][3]) local = std::max(local, double(std::abs(pts[i - 1][2] - pts[i - 2][2])));
      if (i + 1 < pts.size() && pts[i + 1][3] == pts[i][3])
        local = std::max(local, double(std::abs(pts[i + 1][2] - pts[i][2])));
      if (local < 0 || jump < opt.min_jump_ratio * local) continue;
    }
    best.found = true;
    best.jump_mm = jump;
    const auto& a = z0 < z1 ? pts[i - 1] : pts[i];
    const auto& b = z0 < z1 ? pts[i] : pts[i - 1];
    best.near_point = {a[0], a[1], a[2]};
    best.far_point = {b[0], b[1], b[2]};
  }
  return best;
}

ActiveScanner::ActiveScanner(ScanOptions options) : opt_(options) {
  std::string why;
  if (!opt_.validate(&why)) throw_bad_input("", "scan options: " + why);
  pan_ = opt_.patrol_pan_min_deg;
}

cv::Vec2d ActiveScanner::angles_toward(const cv::Point3d& p) const {
  const cv::Point3d d = p - cv::Point3d(opt_.origin_mm);
  const double pan = std::atan2(d.x, d.z);
  const double tilt = std::atan2(d.y, std::hypot(d.x, d.z));  // > 0 down, as the servos
  return {pan * 180 / M_PI, tilt * 180 / M_PI};
}

ScanCommand ActiveScanner::update(const std::vector<cv::Vec4f>& points) {
  ScanCommand cmd;
  switch (mode_) {
    case ScanMode::patrol: {
      // Stripes come ordered along each stripe; look for a jump.
      const Discontinuity d = find_discontinuity(points, opt_);
      if (d.found) {
        mode_ = ScanMode::halt;
        roi_ = d.near_point;
        halt_count_ = 0;
        collected_.clear();
        const cv::Vec2d a = angles_toward(roi_);
        raster_center_pan_ = a[0];
        tilt_ = a[1];
        break;
      }
      pan_ += direction_ * opt_.patrol_step_deg;
      if (pan_ > opt_.patrol_pan_max_deg || pan_ < opt_.patrol_pan_min_deg) {
        direction_ = -direction_;
        pan_ = std::clamp(pan_, opt_.patrol_pan_min_deg, opt_.patrol_pan_max_deg);
      }
      break;
    }
    case ScanMode::halt:
      if (++halt_count_ >= opt_.halt_frames) {
        mode_ = ScanMode::focused;
        raster_pos_ = -opt_.focused_half_width_deg;
        pan_ = raster_center_pan_ + raster_pos_;
      }
      break;
    case ScanMode::focused:
      collected_.insert(collected_.end(), points.begin(), points.end());
      raster_pos_ += opt_.focused_step_deg;
      if (raster_pos_ > opt_.focused_half_width_deg + 1e-9) {
        mode_ = ScanMode::measured;
      } else {
        pan_ = raster_center_pan_ + raster_pos_;
      }
      break;
    case ScanMode::measured:
      // The caller has had one frame to use collected(); resume patrolling.
      mode_ = ScanMode::patrol;
      pan_ = std::clamp(raster_center_pan_, opt_.patrol_pan_min_deg, opt_.patrol_pan_max_deg);
      break;
  }
  cmd.mode = mode_;
  cmd.pan_deg = pan_;
  cmd.tilt_deg = mode_ == ScanMode::patrol ? 0.0 : tilt_;
  cmd.robot_may_move = mode_ == ScanMode::patrol || mode_ == ScanMode::measured;
  cmd.measurement_ready = mode_ == ScanMode::measured;
  return cmd;
}

}  // namespace binocle
