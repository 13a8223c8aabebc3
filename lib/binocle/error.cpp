#include "binocle/error.hpp"

namespace binocle {
namespace {
std::string join(const std::string& file, const std::string& problem) {
  if (file.empty()) return problem;
  std::string out;
  out.reserve(file.size() + 2 + problem.size());
  out.append(file).append(": ").append(problem);
  return out;
}
}  // namespace

void throw_bad_input(const std::string& file, const std::string& problem) {
  throw Error(ExitCode::bad_input, join(file, problem));
}
void throw_job_failed(const std::string& problem) { throw Error(ExitCode::job_failed, problem); }
void throw_device(const std::string& device, const std::string& problem) {
  throw Error(ExitCode::device, join(device, problem));
}
}  // namespace binocle
