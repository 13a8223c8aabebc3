// What `binocle-avoid live` runs on each synchronised pair: rectify -> disparity -> obstacles ->
// maneuver, and the laser path (stripes -> scanner -> jamb / step measurement). The actuators are
// actuators.hpp; the simulated robot is sim_robot.hpp.
#pragma once
#include <memory>
#include <mutex>
#include <optional>

#include <opencv2/core/affine.hpp>

#include <functional>
#include <map>
#include <vector>

#include "binocle/devices.hpp"
#include "binocle/disparity.hpp"
#include "binocle/jamb_edges.hpp"
#include "binocle/laser_geometry.hpp"
#include "binocle/laser_measure.hpp"
#include "binocle/live.hpp"
#include "binocle/maneuver.hpp"
#include "binocle/obstacles.hpp"
#include "binocle/rig.hpp"
#include "binocle/scanning.hpp"
#include "binocle/stripes_job.hpp"

namespace binocle {



struct LivePipelineOptions {
  DisparityOptions disparity = realtime_preset();
  obstacles::Options obstacles;   // step_px 2 by default in live
  ManeuverOptions maneuver;
  bool rectify = true;            // false when the sources deliver rectified images
  // The laser path: stripes -> 3D -> ActiveScanner -> servo aims; door/step when MEASURED.
  bool lasers = false;
  std::vector<LaserMount> laser_mounts;  // one per steerable laser (all get the scanner's aim)
  double laser_plane_mm = 15;     // a 3D point further than this from every laser plane is dropped
  double laser_max_gap_deg = 0.5; // a gap along a line wider than this (~6 px at f 700) splits it
  StripesJobOptions stripes;      // segmentation `red` by default (no laser-off frames live)
  ScanOptions scan;               // origin_mm: the first mount's origin unless set otherwise;
                                  // floor: the rig's mount (height, pitch) unless set
  laser::Options laser;
  // MEASURED: the jambs' thickness from their inner faces' edges in the mean of the left images
  // the robot took standing (the focused raster; blue + green, which the red lasers miss).
  bool jamb_from_image = true;
  laser::JambImageOptions jamb_image;
  // MEASURED: the door is measured on the raster's points no further than the region of interest
  // plus this (what lies beyond is seen through the opening); the step on the points of fans closer
  // to vertical (all points when there are none).
  double measure_depth_mm = 600;
  // An open door with no untraversable step is approached for this many frames (halts suppressed,
  // heading from the door's bearing; a stereo stop for something inside the opening still stops).
  // When no step was measured from where the door was, a focused raster over the floor toward the
  // opening follows (HALT, FOCUSED, MEASURED), and the approach goes on unless it finds a step
  // that is not traversable.
  int approach_frames = 30;
  // Dead reckoning (the pipeline's own commanded motion, no odometry sensor): speed 1 is
  // full_speed_mm_s, turn_percent 100 is full_turn_deg_s; a frame's command acts for
  // frame_interval_s (0: the time between the left images' stamps). When the step check of an
  // approach stands, the door measured from the first raster is moved by the motion commanded since
  // (laser::advance) and its jambs measured again in the step check's mean left image (the left image
  // alone: nearer, the inner faces are wider), unless the robot turned by more than
  // jamb_max_turn_deg since (commanded turns are the least certain part of the motion). The door
  // kept is the first raster's from its fans closer to horizontal, its front corners triangulated
  // from that raster's mean stereo images (refine_far_corners). Off by default: checked on one
  // scene (corridor_door_centred: 20.07 / 19.94 mm of 20 / 20 with jamb_approach_views;
  // test_live_sim), and it adds a jamb fit to every approach frame.
  double full_speed_mm_s = 300;
  double full_turn_deg_s = 45;
  double frame_interval_s = 0;
  bool jamb_nearer = false;
  double jamb_max_turn_deg = 10;
  // With jamb_nearer: the jambs are also fitted in the left image of every frame the robot moved
  // for on the approach to the step check (the kept door dead-reckoned to it); the step check
  // reports each jamb's mean over those views and its own standing fit (door.jamb_views): a back
  // edge's bias follows what lies behind it, which changes with the pose (one pose: +-0.5 mm from
  // ~1.1 m). Each view costs a jamb fit (~0.2 s of process_ms in test_live_sim, against 20-40 ms
  // for such a frame without).
  bool jamb_approach_views = true;
  LivePipelineOptions() {
    obstacles.step_px = 2;
    stripes.stripes.segmentation = Segmentation::red;
    scan.region_includes_heading = true;
  }
  bool validate(std::string* why) const;
};

// Laser planes n.X = d (left camera frame) of the mounts at the given aims.
std::vector<cv::Vec4d> laser_planes_for(const std::vector<LaserMount>& mounts, const std::vector<LaserAim>& aims);

// Laser 3D points grouped per laser (the nearest plane; points further than `max_mm` from every
// plane are dropped), ordered along each line (by the ray's angle atan(x/z) for a fan closer to
// horizontal, atan(y/z) otherwise) and cut into runs where neighbours are more than `max_gap_deg`
// apart along the line (missing samples are no depth edge). The id is the run number, as
// ActiveScanner and laser::analyze expect (one id = one continuous stripe). Points near more than
// one plane (where fans cross) are dropped; points of a fan closer to horizontal are moved along
// their ray onto its plane (stereo is ambiguous along the rectified rows).
// run_laser (optional): the plane index of each run id.
std::vector<cv::Vec4f> order_along_lasers(const std::vector<cv::Vec3d>& points, const std::vector<cv::Vec4d>& planes,
                                          double max_mm = 15, double max_gap_deg = 0.5,
                                          std::vector<int>* run_laser = nullptr);

// The per-pair stage. Thread-compatible (one loop thread).
class LivePipeline {
 public:
  LivePipeline(const Rig& rig, LivePipelineOptions options);
  json process(const StereoPair& pair, int64_t frame);
  // The laser planes of the frame being processed. Default: laser_planes_for(mounts, the aims
  // commanded with the previous frame); the simulator can supply its true planes instead.
  void set_laser_planes_source(std::function<std::vector<cv::Vec4d>()> source) { planes_source_ = std::move(source); }
  // The aims the next frame should be taken with (before the first frame: the patrol start).
  const std::vector<LaserAim>& aims() const { return aims_; }
  const ActiveScanner* scanner() const { return scanner_ ? &*scanner_ : nullptr; }

