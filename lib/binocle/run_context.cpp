#include "binocle/run_context.hpp"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <mutex>

#include <unistd.h>

#include "binocle/simd.hpp"

namespace binocle {
namespace {

Provenance g_provenance;

std::string now_utc() {
  const auto t = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

}  // namespace

json Provenance::to_json() const {
  return json{{"tool", tool}, {"version", version}, {"argv", argv}, {"time", time_utc}, {"simd", simd}};
}

std::string Provenance::to_line() const {
  std::string cmd;
  for (const auto& a : argv) cmd += (cmd.empty() ? "" : " ") + a;
  return tool + " " + version + " at " + time_utc + ": " + cmd;
}

void set_provenance(std::string tool, std::vector<std::string> argv) {
  g_provenance.tool = std::move(tool);
  g_provenance.version = BINOCLE_VERSION;
  g_provenance.time_utc = now_utc();
  g_provenance.simd = simd_target_name();
  g_provenance.argv = std::move(argv);
}

const Provenance& provenance() {
  if (g_provenance.tool.empty()) set_provenance("binocle", {});
  return g_provenance;
}

json meta_json(const std::vector<std::string>& inputs) {
  json m = provenance().to_json();
  if (!inputs.empty()) m["inputs"] = inputs;
  return m;
}

Progress::Progress(std::string label, size_t total)
    : label_(std::move(label)), total_(total), tty_(::isatty(STDERR_FILENO) == 1) {
  if (tty_) draw();
}

Progress::~Progress() {
  if (tty_) std::fputc('\n', stderr);
}

void Progress::tick(size_t n) {
  done_ += n;
  if (tty_) draw();
}

void Progress::draw() {
  static std::mutex mutex;
  std::lock_guard lock(mutex);
  const size_t width = 30, done = std::min(done_.load(), total_);
  const size_t fill = total_ ? done * width / total_ : width;
  std::string bar(fill, '#');
  bar.resize(width, '.');
  std::fprintf(stderr, "\r%s: [%s] %zu/%zu", label_.c_str(), bar.c_str(), done, total_);
  std::fflush(stderr);
}

}  // namespace binocle
