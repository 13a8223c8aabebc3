#include "binocle/error.hpp"

#include <fmt/format.h>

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

std::string one_line(std::string_view message, size_t max_bytes) {
  std::string out;
  for (const char ch : message) {
    const auto c = static_cast<unsigned char>(ch);
    if (out.size() >= max_bytes) {
      out += "...";
      break;
    }
    if (c == '\n' || c == '\r' || c == '\t') out += ' ';
    else if (c < 0x20 || c == 0x7f) out += fmt::format("\\x{:02x}", c);
    else out += ch;
  }
  return out;
}
}  // namespace binocle
