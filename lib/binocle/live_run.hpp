// binocle-avoid live as one library call (docs/formats.md#binocle-avoid-live): the run's options
// with their one JSON field list (--dump-config, --config), the source selection (cameras, a
// side-by-side camera, a recording, or the simulator in closed loop), the actuator selection
// (serial motor driver and servo controller, the simulated robot, or a dry run) and the loop.
#pragma once
#include <memory>
#include <string>
#include <vector>

#include "binocle/actuators.hpp"
#include "binocle/camera_controls.hpp"
#include "binocle/json_cv.hpp"
#include "binocle/live.hpp"
#include "binocle/maneuver.hpp"
#include "binocle/rig.hpp"

namespace binocle {

class SimulatedRobot;

NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(CameraSettings, size, fps, fourcc, exposure, gain, white_balance_k)

struct LiveRunOptions {
  std::string left;    // left camera source, or sim:SCENE.yaml for both eyes
  std::string right;   // right camera source (not with sim:)
  std::string stereo;  // sbs:SOURCE: both eyes side by side in one frame (instead of left/right)
  std::string replay;  // a recorded run's directory (lockstep, drives nothing)
  std::string rig;     // rig YAML with rectification (cameras only)
  std::string motor;   // motor driver serial port
  std::string servos;  // maestro:PORT[@baud] | ssc32:PORT[@baud]
  std::string record;  // save the run as a dataset directory; "" = no
  std::string output = "-";                      // decision and safety records, JSON Lines
  CameraSettings camera;                         // V4L2 controls
  std::vector<int> laser_channels{0, 1, 2, 3};  // servo channels: pan, tilt of laser 0, then of laser 1, ...
  std::vector<std::string> laser_mounts;         // "x,y,z,roll" (mm, deg) per steerable laser
  bool lasers = false;                           // the laser path (stripes, active scanning, door/step)
  bool jamb_nearer = false;                      // lasers: the jambs refitted nearer by dead reckoning
  double max_skew_ms = 20;                       // pairs further apart are rejected, ms
  double stale_ms = 80;                          // STOP when no fresh pair is processed within this, ms
  double max_seconds = -1;                       // stop after this long, s (-1 = unlimited)
  double scan_range_mm = 3000;                   // lasers: depth jumps nearer than this start a HALT, mm
  double scan_step_deg = 0.5;                    // lasers: focused raster step, deg
  int max_frames = -1;                           // stop after this many pairs (-1 = unlimited)
  int max_disp = 128;                            // disparity search range, px (multiple of 16)
  int supersample = 0;                           // simulator samples per pixel side (0 = the scene's)
  bool dry_run = false;                          // drive nothing (decisions are still written)
  uint64_t seed = 0;                             // simulator noise seed
  ManeuverOptions maneuver;                      // the decision rule, as binocle-avoid decide's
};
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(LiveRunOptions, left, right, stereo, replay, rig, motor, servos, record,
                                                output, camera, laser_channels, laser_mounts, lasers, jamb_nearer,
                                                max_skew_ms, stale_ms, max_seconds, scan_range_mm, scan_step_deg,
                                                max_frames, max_disp, supersample, dry_run, seed, maneuver)

// Where the pairs come from. Exactly one of left (with right, or sim:), stereo or replay; usage
// errors (exit 2) for a wrong combination, device errors (exit 5) for a source that cannot open.
struct LiveSource {
  std::unique_ptr<SimulatedRobot> robot;  // sim: only
  std::unique_ptr<StereoCapture> capture;
  Rig rig;
  json camera_record;  // cameras: layout, sources and controls (null otherwise)
  bool sim = false, replay = false;
  LiveSource();
  LiveSource(LiveSource&&) noexcept;
  ~LiveSource();
};
LiveSource open_live_source(const LiveRunOptions& options);

// The serial actuators (opened and stopped now, so a missing port fails before anything runs),
// or null when the run drives none (dry run, replay, no --motor/--servos).
std::unique_ptr<Actuators> open_serial_actuators(const LiveRunOptions& options, const LiveSource& source);

// The whole run: source, actuators, the per-pair pipeline, the fail-safe loop, the records and the
// closing summary written to options.output (and the recording). Returns the exit code.
int run_live(const LiveRunOptions& options);

}  // namespace binocle
