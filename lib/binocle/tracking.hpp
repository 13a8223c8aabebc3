// Moving obstacles (issue #9, seed 003): pyramidal KLT feature tracking with a forward-backward
// check, periodic re-acquisition of features inside the target, per-point depth from a
// left<->right KLT match on the rectified pair (or a given disparity map), a robust target
// position per frame, a constant-velocity Kalman filter and time-to-collision.
//
// Frames:
//  - Stereo: images are the *rectified* pair; 3D points are computed in the rectified left frame
//    and reported in the (raw) left camera frame, X_left = R1^T X_rect (x right, y down, z
//    forward, mm).
//  - Mono: 2D only; positions in px of the input image, the target's apparent size as a scale.
//
// The target reference point is the centre of the initial region of interest at the target's
// robust depth. Each feature stores its 3D offset from the reference when it joins; the
// reference of a frame is the robust mean of (point - offset) over the features, so a rigid
// translating target is followed exactly however features come and go.
#pragma once
#include <functional>
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

#include <opencv2/core.hpp>

#include "binocle/inputs.hpp"
#include "binocle/io.hpp"
#include "binocle/rig.hpp"

namespace binocle::tracking {

struct TrackOptions {
  // --- KLT (cv::calcOpticalFlowPyrLK) ---
  int max_points = 300;             // features per target (and for scene tracking)
  int window_px = 21;               // KLT window side, px (odd)
  int pyramid_levels = 3;           // pyramid levels above the base image (maxLevel)
  int max_iterations = 20;          // KLT iterations per level
  double epsilon = 0.03;            // KLT convergence, px
  double fb_max_px = 3.0;           // forward-backward error above which a point is lost (seed 003: 3 px)
  double motion_gate_px = 2.0;      // a point farther than this (+3 MAD) from the target's
                                    // similarity motion is dropped (it is not on the target)
  // --- feature (re-)acquisition (cv::goodFeaturesToTrack) ---
  double quality_level = 0.01;      // relative corner quality
  double min_distance_px = 6.0;     // between features, px
  int reacquire_every = 10;         // frames between re-acquisitions (0 = only when below min)
  double reacquire_below = 0.6;     // re-acquire at once when fewer than this fraction of max_points
  double roi_margin = 0.1;          // features are sought this fraction inside each ROI border

  // --- stereo depth ---
  int stereo_pyramid_levels = 4;    // left->right KLT levels (disparities up to ~2^levels * window)
  double stereo_fb_max_px = 1.0;    // left->right->left error above which a depth is rejected, px
  double stereo_row_max_px = 1.0;   // |y_right - y_left| above which a depth is rejected (rectified), px
  double min_disparity_px = 1.0;    // smaller disparities are rejected (too far / wrong match), px
  double depth_gate = 0.1;          // a point whose depth differs from the target's by more than
                                    // this fraction (+3 MAD) is dropped (background, mismatch)

  // --- robust position and Kalman filter ---
  double process_accel_mm_s2 = 50;  // white-acceleration noise (stereo), mm/s^2 per sqrt(Hz)
  double process_accel_px_s2 = 30;  // the same for mono tracking, px/s^2
  double measurement_floor_mm = 0.5;  // lower bound of the per-axis measurement sigma, mm
  double initial_speed_sigma_mm_s = 1000;  // prior sigma of the velocity, mm/s (px/s in mono)
  double gap_factor = 1.5;          // a frame step longer than this times the nominal one is a gap
                                    // (velocity is reset)
  double fps = 30;                  // frame rate used when frames carry no time stamp, Hz
  double collision_range_mm = 0;    // ttc = time until the range falls to this (robot radius), mm

  // --- automatic targets (MovingObjectTracker: no ROI, obstacles that move against the scene) ---
  double moving_px = 6.0;           // motion against the scene (frame-to-frame similarity of all
                                    // tracks), leaky-accumulated, that makes a feature "moving", px
  double moving_memory = 0.95;      // leak per frame: steady state 1/(1-m) = 20 x the speed, so the
                                    // threshold is 0.3 px/frame and a stopped feature fades out
  double scene_inlier_px = 0.2;     // RANSAC inlier threshold of the frame-to-frame scene motion, px:
                                    // below the per-frame motion of a target to be found, so its
                                    // features do not drag the scene model (KLT noise ~0.05 px)
  double cluster_px = 40.0;         // moving features closer than this link into one target, px
  double cluster_depth = 0.15;      // ... and (stereo) whose depths differ by less than this fraction
  int min_cluster_points = 5;       // smaller clusters are not targets
  int forget_after = 10;            // frames a target is kept without a cluster before it is dropped

