// binocle-disparity: dense disparity (and depth, point clouds) of rectified stereo pairs.
#include <iostream>
#include <sstream>

#include <CLI/CLI.hpp>
#include <spdlog/spdlog.h>

#include "common/tool.hpp"
#include "binocle/disparity.hpp"
#include "binocle/error.hpp"
#include "binocle/inputs.hpp"

using namespace binocle;

namespace {

const char* kHelp = R"(Dense disparity of a rectified stereo pair: our census + semi-global matcher (default),
OpenCV's SGBM (tuned) or block matching. Disparity is in px of the full-resolution left image,
invalid = +inf (PFM) / 0 (PNG16). With a rig (rig.yaml with P1, P2, Q) also depth (mm) and a
coloured PLY point cloud.

Examples:
  # a Middlebury-style rectified pair, no rig
  binocle-disparity aloeL.jpg aloeR.jpg -o disp.pfm --max-disp 224 --color viz.png --png16 disp.png
  # also a filled map for evaluation or display, its filled pixels marked in a mask
  binocle-disparity aloeL.jpg aloeR.jpg -o disp.pfm --max-disp 224 --fill filled.pfm --fill-mask filled.png
  # raw images of a calibrated rig: rectify, then depth and a point cloud
  binocle-disparity left.png right.png --rig rig.yaml --rectify -o d.pfm --depth z.pfm --ply cloud.ply
  # a dataset directory (left/ right/ rig.yaml): one record per frame on stdout
  binocle-disparity run01/ --rectify -o out/ --color out/
  # records {"left": ..., "right": ..., "rig": ...} on stdin
  cat frames.jsonl | binocle-disparity - -o out/ > disparity.jsonl
  # the effective options, to save and replay with --config
  binocle-disparity --preset realtime --dump-config > rt.json

Input: LEFT RIGHT (a pair), a dataset directory, or '-' (JSON Lines records with left, right,
optionally rig and frame). With a directory or '-', -o and the other output options name
directories; files are <frame>_disp.pfm, <frame>_disp.png, <frame>_color.png,
<frame>_conf.pfm, <frame>_depth.pfm, <frame>.ply, <frame>_filled.pfm, <frame>_filled_mask.png.
stdout: one JSON record per pair (format binocle.disparity/1, docs/formats.md).
Exit codes: 0 ok, 2 usage, 3 bad input (unreadable image, size mismatch, option a method
does not allow), 1 internal.)";

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{kHelp, "binocle-disparity"};
  app.formatter(std::make_shared<CLI::Formatter>());
  add_common_flags(app);
  std::vector<std::string> inputs;
  std::string out_path, png16, color, conf, depth, ply, fill, fill_mask, rig_path, config_path, preset, method, subpixel, roi;
  bool rectify = false, dump_config = false, no_lr = false, no_median = false, edge = false, no_margin = false;
  DisparityOptions cli;
  app.add_option("inputs", inputs, "LEFT RIGHT | DATASET_DIR | - (JSON Lines on stdin)")->expected(0, 2);
  app.add_option("-o,--output", out_path, "disparity PFM (a directory for datasets / stdin)");
  app.add_option("--png16", png16, "also write a KITTI 16-bit PNG (d*256, 0 = invalid)");
  app.add_option("--color", color, "also write a colour visualisation with a scale bar");
  app.add_option("--confidence", conf, "also write the confidence map (PFM, 0..1)");
  app.add_option("--depth", depth, "also write depth (PFM, mm; needs --rig)");
  app.add_option("--ply", ply, "also write a coloured point cloud (PLY, mm; needs --rig)");
  app.add_option("--fill", fill,
                 "also write a filled map (PFM): census-sgm's unconfirmed value where only the texture rules "
                 "removed it, a hole-border median, then each hole from the row's background; the disparity "
                 "itself stays unfilled");
  app.add_option("--fill-mask", fill_mask,
                 "with --fill: also write its mask (8-bit PNG, 255 = not the measured value, 0 = measured)");
  app.add_option("--rig", rig_path, "rig.yaml with rectification (P1, P2, Q)");
  app.add_flag("--rectify", rectify, "the images are raw: rectify them with the rig first");
  app.add_option("--config", config_path, "options JSON (as --dump-config prints); flags override it");
  app.add_option("--preset", preset, "default | accurate (AD-census cost, hole-border median, matched low-texture pixels kept) | realtime (census-sgm, 4 paths, half resolution)")
      ->check(CLI::IsMember({"default", "accurate", "realtime"}));
  app.add_flag("--dump-config", dump_config, "print the effective options as JSON and exit");
  auto* o_method = app.add_option("-m,--method", method, "census-sgm (default) | sgbm | bm");
  auto* o_max = app.add_option("-d,--max-disp", cli.max_disp, "disparities searched [0, N), px, multiple of 16 (128)");
  auto* o_block = app.add_option("--block", cli.block_size, "window size, px, odd (bm 15, sgbm 5)");
  auto* o_p1 = app.add_option("--p1", cli.p1, "penalty for a 1 px disparity change (0 = method default)");
  auto* o_p2 = app.add_option("--p2", cli.p2, "penalty for a larger jump (0 = method default)");
  auto* o_p2g = app.add_option("--p2-gradient", cli.p2_gradient, "census-sgm: P2 / (1 + |dI| / g), grey levels (0 = off)");
  auto* o_paths = app.add_option("--paths", cli.paths, "census-sgm aggregation paths: 4 or 8");
  auto* o_cw = app.add_option("--cost-window", cli.cost_window, "census-sgm: census cost averaged over N×N (1 or 3)");
  auto* o_ad = app.add_option("--ad-cap", cli.ad_cap, "census-sgm: add min(|dI|, N) to the census cost, grey levels (0 = census only, the default; accurate preset 40)");
  auto* o_uniq = app.add_option("--uniqueness", cli.uniqueness, "uniqueness margin, percent (0 = method default)");
  app.add_flag("--no-lr-check", no_lr, "skip the left-right consistency check");
  auto* o_lrd = app.add_option("--lr-max-diff", cli.lr_max_diff, "left-right check tolerance, px (1)");
  auto* o_sub = app.add_option("--subpixel", subpixel, "none | parabola | equiangular (default)");
  auto* o_sw = app.add_option("--speckle-window", cli.speckle_window, "remove regions smaller than this, px (100; 0 off)");
  auto* o_sr = app.add_option("--speckle-range", cli.speckle_range, "disparity step within a region, px (2)");
  app.add_flag("--no-median", no_median, "census-sgm: skip the 3x3 median");
  auto* o_hm = app.add_option("--hole-median", cli.hole_median,
                              "census-sgm: median radius at hole borders, px (0 = off, the default; accurate preset 5)");
  app.add_flag("--edge-filter", edge, "edge-aware weighted median guided by the left image");
  app.add_flag("--no-left-margin", no_margin, "leave the left margin (x < d) invalid");
  auto* o_conf = app.add_option("--min-confidence", cli.min_confidence, "invalidate pixels below this confidence (0..1)");
  auto* o_tex = app.add_option("--min-texture", cli.min_texture, "invalidate pixels whose 9x7 grey std dev is below this (3)");
  auto* o_down = app.add_option("--downscale", cli.downscale, "pyrDown levels before matching (0..3); result in full px");
  app.add_option("--roi", roi, "x,y,width,height in the left image, px");
  auto* o_threads = app.add_option("--threads", cli.threads, "worker threads (0 = all cores)");

  return tool_main(app, argc, argv, [&]() -> int {
    DisparityOptions o = preset == "realtime" ? realtime_preset() : preset == "accurate" ? accurate_preset() : DisparityOptions{};
    if (!config_path.empty()) o = DisparityOptions::from_json(read_json(config_path), config_path);
    if (*o_method) o.method = disparity_method_from_string(method);
    if (*o_max) o.max_disp = cli.max_disp;
    if (*o_block) o.block_size = cli.block_size;
    if (*o_p1) o.p1 = cli.p1;
    if (*o_p2) o.p2 = cli.p2;
    if (*o_p2g) o.p2_gradient = cli.p2_gradient;
    if (*o_paths) o.paths = cli.paths;
    if (*o_cw) o.cost_window = cli.cost_window;
    if (*o_ad) o.ad_cap = cli.ad_cap;
    if (*o_uniq) o.uniqueness = cli.uniqueness;
    if (no_lr) o.lr_check = false;
    if (*o_lrd) o.lr_max_diff = cli.lr_max_diff;
    if (*o_sub) o.subpixel = subpixel_from_string(subpixel);
    if (*o_sw) o.speckle_window = cli.speckle_window;
    if (*o_sr) o.speckle_range = cli.speckle_range;
    if (no_median) o.median = false;
    if (*o_hm) o.hole_median = cli.hole_median;
    if (edge) o.edge_filter = true;
    if (no_margin) o.left_margin = false;
    if (*o_conf) o.min_confidence = cli.min_confidence;
    if (*o_tex) o.min_texture = cli.min_texture;
    if (*o_down) o.downscale = cli.downscale;
    if (*o_threads) o.threads = cli.threads;
    if (!roi.empty()) {
      int x, y, w, h;
      char c1, c2, c3;
      std::istringstream s(roi);
      if (!(s >> x >> c1 >> y >> c2 >> w >> c3 >> h) || c1 != ',' || c2 != ',' || c3 != ',')
        throw Error(ExitCode::usage, "--roi must be x,y,width,height");
      o.roi = cv::Rect(x, y, w, h);
    }
    if (dump_config) {
      std::cout << o.to_json().dump(2) << "\n";
      return 0;
    }
    std::string why;
    if (!o.validate(&why)) {  // a flag's value is a usage error, a --config file's bad input
      if (config_path.empty()) throw bad_option(app, why);
      throw_bad_input(config_path, why);
    }
    if (inputs.empty()) throw Error(ExitCode::usage, "no input (LEFT RIGHT, a dataset directory or -); see --help");
    if (out_path.empty()) throw Error(ExitCode::usage, "-o/--output is required");
    if (!fill_mask.empty() && fill.empty()) throw Error(ExitCode::usage, "--fill-mask needs --fill");
    if (inputs.size() == 2 && rig_path.empty() && (!depth.empty() || !ply.empty()))
      throw Error(ExitCode::usage, std::string(depth.empty() ? "--ply" : "--depth") + " needs --rig");
    if (inputs.size() == 2) {  // one pair: the outputs are files
      check_image_output(color, "--color");
      check_image_output(png16, "--png16");
      check_image_output(fill_mask, "--fill-mask");
    }

    InputOptions io;
    io.rig = rig_path;
    io.need_right = true;
    Inputs frames = open_inputs(inputs, io);
    RigCache rigs;
    Progress progress("disparity", frames.size());
    // One pair: the outputs are files; a sequence: directories of <frame>_... files.
    auto out_in = [&](const std::string& dir, const std::string& name, const std::string& suffix) -> fs::path {
      if (!frames.sequence()) return dir;
      return dir.empty() ? fs::path() : file_in_dir(dir, name, suffix, "frame " + name);
    };
    while (auto f = frames.next()) {
      if (interrupted()) break;
      PairInput in{f->left, f->right, std::nullopt, f->rig.string(), rectify};
      if (!f->rig.empty()) in.rig = rigs.get(f->rig);
      const DisparityOutputs out{out_in(out_path, f->name, "_disp.pfm"), out_in(png16, f->name, "_disp.png"),
                                 out_in(color, f->name, "_color.png"),   out_in(conf, f->name, "_conf.pfm"),
                                 out_in(depth, f->name, "_depth.pfm"),   out_in(ply, f->name, ".ply"),
                                 out_in(fill, f->name, "_filled.pfm"),   out_in(fill_mask, f->name, "_filled_mask.png")};
      const json r = process_pair(in, o, out);
      json rec = f->record;
      for (const auto& [k, v] : r.items()) rec[k] = v;
      if (!frames.sequence()) rec = r;
      rec["left"] = f->left.string();
      rec["right"] = f->right.string();
      if (!f->rig.empty()) rec["rig"] = f->rig.string();
      rec["frame"] = f->name;
      std::vector<std::string> files = {f->left.string(), f->right.string()};
      if (!f->rig.empty()) files.push_back(f->rig.string());
      rec["format"] = "binocle.disparity/1";
      rec["meta"] = meta_json(files);
      write_stdout(rec.dump() + "\n");
      spdlog::debug("{}: valid {:.1f} % in {:.0f} ms", f->name, 100 * r["valid_fraction"].get<double>(),
                    r["time_ms"].get<double>());
      if (frames.kind() == Inputs::Kind::dataset) progress.tick();
    }
    return 0;
  });
}