 private:
  void laser_stage(const StereoPair& pair, int64_t frame, json& decision);
  void measure(json& decision);
  void refine_far_corners();
  struct Approach {
    double bearing_deg = 0, half_angle_deg = 0, distance_mm = 0, gap_mm = 0;
    int frames_left = 0;
    std::optional<double> step_mm;  // the doorstep's height once measured
    bool step_checked = false;      // the step raster on the way has run
  };
  bool step_check_ = false;         // the running raster is the step check of an approach
  void approach_decision(json& decision);
  Rig rig_;
  LivePipelineOptions options_;
  std::optional<RectifyMaps> maps_;
  ManeuverPlanner planner_;
  std::optional<ActiveScanner> scanner_;
  std::vector<LaserAim> aims_;  // commanded with the previous frame (what the current one shows)
  std::function<std::vector<cv::Vec4d>()> planes_source_;
  std::optional<obstacles::Plane> floor_cam_;  // floor in the left camera frame (mount prior)
  int run_base_ = 0;                           // run ids unique across frames
  std::map<int, int> run_laser_;               // run id -> mount index (this raster)
  std::optional<Approach> approach_;
  cv::Mat still_sum_;        // left images (CV_32FC3) taken while the robot stood since it last moved
  cv::Mat still_sum_right_;  // the right images of the same frames
  int still_frames_ = 0;
  bool stood_ = false;       // the previous frame's command kept the robot still
  // Dead reckoning since the door was measured (its floor frame: forward, right, heading).
  void dead_reckon(const StereoPair& pair);
  std::optional<laser::Result> door_far_;  // the first raster's door (before the image jambs)
  std::array<bool, 2> far_corner_stereo_{false, false};  // its corners triangulated (refine_far_corners)
  // jamb_approach_views: per jamb, the thickness fitted in each moving frame of the approach, with
  // the dead-reckoned pose (forward mm, heading rad) it was taken at.
  struct JambView {
    double thickness_mm, forward_mm, heading_rad;
  };
  std::array<std::vector<JambView>, 2> jamb_views_;
  void jamb_approach_view(const cv::Mat& left);
  double odo_forward_mm_ = 0, odo_lateral_mm_ = 0, odo_heading_rad_ = 0;
  double last_speed_ = 0, last_turn_ = 0;  // the previous frame's command (turn: + right)
  std::optional<Clock::time_point> last_stamp_;
};

}  // namespace binocle
