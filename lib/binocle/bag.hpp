// Reading robot recordings: ROS 2 bags (sqlite3 .db3 and MCAP) and ROS 1 .bag files behind one
// interface: the topics with their types and message counts, and the messages of chosen topics in
// file order with their log time and decoded sensor_msgs content (docs/ros.md).
// C++17 (the ROS 1 reader includes it from a C++17 translation unit).
#pragma once
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include "binocle/ros_msgs.hpp"

namespace binocle {

struct BagTopic {
  std::string name;
  std::string type;           // as recorded: "sensor_msgs/msg/Image" (ROS 2), "sensor_msgs/Image" (ROS 1)
  std::string serialization;  // "cdr" (ROS 2), "ros1"
  uint64_t count = 0;         // messages
};

struct BagMessage {
  std::string topic;
  int64_t log_time_ns = 0;  // when the recorder received it
  ros::Message msg;         // monostate for types Binocle does not decode
};

enum class BagFormat { db3, mcap, ros1 };
const char* to_string(BagFormat f);

class BagReader {
 public:
  virtual ~BagReader() = default;
  virtual BagFormat format() const = 0;
  // Every topic of the recording, sorted by name.
  virtual std::vector<BagTopic> topics() = 0;
  // Calls `fn` for each message of `topics` (all when empty), in file order. Messages of types
  // Binocle does not decode arrive with msg = monostate. Truncated or corrupt data throws
  // bad_input "<file>: byte N: <what was expected>".
  virtual void read(const std::set<std::string>& topics, const std::function<void(const BagMessage&)>& fn) = 0;
};

// Throws bad_input "<file>: byte <offset>: expected <expected>": the one error shape of the readers.
[[noreturn]] void throw_bad_bag(const std::string& file, uint64_t offset, const std::string& expected);

// Opens a recording by content: a ROS 2 bag directory (metadata.yaml and its .db3 / .mcap files,
// read in name order), a .db3 (SQLite) file, an .mcap file or a ROS 1 .bag file. Anything else,
// or a file that is not what its first bytes promise, is bad_input.
std::unique_ptr<BagReader> open_bag(const std::filesystem::path& path);

// The single-file readers, for tests and fuzzing.
std::unique_ptr<BagReader> open_db3(const std::vector<std::filesystem::path>& files);
std::unique_ptr<BagReader> open_mcap(const std::vector<std::filesystem::path>& files);
std::unique_ptr<BagReader> open_ros1(const std::filesystem::path& file);  // bad_input when built without ROS 1
bool ros1_supported();

// MCAP from memory: every record of `data` in order (the sequential reader open_mcap uses).
// `fn` gets each Message record's channel topic, schema name, log time and payload.
struct McapMessageView {
  const std::string* topic;
  const std::string* schema_name;
  const std::string* message_encoding;
  int64_t log_time_ns;
  const uint8_t* data;
  size_t size;
  uint64_t file_offset;  // of the Message record (or of its chunk, for chunked messages)
};
void read_mcap_bytes(const uint8_t* data, size_t size, const std::string& name,
                     const std::function<void(const McapMessageView&)>& fn);

}  // namespace binocle
