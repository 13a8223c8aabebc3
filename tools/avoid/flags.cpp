#include "flags.hpp"


using namespace binocle;

// The decision rule's options, for `decide` and for `live` (which decides the same way).
void add_maneuver_options(CLI::App& app, ManeuverOptions& o) {
  app.add_option("--near", o.near_mm, "Near threshold n, mm: closer -> stop")->capture_default_str();
  app.add_option("--far", o.far_mm, "Far threshold f, mm: beyond -> forward")->capture_default_str();
  app.add_option("--robot-width", o.robot_width_mm, "Robot width, mm")->capture_default_str();
  app.add_option("--clearance", o.clearance_mm, "Lateral margin each side, mm")->capture_default_str();
  app.add_option("--overshoot", o.overshoot_percent, "Turn % when the obstacle overshoots the middle")
      ->capture_default_str();
  app.add_option("--windows", o.windows, "Seed 002 windows across the image (even)")->capture_default_str();
  app.add_option("--hysteresis", o.hysteresis, "Switch side only if the other is freer by this (0..1)")
      ->capture_default_str();
  app.add_option("--hysteresis-deg", o.hysteresis_deg, "Profile mode: penalty for the other side, deg")
      ->capture_default_str();
  app.add_option("--max-step", o.max_step_mm, "Highest traversable step, mm")->capture_default_str();
  app.add_option("--ttc-stop", o.ttc_stop_s, "Stop below this time to collision, s")->capture_default_str();
  app.add_option("--ttc-slow", o.ttc_slow_s, "Slow down below this time to collision, s")->capture_default_str();
  app.add_option("--min-confidence", o.min_confidence, "Ignore obstacles below this confidence")
      ->capture_default_str();
  app.add_option("--half-fov", o.half_fov_deg, "Profile mode: headings searched, ±deg")->capture_default_str();
}


void add_live_options(CLI::App& live, LiveRunOptions& c, std::string& camera_size) {
  live.footer(
      "Sources: /dev/videoN or N (V4L2), gst:PIPELINE, a video file, an image pattern (%06d), a directory,\n"
      "or sim:SCENE.yaml for both eyes (the simulator in closed loop with the commanded motion).\n"
      "--stereo sbs:SOURCE: one source with both eyes side by side in each frame (left eye left).\n"
      "Camera controls (--camera-size, --camera-fps, --camera-fourcc, --exposure, --gain, --white-balance)\n"
      "are set on V4L2 devices and read back; a device that refuses or ignores one is exit 5.\n"
      "Safety: STOP and parked lasers when no fresh synchronised pair is processed within --stale-ms,\n"
      "when a stage throws, when a serial write fails, and on SIGINT/SIGTERM.\n\n"
      "Lasers (--lasers): stripes -> 3D -> the PATROL/HALT/FOCUSED scanner steers the servos; the robot\n"
      "stands while it halts and rasters; door and step go into the records when MEASURED.\n\n"
      "Examples:\n"
      "  binocle-avoid live --left sim:data/scenes/avoid_right_obstacle.yaml --max-frames 10 --dry-run\n"
      "  binocle-avoid live --left sim:data/scenes/corridor_door_approach.yaml --lasers --max-frames 24\n"
      "  binocle-avoid live --left /dev/video0 --right /dev/video1 --rig rig.yaml \\\n"
      "      --motor /dev/ttyUSB0 --servos maestro:/dev/ttyACM0 --record run1 > decisions.jsonl\n"
      "  binocle-avoid live --stereo sbs:/dev/video0 --rig rig.yaml --camera-size 2560x720 --camera-fps 30 \\\n"
      "      --exposure 100 --gain 16 --white-balance 4600 --record run2 > decisions.jsonl\n"
      "  binocle-avoid live --replay run1 > replayed.jsonl");
  live.add_option("--left", c.left, "Left camera source (or sim:SCENE.yaml for both)");
  live.add_option("--replay", c.replay, "Replay a --record directory (lockstep, drives nothing)");
  live.add_option("--record", c.record, "Save the run as a dataset directory (must not exist or be empty)");
  live.add_option("--right", c.right, "Right camera source (not with sim:)");
  live.add_option("--stereo", c.stereo, "sbs:SOURCE: both eyes side by side in one frame (instead of --left/--right)");
  live.add_option("--camera-size", camera_size, "V4L2: frame size WxH, px (side by side: both eyes)");
  live.add_option("--camera-fps", c.camera.fps, "V4L2: frame rate, frames/s");
  live.add_option("--camera-fourcc", c.camera.fourcc, "V4L2: pixel format (MJPG, YUYV, ...)");
  live.add_option("--exposure", c.camera.exposure, "V4L2: fixed exposure (auto off), units of 100 us");
  live.add_option("--gain", c.camera.gain, "V4L2: fixed gain, device units");
  live.add_option("--white-balance", c.camera.white_balance_k, "V4L2: fixed white balance (auto off), K");
  live.add_option("--rig", c.rig, "Rig YAML with rectification (not with sim:)");
  live.add_option("--motor", c.motor, "Motor driver serial port (line protocol, docs/formats.md#devices)");
  live.add_option("--servos", c.servos, "Laser servo controller: maestro:PORT[@baud] | ssc32:PORT[@baud]");
  live.add_option("--laser-channels", c.laser_channels,
                  "Servo channels: pan, tilt of laser 0, then of laser 1, ... (parked at 0 deg on STOP)")
      ->capture_default_str();
  live.add_flag("--lasers", c.lasers, "Run the laser path: stripes, active scanning, door/step (off by default)");
  live.add_option("--scan-range-mm", c.scan_range_mm, "--lasers: depth jumps nearer than this start a HALT, mm")
      ->capture_default_str();
  live.add_option("--scan-step-deg", c.scan_step_deg, "--lasers: focused raster step, deg")->capture_default_str();
  live.add_flag("--jamb-nearer", c.jamb_nearer,
                "--lasers: keep the first raster's door, dead-reckon it and refit the jambs in the images on the way "
                "to the step check (a jamb fit per approach frame, ~0.2 s: mind --stale-ms)");
  live.add_option("--laser-mount", c.laser_mounts,
                  "A steerable laser 'x,y,z,roll' (mm in the left camera frame, deg; repeat per laser; "
                  "sim: the scene's)");
  live.add_option("--max-skew-ms", c.max_skew_ms, "Reject pairs further apart than this, ms")->capture_default_str();
  live.add_option("--stale-ms", c.stale_ms, "STOP when no fresh pair is processed within this, ms")
      ->capture_default_str();
  live.add_option("--max-frames", c.max_frames, "Stop after this many pairs (-1 = run until interrupted)");
  live.add_option("--max-seconds", c.max_seconds, "Stop after this long, s");
  live.add_option("--max-disp", c.max_disp, "Disparity search range, px (multiple of 16)")->capture_default_str();
  live.add_option("-o,--output", c.output, "Decision and safety records, JSON Lines ('-' = stdout)");
  live.add_flag("--dry-run", c.dry_run, "Drive nothing (decisions are still printed)");
  live.add_option("--seed", c.seed, "Simulator noise seed");
  live.add_option("--supersample", c.supersample, "Simulator samples per pixel side (0 = the scene's)");
}

