// binocle-avoid: maneuver decisions from obstacle records. `decide` works offline on records;
// `live` drives cameras, servos and motors (binocle::run_live).
#include <CLI/CLI.hpp>

#include "binocle/error.hpp"
#include "binocle/io.hpp"
#include "binocle/live_run.hpp"
#include "binocle/maneuver.hpp"
#include "common/tool.hpp"
#include "flags.hpp"

using namespace binocle;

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
  bool no_profile = false;
  ConfigFlags cfg;
  decide->add_option("input", input, "Obstacle records, JSON Lines; '-' = stdin")->capture_default_str();
  decide->add_option("-o,--output", output, "Decision records, JSON Lines; '-' = stdout")->capture_default_str();
  add_maneuver_options(*decide, o);
  decide->add_flag("--no-profile", no_profile, "Ignore range profiles (seed 002's rule only)");
  add_config_flags(*decide, cfg);

  CLI::App* live = app.add_subcommand("live", "Cameras -> rectify -> disparity -> obstacles -> decision -> motors");
  LiveRunOptions lo;
  std::string camera_size;
  add_live_options(*live, lo, camera_size);
  add_maneuver_options(*live, lo.maneuver);
  add_config_flags(*live, cfg);

  return tool_main(app, argc, argv, [&]() -> int {
    std::string why;
    if (live->parsed()) {
      apply_config(app, cfg, lo, [&](const json& j) { lo = j.get<LiveRunOptions>(); });
      if (!camera_size.empty()) lo.camera.size = parse_frame_size(camera_size, "--camera-size");
      if (!lo.maneuver.validate(&why)) throw option_error(*live, cfg, why);
      if (!cfg.dump) return run_live(lo);
      write_stdout(json(lo).dump(2) + "\n");
      return 0;
    }
    apply_config(app, cfg, o.to_json(), [&](const json& j) { o = j.get<ManeuverOptions>(); });
    if (no_profile) o.use_profile = false;
    if (!o.validate(&why)) throw option_error(*decide, cfg, why);
    if (cfg.dump) {
      write_stdout(o.to_json().dump(2) + "\n");
      return 0;
    }
    decide_records(o, input, output);
    return 0;
  });
}
