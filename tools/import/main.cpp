// binocle-import: a robot recording (ROS 2 bag: sqlite3 .db3 or MCAP; ROS 1 .bag) -> a Binocle
// dataset directory.
#include <iostream>

#include <CLI/CLI.hpp>
#include <spdlog/spdlog.h>

#include "binocle/bag.hpp"
#include "binocle/bag_import.hpp"
#include "common/tool.hpp"
#include "binocle/error.hpp"

int main(int argc, char** argv) {
  CLI::App app{
      "Import a stereo recording into a dataset directory (left/ right/ frames.jsonl [rig.yaml]).\n"
      "Reads ROS 2 bags (a bag directory with metadata.yaml, a .db3 or an .mcap file) and ROS 1 .bag\n"
      "files; images are sensor_msgs Image (mono8, mono16, bgr8, rgb8, bayer_*8) or CompressedImage\n"
      "(jpeg, png: their bytes are kept). Left and right pair by header stamp within --sync-tolerance-ms;\n"
      "frames without a partner are counted and left out. Prints one summary JSON record on stdout.\n"
      "Formats: docs/formats.md#binocle-import, docs/ros.md.\n\n"
      "Example:\n"
      "  $ binocle-import run1/ --list\n"
      "  {\"bag\":\"run1/\",\"format\":\"binocle.import-list/1\",\"storage\":\"mcap\",\"topics\":[{\"count\":300,...}]}\n"
      "  $ binocle-import run1/ --left /stereo/left/image_raw --right /stereo/right/image_raw \\\n"
      "      --camera-info-left /stereo/left/camera_info --camera-info-right /stereo/right/camera_info -o ds1\n"
      "  {\"bag\":\"run1/\",\"format\":\"binocle.import/1\",\"pairs\":300,\"unpaired_left\":0,\"unpaired_right\":1,\"rig\":true,...}\n",
      "binocle-import"};
  std::string bag_path, output;
  bool list = false;
  binocle::ConfigFlags cfg;
  binocle::bag_import::ImportOptions opt;
  app.add_option("bag", bag_path, "ROS 2 bag directory, .db3, .mcap or ROS 1 .bag file")->required();
  app.add_flag("--list", list, "Print the topics, their types and message counts as JSON and exit");
  app.add_option("--left", opt.left_topic, "Left image topic (sensor_msgs Image or CompressedImage)");
  app.add_option("--right", opt.right_topic, "Right image topic");
  app.add_option("--camera-info-left", opt.camera_info_left, "Left sensor_msgs CameraInfo topic (-> rig.yaml)");
  app.add_option("--camera-info-right", opt.camera_info_right, "Right sensor_msgs CameraInfo topic");
  app.add_option("--sync-tolerance-ms", opt.sync_tolerance_ms,
                 "Largest left/right header stamp difference that pairs, ms")
      ->capture_default_str();
  app.add_option("--sync-on", opt.sync_on, "Pair by the images' header stamps or by the recorder's receive (log) times")
      ->check(CLI::IsMember({"header", "log"}))
      ->capture_default_str();
  app.add_option("-o,--output", output, "Output dataset directory (must not exist, or be empty)");
  binocle::add_config_flags(app, cfg);
  binocle::add_common_flags(app);

  return binocle::tool_main(app, argc, argv, [&]() -> int {
    const auto options_json = [&] {
      binocle::json j = opt.to_json();
      j["bag"] = bag_path;
      j["output"] = output;
      return j;
    };
    binocle::apply_config(app, cfg, options_json(), [&](const binocle::json& j) {
      opt = j.get<binocle::bag_import::ImportOptions>();
      bag_path = j.at("bag").get<std::string>();
      output = j.at("output").get<std::string>();
    });
    if (cfg.dump) {
      std::cout << options_json().dump(2) << std::endl;
      return 0;
    }
    if (!list) {
      std::string why;
      if (!opt.validate(&why)) throw binocle::option_error(app, cfg, why);
      if (output.empty()) throw binocle::Error(binocle::ExitCode::usage, "--output is required (or give --list)");
    }
    const auto bag = binocle::open_bag(bag_path);
    if (list) {
      binocle::write_stdout(binocle::bag_import::list_topics(*bag, bag_path).dump() + "\n");
      return 0;
    }
    std::unique_ptr<binocle::Progress> progress;
    const auto summary = binocle::bag_import::import_bag(*bag, bag_path, output, opt, [&](size_t done, size_t total) {
      if (!progress) progress = std::make_unique<binocle::Progress>("importing", total);
      progress->tick();
      (void)done;
    });
    progress.reset();
    for (const auto& w : summary.warnings) spdlog::warn("{}", w);
    spdlog::info("{}: {} pair(s) from {} left and {} right image(s) into {} ({} left, {} right unpaired)", bag_path,
                 summary.pairs, summary.left_messages, summary.right_messages, output, summary.unpaired_left,
                 summary.unpaired_right);
    binocle::json j = summary.to_json();
    j["meta"] = binocle::meta_json({bag_path});
    binocle::write_stdout(j.dump() + "\n");
    return 0;
  });
}