  bool validate(std::string* why) const;
  json to_json() const;
};
// The one field list of TrackOptions: to_json/from_json (--dump-config, --config) cannot drift.
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(TrackOptions, max_points, window_px, pyramid_levels, max_iterations, epsilon, fb_max_px, motion_gate_px, quality_level, min_distance_px, reacquire_every, reacquire_below, roi_margin, stereo_pyramid_levels, stereo_fb_max_px, stereo_row_max_px, min_disparity_px, depth_gate, process_accel_mm_s2, process_accel_px_s2, measurement_floor_mm, initial_speed_sigma_mm_s, gap_factor, fps, collision_range_mm, moving_px, moving_memory, scene_inlier_px, cluster_px, cluster_depth, min_cluster_points, forget_after)

// A constant-velocity Kalman filter on an N-dimensional position (N = 1..4), variable time step.
class ConstantVelocityKalman {
 public:
  ConstantVelocityKalman() = default;
  ConstantVelocityKalman(int dims, double accel_sigma, double initial_speed_sigma);
  bool initialized() const { return initialized_; }
  // Starts at position z (sigma per axis) with zero velocity and the prior velocity sigma.
  void init(const std::vector<double>& z, const std::vector<double>& sigma);
  void predict(double dt_s);
  void update(const std::vector<double>& z, const std::vector<double>& sigma);
  // Keeps the position, forgets the velocity (after a gap).
  void reset_velocity();
  std::vector<double> position() const;
  std::vector<double> velocity() const;
  std::vector<double> velocity_sigma() const;

 private:
  int n_ = 0;
  double q_ = 0, v0_ = 0;
  bool initialized_ = false;
  cv::Mat x_, P_;  // 2N x 1, 2N x 2N, CV_64F
};

// One tracked feature.
struct Feature {
  int id = 0;
  cv::Point2f xy;                     // current position, px
  int age = 0;                        // frames tracked
  float disparity = 0;                // last valid disparity, px (0 = none yet)
  std::optional<cv::Point3d> offset;  // 3D offset from the target reference, mm (rectified frame)
  std::optional<cv::Point3d> point;   // 3D position this frame, mm (rectified frame)
};

// What a frame brings.
struct FrameInput {
  std::string name;         // frame name for records and messages
  double t_s = -1;          // time stamp, s (< 0: index / fps)
  bool gap = false;         // the caller knows a frame is missing before this one
  cv::Mat left;             // 8-bit grey or BGR (rectified in stereo)
  cv::Mat right;            // rectified right, empty for mono (or when disparity is given)
  cv::Mat disparity;        // optional CV_32F disparity on the rectified left grid (invalid <= 0 / inf)
};

// The stereo geometry of the rectified pair.
struct StereoGeometry {
  double f_px = 0, cx = 0, cy = 0;   // rectified left intrinsics
  double baseline_mm = 0;            // positive
  double doffs_px = 0;               // cx_left - cx_right of the rectified pair
  cv::Matx33d R1 = cv::Matx33d::eye();  // left camera -> rectified left
  static StereoGeometry from_rig(const Rig& rig);  // needs rectification
  cv::Point3d point(cv::Point2f xy, double disparity_px) const;  // rectified left frame, mm
  cv::Point3d to_left(const cv::Point3d& rect) const;            // -> left camera frame
};

struct TargetState {
  int id = 1;
  cv::Rect2f roi;                    // current region of interest, px
  int points = 0;                    // features tracked
  int points_3d = 0;                 // of which with a valid 3D point used in the position
  // Stereo (left camera frame, mm), when a 3D measurement exists:
  std::optional<cv::Vec3d> position_mm, velocity_mm_s, measured_mm;
  std::optional<double> speed_mm_s, heading_deg, ttc_s, range_mm;
  // Mono and stereo (image px):
  cv::Point2d position_px, velocity_px_s;
  double scale = 1;                  // apparent size relative to the initial ROI
  std::optional<double> ttc_scale_s; // time to contact from the expansion rate (mono estimate)
  bool lost = false;                 // no features left
  bool scene = false;                // whole-image point tracking (no ROI given)
  std::vector<int> feature_ids;      // the target's features (empty: all features of the tracker)
  json to_json(bool with_points, const std::vector<Feature>& features) const;
};

struct FrameResult {
  std::string name;
  int index = 0;
  double t_s = 0;
  bool gap = false;
  std::vector<TargetState> targets;
};

// The common interface of the trackers, for tools.
class Tracker {
 public:
  virtual ~Tracker() = default;
  virtual FrameResult process(const FrameInput& frame) = 0;
  virtual const std::vector<Feature>& features() const = 0;
};

// Tracks one target given by an initial ROI (or, with an empty ROI, the whole image as a
// "scene" target: point tracks only, no similarity gating, ROI fixed).
class TargetTracker : public Tracker {
 public:
  // geometry: stereo geometry, or nullopt for mono.
  TargetTracker(const TrackOptions& options, std::optional<StereoGeometry> geometry,
                std::optional<cv::Rect2f> roi);
  // Processes the next frame. Throws bad_input on frames of changing size, usage on an ROI
  // outside the first image.
  FrameResult process(const FrameInput& frame) override;
  const std::vector<Feature>& features() const override { return features_; }
  const TrackOptions& options() const { return opt_; }

