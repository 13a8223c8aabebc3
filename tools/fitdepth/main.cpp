// binocle-fitdepth: fit disparity -> distance models, score them honestly, write model.yaml.
#include <iostream>

#include <CLI/CLI.hpp>

#include "common/tool.hpp"
#include "binocle/error.hpp"
#include "binocle/fitdepth_job.hpp"

using namespace binocle;

int main(int argc, char** argv) {
  CLI::App app{
      "Fits disparity (px) -> distance (mm) models to measured pairs: polynomials (seed 002's cubic is\n"
      "degree 3) and the stereo geometry Z = k / (d - d0) [+ c], with Ceres and an optional robust\n"
      "loss. Prints R2, RMSE, MAE, MAPE and the cross-validated MAE of each model (JSON on stdout),\n"
      "marks the best by cross-validation and writes it as a model YAML for binocle-measure\n"
      "--depth-model and binocle-avoid.\n\n"
      "Examples:\n"
      "  binocle-fitdepth data/seed002_table3.csv -o model.yaml --plot fit.png --degree 3\n"
      "  binocle-fitdepth --dataset sweep/ -o model.yaml --pairs-out pairs.csv   # collect mode\n"
      "  printf '142.5,260\\n65,600\\n33.5625,1200\\n14.8125,2800\\n' | binocle-fitdepth - --degree 1\n",
      "binocle-fitdepth"};
  add_common_flags(app);

  FitdepthPaths p;
  FitdepthOptions o;
  DepthFitOptions& fit = o.fit;
  DepthCollectOptions& collect = o.collect;
  std::string loss = "none";
  std::vector<int> roi;
  bool no_poly = false;
  ConfigFlags cfg;
  app.add_option("pairs", p.pairs, "Pairs file: CSV 'disparity_px,distance_mm' or JSON Lines; '-' = stdin");
  app.add_option("--dataset", p.dataset, "Collect mode: a dataset with a target at known distances");
  app.add_option("-o,--output", p.model_out, "Model YAML to write (the --model choice)");
  app.add_option("--plot", p.plot, "Plot PNG to write: data, fitted curves, residuals");
  app.add_option("--pairs-out", p.pairs_out, "Collect mode: also write the measured pairs as CSV");
  app.add_option("--model", o.model, "Which model to write: best (by cross-validation) or a name (poly3, inverse, inverse+c)")
      ->capture_default_str();
  app.add_option("--degree", fit.polynomial_degrees, "Polynomial degrees to fit (repeatable or comma list)")
      ->delimiter(',')
      ->capture_default_str();
  app.add_flag("--no-poly", no_poly, "Fit no polynomial");
  app.add_flag("!--no-inverse", fit.inverse, "Do not fit Z = k / (d - d0)");
  app.add_flag("--inverse-offset", fit.inverse_offset, "Also fit Z = k / (d - d0) + c");
  auto* o_loss = app.add_option("--loss", loss, "Robust loss: none, huber, cauchy")->capture_default_str();
  app.add_option("--loss-scale", fit.loss_scale_mm, "Robust loss scale, mm")->capture_default_str();
  app.add_option("--folds", fit.folds, "Cross-validation folds: 0 = leave-one-out, k >= 2 = k-fold")
      ->capture_default_str();
  app.add_option("--seed", fit.seed, "Seed of the k-fold shuffle")->capture_default_str();
  app.add_option("--roi", roi, "Collect mode: target region x,y,w,h in the rectified left image, px")
      ->delimiter(',')
      ->expected(4);
  app.add_option("--roi-fraction", collect.roi_fraction, "Collect mode: size of the default central region")
      ->capture_default_str();
  app.add_option("--disparity-dir", collect.disparity_dir, "Collect mode: precomputed maps <frame>.pfm|.png");
  app.add_option("--num-disparities", collect.num_disparities, "Collect mode SGBM search range, px")
      ->capture_default_str();
  app.add_option("--block-size", collect.block_size, "Collect mode SGBM block size, px")->capture_default_str();
  app.add_flag("!--no-refine", collect.subpixel_refine, "Collect mode: keep SGBM's region disparity (no subpixel alignment)");
  add_config_flags(app, cfg);

  return tool_main(app, argc, argv, [&]() -> int {
    apply_config(app, cfg, json(o), [&](const json& j) { j.get_to(o); });
    if (no_poly) fit.polynomial_degrees.clear();
    if (*o_loss) fit.loss = robust_loss_from_string(loss);
    if (roi.size() == 4) collect.roi = cv::Rect(roi[0], roi[1], roi[2], roi[3]);
    std::string why;
    if (!o.validate(&why)) throw option_error(app, cfg, why);
    if (cfg.dump) {
      std::cout << json(o).dump(2) << "\n";
      return 0;
    }
    if (p.pairs.empty() == p.dataset.empty())
      throw Error(ExitCode::usage, "give either a pairs file or --dataset (see binocle-fitdepth --help)");
    check_image_output(p.plot, "--plot");
    std::cout << run_fitdepth(o, p).dump() << "\n";
    return 0;
  });
}
