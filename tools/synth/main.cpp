// binocle-synth: renders a scene file into a dataset directory with ground truth.
#include <iostream>
#include <optional>

#include <CLI/CLI.hpp>
#include <spdlog/spdlog.h>

#include "common/tool.hpp"
#include "binocle/error.hpp"
#include "binocle/io.hpp"
#include "binocle/scene_family.hpp"
#include "binocle/synth.hpp"

int main(int argc, char** argv) {
  CLI::App app{
      "Render a simulator scene (stereo or mono, lasers on and off) into a dataset directory with\n"
      "ground truth: rig.yaml, frames.jsonl, left/ right/ [left_off/ right_off/], truth/.\n"
      "Prints one JSON record per frame on stdout. Scene format: docs/formats.md#simulator.\n\n"
      "Example:\n"
      "  $ binocle-synth data/scenes/corridor_door.yaml -o /tmp/door --frames 4 --seed 7\n"
      "  {\"frame\":\"000000\",\"left\":\"/tmp/door/left/000000.png\",...,\"truth\":\"/tmp/door/truth/000000.json\"}\n"
      "  $ binocle-synth data/families/boxes.yaml --draw 12 -o /tmp/boxes12   # scene 12 of a family\n"
      "  $ binocle-synth /tmp/boxes12/scene_drawn.yaml --seed 12 -o /tmp/again  # the same images again\n",
      "binocle-synth"};
  std::string scene, outdir;
  int frames = -1;
  binocle::synth::SimOptions opt;
  binocle::ConfigFlags cfg;
  uint64_t draw_flag = 0;
  std::optional<uint64_t> draw;  // --draw N, or a config file's "draw"
  app.add_option("scene", scene, "Scene YAML file (data/scenes/*.yaml) or scene family (data/families/*.yaml)")
      ->required();
  app.add_option("-o,--output", outdir, "Output dataset directory (created; required unless --config gives it)");
  app.add_option("--frames", frames, "Number of frames (default: the scene's)")->check(CLI::PositiveNumber);
  auto* o_seed = app.add_option("--seed", opt.seed, "Noise seed (same seed -> identical images; with --draw: N)");
  auto* o_draw = app.add_option("--draw", draw_flag,
                                "Draw scene number N of a scene family; the drawn scene is written to "
                                "OUTDIR/scene_drawn.yaml");
  app.add_option("--supersample", opt.supersample, "Samples per pixel side, K x K (default: the scene's)")
      ->check(CLI::Range(1, 16));
  app.add_flag("--noise-free", opt.noise_free, "No sensor noise (exact rounding of the rendered radiance)");
  binocle::add_config_flags(app, cfg);
  binocle::add_common_flags(app);

  return binocle::tool_main(app, argc, argv, [&]() -> int {
    if (*o_draw) draw = draw_flag;
    const auto options_json = [&] {
      binocle::json j = opt.to_json();
      j["scene"] = scene;
      j["output"] = outdir;
      j["frames"] = frames;
      j["draw"] = draw ? binocle::json(*draw) : binocle::json();  // null: not a family draw
      return j;
    };
    binocle::apply_config(app, cfg, options_json(), [&](const binocle::json& j) {
      opt = j.get<binocle::synth::SimOptions>();
      scene = j.at("scene").get<std::string>();
      outdir = j.at("output").get<std::string>();
      frames = j.at("frames").get<int>();
      draw = j.at("draw").is_null() ? std::nullopt : std::optional<uint64_t>(j.at("draw").get<uint64_t>());
    });
    if (*o_draw) draw = draw_flag;  // the flag wins
    std::string why;
    if (!opt.validate(&why)) throw binocle::Error(binocle::ExitCode::usage, why);
    if (*o_draw && !*o_seed && cfg.path.empty()) opt.seed = *draw;  // a config file carries its seed
    if (cfg.dump) {
      std::cout << options_json().dump(2) << std::endl;
      return 0;
    }
    if (outdir.empty()) throw binocle::Error(binocle::ExitCode::usage, "--output is required");
    const binocle::fs::path root(outdir);
    std::string scene_file = scene;
    if (draw) {
      const auto drawn = binocle::synth::draw_scene(scene, *draw);
      binocle::fs::create_directories(root);
      scene_file = (root / "scene_drawn.yaml").string();
      binocle::write_text_atomically(scene_file, drawn.yaml + "# rendered with --seed " + std::to_string(opt.seed) + "\n");
      spdlog::info("drew scene {} of {} ({} value(s), {} attempt(s)) into {}", *draw, scene, drawn.values.size(),
                   drawn.attempts, scene_file);
    } else if (binocle::synth::is_family(scene)) {
      throw binocle::Error(binocle::ExitCode::usage, scene + " is a scene family: give --draw N to draw one scene");
    }
    const auto sim = binocle::synth::Simulator::from_file(scene_file, opt);
    const int n = frames > 0 ? frames : sim.frame_count();
    spdlog::info("rendering {} frame(s) of scene '{}' ({}x{}, {}, supersample {}x{}) into {}", n, sim.scene_name(),
                 sim.rig().image_size.width, sim.rig().image_size.height, sim.rig().is_stereo() ? "stereo" : "mono",
                 sim.supersample(), sim.supersample(), outdir);
    size_t stripe_points = 0;
    const int written = sim.write_dataset(root, n, [&](const binocle::synth::RenderedFrame& f, const binocle::json& rec) {
      binocle::json out;
      out["frame"] = f.name;
      out["t"] = rec["t"];
      out["left"] = (root / rec["left"].get<std::string>()).string();
      if (rec.contains("right")) out["right"] = (root / rec["right"].get<std::string>()).string();
      if (rec.contains("left_off")) out["left_off"] = (root / rec["left_off"].get<std::string>()).string();
      if (rec.contains("right_off")) out["right_off"] = (root / rec["right_off"].get<std::string>()).string();
      out["rig"] = (root / "rig.yaml").string();
      out["truth"] = (root / rec["truth"].get<std::string>()).string();
      out["lasers"] = rec["lasers"];
      std::cout << out.dump() << std::endl;
      for (const auto& s : f.truth["stripes"]) stripe_points += s["points"].size();
    });
    spdlog::info("wrote {} of {} frame(s), {} truth stripe point(s) to {}", written, n, stripe_points, outdir);
    return 0;
  });
}