 private:
  void acquire(const cv::Mat& grey);
  void stereo_depth(const FrameInput& frame);
  void measure_3d(TargetState& st);

  TrackOptions opt_;
  std::optional<StereoGeometry> geo_;
  std::optional<cv::Rect2f> roi0_;
  bool scene_ = false;
  cv::Rect2f roi_;
  cv::Size size_;
  int index_ = 0, next_id_ = 1;
  double t_prev_ = 0, dt_nominal_ = 0;
  std::vector<cv::Mat> pyr_prev_;
  std::vector<Feature> features_;
  ConstantVelocityKalman kf3_, kf2_, kfs_;  // 3D (mm), ROI centre (px), log scale
  std::optional<cv::Point3d> reference_;  // last measured reference, rectified frame
  double scale_ = 1, target_disparity_ = 0;
  int since_acquire_ = 0;
  bool lost_ = false;
};

// Finds and follows the obstacles that move against the static (or homography-moving) scene:
// whole-image KLT tracks, each feature's motion relative to the frame-to-frame homography of all
// tracks (RANSAC) accumulated over its life, moving features clustered by image distance (and
// depth), clusters associated with targets by shared features. Each target has its own Kalman
// filters; its position is the median of (feature - its offset at joining), as TargetTracker's.
class MovingObjectTracker : public Tracker {
 public:
  MovingObjectTracker(const TrackOptions& options, std::optional<StereoGeometry> geometry);
  FrameResult process(const FrameInput& frame) override;
  const std::vector<Feature>& features() const override { return scene_.features(); }

 private:
  struct Target {
    int id = 0, missed = 0;
    std::vector<int> ids;
    double size0 = 0;
    // Each member's offset from the target's reference point when it joined (px; mm, left frame),
    // so features coming and going do not move the target.
    std::unordered_map<int, cv::Point2d> offset_px;
    std::unordered_map<int, cv::Vec3d> offset_mm;
    ConstantVelocityKalman kf2, kf3;
  };
  TrackOptions opt_;
  std::optional<StereoGeometry> geo_;
  TargetTracker scene_;
  std::unordered_map<int, cv::Point2f> residual_;  // accumulated motion against the scene, px
  std::vector<Target> targets_;
  int next_target_ = 1;
  double t_prev_ = 0;
  bool first_ = true;
};

// Parses "x,y,w,h" (px); throws usage on a malformed value.
cv::Rect2f parse_roi(const std::string& text);

// The record of one frame: {"format": "binocle.tracks/1", "frame", "index", "t", "gap",
// "targets": [...], "meta"}.
json frame_record(const FrameResult& r, const std::vector<Feature>& features, bool with_points,
                  const json& meta);

// Draws the ROI, features (green: with depth, yellow: 2D only) and their recent motion.
cv::Mat draw_overlay(const cv::Mat& image, const FrameResult& r, const std::vector<Feature>& features,
                     const std::vector<Feature>& previous);

// A stereo rig for tracking: K2, D2, R, T required (else bad input naming `path`), rectified with
// alpha 0 when it has no rectification.
Rig load_stereo_rig(const fs::path& path);

// Rectifies raw pairs with a rig's maps, built on first use (reset() when the rig changes).
class Rectifier {
 public:
  // The left image must be the rig's size (bad input naming `name`).
  void operator()(const Rig& rig, const cv::Mat& left, const cv::Mat& right, const std::string& name, cv::Mat& left_rect,
                  cv::Mat& right_rect);
  void reset() { maps_.reset(); }

 private:
  std::optional<RectifyMaps> maps_;
};

// What binocle-track runs (docs/formats.md#binocle-track).
struct RunOptions {
  TrackOptions track;
  std::optional<cv::Rect2f> roi;  // the target of a TargetTracker; none: the whole image as a scene
  bool auto_targets = false;      // a MovingObjectTracker instead (no roi)
  std::string disparity_dir;      // a dataset's <frame>.pfm|png disparity maps instead of a KLT match
};
// Gets every tracked frame: the tracker (its features), the frame, its result and the record to
// extend (a records line; {} for a dataset or a video).
using FrameSink = std::function<void(const Tracker&, const FrameInput&, const FrameResult&, json)>;

// Tracks a dataset's frames or records (Inputs): stereo pairs rectified with the frame's rig (a
// stereo dataset needs one), a dataset's missing numbered frames flagged as gaps and its frames of
// one size, a record's `t` and `disparity` used. Stops at an interrupt.
void track_frames(Inputs& frames, const RunOptions& o, const FrameSink& sink);
// Tracks a mono video (2D only) at its own frame rate, or o.track.fps when `fps_given` or the
// video has none.
void track_video(const std::string& path, RunOptions o, bool fps_given, const FrameSink& sink);

}  // namespace binocle::tracking
