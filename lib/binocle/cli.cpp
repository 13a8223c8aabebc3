#include "binocle/cli.hpp"

#include <algorithm>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <ctime>
#include <iostream>
#include <mutex>

#include <CLI/CLI.hpp>
#include <opencv2/core.hpp>
#include <opencv2/core/utils/logger.hpp>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include "binocle/error.hpp"
#include "binocle/simd.hpp"

namespace binocle {
namespace {

Provenance g_provenance;
int g_verbosity = 0;

std::string now_utc() {
  const auto t = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

}  // namespace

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

json Provenance::to_json() const {
  return json{{"tool", tool}, {"version", version}, {"argv", argv}, {"time", time_utc}, {"simd", simd}};
}

std::string Provenance::to_line() const {
  std::string cmd;
  for (const auto& a : argv) cmd += (cmd.empty() ? "" : " ") + a;
  return tool + " " + version + " at " + time_utc + ": " + cmd;
}

const Provenance& provenance() {
  if (g_provenance.tool.empty()) {
    g_provenance.tool = "binocle";
    g_provenance.version = BINOCLE_VERSION;
    g_provenance.time_utc = now_utc();
    g_provenance.simd = simd_target_name();
  }
  return g_provenance;
}

json meta_json(const std::vector<std::string>& inputs) {
  json m = provenance().to_json();
  if (!inputs.empty()) m["inputs"] = inputs;
  return m;
}

Error bad_option(const CLI::App& app, const std::string& why) {
  const size_t end = why.find_first_not_of("abcdefghijklmnopqrstuvwxyz0123456789_");
  std::string flag = "--" + why.substr(0, end);
  std::replace(flag.begin(), flag.end(), '_', '-');
  if (flag.size() > 2 && app.get_option_no_throw(flag) != nullptr)
    return Error(ExitCode::usage, flag + ": " + why);
  return Error(ExitCode::usage, "bad option: " + why);
}

void add_common_flags(CLI::App& app) {
  // "<tool> <version>", the form help2man reads for the man pages.
  app.set_version_flag("--version", app.get_name() + " " + BINOCLE_VERSION, "Print the version and exit");
  app.add_flag_function("-v,--verbose", [](int64_t n) { g_verbosity += int(n); }, "More log output on stderr");
  app.add_flag_function("-q,--quiet", [](int64_t n) { g_verbosity -= int(n); }, "Only errors on stderr");
}

int tool_main(CLI::App& app, int argc, char** argv, const std::function<int()>& body) {
  const std::string tool = app.get_name();
  g_provenance.tool = tool;
  g_provenance.version = BINOCLE_VERSION;
  g_provenance.time_utc = now_utc();
  g_provenance.simd = simd_target_name();
  g_provenance.argv.assign(argv, argv + argc);

  auto logger = spdlog::stderr_color_mt("binocle");
  logger->set_pattern(tool + ": %^%l%$: %v");
  spdlog::set_default_logger(logger);
  spdlog::set_level(spdlog::level::info);
  cv::setNumThreads(std::max(1, cv::getNumberOfCPUs()));
  cv::utils::logging::setLogLevel(cv::utils::logging::LOG_LEVEL_ERROR);  // our messages only

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::cerr << tool << ": error: " << one_line(e.what()) << " (see " << tool << " --help)\n";
    return int(ExitCode::usage);
  }
  if (g_verbosity > 0) spdlog::set_level(g_verbosity > 1 ? spdlog::level::trace : spdlog::level::debug);
  if (g_verbosity < 0) spdlog::set_level(spdlog::level::err);
  spdlog::debug("SIMD target {} (Highway run-time dispatch)", g_provenance.simd);

  install_interrupt_handlers();
  std::signal(SIGPIPE, SIG_IGN);  // a closed stdout is EPIPE, reported as ExitCode::broken_pipe
  const auto fail = [&](ExitCode code, const std::string& message) {
    if (code == ExitCode::broken_pipe) {
      spdlog::debug("{}", one_line(message));
      return int(code);
    }
    spdlog::error("{}", one_line(message));
    return int(code);
  };
  try {
    int rc = body();
    check_stdout();
    if (interrupted() && rc == 0) rc = int(ExitCode::interrupted);
    return rc;
  } catch (const Error& e) {
    return fail(e.code(), e.what());
  } catch (const CLI::ParseError& e) {
    return fail(ExitCode::usage, e.what());
  } catch (const json::exception& e) {
    // A value of the wrong type or range in a record or config: the input's fault.
    return fail(ExitCode::bad_input, std::string("bad value in JSON input: ") + e.what());
  } catch (const fs::filesystem_error& e) {
    return fail(ExitCode::bad_input, e.path1().string() + ": " + e.code().message());
  } catch (const std::bad_alloc&) {
    return fail(ExitCode::bad_input, "out of memory (an input declares more data than fits)");
  } catch (const cv::Exception& e) {
    return fail(ExitCode::internal, std::string("internal error (OpenCV): ") + e.what());
  } catch (const std::exception& e) {
    return fail(ExitCode::internal, std::string("internal error: ") + e.what());
  }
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
