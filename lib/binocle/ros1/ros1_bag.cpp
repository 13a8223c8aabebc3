// The ROS 1 bag reader, through Debian's rosbag_storage (rosbag::Bag, rosbag::View) and the
// generated sensor_msgs types. Built as C++17: the generated messages use
// std::allocator<void>::rebind, which C++20 removed.
#include <cstring>
#include <fstream>
#include <map>

#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/CompressedImage.h>
#include <sensor_msgs/Image.h>

#include "binocle/bag.hpp"
#include "binocle/error.hpp"

namespace binocle {
namespace fs = std::filesystem;
namespace {

[[noreturn]] void fail_at(const std::string& file, uint64_t offset, const std::string& expected) {
  throw_bad_bag(file, offset, expected);
}

// rosbag reports a truncated file as an unindexed bag or a short read without an offset, so read
// the bag header record (format 2.0: "#ROSBAG V2.0\n", then header_len, fields name=value,
// data_len, data) and compare its index position with the file.
void check_ros1_header(const fs::path& p) {
  const std::string name = p.string();
  std::ifstream in(p, std::ios::binary);
  const uint64_t size = fs::file_size(p);
  char magic[13];
  in.read(magic, 13);
  auto u32 = [&](uint64_t at, const char* what) {
    uint8_t b[4];
    if (!in.read(reinterpret_cast<char*>(b), 4)) fail_at(name, at, std::string(what) + " (4 bytes), the file ends (truncated)");
    return uint32_t(b[0]) | uint32_t(b[1]) << 8 | uint32_t(b[2]) << 16 | uint32_t(b[3]) << 24;
  };
  const uint32_t header_len = u32(13, "the bag header record's header length");
  if (header_len > 4096 || 17 + uint64_t(header_len) > size)
    fail_at(name, 17, "a bag header record of at most 4096 bytes inside the file, found " + std::to_string(header_len));
  std::string h(header_len, '\0');
  in.read(h.data(), header_len);
  std::map<std::string, std::string> fields;
  for (size_t pos = 0; pos + 4 <= h.size();) {
    uint32_t n = 0;
    std::memcpy(&n, h.data() + pos, 4);
    pos += 4;
    if (n > h.size() - pos) fail_at(name, 17 + pos, "a bag header field inside the header");
    const std::string f = h.substr(pos, n);
    pos += n;
    const size_t eq = f.find('=');
    if (eq != std::string::npos) fields[f.substr(0, eq)] = f.substr(eq + 1);
  }
  if (fields["op"] != std::string(1, '\x03')) fail_at(name, 17, "a bag header record (op 0x03) first");
  const std::string& ip = fields["index_pos"];
  if (ip.size() != 8) fail_at(name, 17, "an 8-byte index_pos in the bag header");
  uint64_t index_pos = 0;
  for (int i = 7; i >= 0; --i) index_pos = index_pos << 8 | uint8_t(ip[size_t(i)]);
  if (index_pos == 0) fail_at(name, 17, "an indexed bag (index_pos 0: the recorder did not close it; `rosbag reindex` it)");
  if (index_pos >= size)
    fail_at(name, size, "the bag index at byte " + std::to_string(index_pos) + ", the file ends (truncated)");
  // The index: conn_count connection records, then chunk_count chunk-info records, each
  // header_len, header, data_len, data.
  auto count = [&](const char* key) {
    const std::string& v = fields[key];
    if (v.size() != 4) fail_at(name, 17, std::string("a 4-byte ") + key + " in the bag header");
    return uint32_t(uint8_t(v[0])) | uint32_t(uint8_t(v[1])) << 8 | uint32_t(uint8_t(v[2])) << 16 |
           uint32_t(uint8_t(v[3])) << 24;
  };
  const uint64_t records = uint64_t(count("conn_count")) + count("chunk_count");
  uint64_t at = index_pos;
  in.seekg(std::streamoff(at));
  for (uint64_t i = 0; i < records; ++i) {
    for (const char* part : {"header", "data"}) {
      const uint32_t n = u32(at, (std::string("an index record's ") + part + " length").c_str());
      if (n > size - at - 4)
        fail_at(name, size, "an index record " + std::string(part) + " of " + std::to_string(n) + " bytes at byte " +
                                std::to_string(at + 4) + ", the file ends (truncated)");
      at += 4 + uint64_t(n);
      in.seekg(std::streamoff(at));
    }
  }
}

ros::Header header(const std_msgs::Header& h) {
  ros::Header out;
  out.stamp.sec = int32_t(h.stamp.sec);
  out.stamp.nanosec = h.stamp.nsec;
  out.frame_id = h.frame_id;
  return out;
}

ros::Message convert(const rosbag::MessageInstance& m, const std::string& file) {
  const std::string& type = m.getDataType();
  switch (ros::kind_of(type)) {
    case ros::Kind::image: {
      const auto p = m.instantiate<sensor_msgs::Image>();
      if (!p) break;
      ros::Image o;
      o.header = header(p->header);
      o.height = p->height;
      o.width = p->width;
      o.encoding = p->encoding;
      o.is_bigendian = p->is_bigendian;
      o.step = p->step;
      o.data = p->data;
      return o;
    }
    case ros::Kind::compressed_image: {
      const auto p = m.instantiate<sensor_msgs::CompressedImage>();
      if (!p) break;
      ros::CompressedImage o;
      o.header = header(p->header);
      o.format = p->format;
      o.data = p->data;
      return o;
    }
    case ros::Kind::camera_info: {
      const auto p = m.instantiate<sensor_msgs::CameraInfo>();
      if (!p) break;
      ros::CameraInfo o;
      o.header = header(p->header);
      o.height = p->height;
      o.width = p->width;
      o.distortion_model = p->distortion_model;
      o.d = p->D;
      std::copy(p->K.begin(), p->K.end(), o.k.begin());
      std::copy(p->R.begin(), p->R.end(), o.r.begin());
      std::copy(p->P.begin(), p->P.end(), o.p.begin());
      o.binning_x = p->binning_x;
      o.binning_y = p->binning_y;
      o.roi_x_offset = p->roi.x_offset;
      o.roi_y_offset = p->roi.y_offset;
      o.roi_height = p->roi.height;
      o.roi_width = p->roi.width;
      o.roi_do_rectify = p->roi.do_rectify;
      return o;
    }
    case ros::Kind::unknown: return std::monostate{};
  }
  throw_bad_input(file, "message on " + m.getTopic() + " of type " + type + " (md5 " + m.getMD5Sum() +
                          ") does not match Debian's sensor_msgs definition");
}

class Ros1Reader : public BagReader {
 public:
  explicit Ros1Reader(const fs::path& file) : name_(file.string()) {
    check_ros1_header(file);
    guard([&] { bag_.open(name_, rosbag::bagmode::Read); });
  }
  BagFormat format() const override { return BagFormat::ros1; }

