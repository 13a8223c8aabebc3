// A program built against an installed Binocle: fits Z = k / (d - d0) to exact pairs (Ceres,
// inside libbinocle) and checks the fitted model's distance at 25 px against the truth, 2000 mm.
#include <binocle/depth_model.hpp>
#include <cmath>
#include <cstdio>

int main() {
  std::vector<binocle::DepthSample> samples;
  for (double d = 10; d <= 100; d += 10) samples.push_back({d, 50000.0 / d, "truth"});
  const auto fit = binocle::fit_depth_model(samples, binocle::DepthModelKind::inverse, 0, false, {});
  const double z = fit.model.distance_mm(25);
  std::printf("%s: Z(25 px) = %.3f mm\n", fit.model.name().c_str(), z);
  return std::abs(z - 2000.0) < 0.01 ? 0 : 1;
}
