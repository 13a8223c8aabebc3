// binocle-rectify: rectifies stereo pairs with a rig; optional drift check and epipolar lines.
#include <iostream>

#include <CLI/CLI.hpp>
#include <spdlog/spdlog.h>

#include "common/tool.hpp"
#include "binocle/dataset.hpp"
#include "binocle/error.hpp"
#include "binocle/rectify.hpp"

using namespace binocle;

namespace {

struct Pair {
  std::string frame;
  fs::path left, right;
  json record = json::object();
};

std::vector<Pair> pairs_from_inputs(const std::vector<std::string>& in) {
  std::vector<Pair> out;
  if (in.size() == 1) {
    const Dataset ds = open_dataset(in[0]);
    for (const auto& f : ds.frames) {
      Pair p{f.name, f.left, f.right, f.record};
      // frames.jsonl paths are relative to the dataset; records leave here usable from anywhere
      for (const char* key : {"left_off", "right_off"})
        if (p.record.contains(key) && p.record[key].is_string() && fs::path(p.record[key].get<std::string>()).is_relative())
          p.record[key] = (ds.root / p.record[key].get<std::string>()).string();
      out.push_back(std::move(p));
    }
    if (!ds.stereo) throw_bad_input(in[0], "dataset has no right/ directory");
  } else if (fs::is_directory(in[0]) || fs::is_directory(in[1]) || in[0].find_first_of("*?[") != std::string::npos) {
    for (const auto& [l, r] : pair_by_name(list_images(in[0]), list_images(in[1])))
      out.push_back({l.stem().string(), l, r, json::object()});
  } else {
    out.push_back({fs::path(in[0]).stem().string(), in[0], in[1], json::object()});
  }
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "Rectifies stereo pairs with a calibrated rig (maps computed once, fixed-point remap) and\n"
      "prints one JSON record per pair (docs/formats.md#binocle-rectify). --check measures the\n"
      "vertical disparity of matched features and says when the rig has moved.\n\n"
      "Examples:\n"
      "  binocle-rectify --rig rig.yaml left01.jpg right01.jpg -o rect --check --epilines\n"
      "  binocle-rectify --rig rig.yaml DATASET -o rect\n"
      "  binocle-synth scene.yaml -o ds | binocle-rectify --rig ds/rig.yaml - -o rect   # records with left/right",
      "binocle-rectify"};
  add_common_flags(app);
  std::string rig_path, outdir;
  std::vector<std::string> inputs;
  rectify::Options o;
  bool fail_on_drift = false, dump_config = false;
  app.add_option("--rig", rig_path, "Rig YAML (binocle-calibrate stereo)")->required();
  app.add_option("inputs", inputs, "DATASET directory, LEFT RIGHT images (or directories/globs), or - for records")
      ->expected(1, 2);
  app.add_option("-o,--output", outdir, "Output directory (left/ right/ rig.yaml [epilines/])")->required();
  app.add_option("--alpha", o.alpha, "Recompute rectification: 0 = only valid pixels, 1 = all pixels");
  app.add_flag("--check", o.check, "Measure vertical disparity of matched features (drift detector)");
  app.add_option("--threshold", o.check_options.threshold_px, "--check: median |dy| (px) that means drift");
  app.add_option("--max-dy", o.check_options.max_dy_px, "--check: vertical search band, +- px");
  app.add_flag("--fail-on-drift", fail_on_drift, "Exit 4 when --check finds drift in any pair");
  app.add_flag("--epilines", o.epilines, "Write side-by-side pictures with horizontal lines to epilines/");
  app.add_flag("--dump-config", dump_config, "Print the effective options as JSON and exit");

