// libFuzzer harness: binocle-fitdepth's samples, CSV or JSON Lines (bit 0 of the first byte picks
// which), then every model fitdepth offers (polynomials, inverse, inverse with offset, bit 1 picks
// a robust loss) on what was read, as `binocle-fitdepth --inverse-offset` does.
#include <sstream>

#include "binocle/depth_model.hpp"
#include "fuzz_input.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const bool jsonl = (data[0] & 1) != 0;
  try {
    std::istringstream in(std::string(reinterpret_cast<const char*>(data) + 1, size - 1));
    const binocle::SampleReadResult read = binocle::read_depth_samples(in, "fuzz", jsonl);
    const binocle::SampleReadResult screened = binocle::screen_depth_samples(read.samples);
    binocle::DepthFitOptions options;
    options.polynomial_degrees = {1, 3};
    options.inverse_offset = true;
    options.loss = (data[0] & 2) != 0 ? binocle::RobustLoss::huber : binocle::RobustLoss::none;
    options.max_iterations = 50;
    if (screened.samples.size() <= 64) (void)binocle::fit_depth_models(screened.samples, options).to_json().dump();
  } catch (const binocle::Error&) {
  }
  return 0;
}
