#include "binocle/fitdepth_job.hpp"

#include <spdlog/spdlog.h>

#include "binocle/dataset.hpp"
#include "binocle/error.hpp"
#include "binocle/run_context.hpp"

namespace binocle {
namespace {

SampleReadResult read_or_collect(const FitdepthOptions& o, const FitdepthPaths& p, json& skipped) {
  if (!p.pairs.empty()) return read_depth_samples(p.pairs);
  const Dataset ds = open_dataset(p.dataset);
  DepthCollectResult c = collect_depth_samples(ds, o.collect);
  for (const auto& s : c.skipped) {
    spdlog::warn("skipped {}", s);
    skipped.push_back(s);
  }
  SampleReadResult in = screen_depth_samples(std::move(c.samples));
  spdlog::info("collected {} pairs from {} frames", in.samples.size(), ds.frames.size());
  return in;
}

}  // namespace

json run_fitdepth(const FitdepthOptions& o, const FitdepthPaths& p) {
  json skipped = json::array();
  const SampleReadResult in = read_or_collect(o, p, skipped);
  const std::vector<std::string> inputs{p.pairs.empty() ? p.dataset : p.pairs};
  if (in.rejected_disparity > 0)
    spdlog::warn("rejected {} pair{} with non-positive or invalid disparity (first: {})", in.rejected_disparity,
                 in.rejected_disparity == 1 ? "" : "s", in.rejected_sources.front());
  if (in.rejected_distance > 0)
    spdlog::warn("rejected {} pair{} with non-positive or invalid distance", in.rejected_distance,
                 in.rejected_distance == 1 ? "" : "s");

  const DepthFitReport report = fit_depth_models(in.samples, o.fit);
  int chosen = report.best;
  if (o.model != "best") {
    chosen = -1;
    for (size_t i = 0; i < report.models.size(); ++i)
      if (report.models[i].model.name() == o.model) chosen = int(i);
    if (chosen < 0) throw Error(ExitCode::usage, "--model " + o.model + ": not among the fitted models");
  }
  for (const auto& m : report.models)
    spdlog::info("{:>9}: R2 {:.5f}  MAE {:.2f} mm  {} MAE {} mm{}", m.model.name(), m.scores.r2, m.scores.mae_mm,
                 m.scores.cv_method, m.scores.cv_mae_mm ? fmt::format("{:.2f}", *m.scores.cv_mae_mm) : "n/a",
                 m.best ? "  (best)" : "");

  json metrics{{"format", "binocle.depth_fit/1"}, {"samples", report.samples}};
  metrics["rejected"] = {{"disparity", in.rejected_disparity},
                         {"distance", in.rejected_distance},
                         {"sources", in.rejected_sources}};
  if (!p.dataset.empty()) metrics["skipped"] = skipped;
  const json r = report.to_json();
  metrics["models"] = r["models"];
  metrics["best"] = r["best"];
  metrics["best_by"] = r["best_by"];
  metrics["written"] = chosen >= 0 ? json(report.models[chosen].model.name()) : json(nullptr);
  const auto path_or_null = [](const std::string& s) { return s.empty() ? json(nullptr) : json(s); };
  metrics["outputs"] = {{"model", path_or_null(p.model_out)}, {"plot", path_or_null(p.plot)}, {"pairs", path_or_null(p.pairs_out)}};
  metrics["options"] = o.fit.to_json();
  metrics["meta"] = meta_json(inputs);

  if (!p.pairs_out.empty()) {
    std::string csv = "# " + provenance().to_line() + "\ndisparity_px,distance_mm\n";
    for (const auto& s : in.samples) csv += fmt::format("{:.6f},{:.3f}  # {}\n", s.disparity_px, s.distance_mm, s.source);
    write_text_atomically(p.pairs_out, csv);
  }
  if (!p.model_out.empty()) {
    json scores = r["models"][chosen];
    for (const char* k : {"residuals_mm", "coefficients", "name", "kind", "min_disparity_px", "max_disparity_px",
                          "k_px_mm", "d0_px", "c_mm", "degree"})
      scores.erase(k);
    save_depth_model(p.model_out, report.models[chosen].model, scores, provenance().to_line());
  }
  if (!p.plot.empty()) write_image(p.plot, plot_depth_fit(in.samples, report));
  return metrics;
}

}  // namespace binocle