  return tool_main(app, argc, argv, [&] {
    std::string why;
    if (!o.validate(&why)) throw Error(ExitCode::usage, "invalid option: " + why);
    if (dump_config) {
      std::cout << o.to_json().dump(2) << "\n";
      return 0;
    }
    if (inputs.empty()) throw Error(ExitCode::usage, "give a DATASET, LEFT RIGHT, or - (see --help)");
    Rig rig;
    try {
      rig = rectify::prepare_rig(load_rig(rig_path), o);
    } catch (const Error& e) {
      if (std::string(e.what()).rfind(rig_path, 0) == 0) throw;
      throw_bad_input(rig_path, e.what());
    }
    const RectifyMaps maps = make_rectify_maps(rig);
    const fs::path out(outdir);
    // OUTDIR is made once the first pair has been read and checked, so bad input leaves nothing.
    bool started = false;
    const auto start_output = [&] {
      if (started) return;
      started = true;
      fs::create_directories(out / "left");
      fs::create_directories(out / "right");
      if (o.epilines) fs::create_directories(out / "epilines");
      save_rig(out / "rig.yaml", rig, provenance().to_line());
    };

    const bool from_stdin = inputs.size() == 1 && inputs[0] == "-";
    std::unique_ptr<JsonLinesReader> reader;
    std::vector<Pair> pairs;
    if (from_stdin) reader = std::make_unique<JsonLinesReader>("-");
    else pairs = pairs_from_inputs(inputs);
    size_t next = 0;
    auto next_pair = [&]() -> std::optional<Pair> {
      if (!reader) return next < pairs.size() ? std::optional<Pair>(pairs[next++]) : std::nullopt;
      auto r = reader->next();
      if (!r) return std::nullopt;
      PipelineRecord rec{*r};
      if (rec.str("left").empty() || rec.str("right").empty())
        throw_bad_input("<stdin>", "record on line " + std::to_string(reader->line_number()) +
                                       " has no \"left\" and \"right\" image paths");
      std::string frame = rec.str("frame");
      if (frame.empty()) frame = fs::path(rec.str("left")).stem().string();
      return Pair{frame, rec.str("left"), rec.str("right"), *r};
    };

    JsonLinesWriter writer("-");
    int n = 0, drifted = 0;
    while (auto p = next_pair()) {
      if (interrupted()) break;
      const cv::Mat l = read_image(p->left), r = read_image(p->right);
      for (const auto& [img, file] : {std::pair{l, p->left}, std::pair{r, p->right}})
        if (img.size() != rig.image_size)
          throw_bad_input(file.string(), "is " + std::to_string(img.cols) + "x" + std::to_string(img.rows) + " but " +
                                             rig_path + " says " + std::to_string(rig.image_size.width) + "x" +
                                             std::to_string(rig.image_size.height) + " (wrong rig for these images?)");
      start_output();
      cv::Mat lr, rr;
      rectify_pair(maps, l, r, lr, rr);
      const std::string name = p->left.stem().string() + ".png", rname = p->right.stem().string() + ".png";
      write_image(out / "left" / name, lr);
      write_image(out / "right" / rname, rr);
      json rec = p->record;
      // The laser-off pair is rectified with the laser-on pair: downstream stages see one geometry.
      const PipelineRecord in{p->record};
      if (!in.str("left_off").empty() && !in.str("right_off").empty()) {
        const cv::Mat lo = read_image(in.str("left_off")), ro = read_image(in.str("right_off"));
        for (const auto& [img, file] : {std::pair{lo, in.str("left_off")}, std::pair{ro, in.str("right_off")}})
          if (img.size() != rig.image_size)
            throw_bad_input(file, "is " + std::to_string(img.cols) + "x" + std::to_string(img.rows) + " but its laser-on image is " +
                                      std::to_string(rig.image_size.width) + "x" + std::to_string(rig.image_size.height));
        cv::Mat lor, ror;
        rectify_pair(maps, lo, ro, lor, ror);
        fs::create_directories(out / "left_off");
        fs::create_directories(out / "right_off");
        write_image(out / "left_off" / name, lor);
        write_image(out / "right_off" / rname, ror);
        rec["left_off_raw"] = in.str("left_off");
        rec["right_off_raw"] = in.str("right_off");
        rec["left_off"] = (out / "left_off" / name).string();
        rec["right_off"] = (out / "right_off" / rname).string();
      }
      rec["format"] = "binocle.rectify/1";
      rec["frame"] = p->frame;
      rec["left_raw"] = p->left.string();
      rec["right_raw"] = p->right.string();
      rec["left"] = (out / "left" / name).string();
      rec["right"] = (out / "right" / rname).string();
      rec["rig"] = (out / "rig.yaml").string();
      if (o.check) {
        const auto c = rectify::check_vertical_disparity(lr, rr, o.check_options);
        rec["check"] = c.to_json();
        if (!c.conclusive)
          spdlog::warn("{}: check inconclusive: only {} matches", p->frame, c.matches);
        else if (c.drifted) {
          drifted++;
          spdlog::warn("{}: median |dy| {:.2f} px > {:.2f} px: the rig has moved, recalibrate it", p->frame,
                       c.median_abs_dy_px, o.check_options.threshold_px);
        } else {
          spdlog::info("{}: median |dy| {:.2f} px over {} matches: rectification holds", p->frame,
                       c.median_abs_dy_px, c.matches);
        }
      }
      if (o.epilines) {
        const fs::path e = out / "epilines" / name;
        write_image(e, rectify::draw_epilines(lr, rr));
        rec["epilines"] = e.string();
      }
      rec["meta"] = meta_json({p->left.string(), p->right.string(), rig_path});
      writer.write(rec);
      n++;
    }
    writer.close();
    if (!interrupted()) start_output();  // no pairs: OUTDIR still holds the rectified rig
    spdlog::info("rectified {} pair(s) into {}", n, out.string());
    if (drifted && fail_on_drift) return int(ExitCode::job_failed);
    return 0;
  });
}
