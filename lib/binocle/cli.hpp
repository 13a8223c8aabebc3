// The tool boundary: logging setup, provenance, the single try/catch that maps exceptions to
// exit codes, and a TTY progress bar. Tools call tool_main() from main().
#pragma once
#include <atomic>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "binocle/error.hpp"
#include "binocle/interrupt.hpp"
#include "binocle/io.hpp"

namespace CLI { class App; }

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
const Provenance& provenance();  // set by tool_main
json meta_json(const std::vector<std::string>& inputs = {});

// Parses argv with `app` (exit 2 on a usage error, 0 for --help), installs the stderr logger
// ("<tool>: <level>: message") and SIGINT/SIGTERM handlers, runs `body` and maps exceptions:
// binocle::Error -> its code, anything else -> 1. The message is one line on stderr.
int tool_main(CLI::App& app, int argc, char** argv, const std::function<int()>& body);

// A message made safe for one stderr line: control bytes escaped (\xNN), newlines as spaces,
// cut after max_bytes with "...".
std::string one_line(std::string_view message, size_t max_bytes = 400);

// A usage error (exit 2) for an options struct's validate() message; when the message starts with
// a field whose flag exists in `app` (max_disp -> --max-disp) the flag is named first.
Error bad_option(const CLI::App& app, const std::string& why);

// Adds -v/--verbose and -q/--quiet (tool_main reads them) and --version to an app.
void add_common_flags(CLI::App& app);

// "prefix: [#####.....] 12/40" on stderr, redrawn only when stderr is a terminal.
class Progress {
 public:
  Progress(std::string label, size_t total);
  ~Progress();
  void tick(size_t n = 1);

 private:
  void draw();
  std::string label_;
  size_t total_;
  std::atomic<size_t> done_{0};
  bool tty_;
};

}  // namespace binocle
