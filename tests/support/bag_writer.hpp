// Test fixtures: ROS 2 bags written from the public specifications, independently of the reader
// in lib/binocle/bag.cpp (its own CDR encoder, its own MCAP record writer, rosbag2's sqlite3
// schema), and ROS 1 bags written by Debian's python3-rosbag (tests/support/write_ros1_bag.py).
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "binocle/io.hpp"

namespace binocle::testing {

// One message to record. kind: "Image", "CompressedImage" or "CameraInfo".
struct SpecMessage {
  std::string topic, kind;
  int32_t sec = 0;
  uint32_t nanosec = 0;
  int64_t log_ns = 0;
  std::string frame_id = "cam";
  // Image
  uint32_t height = 0, width = 0, step = 0;
  std::string encoding;
  uint8_t is_bigendian = 0;
  std::vector<uint8_t> data;  // Image pixels (rows `step` bytes apart) or CompressedImage bytes
  // CompressedImage
  std::string format;
  // CameraInfo
  std::string distortion_model;
  std::vector<double> d, k, r, p;
};

struct BagSpec {
  std::vector<SpecMessage> messages;  // in log order
  // Topic name -> ROS 2 type ("sensor_msgs/msg/Image").
  std::vector<std::pair<std::string, std::string>> topics() const;
};

// CDR of one message: little endian (encapsulation 00 01 00 00), or big endian (00 00 00 00).
std::vector<uint8_t> encode_cdr(const SpecMessage& m, bool big_endian = false);

// rosbag2's sqlite3 storage: topics(id, name, type, serialization_format, offered_qos_profiles),
// messages(id, topic_id, timestamp, data).
void write_db3(const fs::path& path, const BagSpec& spec);

enum class McapCompression { none, zstd, lz4 };
struct McapOptions {
  bool chunked = true;
  McapCompression compression = McapCompression::none;
  size_t chunk_bytes = 64 * 1024;  // a chunk is closed once its records reach this size
  bool summary = true;             // Schema/Channel/Statistics/ChunkIndex summary section
  bool crc = true;                 // chunk CRC-32 (0 = not computed)
};
void write_mcap(const fs::path& path, const BagSpec& spec, const McapOptions& options);

// ROS 1 bag via /usr/bin/python3 and Debian's rosbag module. Returns false (and the reason) when
// that python or its rosbag/sensor_msgs modules are missing.
bool write_ros1_bag(const fs::path& path, const BagSpec& spec, std::string* why);

}  // namespace binocle::testing
