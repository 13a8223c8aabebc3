#include "binocle/live_pipeline.hpp"

#include <algorithm>

#include <opencv2/imgproc.hpp>

#include "binocle/error.hpp"
#include "binocle/io.hpp"
#include "binocle/image_size.hpp"

namespace binocle {

bool LivePipelineOptions::validate(std::string* why) const {
  std::string w;
  if (!disparity.validate(&w)) {
    if (why) *why = "disparity: " + w;
    return false;
  }
  if (!obstacles.validate(&w)) {
    if (why) *why = "obstacles: " + w;
    return false;
  }
  if (!maneuver.validate(&w)) {
    if (why) *why = "maneuver: " + w;
    return false;
  }
  if (!(full_speed_mm_s > 0) || !(full_turn_deg_s >= 0)) {
    if (why) *why = full_speed_mm_s > 0 ? "full_turn_deg_s: must be >= 0" : "full_speed_mm_s: must be > 0";
    return false;
  }
  if (!(frame_interval_s >= 0)) {
    if (why) *why = "frame_interval_s: must be >= 0 (0: from the frames' stamps)";
    return false;
  }
  if (!(jamb_max_turn_deg >= 0)) {
    if (why) *why = "jamb_max_turn_deg: must be >= 0";
    return false;
  }
  if (lasers) {
    auto fail = [&](const char* stage) {
      if (why) *why = std::string(stage).append(": ").append(w);
      return false;
    };
    if (!stripes.validate(&w)) return fail("stripes");
    if (!scan.validate(&w)) return fail("scan");
    if (!laser.validate(&w)) return fail("laser");
    if (!jamb_image.validate(&w)) return fail("jamb_image");
    if (laser_mounts.empty()) {
      if (why) *why = "laser_mounts: the laser path needs at least one steerable laser";
      return false;
    }
  }
  return true;
}

std::vector<cv::Vec4d> laser_planes_for(const std::vector<LaserMount>& mounts, const std::vector<LaserAim>& aims) {
  std::vector<cv::Vec4d> out;
  for (size_t k = 0; k < mounts.size(); ++k) {
    const LaserAim a = k < aims.size() ? aims[k] : LaserAim{};
    out.push_back(laser_geometry(mounts[k], a.pan_deg, a.tilt_deg).plane());
  }
  return out;
}

std::vector<cv::Vec4f> order_along_lasers(const std::vector<cv::Vec3d>& points, const std::vector<cv::Vec4d>& planes,
                                          double max_mm, double max_gap_deg, std::vector<int>* run_laser) {
  std::vector<std::vector<std::pair<double, cv::Vec3d>>> per(planes.size());
  for (const auto& X : points) {
    int best = -1, near = 0;
    double best_d = max_mm;
    for (size_t k = 0; k < planes.size(); ++k) {
      const cv::Vec4d& P = planes[k];
      const double d = std::abs(P[0] * X[0] + P[1] * X[1] + P[2] * X[2] - P[3]);
      near += d <= max_mm;
      if (d <= best_d) best = int(k), best_d = d;
    }
    // Near where two fans cross a point cannot be told apart: interleaved in the wrong line it
    // would look like a depth edge.
    if (best < 0 || near > 1 || X[2] <= 0) continue;
    // A fan closer to horizontal (normal mostly along y) runs along x in the image, i.e. along the
    // rectified rows, where stereo depth is ambiguous: a wrong match lands on the same ray, still
    // near the plane (which nearly contains the rays). Its depth is the ray's meeting with the plane.
    const cv::Vec4d& P = planes[size_t(best)];
    const bool horizontal = std::abs(P[1]) >= std::abs(P[0]);
    cv::Vec3d Y = X;
    if (horizontal) {
      const double nx = P[0] * X[0] + P[1] * X[1] + P[2] * X[2];
      if (std::abs(nx) > 1e-9 && P[3] / nx > 0) Y = X * (P[3] / nx);
    }
    const double key = horizontal ? std::atan2(Y[0], Y[2]) : std::atan2(Y[1], Y[2]);
    per[size_t(best)].push_back({key, Y});
  }
  std::vector<cv::Vec4f> out;
  const double max_gap = max_gap_deg * M_PI / 180;
  int run = -1;
  if (run_laser) run_laser->clear();
  for (size_t k = 0; k < per.size(); ++k) {
    auto& line = per[k];
    std::sort(line.begin(), line.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    for (size_t i = 0; i < line.size(); ++i) {
      // Unlit or unmatched samples are no depth edge: a gap along the line starts a new run.
      if (i == 0 || line[i].first - line[i - 1].first > max_gap) {
        ++run;
        if (run_laser) run_laser->push_back(int(k));
      }
      const cv::Vec3d& X = line[i].second;
      out.emplace_back(float(X[0]), float(X[1]), float(X[2]), float(run));
    }
  }
  return out;
}

LivePipeline::LivePipeline(const Rig& rig, LivePipelineOptions options)
    : rig_(rig), options_(std::move(options)), planner_(options_.maneuver) {
  std::string why;
  if (!options_.validate(&why)) throw Error(ExitCode::usage, why);
  if (!rig_.is_stereo() || !rig_.has_rectification())
    throw_bad_input("", "live needs a stereo rig with rectification (R1, R2, P1, P2, Q)");
  if (options_.rectify) maps_ = make_rectify_maps(rig_);
  if (options_.lasers) {
    options_.stripes.rectified = !options_.rectify;
    if (cv::norm(options_.scan.origin_mm) == 0) options_.scan.origin_mm = options_.laser_mounts.front().origin_mm;
    if (rig_.mount_height_mm && *rig_.mount_height_mm > 0) {
      // World down in the raw left camera frame (the mount's pitch), as obstacles::floor_from_mount.
      const double p = rig_.mount_pitch_deg.value_or(0.0) * M_PI / 180;
      floor_cam_ = obstacles::Plane{cv::Vec3d(0, std::cos(p), std::sin(p)), *rig_.mount_height_mm};
      if (options_.scan.floor_d_mm == 0) {
        options_.scan.floor_normal = floor_cam_->n;
        options_.scan.floor_d_mm = floor_cam_->d;
      }
    }
    scanner_.emplace(options_.scan);
    // Where the scanner starts; callers aim the lasers there before the first frame.
    ScanCommand start;
    start.pan_deg = options_.scan.patrol_pan_min_deg;
    start.horizontal_pan_deg = 0.5 * (options_.scan.patrol_pan_min_deg + options_.scan.patrol_pan_max_deg);
    start.horizontal_tilt_deg = scanner_->level_tilt_deg();
    for (const auto& m : options_.laser_mounts) {
      const cv::Vec2d a = start.aim_for_roll(m.roll_deg);
      aims_.push_back(LaserAim{a[0], a[1]});
    }
  }
}

// Stripes -> 3D (left camera frame) -> scanner; fills `scan`, `servo_deg` and, once MEASURED,
// `door` and `step` into the decision, and overrides the action while the robot must stand.
void LivePipeline::laser_stage(const StereoPair& pair, int64_t frame, json& out) {
  StripesFrame sf;
  sf.name = std::to_string(frame);
  sf.left = pair.left.image;
  sf.right = pair.right.image;
  sf.planes = planes_source_ ? planes_source_() : laser_planes_for(options_.laser_mounts, aims_);
  const StripesFrameResult sr = run_stripes_frame(&rig_, sf, options_.stripes);
  dead_reckon(pair);
  if (options_.jamb_nearer && options_.jamb_approach_views && options_.jamb_from_image && door_far_ && approach_ &&
      !approach_->step_checked && !stood_)
    jamb_approach_view(pair.left.image);
  // The mean images of one standing pose, for the jamb edges (both cameras).
  if (options_.jamb_from_image) {
    if (!stood_) {
      still_sum_.release();
      still_sum_right_.release();
      still_frames_ = 0;
    } else {
      cv::Mat fl, fr;
      pair.left.image.convertTo(fl, CV_32FC(pair.left.image.channels()));
      pair.right.image.convertTo(fr, CV_32FC(pair.right.image.channels()));
      if (still_sum_.empty() || still_sum_.size() != fl.size() || still_sum_.type() != fl.type() ||
          still_sum_right_.size() != fr.size() || still_sum_right_.type() != fr.type()) {
        still_sum_ = fl;
        still_sum_right_ = fr;
        still_frames_ = 1;
      } else {
        still_sum_ += fl;
        still_sum_right_ += fr;
        ++still_frames_;
      }
    }
  }
  // Stereo points are in the left rectified frame: back to the left camera frame (X = R1^T X_rect).
  cv::Matx33d R1;
  rig_.R1.convertTo(cv::Mat(3, 3, CV_64F, R1.val), CV_64F);
  std::vector<cv::Vec3d> pts;
  pts.reserve(sr.stereo.points3d.size());
  for (const auto& p : sr.stereo.points3d) pts.push_back(R1.t() * cv::Vec3d(p[0], p[1], p[2]));
  std::vector<int> run_laser;
  std::vector<cv::Vec4f> ordered =
      order_along_lasers(pts, sf.planes, options_.laser_plane_mm, options_.laser_max_gap_deg, &run_laser);
  // Run ids unique across frames, so a raster's lines stay apart in laser::analyze.
  const bool patrol = scanner_->mode() == ScanMode::patrol;
  if (patrol) {
    // PATROL looks for edges across gaps too: an occluding edge (a jamb before a far wall) often
    // leaves a gap (shadow, dim far stripe) beside the jump. One id per laser, in angle order.
    run_laser_.clear();
    for (auto& p : ordered) p[3] = float(run_laser[size_t(p[3])]);
    run_laser.assign(options_.laser_mounts.size(), 0);
    for (size_t k = 0; k < run_laser.size(); ++k) run_laser[k] = int(k);
  }
  for (auto& p : ordered) p[3] += float(run_base_);
  for (size_t r = 0; r < run_laser.size(); ++r) run_laser_[run_base_ + int(r)] = run_laser[r];
  run_base_ += int(run_laser.size());
  if (run_base_ > (1 << 22)) run_base_ = 0;  // ids stay exact as floats
  const ScanCommand cmd = scanner_->update(ordered);
  aims_.clear();
  for (const auto& m : options_.laser_mounts) {
    const cv::Vec2d a = cmd.aim_for_roll(m.roll_deg);
    aims_.push_back(LaserAim{a[0], a[1]});
  }
  out["scan"] = {{"mode", to_string(cmd.mode)}, {"pan_deg", cmd.pan_deg}, {"tilt_deg", cmd.tilt_deg},
                 {"horizontal_pan_deg", cmd.horizontal_pan_deg}, {"horizontal_tilt_deg", cmd.horizontal_tilt_deg}};
  if (cmd.mode != ScanMode::patrol) {
    const cv::Point3d roi = scanner_->region_of_interest();
    out["scan"]["roi_mm"] = {roi.x, roi.y, roi.z};
  }
  json servo = json::array();
  for (const auto& a : aims_) servo.push_back({a.pan_deg, a.tilt_deg});
  out["servo_deg"] = servo;
  out["laser_points"] = ordered.size();
  if (!cmd.robot_may_move) {
    out["action"] = "stop";
    out["speed"] = 0.0;
    out["turn_percent"] = 0.0;
    out["reason"] = "scan: " + to_string(cmd.mode);
  }
  if (cmd.measurement_ready) measure(out);
  else if (approach_ && cmd.mode == ScanMode::patrol) approach_decision(out);
  const std::string action = out.value("action", "");
  stood_ = action == "stop";
  // What the loop will command (as run_live_loop maps the decision), for the dead reckoning.
  last_speed_ = stood_ ? 0.0 : out.value("speed", 0.0);
  last_turn_ = stood_ ? 0.0 : (action == "left" ? -1.0 : 1.0) * std::abs(out.value("turn_percent", 0.0));
}

// The previous frame's command acted from its image to this one: a unicycle on the floor, the
// step along the heading it started with (then the turn), in the door's floor frame.
void LivePipeline::dead_reckon(const StereoPair& pair) {
  double dt = options_.frame_interval_s;
  if (dt <= 0) dt = last_stamp_ ? std::chrono::duration<double>(pair.left.stamp - *last_stamp_).count() : 0.0;
  last_stamp_ = pair.left.stamp;
  if (!door_far_ || !(dt > 0)) return;
  const double step = last_speed_ * options_.full_speed_mm_s * dt;
  odo_forward_mm_ += step * std::cos(odo_heading_rad_);
  odo_lateral_mm_ += step * std::sin(odo_heading_rad_);
  odo_heading_rad_ += last_turn_ / 100.0 * options_.full_turn_deg_s * M_PI / 180 * dt;
}

// MEASURED: door (all points up to the region's depth + measure_depth_mm) and step (fans closer
// to vertical) by laser::analyze with the mount's floor prior; then the decision.
void LivePipeline::measure(json& out) {
  const double zmax = scanner_->region_of_interest().z + options_.measure_depth_mm;
  std::vector<laser::LaserPoint> door_pts, door_h_pts, step_pts, all;
  for (const auto& p : scanner_->collected()) {
    const laser::LaserPoint lp{cv::Vec3d(p[0], p[1], p[2]), int(p[3])};
    all.push_back(lp);
    const auto it = run_laser_.find(int(p[3]));
    bool vertical = false, horizontal = false;
    if (it != run_laser_.end() && size_t(it->second) < options_.laser_mounts.size()) {
      const double r = options_.laser_mounts[size_t(it->second)].roll_deg * M_PI / 180;
      vertical = std::abs(std::sin(r)) > std::abs(std::cos(r));
      horizontal = !vertical;
      if (vertical) step_pts.push_back(lp);
    }
    if (p[2] <= zmax) {
      door_pts.push_back(lp);
      if (horizontal) door_h_pts.push_back(lp);
    }
  }
  if (step_pts.empty()) step_pts = all;
  out["measured_points"] = all.size();
  std::optional<laser::Door> door;
  std::optional<laser::Step> step;
  json door_odometry, door_views;
  if (step_check_ && door_far_ && options_.jamb_nearer) {
    // The step check stands nearer the door: the first raster's door, moved by the motion
    // commanded since, is the door (the jambs may be out of the lasers' reach from here), its
    // jambs measured in this pose's mean left image.
    laser::Result r = *door_far_;
    const double turned_deg = odo_heading_rad_ * 180 / M_PI;
    laser::advance(r, odo_forward_mm_, odo_lateral_mm_, turned_deg);
    const laser::Door& dd = *r.door;
    door_odometry = {{"forward_mm", odo_forward_mm_},
                     {"lateral_mm", odo_lateral_mm_},
                     {"turn_deg", turned_deg},
                     {"edge_lateral_mm", {dd.edge_lateral_mm[0], dd.edge_lateral_mm[1]}},
                     {"front_mm", {dd.front_mm[0], dd.front_mm[1]}},
                     {"corners", {far_corner_stereo_[0] ? "stereo" : "laser", far_corner_stereo_[1] ? "stereo" : "laser"}}};
    if (options_.jamb_from_image && still_frames_ > 0 && std::abs(turned_deg) <= options_.jamb_max_turn_deg) {
      laser::JambImageOptions jo = options_.jamb_image;
      jo.combine_right = false;
      const cv::Mat right = jo.front_from_stereo ? cv::Mat(still_sum_right_ / double(still_frames_)) : cv::Mat();
      const auto fits = laser::measure_jambs(r, cv::Mat(still_sum_ / double(still_frames_)), rig_, jo, true, right);
      if (options_.jamb_approach_views) {
        json views = json::array();
        for (size_t j = 0; j < 2; ++j) {
          // The moving views, less any at this pose (the first frame after the halt), and this one.
          std::vector<double> t;
          for (const auto& v : jamb_views_[j])
            if (std::abs(v.forward_mm - odo_forward_mm_) > 1 || std::abs(v.heading_rad - odo_heading_rad_) > 1e-4)
              t.push_back(v.thickness_mm);
          if (fits[j].ok) t.push_back(fits[j].thickness_mm);
          double mean = 0, ss = 0;
          for (double x : t) mean += x / double(t.size());
          for (double x : t) ss += (x - mean) * (x - mean);
          const double sd = t.size() > 1 ? std::sqrt(ss / double(t.size() - 1)) : 0.0;
          if (fits[j].ok && t.size() > 1) r.door->jamb_thickness_mm[j] = mean;
          views.push_back({{"views", t.size()}, {"sd_mm", sd}});
        }
        door_views = views;
      }
    }
    door = r.door;
  } else if (!door_pts.empty()) {
    laser::Result r = laser::analyze(door_pts, options_.laser, floor_cam_);
    if (r.door && !step_check_) {
      // The door kept for the nearer pose, from the fans closer to horizontal when they show one:
      // such a fan crosses a jamb along the image row, a point per column, where a vertical fan
      // samples it only at the raster's pan step (2.5 deg: ~56 mm at 1.3 m), which moves the inner
      // faces outward (closed loop, 1 x 1 samples: gap 846 mm of 800 from all the fans, 802 from
      // these).
      door_far_ = r;  // before its image jambs: the nearer pose measures them again
      if (options_.jamb_nearer && !door_h_pts.empty()) {
        laser::Result h = laser::analyze(door_h_pts, options_.laser, floor_cam_);
        if (h.door) door_far_ = h;
      }
      odo_forward_mm_ = odo_lateral_mm_ = odo_heading_rad_ = 0;
      far_corner_stereo_ = {false, false};
      jamb_views_ = {};
      if (options_.jamb_nearer && options_.jamb_from_image && still_frames_ > 0) refine_far_corners();
    }
    if (r.door && options_.jamb_from_image && still_frames_ > 0)
      laser::measure_jambs(r, cv::Mat(still_sum_ / double(still_frames_)), rig_, options_.jamb_image, true,
                           cv::Mat(still_sum_right_ / double(still_frames_)));
    door = r.door;
  }
  if (!step_pts.empty()) step = laser::analyze(step_pts, options_.laser, floor_cam_).step;
  out["door"] = door ? door->to_json() : json();
  if (door && !door_odometry.is_null()) out["door"]["odometry"] = door_odometry;
  if (door && !door_views.is_null()) out["door"]["jamb_views"] = door_views;
  out["step"] = step ? step->to_json() : json();
  auto stop = [&](const std::string& why) {
    out["action"] = "stop";
    out["speed"] = 0.0;
    out["turn_percent"] = 0.0;
    out["reason"] = why;
  };
  if (step && !step->traversable) {
    stop(cv::format("step: %.1f mm is not traversable (max %.1f mm)", step->height_mm,
                    options_.laser.max_step_height_mm));
  } else if (door && !door->open) {
    stop(cv::format("door: closed (%.0f mm ahead)", door->distance_mm));
  } else if (approach_ && step_check_) {
    // The step check on the way through (the jambs may be out of view by now): carry on.
    step_check_ = false;
    approach_->step_mm = step ? std::optional<double>(step->height_mm) : std::nullopt;
    approach_->frames_left = options_.approach_frames;
    scanner_->suppress_halts(true);
    approach_decision(out);
  } else if (door) {
    Approach a;
    a.bearing_deg = std::atan2(door->lateral_mm, door->distance_mm) * 180 / M_PI;
    a.half_angle_deg = std::atan2(0.5 * door->gap_mm, door->distance_mm) * 180 / M_PI;
    a.distance_mm = door->distance_mm;
    a.gap_mm = door->gap_mm;
    a.frames_left = options_.approach_frames;
    if (step) a.step_mm = step->height_mm;
    approach_ = a;
    scanner_->suppress_halts(true);
    approach_decision(out);
  }
}

// One view of the approach: the kept door dead-reckoned to this frame, its jambs in this left image.
void LivePipeline::jamb_approach_view(const cv::Mat& left) {
  if (std::abs(odo_heading_rad_) * 180 / M_PI > options_.jamb_max_turn_deg) return;
  laser::Result r = *door_far_;
  laser::advance(r, odo_forward_mm_, odo_lateral_mm_, odo_heading_rad_ * 180 / M_PI);
  laser::JambImageOptions jo = options_.jamb_image;
  jo.combine_right = false;
  jo.front_from_stereo = false;
  const auto fits = laser::measure_jambs(r, left, rig_, jo, true);
  for (size_t j = 0; j < 2; ++j)
    if (fits[j].ok) jamb_views_[j].push_back({fits[j].thickness_mm, odo_forward_mm_, odo_heading_rad_});
}

// The kept door's front corners triangulated from the standing raster's mean left and right
// images (measure_jambs' front_from_stereo), in place of the lasers' inner faces and front faces:
// the horizontal fans' depth comes from the laser plane (30 mm from the camera: ~80 mm per px of
// stripe at 1.3 m), which left the door's yaw ~0.3-0.4 deg off; the nearer image fit takes its
// front plane from these corners, and a yaw error there grazes the back-edge ray along the inner
// face (~0.15 mm of thickness per mm of front-depth difference).
void LivePipeline::refine_far_corners() {
  laser::Result r = *door_far_;
  laser::JambImageOptions jo = options_.jamb_image;
  jo.front_from_stereo = true;
  const auto fits = laser::measure_jambs(r, cv::Mat(still_sum_ / double(still_frames_)), rig_, jo, true,
                                         cv::Mat(still_sum_right_ / double(still_frames_)));
  laser::Door& d = *door_far_->door;
  for (size_t j = 0; j < 2; ++j) {
    if (!std::isfinite(fits[j].corner_front_mm) || !std::isfinite(fits[j].corner_lateral_mm)) continue;
    d.edge_lateral_mm[j] = fits[j].corner_lateral_mm;
    d.front_mm[j] = fits[j].corner_front_mm;
    far_corner_stereo_[j] = true;
  }
}

// Toward the middle of a measured open door: forward, turning by its bearing (as the profile
// mode's turn_percent = |heading| / half_fov_deg). A stereo stop for an obstacle inside the
// opening's bearings still stops.
void LivePipeline::approach_decision(json& out) {
  Approach& a = *approach_;
  const bool in_opening = out.contains("nearest") && out["nearest"].is_object() &&
                          out["nearest"].contains("bearing_deg") && out["nearest"]["bearing_deg"].is_number() &&
                          std::abs(out["nearest"]["bearing_deg"].get<double>() - a.bearing_deg) < a.half_angle_deg;
  if (!(out.value("action", "") == "stop" && in_opening)) {
    const double turn = std::min(100.0, std::abs(a.bearing_deg) / options_.maneuver.half_fov_deg * 100.0);
    out["action"] = turn < 1.0 ? "forward" : (a.bearing_deg < 0 ? "left" : "right");
    out["turn_percent"] = turn < 1.0 ? 0.0 : turn;
    out["speed"] = options_.maneuver.forward_speed;
    out["reason"] = cv::format("door: open, gap %.0f mm, %.0f mm ahead at %.1f deg: approaching", a.gap_mm,
                               a.distance_mm, a.bearing_deg);
  }
  out["approach"] = {{"bearing_deg", a.bearing_deg}, {"distance_mm", a.distance_mm}, {"gap_mm", a.gap_mm},
                     {"frames_left", a.frames_left}, {"step_mm", a.step_mm ? json(*a.step_mm) : json()}};
  if (--a.frames_left > 0) return;
  if (!a.step_mm && !a.step_checked) {
    // No step measured from where the door was: nearer now, a focused raster over the floor
    // toward the opening (a doorstep's tread is resolved from ~1 m).
    a.step_checked = true;
    step_check_ = true;
    const double b = a.bearing_deg * M_PI / 180;
    const double h = floor_cam_ ? floor_cam_->d : 300.0;
    // The vertical fans pan over the middle half of the opening (its bearings from the door).
    scanner_->rescan(cv::Point3d(a.distance_mm * std::sin(b), h, a.distance_mm * std::cos(b)),
                     a.bearing_deg - 0.5 * a.half_angle_deg, a.bearing_deg + 0.5 * a.half_angle_deg);
    return;
  }
  approach_.reset();
  door_far_.reset();
  scanner_->suppress_halts(false);
}

json LivePipeline::process(const StereoPair& pair, int64_t frame) {
  const auto t0 = Clock::now();
  auto lap = [t = t0]() mutable {
    const auto now = Clock::now();
    const double ms = std::chrono::duration<double, std::milli>(now - t).count();
    t = now;
    return ms;
  };
  json stage_ms;
  check_size(pair.left.image.size(), rig_.image_size, "", "the rig says", "", "frame");
  check_size(pair.right.image.size(), rig_.image_size, "", "the rig says", "", "right frame");
  const cv::Mat lg = to_grey(pair.left.image), rg = to_grey(pair.right.image);
  cv::Mat l, r;
  if (maps_) rectify_pair(*maps_, lg, rg, l, r);
  else l = lg, r = rg;
  stage_ms["rectify"] = lap();
  const DisparityResult disp = compute_disparity(l, r, options_.disparity);
  stage_ms["disparity"] = lap();
  // The rectified pair places the widths' silhouettes and occluding contours.
  const obstacles::Result obs = obstacles::detect(disp.disparity, rig_, options_.obstacles, {}, l, r);
  stage_ms["obstacles"] = lap();
  json rec = obs.to_json();
  rec["frame"] = std::to_string(frame);
  rec["image_width"] = rig_.image_size.width;
  const ObstacleFrame of = parse_obstacle_frame(rec, "live frame " + std::to_string(frame));
  const ManeuverDecision d = planner_.decide(of);
  json out = d.to_json(std::to_string(frame));
  out["obstacles"] = rec["obstacles"].size();
  out["valid_fraction"] = disp.valid_fraction;
  stage_ms["decide"] = lap();
  if (scanner_) {
    laser_stage(pair, frame, out);
    stage_ms["laser"] = lap();
  }
  out["process_ms"] = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  out["stage_ms"] = std::move(stage_ms);
  return out;
}

}  // namespace binocle
