#include "binocle/ros_msgs.hpp"

#include <cstring>

#include "binocle/error.hpp"

namespace binocle::ros {
namespace {

// A CDR (OMG XCDR1, as ROS 2's Fast-CDR writes it) reader: primitives are aligned to their own
// size, counted from the first byte after the 4-byte encapsulation header.
class CdrReader {
 public:
  CdrReader(const uint8_t* data, size_t size, const std::string& where, uint64_t base)
      : data_(data), size_(size), where_(where), base_(base) {
    if (size < 4) fail(0, "a 4-byte CDR encapsulation header");
    if (data[0] != 0 || (data[1] != 0 && data[1] != 1))
      fail(0, "a CDR encapsulation header 00 00 (big endian) or 00 01 (little endian)");
    little_ = data[1] == 1;
    pos_ = 4;
  }

  template <typename T>
  T get(const char* what) {
    align(sizeof(T));
    need(sizeof(T), what);
    uint8_t b[sizeof(T)];
    std::memcpy(b, data_ + pos_, sizeof(T));
    const uint16_t one = 1;
    const bool host_little = *reinterpret_cast<const uint8_t*>(&one) == 1;
    if (host_little != little_)
      for (size_t i = 0; i < sizeof(T) / 2; ++i) std::swap(b[i], b[sizeof(T) - 1 - i]);
    T v;
    std::memcpy(&v, b, sizeof(T));
    pos_ += sizeof(T);
    return v;
  }

  std::string string(const char* what) {
    const size_t at = aligned(4);
    const uint32_t n = get<uint32_t>(what);
    if (n == 0) fail(at, std::string(what) + ": a string length of at least 1 (the terminating NUL)");
    need(n, what);
    if (data_[pos_ + n - 1] != 0) fail(pos_ + n - 1, std::string(what) + ": the string's terminating NUL");
    std::string s(reinterpret_cast<const char*>(data_ + pos_), n - 1);
    pos_ += n;
    return s;
  }

  std::vector<uint8_t> bytes(const char* what) {
    const uint32_t n = get<uint32_t>(what);
    need(n, what);
    std::vector<uint8_t> v(data_ + pos_, data_ + pos_ + n);
    pos_ += n;
    return v;
  }

  std::vector<double> doubles(const char* what) {
    const size_t at = aligned(4);
    const uint32_t n = get<uint32_t>(what);
    if (n > (size_ - std::min(size_, pos_)) / 8) fail(at, std::string(what) + ": " + std::to_string(n) + " doubles, the message is shorter");
    std::vector<double> v(n);
    for (auto& x : v) x = get<double>(what);
    return v;
  }

  template <size_t N>
  void doubles(std::array<double, N>& out, const char* what) {
    for (auto& x : out) x = get<double>(what);
  }

  Header header() {
    Header h;
    h.stamp.sec = get<int32_t>("header.stamp.sec");
    h.stamp.nanosec = get<uint32_t>("header.stamp.nanosec");
    h.frame_id = string("header.frame_id");
    return h;
  }

  [[noreturn]] void fail(size_t at, const std::string& expected) const {
    throw_bad_input(where_, "byte " + std::to_string(base_ + at) + ": expected " + expected);
  }

 private:
  size_t aligned(size_t n) const {
    const size_t rel = pos_ - 4;
    return pos_ + (n - rel % n) % n;
  }
  void align(size_t n) { pos_ = aligned(n); }
  void need(size_t n, const char* what) const {
    if (pos_ > size_ || size_ - pos_ < n)
      fail(std::min(pos_, size_), std::string(what) + " (" + std::to_string(n) + " bytes), the message ends");
  }

  const uint8_t* data_;
  size_t size_, pos_ = 0;
  const std::string& where_;
  uint64_t base_;
  bool little_ = true;
};

}  // namespace

Kind kind_of(const std::string& t) {
  if (t == "sensor_msgs/msg/Image" || t == "sensor_msgs/Image") return Kind::image;
  if (t == "sensor_msgs/msg/CompressedImage" || t == "sensor_msgs/CompressedImage") return Kind::compressed_image;
  if (t == "sensor_msgs/msg/CameraInfo" || t == "sensor_msgs/CameraInfo") return Kind::camera_info;
  return Kind::unknown;
}

Message decode_cdr(Kind kind, const uint8_t* data, size_t size, const std::string& where, uint64_t base_offset) {
  if (kind == Kind::unknown) return std::monostate{};
  CdrReader r(data, size, where, base_offset);
  switch (kind) {
    case Kind::image: {
      Image m;
      m.header = r.header();
      m.height = r.get<uint32_t>("height");
      m.width = r.get<uint32_t>("width");
      m.encoding = r.string("encoding");
      m.is_bigendian = r.get<uint8_t>("is_bigendian");
      m.step = r.get<uint32_t>("step");
      m.data = r.bytes("data");
      return m;
    }
    case Kind::compressed_image: {
      CompressedImage m;
      m.header = r.header();
      m.format = r.string("format");
      m.data = r.bytes("data");
      return m;
    }
    case Kind::camera_info: {
      CameraInfo m;
      m.header = r.header();
      m.height = r.get<uint32_t>("height");
      m.width = r.get<uint32_t>("width");
      m.distortion_model = r.string("distortion_model");
      m.d = r.doubles("d");
      r.doubles(m.k, "k");
      r.doubles(m.r, "r");
      r.doubles(m.p, "p");
      m.binning_x = r.get<uint32_t>("binning_x");
      m.binning_y = r.get<uint32_t>("binning_y");
      m.roi_x_offset = r.get<uint32_t>("roi.x_offset");
      m.roi_y_offset = r.get<uint32_t>("roi.y_offset");
      m.roi_height = r.get<uint32_t>("roi.height");
      m.roi_width = r.get<uint32_t>("roi.width");
      m.roi_do_rectify = r.get<uint8_t>("roi.do_rectify") != 0;
      return m;
    }
    case Kind::unknown: break;
  }
  return std::monostate{};
}

}  // namespace binocle::ros
