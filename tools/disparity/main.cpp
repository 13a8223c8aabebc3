// binocle-disparity: dense disparity (and depth, point clouds) of rectified stereo pairs.
#include <iostream>

#include <CLI/CLI.hpp>

#include "common/tool.hpp"
#include "binocle/disparity_job.hpp"
#include "binocle/error.hpp"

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
  DisparityPaths p;
  DisparityOptions o;
  ConfigFlags cfg;
  std::string preset, method, subpixel;
  std::vector<int> roi;
  app.add_option("inputs", p.inputs, "LEFT RIGHT | DATASET_DIR | - (JSON Lines on stdin)")->expected(0, 2);
  app.add_option("-o,--output", p.output, "disparity PFM (a directory for datasets / stdin)");
  app.add_option("--png16", p.png16, "also write a KITTI 16-bit PNG (d*256, 0 = invalid)");
  app.add_option("--color", p.color, "also write a colour visualisation with a scale bar");
  app.add_option("--confidence", p.confidence, "also write the confidence map (PFM, 0..1)");
  app.add_option("--depth", p.depth, "also write depth (PFM, mm; needs --rig)");
  app.add_option("--ply", p.ply, "also write a coloured point cloud (PLY, mm; needs --rig)");
  app.add_option("--fill", p.fill,
                 "also write a filled map (PFM): census-sgm's unconfirmed value where only the texture rules "
                 "removed it, a hole-border median, then each hole from the row's background; the disparity "
                 "itself stays unfilled");
  app.add_option("--fill-mask", p.fill_mask,
                 "with --fill: also write its mask (8-bit PNG, 255 = not the measured value, 0 = measured)");
  app.add_option("--rig", p.rig, "rig.yaml with rectification (P1, P2, Q)");
  app.add_flag("--rectify", p.rectify, "the images are raw: rectify them with the rig first");
  app.add_option("--preset", preset, "default | accurate (AD-census cost, hole-border median, matched low-texture pixels kept) | realtime (census-sgm, 4 paths, half resolution)")
      ->check(CLI::IsMember({"default", "accurate", "realtime"}));
  add_config_flags(app, cfg);
  auto* o_method = app.add_option("-m,--method", method, "census-sgm (default) | sgbm | bm");
  app.add_option("-d,--max-disp", o.max_disp, "disparities searched [0, N), px, multiple of 16 (128)");
  app.add_option("--block", o.block_size, "window size, px, odd (bm 15, sgbm 5)");
  app.add_option("--p1", o.p1, "penalty for a 1 px disparity change (0 = method default)");
  app.add_option("--p2", o.p2, "penalty for a larger jump (0 = method default)");
  app.add_option("--p2-gradient", o.p2_gradient, "census-sgm: P2 / (1 + |dI| / g), grey levels (0 = off)");
  app.add_option("--paths", o.paths, "census-sgm aggregation paths: 4 or 8");
  app.add_option("--cost-window", o.cost_window, "census-sgm: census cost averaged over N×N (1 or 3)");
  app.add_option("--ad-cap", o.ad_cap, "census-sgm: add min(|dI|, N) to the census cost, grey levels (0 = census only, the default; accurate preset 40)");
  app.add_option("--uniqueness", o.uniqueness, "uniqueness margin, percent (0 = method default)");
  app.add_flag("!--no-lr-check", o.lr_check, "skip the left-right consistency check");
  app.add_option("--lr-max-diff", o.lr_max_diff, "left-right check tolerance, px (1)");
  auto* o_sub = app.add_option("--subpixel", subpixel, "none | parabola | equiangular (default)");
  app.add_option("--speckle-window", o.speckle_window, "remove regions smaller than this, px (100; 0 off)");
  app.add_option("--speckle-range", o.speckle_range, "disparity step within a region, px (2)");
  app.add_flag("!--no-median", o.median, "census-sgm: skip the 3x3 median");
  app.add_option("--hole-median", o.hole_median,
                 "census-sgm: median radius at hole borders, px (0 = off, the default; accurate preset 5)");
  app.add_flag("--edge-filter", o.edge_filter, "edge-aware weighted median guided by the left image");
  app.add_flag("!--no-left-margin", o.left_margin, "leave the left margin (x < d) invalid");
  app.add_option("--min-confidence", o.min_confidence, "invalidate pixels below this confidence (0..1)");
  app.add_option("--min-texture", o.min_texture, "invalidate pixels whose 9x7 grey std dev is below this (3)");
  app.add_option("--downscale", o.downscale, "pyrDown levels before matching (0..3); result in full px");
  app.add_option("--roi", roi, "x,y,width,height in the left image, px")->delimiter(',')->expected(4);
  app.add_option("--threads", o.threads, "worker threads (0 = all cores)");

  return tool_main(app, argc, argv, [&]() -> int {
    // The preset, then the --config file over it, then the flags given over both.
    const DisparityOptions base = disparity_preset(preset);
    if (!preset.empty()) {
      o = base;
      parse_again(app);
    }
    apply_config(app, cfg, base.to_json(), [&](const json& j) { o = DisparityOptions::from_json(j, cfg.path); });
    if (*o_method) o.method = disparity_method_from_string(method);
    if (*o_sub) o.subpixel = subpixel_from_string(subpixel);
    if (roi.size() == 4) o.roi = cv::Rect(roi[0], roi[1], roi[2], roi[3]);
    if (cfg.dump) {
      std::cout << o.to_json().dump(2) << "\n";
      return 0;
    }
    std::string why;  // a flag's value is a usage error, a --config file's bad input
    if (!o.validate(&why)) throw option_error(app, cfg, why);
    check_paths(p);
    run_disparity_frames(o, p);
    return 0;
  });
}
