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
  if (side_points < 1) return fail("side_points must be >= 1");
  if (!(floor_d_mm >= 0)) return fail("floor_d_mm must be >= 0 (0 = no floor)");
  if (floor_d_mm > 0 && std::abs(cv::norm(floor_normal) - 1) > 1e-6) return fail("floor_normal must be a unit vector");
  if (!(focused_min_height_mm < focused_max_height_mm)) return fail("focused_min_height_mm must be < focused_max_height_mm");
  if (!(roi_depth_mm >= 0)) return fail("roi_depth_mm must be >= 0");
  return true;
}

json ScanCommand::to_json() const {
  return json{{"mode", to_string(mode)}, {"pan_deg", pan_deg}, {"tilt_deg", tilt_deg},
              {"robot_may_move", robot_may_move}, {"measurement_ready", measurement_ready}};
}

std::vector<Discontinuity> find_discontinuities(const std::vector<cv::Vec4f>& pts, const ScanOptions& opt) {
  std::vector<Discontinuity> out;
  const bool floor = opt.floor_d_mm > 0;
  for (size_t i = 1; i < pts.size(); ++i) {
    if (pts[i][3] != pts[i - 1][3]) continue;  // different stripes
    const double z0 = pts[i - 1][2], z1 = pts[i][2];
    // The near side within range; the far side may be anything beyond (e.g. through a doorway).
    if (std::min(z0, z1) < opt.min_range_mm || std::min(z0, z1) > opt.max_range_mm) continue;
    const double jump = std::abs(z1 - z0);
    if (jump < opt.discontinuity_mm) continue;
    if (opt.min_jump_ratio > 0) {
      // The steps beside this one on the same stripe (up to side_points each side, at least one);
      // a lone pair says nothing about an edge, and interleaved surfaces (mismatches) step as much.
      double local = -1;
      for (int k = 1; k <= std::max(1, opt.side_points); ++k) {
        if (i >= size_t(k) + 1 && pts[i - k - 1][3] == pts[i][3])
          local = std::max(local, double(std::abs(pts[i - k][2] - pts[i - k - 1][2])));
        if (i + size_t(k) < pts.size() && pts[i + k][3] == pts[i][3])
          local = std::max(local, double(std::abs(pts[i + k][2] - pts[i + k - 1][2])));
      }
      if (local < 0 || jump < opt.min_jump_ratio * local) continue;
    }
    const auto& a = z0 < z1 ? pts[i - 1] : pts[i];
    const auto& b = z0 < z1 ? pts[i] : pts[i - 1];
    Discontinuity d;
    d.found = true;
    d.jump_mm = jump;
    d.near_point = {a[0], a[1], a[2]};
    d.far_point = {b[0], b[1], b[2]};
    // Obstacle-like: the near side stands above the floor.
    if (floor && opt.floor_d_mm - opt.floor_normal.dot(cv::Vec3d(d.near_point)) < opt.min_obstacle_height_mm) continue;
    out.push_back(d);
  }
  return out;
}

Discontinuity find_discontinuity(const std::vector<cv::Vec4f>& pts, const ScanOptions& opt) {
  Discontinuity best;
  for (const auto& d : find_discontinuities(pts, opt))
    if (d.jump_mm > best.jump_mm) best = d;
  return best;
}

