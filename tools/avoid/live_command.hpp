// binocle-avoid live: option parsing and the run, kept apart from main.cpp's `decide`.
#pragma once
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "binocle/camera_controls.hpp"
#include "binocle/maneuver.hpp"

struct LiveCommand {
  std::string left, right, rig, motor, servos, record, replay, output = "-";
  std::string stereo;                            // sbs:SOURCE
  std::string camera_size;                       // WxH, the device's frame
  binocle::CameraSettings camera;                // V4L2 controls (size from camera_size)
  std::vector<int> laser_channels{0, 1, 2, 3};  // pan, tilt of laser 0, then of laser 1, ...
  std::vector<std::string> laser_mounts;         // "x,y,z,roll" (mm, deg) per steerable laser
  bool lasers = false;
  bool jamb_nearer = false;  // --lasers: the jambs refitted nearer by dead reckoning
  double max_skew_ms = 20, stale_ms = 80, max_seconds = -1;
  double scan_range_mm = 3000, scan_step_deg = 0.5;  // --lasers: discontinuities nearer than this halt; raster step
  int max_frames = -1, max_disp = 128, supersample = 0;
  bool dry_run = false;
  uint64_t seed = 0;
};

void add_live_options(CLI::App& live, LiveCommand& c);
int run_live_command(const LiveCommand& c, const binocle::ManeuverOptions& maneuver);
