// What a library stage may know of the run it is part of: the provenance its outputs record and
// a progress bar for long work. The cancel flag is interrupt.hpp. The tool boundary that fills
// these in (argument parsing, logging, exit codes) is tools/common/tool.hpp, outside the library.
#pragma once
#include <atomic>
#include <string>
#include <vector>

#include "binocle/io.hpp"

namespace binocle {

// What every output records about the run that made it.
struct Provenance {
  std::string tool;
  std::string version;
  std::vector<std::string> argv;
  std::string time_utc;  // ISO 8601
  std::string simd;      // the SIMD target the vector kernels dispatched to (simd_target_name())
  json to_json() const;
  std::string to_line() const;  // one line, for YAML comments / meta strings
};

// The run's provenance: set once by the tool boundary; a library used on its own gets
// tool "binocle", the library version and the time of the first call.
const Provenance& provenance();
void set_provenance(std::string tool, std::vector<std::string> argv);

// The provenance as a record's "meta" block, with the inputs named.
json meta_json(const std::vector<std::string>& inputs = {});

// "prefix: [#####.....] 12/40" on stderr, redrawn only when stderr is a terminal. Thread-safe.
class Progress {
 public:
  Progress(std::string label, size_t total);
  ~Progress();
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;
  void tick(size_t n = 1);

 private:
  void draw();
  std::string label_;
  size_t total_;
  std::atomic<size_t> done_{0};
  bool tty_;
};

}  // namespace binocle
