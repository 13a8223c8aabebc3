#include "live_command.hpp"

#include <cstdio>
#include <iostream>

#include <spdlog/spdlog.h>

#include "common/tool.hpp"
#include "binocle/actuators.hpp"
#include "binocle/error.hpp"
#include "binocle/live.hpp"
#include "binocle/live_pipeline.hpp"
#include "binocle/live_record.hpp"
#include "binocle/sim_robot.hpp"

using namespace binocle;

void add_live_options(CLI::App& live, LiveCommand& c) {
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
  live.add_option("--camera-size", c.camera_size, "V4L2: frame size WxH, px (side by side: both eyes)");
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

namespace {
LaserMount parse_mount(const std::string& s) {
  LaserMount m;
  double v[4];
  char tail = 0;
  if (std::sscanf(s.c_str(), "%lf,%lf,%lf,%lf%c", &v[0], &v[1], &v[2], &v[3], &tail) != 4)
    throw Error(ExitCode::usage, std::string("--laser-mount '").append(s).append("': expected x,y,z,roll (mm, deg)"));
  m.origin_mm = {v[0], v[1], v[2]};
  m.roll_deg = v[3];
  return m;
}
}  // namespace

int run_live_command(const LiveCommand& c, const ManeuverOptions& maneuver) {
  std::unique_ptr<SimulatedRobot> robot;
  std::unique_ptr<StereoCapture> capture;
  LivePipelineOptions popt;  // its full speed and full turn are the simulated robot's too
  Rig rig;
  const bool sim = c.left.rfind("sim:", 0) == 0;
  const bool replay = !c.replay.empty();
  const bool sbs = !c.stereo.empty();
  if (int(replay) + int(!c.left.empty()) + int(sbs) != 1)
    throw Error(ExitCode::usage, "give one of --left (with --right), --stereo sbs:SOURCE or --replay");
  CameraSettings camera = c.camera;
  if (!c.camera_size.empty()) camera.size = parse_frame_size(c.camera_size, "--camera-size");
  if (camera.any() && (replay || sim))
    throw Error(ExitCode::usage, "camera controls are not used with --replay or a sim: source");
  json camera_record;
  if (replay) {
    if (!c.right.empty() || !c.rig.empty()) throw Error(ExitCode::usage, "--right and --rig are not used with --replay");
    Replay r = open_replay(c.replay);
    rig = r.rig;
    capture = std::make_unique<StereoCapture>(std::move(r.left), std::move(r.right), c.max_skew_ms);
  } else if (sim) {
    if (!c.right.empty()) throw Error(ExitCode::usage, "--right is not used with a sim: source");
    try {
      robot = std::make_unique<SimulatedRobot>(c.left.substr(4), c.seed, popt.full_speed_mm_s, popt.full_turn_deg_s,
                                               c.supersample);
    } catch (const Error& e) {
      throw_device(c.left, e.what());
    }
    rig = robot->rig();
    capture = std::make_unique<StereoCapture>(robot->left_source(), robot->right_source(), c.max_skew_ms);
  } else {
    if (sbs && !c.right.empty()) throw Error(ExitCode::usage, "--right is not used with --stereo");
    if (!sbs && c.right.empty()) throw Error(ExitCode::usage, "--right is required for a camera source");
    if (c.rig.empty()) throw Error(ExitCode::usage, "--rig is required for a camera source");
    StereoCameras cams = open_stereo_cameras(
        c.stereo, c.left, c.right, camera,
        [&] {
          rig = load_rig(c.rig);
          return rig.image_size;
        },
        c.max_skew_ms);
    capture = std::move(cams.capture);
    camera_record = std::move(cams.camera);
  }
  // Actuators: serial devices are opened before anything runs, so a missing port fails early (exit 5).
  std::unique_ptr<Actuators> serial;
  if (!c.dry_run && !replay && (!c.motor.empty() || !c.servos.empty())) {
    std::unique_ptr<MotorDriver> motors;
    std::unique_ptr<ServoController> servos;
    if (!c.motor.empty()) motors = std::make_unique<MotorDriver>(std::make_shared<SerialPort>(c.motor, 115200));
    if (!c.servos.empty()) servos = open_servo_controller(c.servos);
    serial = std::make_unique<SerialActuators>(std::move(motors), std::move(servos), c.laser_channels);
    serial->stop();  // a known state before the first frame
  }
  DryRunActuators dry;
  Actuators& act = serial ? *serial : (robot && !c.dry_run ? robot->actuators() : static_cast<Actuators&>(dry));

  popt.disparity.max_disp = c.max_disp;
  popt.maneuver = maneuver;
  popt.lasers = c.lasers;
  popt.scan.max_range_mm = c.scan_range_mm;
  popt.scan.focused_step_deg = c.scan_step_deg;
  popt.jamb_nearer = c.jamb_nearer;
  if (c.jamb_nearer && !c.lasers) throw Error(ExitCode::usage, "--jamb-nearer needs --lasers");
  for (const auto& m : c.laser_mounts) popt.laser_mounts.push_back(parse_mount(m));
  if (c.lasers && popt.laser_mounts.empty() && robot) popt.laser_mounts = robot->laser_mounts();
  // The simulator runs in lockstep (its frames' stamps are wall time): dead reckoning at its rate.
  if (robot) popt.frame_interval_s = robot->frame_interval_s();
  if (c.lasers && popt.laser_mounts.empty())
    throw Error(ExitCode::usage, robot ? "--lasers: the scene has no steerable laser"
                                       : "--lasers needs --laser-mount x,y,z,roll for each steerable laser");
  LivePipeline pipeline(rig, popt);
  // The first frame is taken with the lasers where the scanner starts its patrol.
  if (c.lasers && !replay) act.aim_lasers(pipeline.aims());
  LiveOptions lopt;
  lopt.max_skew_ms = c.max_skew_ms;
  // The renderer and the disk are no cameras: their pace is not a fault.
  lopt.stale_timeout_ms = sim || replay || capture->lockstep() ? std::max(c.stale_ms, 60000.0) : c.stale_ms;
  lopt.max_frames = c.max_frames;
  lopt.max_seconds = c.max_seconds;
  std::string why;
  if (!lopt.validate(&why)) throw Error(ExitCode::usage, why);

  const json meta = meta_json({replay ? c.replay : sbs ? c.stereo : c.left, c.right, c.rig});
  std::unique_ptr<LiveRecorder> recorder;
  if (!c.record.empty()) {
    recorder = std::make_unique<LiveRecorder>(c.record, rig);
    if (!camera_record.is_null()) recorder->set_camera(camera_record);
  }
  JsonLinesWriter out(c.output);
  out.keep_when_interrupted();  // a live run ends at the interrupt: its log up to there is complete
  bool first = true;
  const LiveSummary summary = run_live_loop(
      *capture,
      [&](const StereoPair& p, int64_t f) {
        json d;
        try {
          d = pipeline.process(p, f);
        } catch (const std::exception& e) {
          if (recorder) recorder->add_frame(f, p, json{{"error", e.what()}});
          throw;
        }
        if (recorder) recorder->add_frame(f, p, d);
        return d;
      },
      act,
      [&](const json& r) {
        json rec = r;
        if (first) rec["meta"] = meta;
        if (first && !camera_record.is_null()) rec["camera"] = camera_record;
        first = false;
        if (recorder && rec.contains("event")) recorder->add_event(rec);
        out.write(rec);
      },
      lopt);
  json s = summary.to_json();
  s["format"] = "binocle.live_summary/1";
  if (robot) s["render_ms_total"] = robot->render_ms_total();
  if (recorder) {
    s["recorded_frames"] = recorder->close();
    s["record_dropped"] = recorder->dropped();
  }
  out.write(s);
  out.close();
  spdlog::info("{} frames, {:.1f} fps, latency mean {:.1f} ms, {} stops", summary.frames, summary.fps,
               summary.mean_latency_ms, summary.stops);
  return interrupted() ? int(ExitCode::interrupted) : 0;
}
