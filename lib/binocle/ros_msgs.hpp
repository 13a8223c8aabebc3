// ROS message types Binocle imports (sensor_msgs Image, CompressedImage, CameraInfo) and their
// CDR decoding (ROS 2 bags, docs/ros.md#cdr). Plain C++17 structs: the ROS 1 reader, built as
// C++17 against Debian's ROS headers, fills the same structs.
#pragma once
#include <array>
#include <cstdint>
#include <string>
#include <variant>
#include <vector>

namespace binocle::ros {

struct Stamp {
  int32_t sec = 0;
  uint32_t nanosec = 0;
  int64_t ns() const { return int64_t(sec) * 1000000000LL + nanosec; }
  bool operator==(const Stamp& o) const { return sec == o.sec && nanosec == o.nanosec; }
};

struct Header {
  Stamp stamp;
  std::string frame_id;
};

struct Image {  // sensor_msgs/msg/Image
  Header header;
  uint32_t height = 0, width = 0;
  std::string encoding;
  uint8_t is_bigendian = 0;
  uint32_t step = 0;  // bytes per row
  std::vector<uint8_t> data;
};

struct CompressedImage {  // sensor_msgs/msg/CompressedImage
  Header header;
  std::string format;  // "jpeg", "png", or "<encoding>; jpeg compressed <fmt>" (image_transport)
  std::vector<uint8_t> data;
};

struct CameraInfo {  // sensor_msgs/msg/CameraInfo
  Header header;
  uint32_t height = 0, width = 0;
  std::string distortion_model;  // plumb_bob, rational_polynomial, equidistant
  std::vector<double> d;
  std::array<double, 9> k{}, r{};
  std::array<double, 12> p{};
  uint32_t binning_x = 0, binning_y = 0;
  uint32_t roi_x_offset = 0, roi_y_offset = 0, roi_height = 0, roi_width = 0;
  bool roi_do_rectify = false;
};

using Message = std::variant<std::monostate, Image, CompressedImage, CameraInfo>;

// The ROS 2 type names ("sensor_msgs/msg/Image"); a ROS 1 name ("sensor_msgs/Image") maps to
// the same kind. Unknown types -> "".
enum class Kind { unknown, image, compressed_image, camera_info };
Kind kind_of(const std::string& type_name);

// Decodes one CDR-serialized message (encapsulation header included) of `kind`. Malformed data
// throws bad_input "<where>: byte N: <what was expected>", N counted from the first byte of
// `data` plus `base_offset` (the message's offset in its file, when known).
Message decode_cdr(Kind kind, const uint8_t* data, size_t size, const std::string& where, uint64_t base_offset = 0);

}  // namespace binocle::ros
