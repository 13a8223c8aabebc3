// binocle-rectify: rectifies stereo pairs with a rig; optional drift check and epipolar lines.
#include <iostream>

#include <CLI/CLI.hpp>
#include <spdlog/spdlog.h>

#include "common/tool.hpp"
#include "binocle/error.hpp"
#include "binocle/inputs.hpp"
#include "binocle/rectify.hpp"

using namespace binocle;

int main(int argc, char** argv) {
  CLI::App app{
      "Rectifies stereo pairs with a calibrated rig (maps computed once, fixed-point remap) and\n"
      "prints one JSON record per pair (docs/formats.md#binocle-rectify). --check measures the\n"
      "vertical disparity of matched features and says when the rig has moved.\n\n"
      "Examples:\n"
      "  binocle-rectify --rig rig.yaml left01.jpg right01.jpg -o rect --check --epilines\n"
      "  binocle-rectify --rig rig.yaml DATASET -o rect\n"
      "  binocle-synth scene.yaml -o ds | binocle-rectify --rig ds/rig.yaml - -o rect   # records with left/right",
      "binocle-rectify"};
  add_common_flags(app);
  std::string rig_path, outdir;
  std::vector<std::string> inputs;
  rectify::Options o;
  bool fail_on_drift = false;
  ConfigFlags cfg;
  app.add_option("--rig", rig_path, "Rig YAML (binocle-calibrate stereo)")->required();
  app.add_option("inputs", inputs, "DATASET directory, LEFT RIGHT images (or directories/globs), or - for records")
      ->expected(1, 2);
  app.add_option("-o,--output", outdir, "Output directory (left/ right/ rig.yaml [epilines/])")->required();
  app.add_option("--alpha", o.alpha, "Recompute rectification: 0 = only valid pixels, 1 = all pixels");
  app.add_flag("--check", o.check, "Measure vertical disparity of matched features (drift detector)");
  app.add_option("--threshold", o.check_options.threshold_px, "--check: median |dy| (px) that means drift");
  app.add_option("--max-dy", o.check_options.max_dy_px, "--check: vertical search band, +- px");
  app.add_flag("--fail-on-drift", fail_on_drift, "Exit 4 when --check finds drift in any pair");
  app.add_flag("--epilines", o.epilines, "Write side-by-side pictures with horizontal lines to epilines/");
  add_config_flags(app, cfg);

  return tool_main(app, argc, argv, [&] {
    apply_config(app, cfg, o.to_json(), [&](const json& j) { o = rectify::Options::from_json(j); });
    std::string why;
    if (!o.validate(&why)) throw Error(ExitCode::usage, "invalid option: " + why);
    if (cfg.dump) {
      std::cout << o.to_json().dump(2) << "\n";
      return 0;
    }
    if (inputs.empty()) throw Error(ExitCode::usage, "give a DATASET, LEFT RIGHT, or - (see --help)");
    Rig rig;
    try {
      rig = rectify::prepare_rig(load_rig(rig_path), o);
    } catch (const Error& e) {
      if (std::string(e.what()).rfind(rig_path, 0) == 0) throw;
      throw_bad_input(rig_path, e.what());
    }
    const RectifyMaps maps = make_rectify_maps(rig);
    const fs::path out(outdir);
    // OUTDIR is made once the first pair has been read and checked, so bad input leaves nothing.
    bool started = false;
    const auto start_output = [&] {
      if (started) return;
      started = true;
      fs::create_directories(out / "left");
      fs::create_directories(out / "right");
      if (o.epilines) fs::create_directories(out / "epilines");
      save_rig(out / "rig.yaml", rig, provenance().to_line());
    };

    InputOptions io;
    io.rig = rig_path;
    io.need_right = true;
    Inputs frames = open_inputs(inputs, io);
    JsonLinesWriter writer("-");
    int n = 0, drifted = 0;
    while (auto f = frames.next()) {
      if (interrupted()) break;
      rectify::FrameResult r = rectify::rectify_frame(maps, rig, *f, out, o, rig_path, start_output);
      drifted += r.drifted;
      r.record["meta"] = meta_json({f->left.string(), f->right.string(), rig_path});
      writer.write(r.record);
      n++;
    }
    writer.close();
    if (!interrupted()) start_output();  // no pairs: OUTDIR still holds the rectified rig
    spdlog::info("rectified {} pair(s) into {}", n, out.string());
    if (drifted && fail_on_drift) return int(ExitCode::job_failed);
    return 0;
  });
}
