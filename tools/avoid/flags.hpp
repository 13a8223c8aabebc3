// binocle-avoid's flags: the decision rule's (decide and live) and live's.
#pragma once
#include <string>

#include <CLI/CLI.hpp>

#include "binocle/live_run.hpp"
#include "binocle/maneuver.hpp"

void add_maneuver_options(CLI::App& app, binocle::ManeuverOptions& o);
// --camera-size is text (WxH) until parsed into options.camera.size.
void add_live_options(CLI::App& live, binocle::LiveRunOptions& c, std::string& camera_size);
