// binocle-fitdepth's run as a library call (docs/formats.md#binocle-fitdepth): measured pairs (a
// file, or collected from a dataset) -> fitted and scored depth models -> the metrics record, the
// chosen model's YAML, the plot and the pairs CSV.
#pragma once
#include <string>

#include "binocle/depth_model.hpp"
#include "binocle/io.hpp"

namespace binocle {

struct FitdepthOptions {
  DepthFitOptions fit;
  DepthCollectOptions collect;     // collect mode (a dataset)
  std::string model = "best";      // the model written: best (by cross-validation) or a name (poly3, inverse, ...)
  bool validate(std::string* why) const { return fit.validate(why) && collect.validate(why); }
};
// The one field list of --dump-config / --config.
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(FitdepthOptions, fit, collect, model)

struct FitdepthPaths {
  std::string pairs;      // CSV or JSON Lines pairs ("-" = stdin); or
  std::string dataset;    // collect mode: a dataset with a target at known distances
  std::string model_out, plot, pairs_out;  // "" = not written
};

// Reads (or collects) the pairs, fits, writes the named outputs and returns the metrics record
// (format binocle.depth_fit/1, with meta). A --model name not among the fitted models is a usage error.
json run_fitdepth(const FitdepthOptions& o, const FitdepthPaths& p);

}  // namespace binocle
