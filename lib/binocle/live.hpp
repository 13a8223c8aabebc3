// The live robot loop of `binocle-avoid live`: camera sources, synchronised stereo capture
// (newest pair wins, frames dropped, never queued), and a fail-safe loop that tells the robot
// to STOP whenever its inputs or stages fail (docs/formats.md#binocle-avoid-live).
#pragma once
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <opencv2/core.hpp>

#include "binocle/camera_controls.hpp"
#include "binocle/io.hpp"

namespace binocle {

using Clock = std::chrono::steady_clock;

struct StampedImage {
  cv::Mat image;
  Clock::time_point stamp;  // when the frame was grabbed
  int64_t seq = 0;
};

// One camera. read() blocks until the next frame; nullopt = the source ended or failed.
class CameraSource {
 public:
  virtual ~CameraSource() = default;
  virtual std::optional<StampedImage> read() = 0;
  virtual std::string name() const = 0;
  // Live sources (devices, network streams) are read in their own threads; finite ones (files,
  // sequences, the simulator) are read in lockstep so a replay is deterministic.
  virtual bool is_live() const = 0;
  // The frame size the source reports before its first frame (0x0: unknown).
  virtual cv::Size frame_size() const { return {}; }
  // The device's controls (V4L2 devices); nullptr for files, sequences and the simulator.
  virtual ControlDevice* controls() { return nullptr; }
};

// Source strings: "/dev/videoN" or "N" (V4L2), "gst:<pipeline>" (GStreamer), a video file,
// an image-sequence pattern ("dir/left_%06d.png") or a directory of images.
// Throws a device error (exit 5) for an unknown or unopenable source.
std::unique_ptr<CameraSource> open_camera_source(const std::string& spec);

struct StereoPair {
  StampedImage left, right;
  double skew_ms() const;
};

// A side-by-side frame (left eye in the left half) as a pair with the frame's stamp and seq for
// both eyes (copies). An odd width gives a right eye one column wider, which the pipeline's size
// check refuses (a stage error): a camera that changes its format mid-run is answered with STOP.
StereoPair split_side_by_side(const StampedImage& frame);

// Captures both eyes; live sources each in a thread keeping only the newest frame.
class StereoCapture {
 public:
  StereoCapture(std::unique_ptr<CameraSource> left, std::unique_ptr<CameraSource> right, double max_skew_ms);
  // One source delivering both eyes side by side in each frame (split_side_by_side): one clock,
  // so every pair is synchronised (skew 0).
  StereoCapture(std::unique_ptr<CameraSource> side_by_side, double max_skew_ms);
  ~StereoCapture();
  // The newest synchronised pair not yet returned, waiting at most `timeout`. nullopt on timeout,
  // on an unsynchronised pair (counted in rejected()), or when a source has ended (ended()).
  std::optional<StereoPair> next(std::chrono::milliseconds timeout);
  bool ended() const { return ended_; }
  // Finite sources only (files, sequences, directories, the simulator): read in lockstep.
  bool lockstep() const { return lockstep_; }
  int64_t rejected() const { return rejected_; }
  int64_t dropped() const { return dropped_; }

 private:
  struct Slot {
    std::mutex m;
    std::optional<StampedImage> newest;
    int64_t taken_seq = -1;  // seq of the newest frame once next() has used it
    bool ended = false;
  };
  void run(CameraSource* src, Slot* slot);
  void start_threads();
  std::unique_ptr<CameraSource> left_, right_;  // side by side: left_ only
  bool side_by_side_ = false;
  double max_skew_ms_;
  bool lockstep_;
  Slot slots_[2];
  std::condition_variable cv_;
  std::mutex cv_m_;
  std::atomic<bool> stop_{false};
  std::thread threads_[2];
  std::atomic<bool> finished_[2] = {false, false};
  int64_t last_seq_[2] = {-1, -1};
  bool ended_ = false;
  std::atomic<int64_t> rejected_{0}, dropped_{0};
};

// The cameras of a live run, checked against the rig's image size (px; `eye_size` is called once
// the sources are open, so a missing camera is reported before a missing rig): `stereo` =
// "sbs:SOURCE" (one source, both eyes side by side) or, when empty, `left` and `right` (source
// strings as open_camera_source). `settings` go to every V4L2 device (apply_camera_settings, read
// back); given for a source that is no device they are a usage error (exit 2). A reported frame size
// that does not fit (an odd side-by-side width, eyes other than `eye`) throws before any frame is
// taken: bad input (exit 3) for files, sequences and directories, a device error (exit 5) for live
// sources (devices, gst: pipelines).
struct StereoCameras {
  std::unique_ptr<StereoCapture> capture;
  json camera;  // layout, sources, frame and eye size, controls: kept in a recording's camera.json
};
StereoCameras open_stereo_cameras(const std::string& stereo, const std::string& left, const std::string& right,
                                  const CameraSettings& settings, const std::function<cv::Size()>& eye_size,
                                  double max_skew_ms);

// Servo angles of one steerable laser, deg (pan > 0 turns the fan right, tilt > 0 down; the
// simulator's convention, docs/formats.md#binocle-avoid-live).
struct LaserAim {
  double pan_deg = 0, tilt_deg = 0;
};

// What the loop drives. Implementations: serial motors/servos, a record for tests.
class Actuators {
 public:
  virtual ~Actuators() = default;
  virtual void stop() = 0;                                   // must not throw
  virtual void drive(double speed, double turn_percent) = 0;  // may throw a device error
  virtual void park_lasers() = 0;                            // must not throw
  // One aim per laser, in laser order; may throw a device error. Default: no laser servos.
  virtual void aim_lasers(const std::vector<LaserAim>& aims) { (void)aims; }
};

// The `servo_deg` key of a decision record ([[pan, tilt], ...]); empty when absent or malformed.
std::vector<LaserAim> aims_from_json(const json& decision);

struct LiveOptions {
  double max_skew_ms = 20.0;         // pairs further apart are rejected
  double stale_timeout_ms = 80.0;    // no decision from a fresh pair within this -> STOP (watchdog)
  int max_frames = -1;               // stop after this many processed pairs (-1 = unlimited)
  double max_seconds = -1;           // stop after this long (-1 = unlimited)
  bool validate(std::string* why) const;
};

struct LiveSummary {
  int64_t frames = 0, stops = 0, stale = 0, stage_errors = 0, device_errors = 0, rejected = 0;
  double mean_latency_ms = 0, max_latency_ms = 0, fps = 0;
  json to_json() const;
};

// Per pair: the stage computes a decision record with at least `action`, `speed`,
// `turn_percent` (and `servo_deg` when it steers lasers: passed to Actuators::aim_lasers); exceptions are caught, logged, recorded and answered with STOP.
using LiveStage = std::function<json(const StereoPair& pair, int64_t frame)>;
// Receives every record (decisions and safety events) for stdout / recording.
using LiveSink = std::function<void(const json& record)>;

// Runs until the sources end, max_frames/max_seconds, or interrupted(); always ends with STOP
// and parked lasers. Safety events: "stale" (no fresh pair in time), "stage_error", "device_error",
// "interrupted", "ended".
LiveSummary run_live_loop(StereoCapture& capture, const LiveStage& stage, Actuators& actuators,
                          const LiveSink& sink, const LiveOptions& options);

}  // namespace binocle
