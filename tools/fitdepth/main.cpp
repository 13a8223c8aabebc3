// binocle-fitdepth: fit disparity -> distance models, score them honestly, write model.yaml.
#include <fstream>
#include <iostream>

#include <CLI/CLI.hpp>
#include <spdlog/spdlog.h>

#include "common/tool.hpp"
#include "binocle/dataset.hpp"
#include "binocle/depth_model.hpp"
#include "binocle/error.hpp"
#include "binocle/io.hpp"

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

  std::string pairs_path, dataset_dir, model_out, plot_out, pairs_out, which = "best", loss = "none";
  DepthFitOptions fit;
  DepthCollectOptions collect;
  std::vector<int> roi;
  bool no_inverse = false, no_poly = false, dump_config = false;
  app.add_option("pairs", pairs_path, "Pairs file: CSV 'disparity_px,distance_mm' or JSON Lines; '-' = stdin");
  app.add_option("--dataset", dataset_dir, "Collect mode: a dataset with a target at known distances");
  app.add_option("-o,--output", model_out, "Model YAML to write (the --model choice)");
  app.add_option("--plot", plot_out, "Plot PNG to write: data, fitted curves, residuals");
  app.add_option("--pairs-out", pairs_out, "Collect mode: also write the measured pairs as CSV");
  app.add_option("--model", which, "Which model to write: best (by cross-validation) or a name (poly3, inverse, inverse+c)")
      ->capture_default_str();
  app.add_option("--degree", fit.polynomial_degrees, "Polynomial degrees to fit (repeatable or comma list)")
      ->delimiter(',')
      ->capture_default_str();
  app.add_flag("--no-poly", no_poly, "Fit no polynomial");
  app.add_flag("--no-inverse", no_inverse, "Do not fit Z = k / (d - d0)");
  app.add_flag("--inverse-offset", fit.inverse_offset, "Also fit Z = k / (d - d0) + c");
  app.add_option("--loss", loss, "Robust loss: none, huber, cauchy")->capture_default_str();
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
  bool no_refine = false;
  app.add_flag("--no-refine", no_refine, "Collect mode: keep SGBM's region disparity (no subpixel alignment)");
  app.add_flag("--dump-config", dump_config, "Print the effective options as JSON and exit");

  return tool_main(app, argc, argv, [&]() -> int {
    if (no_poly) fit.polynomial_degrees.clear();
    fit.inverse = !no_inverse;
    fit.loss = robust_loss_from_string(loss);
    collect.subpixel_refine = !no_refine;
    if (roi.size() == 4) collect.roi = cv::Rect(roi[0], roi[1], roi[2], roi[3]);
    std::string why;
    if (!fit.validate(&why)) throw Error(ExitCode::usage, why);
    if (!collect.validate(&why)) throw Error(ExitCode::usage, why);
    if (dump_config) {
      std::cout << json{{"fit", fit.to_json()}, {"collect", collect.to_json()}, {"model", which}}.dump(2) << "\n";
      return 0;
    }
    if (pairs_path.empty() == dataset_dir.empty())
      throw Error(ExitCode::usage, "give either a pairs file or --dataset (see binocle-fitdepth --help)");
    check_image_output(plot_out, "--plot");

    SampleReadResult in;
    json skipped = json::array();
    std::vector<std::string> inputs;
    if (!pairs_path.empty()) {
      in = read_depth_samples(pairs_path);
      inputs.push_back(pairs_path);
    } else {
      const Dataset ds = open_dataset(dataset_dir);
      inputs.push_back(dataset_dir);
      DepthCollectResult c = collect_depth_samples(ds, collect);
      for (const auto& s : c.skipped) {
        spdlog::warn("skipped {}", s);
        skipped.push_back(s);
      }
      in = screen_depth_samples(std::move(c.samples));
      spdlog::info("collected {} pairs from {} frames", in.samples.size(), ds.frames.size());
    }
    if (in.rejected_disparity > 0)
      spdlog::warn("rejected {} pair{} with non-positive or invalid disparity (first: {})", in.rejected_disparity,
                   in.rejected_disparity == 1 ? "" : "s", in.rejected_sources.front());
    if (in.rejected_distance > 0)
      spdlog::warn("rejected {} pair{} with non-positive or invalid distance", in.rejected_distance,
                   in.rejected_distance == 1 ? "" : "s");

    const DepthFitReport report = fit_depth_models(in.samples, fit);
    int chosen = report.best;
    if (which != "best") {
      chosen = -1;
      for (size_t i = 0; i < report.models.size(); ++i)
        if (report.models[i].model.name() == which) chosen = int(i);
      if (chosen < 0) throw Error(ExitCode::usage, "--model " + which + ": not among the fitted models");
    }
    for (const auto& m : report.models)
      spdlog::info("{:>9}: R2 {:.5f}  MAE {:.2f} mm  {} MAE {} mm{}", m.model.name(), m.scores.r2, m.scores.mae_mm,
                   m.scores.cv_method, m.scores.cv_mae_mm ? fmt::format("{:.2f}", *m.scores.cv_mae_mm) : "n/a",
                   m.best ? "  (best)" : "");

    json metrics{{"format", "binocle.depth_fit/1"}, {"samples", report.samples}};
    metrics["rejected"] = {{"disparity", in.rejected_disparity},
                           {"distance", in.rejected_distance},
                           {"sources", in.rejected_sources}};
    if (!dataset_dir.empty()) metrics["skipped"] = skipped;
    const json r = report.to_json();
    metrics["models"] = r["models"];
    metrics["best"] = r["best"];
    metrics["best_by"] = r["best_by"];
    metrics["written"] = chosen >= 0 ? json(report.models[chosen].model.name()) : json(nullptr);
    metrics["outputs"] = {{"model", model_out.empty() ? json(nullptr) : json(model_out)},
                          {"plot", plot_out.empty() ? json(nullptr) : json(plot_out)},
                          {"pairs", pairs_out.empty() ? json(nullptr) : json(pairs_out)}};
    metrics["options"] = fit.to_json();
    metrics["meta"] = meta_json(inputs);

    if (!pairs_out.empty()) {
      std::string csv = "# " + provenance().to_line() + "\ndisparity_px,distance_mm\n";
      for (const auto& s : in.samples) csv += fmt::format("{:.6f},{:.3f}  # {}\n", s.disparity_px, s.distance_mm, s.source);
      write_text_atomically(pairs_out, csv);
    }
    if (!model_out.empty()) {
      json scores = r["models"][chosen];
      for (const char* k : {"residuals_mm", "coefficients", "name", "kind", "min_disparity_px", "max_disparity_px",
                            "k_px_mm", "d0_px", "c_mm", "degree"})
        scores.erase(k);
      save_depth_model(model_out, report.models[chosen].model, scores, provenance().to_line());
    }
    if (!plot_out.empty()) write_image(plot_out, plot_depth_fit(in.samples, report));
    std::cout << metrics.dump() << "\n";
    return 0;
  });
}
