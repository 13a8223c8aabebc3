#include "binocle/disparity_job.hpp"

#include <spdlog/spdlog.h>

#include "binocle/error.hpp"
#include "binocle/inputs.hpp"
#include "binocle/interrupt.hpp"
#include "binocle/run_context.hpp"

namespace binocle {

DisparityOptions disparity_preset(const std::string& name) {
  if (name == "realtime") return realtime_preset();
  if (name == "accurate") return accurate_preset();
  return {};
}

void check_paths(const DisparityPaths& p) {
  if (p.inputs.empty()) throw Error(ExitCode::usage, "no input (LEFT RIGHT, a dataset directory or -); see --help");
  if (p.output.empty()) throw Error(ExitCode::usage, "-o/--output is required");
  if (!p.fill_mask.empty() && p.fill.empty()) throw Error(ExitCode::usage, "--fill-mask needs --fill");
  if (p.inputs.size() == 2 && p.rig.empty() && (!p.depth.empty() || !p.ply.empty()))
    throw Error(ExitCode::usage, std::string(p.depth.empty() ? "--ply" : "--depth") + " needs --rig");
  if (p.inputs.size() == 2) {  // one pair: the outputs are files
    check_image_output(p.color, "--color");
    check_image_output(p.png16, "--png16");
    check_image_output(p.fill_mask, "--fill-mask");
  }
}

void run_disparity_frames(const DisparityOptions& o, const DisparityPaths& p) {
  InputOptions io;
  io.rig = p.rig;
  io.need_right = true;
  Inputs frames = open_inputs(p.inputs, io);
  RigCache rigs;
  Progress progress("disparity", frames.size());
  // One pair: the outputs are files; a sequence: directories of <frame>_... files.
  auto out_in = [&](const std::string& dir, const std::string& name, const std::string& suffix) -> fs::path {
    if (!frames.sequence()) return dir;
    return dir.empty() ? fs::path() : file_in_dir(dir, name, suffix, "frame " + name);
  };
  while (auto f = frames.next()) {
    if (interrupted()) break;
    PairInput in{f->left, f->right, std::nullopt, f->rig.string(), p.rectify};
    if (!f->rig.empty()) in.rig = rigs.get(f->rig);
    const DisparityOutputs out{out_in(p.output, f->name, "_disp.pfm"), out_in(p.png16, f->name, "_disp.png"),
                               out_in(p.color, f->name, "_color.png"),  out_in(p.confidence, f->name, "_conf.pfm"),
                               out_in(p.depth, f->name, "_depth.pfm"),  out_in(p.ply, f->name, ".ply"),
                               out_in(p.fill, f->name, "_filled.pfm"),  out_in(p.fill_mask, f->name, "_filled_mask.png")};
    const json r = process_pair(in, o, out);
    json rec = f->record;
    for (const auto& [k, v] : r.items()) rec[k] = v;
    if (!frames.sequence()) rec = r;
    rec["left"] = f->left.string();
    rec["right"] = f->right.string();
    if (!f->rig.empty()) rec["rig"] = f->rig.string();
    rec["frame"] = f->name;
    std::vector<std::string> files = {f->left.string(), f->right.string()};
    if (!f->rig.empty()) files.push_back(f->rig.string());
    rec["format"] = "binocle.disparity/1";
    rec["meta"] = meta_json(files);
    write_stdout(rec.dump() + "\n");
    spdlog::debug("{}: valid {:.1f} % in {:.0f} ms", f->name, 100 * r["valid_fraction"].get<double>(),
                  r["time_ms"].get<double>());
    if (frames.kind() == Inputs::Kind::dataset) progress.tick();
  }
}

}  // namespace binocle
