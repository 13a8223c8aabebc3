// binocle-avoid: maneuver decisions from obstacle records. `decide` works offline on records;
// `live` drives cameras, servos and motors (live_command.cpp).
#include <iostream>
#include <map>

#include <CLI/CLI.hpp>
#include <spdlog/spdlog.h>

#include "common/tool.hpp"
#include "binocle/error.hpp"
#include "binocle/io.hpp"
#include "binocle/maneuver.hpp"
#include "live_command.hpp"

using namespace binocle;

namespace {
// The decision rule's options, for `decide` and for `live` (which decides the same way).
void add_maneuver_options(CLI::App& app, binocle::ManeuverOptions& o) {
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
}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "Decides stop / forward / left / right per frame from obstacle records (seed 002's near/far rule\n"
      "and turn percentage, the freest heading of a polar range profile, time-to-collision slow-down,\n"
      "hysteresis, step traversability). One JSON record per frame on stdout.\n\n"
      "Examples:\n"
      "  binocle-avoid decide obstacles.jsonl --near 400 --far 1200 > decisions.jsonl\n"
      "  binocle-measure ... | binocle-avoid decide - --robot-width 300\n",
      "binocle-avoid"};
  add_common_flags(app);
  app.require_subcommand(1);

  CLI::App* decide = app.add_subcommand("decide", "Offline: obstacle records (JSON Lines) -> decisions");
  ManeuverOptions o;
  std::string input = "-", output = "-";
  bool dump_config = false, no_profile = false;
  decide->add_option("input", input, "Obstacle records, JSON Lines; '-' = stdin")->capture_default_str();
  decide->add_option("-o,--output", output, "Decision records, JSON Lines; '-' = stdout")->capture_default_str();
  add_maneuver_options(*decide, o);
  decide->add_flag("--no-profile", no_profile, "Ignore range profiles (seed 002's rule only)");
  decide->add_flag("--dump-config", dump_config, "Print the effective options as JSON and exit");

  CLI::App* live = app.add_subcommand("live", "Cameras -> rectify -> disparity -> obstacles -> decision -> motors");
  LiveCommand lc;
  add_live_options(*live, lc);
  add_maneuver_options(*live, o);

  return tool_main(app, argc, argv, [&]() -> int {
    o.use_profile = !no_profile;
    std::string why;
    if (!o.validate(&why)) throw bad_option(live->parsed() ? *live : *decide, why);
    if (live->parsed()) return run_live_command(lc, o);
    if (dump_config) {
      std::cout << o.to_json().dump(2) << "\n";
      return 0;
    }
    ManeuverPlanner planner(o);
    JsonLinesReader in(input);
    JsonLinesWriter out(output);
    int n = 0;
    std::map<std::string, int> counts;
    while (auto rec = in.next()) {
      if (interrupted()) break;
      const ObstacleFrame fr =
          parse_obstacle_frame(*rec, in.name() + ": line " + std::to_string(in.line_number()));
      const ManeuverDecision d = planner.decide(fr);
      json j = d.to_json(fr.frame.empty() ? std::to_string(n) : fr.frame);
      if (n == 0) j["meta"] = meta_json({input});
      out.write(j);
      ++counts[d.action];
      ++n;
    }
    out.close();
    spdlog::info("{} frames: {} forward, {} left, {} right, {} stop", n, counts["forward"], counts["left"],
                 counts["right"], counts["stop"]);
    return 0;
  });
}
