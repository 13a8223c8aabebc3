// Errors and the documented exit codes (docs/formats.md#exit-codes).
#pragma once
#include <stdexcept>
#include <string>
#include <string_view>

namespace binocle {

enum class ExitCode : int {
  ok = 0,
  internal = 1,     // a bug: an unexpected exception
  usage = 2,        // bad command line
  bad_input = 3,    // missing/corrupt/malformed input file, size mismatch, no pattern found
  job_failed = 4,   // valid input, but the job could not succeed (e.g. calibration diverged)
  device = 5,       // camera, serial port or other hardware problem
  interrupted = 130, // SIGINT/SIGTERM
  broken_pipe = 141  // stdout's reader went away (EPIPE); quiet, as a shell's SIGPIPE death
};

// The one exception type that crosses library boundaries. `what()` is a complete
// one-line message for a person: it names the file (when there is one) and the problem.
class Error : public std::runtime_error {
 public:
  Error(ExitCode code, const std::string& message) : std::runtime_error(message), code_(code) {}
  ExitCode code() const { return code_; }

 private:
  ExitCode code_;
};

// "<file>: <problem>" or just "<problem>" when file is empty.
[[noreturn]] void throw_bad_input(const std::string& file, const std::string& problem);
[[noreturn]] void throw_job_failed(const std::string& problem);
[[noreturn]] void throw_device(const std::string& device, const std::string& problem);

// A message made safe for one stderr line: control bytes escaped (\xNN), newlines and tabs as
// spaces, cut after max_bytes with "...".
std::string one_line(std::string_view message, size_t max_bytes = 400);

}  // namespace binocle
