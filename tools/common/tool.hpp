// The tool boundary, for tools/<name>/main.cpp only (not part of the library): argument parsing
// with CLI11, the stderr logger, the signal handlers and the single try/catch that maps
// exceptions to the documented exit codes. Tools call tool_main() from main().
#pragma once
#include <functional>
#include <string>

#include "binocle/error.hpp"
#include "binocle/interrupt.hpp"
#include "binocle/io.hpp"
#include "binocle/run_context.hpp"

namespace CLI { class App; }

namespace binocle {

// Parses argv with `app` (exit 2 on a usage error, 0 for --help), records the provenance,
// installs the stderr logger ("<tool>: <level>: message") and SIGINT/SIGTERM handlers, runs
// `body` and maps exceptions: binocle::Error -> its code, anything else -> 1. The message is one
// line on stderr.
int tool_main(CLI::App& app, int argc, char** argv, const std::function<int()>& body);

// A usage error (exit 2) for an options struct's validate() message; when the message starts with
// a field whose flag exists in `app` (max_disp -> --max-disp) the flag is named first.
Error bad_option(const CLI::App& app, const std::string& why);

// Adds -v/--verbose and -q/--quiet (tool_main reads them) and --version to an app; subcommands
// added afterwards accept them too (after the subcommand name).
void add_common_flags(CLI::App& app);

// Options replay (docs/formats.md "Options files"): --config FILE and --dump-config.
struct ConfigFlags {
  std::string path;   // --config
  bool dump = false;  // --dump-config
};
void add_config_flags(CLI::App& app, ConfigFlags& flags);

// With --config FILE: every key of FILE must be one of `current`'s (an unknown key is bad input,
// exit 3, naming the file and the key); `current` updated with FILE is handed to `set`, then the
// command line is parsed again so that the flags given explicitly win over the file.
// A value of the wrong type (or a usage Error thrown by `set`) is bad input naming the file.
void apply_config(CLI::App& app, const ConfigFlags& flags, const json& current,
                  const std::function<void(const json&)>& set);

// Parses the command line again, so that the flags given explicitly win over whatever the bound
// options were set to since (a preset, a --config file).
void parse_again(CLI::App& app);

// An options struct's validate() message as the error it is: without --config a usage error
// (bad_option), with --config bad input naming the file.
Error option_error(const CLI::App& app, const ConfigFlags& flags, const std::string& why);

}  // namespace binocle
