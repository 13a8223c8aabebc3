// libFuzzer harness: PFM disparity maps through read_pfm (a stream, as on stdin, and a file).
#include <sstream>

#include "binocle/io.hpp"
#include "fuzz_input.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    std::istringstream in(std::string(reinterpret_cast<const char*>(data), size));
    (void)binocle::read_pfm(in, "fuzz.pfm").total();
  } catch (const binocle::Error&) {
  }
  return binocle::fuzz::run_on_file(data, size, ".pfm",
                                    [](const std::string& path) { (void)binocle::read_pfm(path).total(); });
}
