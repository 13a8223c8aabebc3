// libFuzzer harness: every JSON Lines record reader goes through binocle::parse_json (one call
// per line, as JsonLinesReader does). Bad input must be binocle::Error; anything else (a crash,
// another exception, a sanitizer report) is a finding.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "binocle/error.hpp"
#include "binocle/io.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  size_t start = 0;
  while (start <= text.size()) {
    const size_t nl = text.find('\n', start);
    const std::string_view line = text.substr(start, nl == std::string_view::npos ? std::string_view::npos : nl - start);
    try {
      const binocle::json j = binocle::parse_json(line, "fuzz");
      (void)j.dump();
    } catch (const binocle::Error&) {
    }
    if (nl == std::string_view::npos) break;
    start = nl + 1;
  }
  return 0;
}