  std::vector<BagTopic> topics() override {
    std::map<std::string, BagTopic> all;
    guard([&] {
      rosbag::View view(bag_);
      for (const rosbag::ConnectionInfo* c : view.getConnections()) {
        BagTopic& t = all[c->topic];
        t.name = c->topic;
        t.type = c->datatype;
        t.serialization = "ros1";
      }
      for (auto& [name, t] : all) t.count = rosbag::View(bag_, rosbag::TopicQuery(name)).size();
    });
    std::vector<BagTopic> out;
    for (auto& [k, t] : all) out.push_back(t);
    return out;
  }

  void read(const std::set<std::string>& topics, const std::function<void(const BagMessage&)>& fn) override {
    guard([&] {
      std::unique_ptr<rosbag::View> view;
      if (topics.empty())
        view = std::make_unique<rosbag::View>(bag_);
      else
        view = std::make_unique<rosbag::View>(bag_, rosbag::TopicQuery(std::vector<std::string>(topics.begin(), topics.end())));
      for (const rosbag::MessageInstance& mi : *view) {
        BagMessage m;
        m.topic = mi.getTopic();
        m.log_time_ns = int64_t(mi.getTime().toNSec());
        m.msg = convert(mi, name_);
        fn(m);
      }
    });
  }

 private:
  // rosbag and roscpp_serialization throw their own exceptions on bad data; name the file.
  template <typename F>
  void guard(F&& f) {
    try {
      f();
    } catch (const Error&) {
      throw;
    } catch (const std::exception& e) {
      throw_bad_input(name_, std::string("rosbag: ") + e.what());
    }
  }
  std::string name_;
  rosbag::Bag bag_;
};

}  // namespace

bool ros1_supported() { return true; }
std::unique_ptr<BagReader> open_ros1(const fs::path& file) { return std::make_unique<Ros1Reader>(file); }

}  // namespace binocle
