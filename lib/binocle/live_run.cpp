#include "binocle/live_run.hpp"

#include <algorithm>
#include <cstdio>

#include <spdlog/spdlog.h>

#include "binocle/devices.hpp"
#include "binocle/error.hpp"
#include "binocle/interrupt.hpp"
#include "binocle/live_pipeline.hpp"
#include "binocle/live_record.hpp"
#include "binocle/run_context.hpp"
#include "binocle/sim_robot.hpp"

namespace binocle {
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

LiveSource::LiveSource() = default;
LiveSource::LiveSource(LiveSource&&) noexcept = default;
LiveSource::~LiveSource() = default;

LiveSource open_live_source(const LiveRunOptions& c) {
  LiveSource s;
  s.sim = c.left.rfind("sim:", 0) == 0;
  s.replay = !c.replay.empty();
  const bool sbs = !c.stereo.empty();
  if (int(s.replay) + int(!c.left.empty()) + int(sbs) != 1)
    throw Error(ExitCode::usage, "give one of --left (with --right), --stereo sbs:SOURCE or --replay");
  if (c.camera.any() && (s.replay || s.sim))
    throw Error(ExitCode::usage, "camera controls are not used with --replay or a sim: source");
  if (s.replay) {
    if (!c.right.empty() || !c.rig.empty()) throw Error(ExitCode::usage, "--right and --rig are not used with --replay");
    Replay r = open_replay(c.replay);
    s.rig = r.rig;
    s.capture = std::make_unique<StereoCapture>(std::move(r.left), std::move(r.right), c.max_skew_ms);
  } else if (s.sim) {
    if (!c.right.empty()) throw Error(ExitCode::usage, "--right is not used with a sim: source");
    const LivePipelineOptions popt;  // its full speed and full turn are the simulated robot's too
    try {
      s.robot = std::make_unique<SimulatedRobot>(c.left.substr(4), c.seed, popt.full_speed_mm_s, popt.full_turn_deg_s,
                                                 c.supersample);
    } catch (const Error& e) {
      throw_device(c.left, e.what());
    }
    s.rig = s.robot->rig();
    s.capture = std::make_unique<StereoCapture>(s.robot->left_source(), s.robot->right_source(), c.max_skew_ms);
  } else {
    if (sbs && !c.right.empty()) throw Error(ExitCode::usage, "--right is not used with --stereo");
    if (!sbs && c.right.empty()) throw Error(ExitCode::usage, "--right is required for a camera source");
    if (c.rig.empty()) throw Error(ExitCode::usage, "--rig is required for a camera source");
    StereoCameras cams = open_stereo_cameras(
        c.stereo, c.left, c.right, c.camera,
        [&] {
          s.rig = load_rig(c.rig);
          return s.rig.image_size;
        },
        c.max_skew_ms);
    s.capture = std::move(cams.capture);
    s.camera_record = std::move(cams.camera);
  }
  return s;
}

std::unique_ptr<Actuators> open_serial_actuators(const LiveRunOptions& c, const LiveSource& source) {
  if (c.dry_run || source.replay || (c.motor.empty() && c.servos.empty())) return nullptr;
  std::unique_ptr<MotorDriver> motors;
  std::unique_ptr<ServoController> servos;
  if (!c.motor.empty()) motors = std::make_unique<MotorDriver>(std::make_shared<SerialPort>(c.motor, 115200));
  if (!c.servos.empty()) servos = open_servo_controller(c.servos);
  auto serial = std::make_unique<SerialActuators>(std::move(motors), std::move(servos), c.laser_channels);
  serial->stop();  // a known state before the first frame
  return serial;
}

int run_live(const LiveRunOptions& c) {
  LiveSource src = open_live_source(c);
  SimulatedRobot* robot = src.robot.get();
  const std::unique_ptr<Actuators> serial = open_serial_actuators(c, src);
  DryRunActuators dry;
  Actuators& act = serial ? *serial : (robot && !c.dry_run ? robot->actuators() : static_cast<Actuators&>(dry));

  LivePipelineOptions popt;
  popt.disparity.max_disp = c.max_disp;
  popt.maneuver = c.maneuver;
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
  LivePipeline pipeline(src.rig, popt);
  // The first frame is taken with the lasers where the scanner starts its patrol.
  if (c.lasers && !src.replay) act.aim_lasers(pipeline.aims());
  LiveOptions lopt;
  lopt.max_skew_ms = c.max_skew_ms;
  // The renderer and the disk are no cameras: their pace is not a fault.
  lopt.stale_timeout_ms =
      src.sim || src.replay || src.capture->lockstep() ? std::max(c.stale_ms, 60000.0) : c.stale_ms;
  lopt.max_frames = c.max_frames;
  lopt.max_seconds = c.max_seconds;
  std::string why;
  if (!lopt.validate(&why)) throw Error(ExitCode::usage, why);

  const json meta = meta_json({src.replay ? c.replay : !c.stereo.empty() ? c.stereo : c.left, c.right, c.rig});
  const json& camera_record = src.camera_record;
  std::unique_ptr<LiveRecorder> recorder;
  if (!c.record.empty()) {
    recorder = std::make_unique<LiveRecorder>(c.record, src.rig);
    if (!camera_record.is_null()) recorder->set_camera(camera_record);
  }
  JsonLinesWriter out(c.output);
  out.keep_when_interrupted();  // a live run ends at the interrupt: its log up to there is complete
  bool first = true;
  const LiveSummary summary = run_live_loop(
      *src.capture,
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

}  // namespace binocle
