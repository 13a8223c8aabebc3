// A recording (ROS 1/2 bag, lib/binocle/bag.hpp) -> a Binocle dataset directory: stereo pairs
// matched by header stamp, images written losslessly, frames.jsonl with the original stamps,
// rig.yaml from the two camera_info topics (docs/formats.md#binocle-import).
#pragma once
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "binocle/bag.hpp"
#include "binocle/io.hpp"
#include "binocle/rig.hpp"

namespace binocle::bag_import {

struct ImportOptions {
  std::string left_topic;               // sensor_msgs Image or CompressedImage
  std::string right_topic;              // same
  std::string camera_info_left;         // sensor_msgs CameraInfo; "" = none
  std::string camera_info_right;        // same
  double sync_tolerance_ms = 10.0;      // ms: a left and a right stamp closer than this may pair
  std::string sync_on = "header";       // "header": the images' header stamps; "log": the recorder's receive times
  bool validate(std::string* why) const;
  json to_json() const;  // the field list below
};
// The one field list of ImportOptions (--dump-config, --config).
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(ImportOptions, left_topic, right_topic, camera_info_left,
                                                camera_info_right, sync_tolerance_ms, sync_on)

// Approximate time sync: pairs left and right stamps (ns) whose difference is at most
// tolerance_ns, each stamp used at most once, closest differences first (ties: earlier stamps
// first). Returns (left index, right index) sorted by left stamp; the rest stay unpaired.
std::vector<std::pair<size_t, size_t>> pair_stamps(const std::vector<int64_t>& left, const std::vector<int64_t>& right,
                                                   int64_t tolerance_ns);

// A raw sensor_msgs Image as an OpenCV matrix: mono8 -> 8UC1, mono16 -> 16UC1 (byte order from
// is_bigendian), bgr8/rgb8 -> 8UC3 BGR, bgra8/rgba8 -> 8UC4 BGRA, bayer_{rggb,bggr,gbrg,grbg}8 ->
// 8UC3 BGR demosaiced (bilinear, cv::demosaicing). Rows are read `step` bytes apart. Bad sizes or
// encodings are bad_input naming `where`.
cv::Mat image_to_mat(const ros::Image& image, const std::string& where);

// A stereo rig from the two cameras' CameraInfo: rig_from_ros_camera_info (camera_info.hpp) on the
// messages (an empty distortion model and D: plumb_bob without distortion). Bad input names `where`.
Rig rig_from_camera_info(const ros::CameraInfo& left, const ros::CameraInfo& right, const std::string& where);

struct ImportSummary {
  std::string bag, format, output;  // format: the storage, db3 | mcap | ros1
  size_t left_messages = 0, right_messages = 0;
  size_t pairs = 0, unpaired_left = 0, unpaired_right = 0;
  double max_pair_dt_ms = 0;  // |left stamp - right stamp| over the pairs
  std::string image_storage;  // "png" (raw images encoded), "jpeg"/"png" (compressed bytes kept), "mixed"
  bool rig = false;
  std::vector<std::string> warnings;
  json to_json() const;
};

// Imports `bag` into the dataset directory `out` (which must not exist, or be empty). Everything
// is written in a temporary directory beside `out` and renamed onto it at the end: on any error no
// output is left. `progress(done, total)` is called per image message read.
ImportSummary import_bag(BagReader& bag, const fs::path& bag_path, const fs::path& out, const ImportOptions& options,
                         const std::function<void(size_t done, size_t total)>& progress = {});

// `--list`: {"format": "binocle.import-list/1", "bag", "storage", "topics": [{"name", "type", "serialization", "count"}]}.
json list_topics(BagReader& bag, const fs::path& bag_path);

}  // namespace binocle::bag_import
