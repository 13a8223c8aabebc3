// Shared plumbing of the file-format harnesses: libFuzzer's bytes become a file (the parsers under
// test read paths, as the tools do) and the parser runs on it. binocle::Error is the documented
// answer to bad input; anything else escaping (another exception, a crash, a sanitizer report,
// a timeout) is a finding.
#pragma once
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <fstream>
#include <string>
#include <string_view>

#include "binocle/error.hpp"

namespace binocle::fuzz {

// One file per process, rewritten for every input; `suffix` keeps the extension readers look at.
inline std::string input_file(const uint8_t* data, size_t size, const char* suffix) {
  static const std::string dir = [] {
    const char* tmp = std::getenv("TMPDIR");
    return std::string(tmp && *tmp ? tmp : "/tmp");
  }();
  const std::string path = dir + "/binocle-fuzz-" + std::to_string(::getpid()) + suffix;
  std::ofstream(path, std::ios::binary | std::ios::trunc).write(reinterpret_cast<const char*>(data),
                                                                static_cast<std::streamsize>(size));
  return path;
}

template <class Parse>
int run_on_file(const uint8_t* data, size_t size, const char* suffix, Parse&& parse) {
  const std::string path = input_file(data, size, suffix);
  try {
    parse(path);
  } catch (const binocle::Error&) {
  }
  return 0;
}

}  // namespace binocle::fuzz
