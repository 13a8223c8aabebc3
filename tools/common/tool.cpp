#include "common/tool.hpp"

#include <algorithm>
#include <csignal>
#include <iostream>

#include <CLI/CLI.hpp>
#include <opencv2/core.hpp>
#include <opencv2/core/utils/logger.hpp>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

namespace binocle {
namespace {
int g_verbosity = 0;
std::vector<std::string> g_args;  // argv[1..], parsed again after a --config file

// `into` updated with `file` (objects key by key); a key `into` does not have is bad input.
void update_known(json& into, const json& file, const std::string& path, const std::string& prefix) {
  if (!file.is_object()) throw_bad_input(path, prefix.empty() ? "options must be a JSON object" : "'" + prefix + "' must be an object");
  for (const auto& [k, v] : file.items()) {
    const std::string key = prefix.empty() ? k : prefix + "." + k;
    if (!into.contains(k)) throw_bad_input(path, "unknown key '" + key + "'");
    if (into[k].is_object()) update_known(into[k], v, path, key);
    else into[k] = v;
  }
}
}  // namespace

void add_config_flags(CLI::App& app, ConfigFlags& flags) {
  app.add_option("--config", flags.path, "Options JSON (as --dump-config prints); flags given beside it win");
  app.add_flag("--dump-config", flags.dump, "Print the effective options as JSON and exit");
}

void apply_config(CLI::App& app, const ConfigFlags& flags, const json& current,
                  const std::function<void(const json&)>& set) {
  if (flags.path.empty()) return;
  json merged = current;
  update_known(merged, read_json(flags.path), flags.path, "");
  try {
    set(merged);
  } catch (const json::exception& e) {
    throw_bad_input(flags.path, std::string("bad value: ") + e.what());
  } catch (const Error& e) {
    if (e.code() != ExitCode::usage) throw;  // a bad value (bad input names the file already)
    throw_bad_input(flags.path, e.what());
  }
  parse_again(app);
}

void parse_again(CLI::App& app) {
  std::vector<std::string> args(g_args.rbegin(), g_args.rend());  // CLI11 takes them reversed
  app.parse(args);
}

Error option_error(const CLI::App& app, const ConfigFlags& flags, const std::string& why) {
  if (flags.path.empty()) return bad_option(app, why);
  return Error(ExitCode::bad_input, flags.path + ": " + why);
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
  app.fallthrough();  // subcommands made after this take -v/-q/--version too
}

int tool_main(CLI::App& app, int argc, char** argv, const std::function<int()>& body) {
  const std::string tool = app.get_name();
  set_provenance(tool, std::vector<std::string>(argv, argv + argc));
  g_args.assign(argv + std::min(argc, 1), argv + argc);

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
  spdlog::debug("SIMD target {} (Highway run-time dispatch)", provenance().simd);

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

}  // namespace binocle