cv::Vec2d ScanCommand::aim_for_roll(double roll_deg) const {
  const double r = roll_deg * M_PI / 180;
  if (std::abs(std::cos(r)) >= std::abs(std::sin(r))) return {horizontal_pan_deg, horizontal_tilt_deg};
  return {pan_deg, tilt_deg};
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

// The tilt that makes a horizontal fan level with the floor (0 without a floor): from a pitched
// rig a fan at tilt 0 meets the floor at grazing incidence a few metres ahead, where it gives no
// stripe; level, it crosses what stands on the floor and, through an opening, what lies behind.
double ActiveScanner::level_tilt_deg() const {
  if (opt_.floor_d_mm <= 0) return 0.0;
  return -std::atan2(opt_.floor_normal[2], opt_.floor_normal[1]) * 180 / M_PI;
}

// Aims for the current raster position: fans closer to vertical pan (pan_), the others tilt from
// the top of the height range down to its bottom as the raster advances.
void ActiveScanner::aim_focused() {
  const double start = roi_pan_min_ - opt_.focused_half_width_deg, end = roi_pan_max_ + opt_.focused_half_width_deg;
  pan_ = start + raster_pos_;
  const double a = end > start ? std::clamp(raster_pos_ / (end - start), 0.0, 1.0) : 0.5;
  if (opt_.floor_d_mm > 0) {
    h_pan_ = 0.5 * (opt_.patrol_pan_min_deg + opt_.patrol_pan_max_deg);  // wide already, as in PATROL
    h_tilt_ = h_tilt_lo_ + a * (h_tilt_hi_ - h_tilt_lo_);
  } else {
    h_pan_ = pan_, h_tilt_ = tilt_;
  }
}

void ActiveScanner::start_halt(const cv::Point3d& roi, const std::vector<cv::Point3d>& edges) {
  mode_ = ScanMode::halt;
  roi_ = roi;
  halt_count_ = 0;
  collected_.clear();
  const cv::Vec2d a = angles_toward(roi_);
  raster_center_pan_ = a[0];
  tilt_ = a[1];
  // The region: every jump edge at about the depth of the nearest (both jambs of a door).
  roi_pan_min_ = roi_pan_max_ = a[0];
  for (const auto& e : edges) {
    const double p = angles_toward(e)[0];
    roi_pan_min_ = std::min(roi_pan_min_, p), roi_pan_max_ = std::max(roi_pan_max_, p);
  }
  if (opt_.region_includes_heading) {
    const double h = 0.5 * (opt_.patrol_pan_min_deg + opt_.patrol_pan_max_deg);
    roi_pan_min_ = std::min(roi_pan_min_, h), roi_pan_max_ = std::max(roi_pan_max_, h);
  }
  if (opt_.floor_d_mm > 0) {
    // The point of the region at a given height above the floor.
    const cv::Vec3d n = opt_.floor_normal, X(roi_);
    const double h = opt_.floor_d_mm - n.dot(X);
    auto at = [&](double height) { return cv::Point3d(X + n * (h - height)); };
    h_tilt_lo_ = angles_toward(at(opt_.focused_max_height_mm))[1];
    h_tilt_hi_ = angles_toward(at(opt_.focused_min_height_mm))[1];
  }
  pan_ = raster_center_pan_;
  h_pan_ = pan_, h_tilt_ = tilt_;
}

void ActiveScanner::rescan(const cv::Point3d& p, double pan_min_deg, double pan_max_deg) {
  start_halt(p, {});
  roi_pan_min_ = std::min(roi_pan_min_, pan_min_deg);
  roi_pan_max_ = std::max(roi_pan_max_, pan_max_deg);
}

ScanCommand ActiveScanner::update(const std::vector<cv::Vec4f>& points) {
  ScanCommand cmd;
  bool focused_aim = false;
  switch (mode_) {
    case ScanMode::patrol: {
      // Stripes come ordered along each stripe; look for obstacle-like jumps.
      const std::vector<Discontinuity> all = suppress_ ? std::vector<Discontinuity>{} : find_discontinuities(points, opt_);
      if (!all.empty()) {
        const Discontinuity* best = &all.front();
        double zmin = 1e18;
        for (const auto& d : all) {
          if (d.jump_mm > best->jump_mm) best = &d;
          zmin = std::min(zmin, d.near_point.z);
        }
        std::vector<cv::Point3d> edges;
        for (const auto& d : all)
          if (d.near_point.z <= zmin + opt_.roi_depth_mm) edges.push_back(d.near_point);
        start_halt(best->near_point, edges);
        break;
      }
      pan_ += direction_ * opt_.patrol_step_deg;
      if (pan_ > opt_.patrol_pan_max_deg || pan_ < opt_.patrol_pan_min_deg) {
        direction_ = -direction_;
        pan_ = std::clamp(pan_, opt_.patrol_pan_min_deg, opt_.patrol_pan_max_deg);
      }
      // A horizontal fan is wide already: it stays centred on the patrol range.
      h_pan_ = 0.5 * (opt_.patrol_pan_min_deg + opt_.patrol_pan_max_deg), h_tilt_ = level_tilt_deg();
      break;
    }
    case ScanMode::halt:
      if (++halt_count_ >= opt_.halt_frames) {
        mode_ = ScanMode::focused;
        raster_pos_ = 0;
        focused_aim = true;
      }
      break;
    case ScanMode::focused: {
      collected_.insert(collected_.end(), points.begin(), points.end());
      raster_pos_ += opt_.focused_step_deg;
      const double span = roi_pan_max_ - roi_pan_min_ + 2 * opt_.focused_half_width_deg;
      if (raster_pos_ > span + 1e-9) mode_ = ScanMode::measured;
      else focused_aim = true;
      break;
    }
    case ScanMode::measured:
      // The caller has had one frame to use collected(); resume patrolling.
      mode_ = ScanMode::patrol;
      pan_ = std::clamp(raster_center_pan_, opt_.patrol_pan_min_deg, opt_.patrol_pan_max_deg);
      h_pan_ = 0.5 * (opt_.patrol_pan_min_deg + opt_.patrol_pan_max_deg), h_tilt_ = level_tilt_deg();
      break;
  }
  if (focused_aim) aim_focused();
  cmd.mode = mode_;
  cmd.pan_deg = pan_;
  cmd.tilt_deg = mode_ == ScanMode::patrol ? 0.0 : tilt_;
  cmd.horizontal_pan_deg = h_pan_;
  cmd.horizontal_tilt_deg = mode_ == ScanMode::patrol ? level_tilt_deg() : h_tilt_;
  cmd.robot_may_move = mode_ == ScanMode::patrol || mode_ == ScanMode::measured;
  cmd.measurement_ready = mode_ == ScanMode::measured;
  return cmd;
}

}  // namespace binocle
