#include "bag_writer.hpp"

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cstring>
#include <fstream>
#include <map>
#include <stdexcept>

#include <lz4frame.h>
#include <sqlite3.h>
#include <zlib.h>
#include <zstd.h>

#include "testing.hpp"

namespace binocle::testing {
namespace {

const char* ros2_type(const std::string& kind) {
  if (kind == "Image") return "sensor_msgs/msg/Image";
  if (kind == "CompressedImage") return "sensor_msgs/msg/CompressedImage";
  if (kind == "CameraInfo") return "sensor_msgs/msg/CameraInfo";
  throw std::invalid_argument("unknown kind " + kind);
}

// CDR writer: alignment counted from the byte after the encapsulation header.
struct Cdr {
  explicit Cdr(bool big) : big_endian(big), b{0x00, uint8_t(big ? 0x00 : 0x01), 0x00, 0x00} {}
  bool big_endian;
  std::vector<uint8_t> b;
  void pad(size_t n) {
    while ((b.size() - 4) % n) b.push_back(0);
  }
  template <typename T>
  void put(T v) {
    pad(sizeof(T));
    uint8_t raw[sizeof(T)];
    std::memcpy(raw, &v, sizeof(T));  // the test machines are little endian
    if (big_endian) std::reverse(raw, raw + sizeof(T));
    b.insert(b.end(), raw, raw + sizeof(T));
  }
  void str(const std::string& s) {
    put<uint32_t>(uint32_t(s.size() + 1));
    b.insert(b.end(), s.begin(), s.end());
    b.push_back(0);
  }
  void bytes(const std::vector<uint8_t>& v) {
    put<uint32_t>(uint32_t(v.size()));
    b.insert(b.end(), v.begin(), v.end());
  }
};

void le(std::vector<uint8_t>& out, uint64_t v, int n) {
  for (int i = 0; i < n; ++i) out.push_back(uint8_t(v >> (8 * i)));
}
void le_str(std::vector<uint8_t>& out, const std::string& s) {
  le(out, s.size(), 4);
  out.insert(out.end(), s.begin(), s.end());
}
void record(std::vector<uint8_t>& out, uint8_t op, const std::vector<uint8_t>& content) {
  out.push_back(op);
  le(out, content.size(), 8);
  out.insert(out.end(), content.begin(), content.end());
}

}  // namespace

std::vector<std::pair<std::string, std::string>> BagSpec::topics() const {
  std::vector<std::pair<std::string, std::string>> t;
  for (const auto& m : messages) {
    bool seen = false;
    for (const auto& [n, ty] : t) seen |= n == m.topic;
    if (!seen) t.emplace_back(m.topic, ros2_type(m.kind));
  }
  return t;
}

std::vector<uint8_t> encode_cdr(const SpecMessage& m, bool big_endian) {
  Cdr c(big_endian);
  c.put<int32_t>(m.sec);
  c.put<uint32_t>(m.nanosec);
  c.str(m.frame_id);
  if (m.kind == "Image") {
    c.put<uint32_t>(m.height);
    c.put<uint32_t>(m.width);
    c.str(m.encoding);
    c.put<uint8_t>(m.is_bigendian);
    c.put<uint32_t>(m.step);
    c.bytes(m.data);
  } else if (m.kind == "CompressedImage") {
    c.str(m.format);
    c.bytes(m.data);
  } else if (m.kind == "CameraInfo") {
    c.put<uint32_t>(m.height);
    c.put<uint32_t>(m.width);
    c.str(m.distortion_model);
    c.put<uint32_t>(uint32_t(m.d.size()));
    for (double x : m.d) c.put<double>(x);
    for (const auto* arr : {&m.k, &m.r, &m.p})
      for (double x : *arr) c.put<double>(x);
    c.put<uint32_t>(0);  // binning_x
    c.put<uint32_t>(0);  // binning_y
    for (int i = 0; i < 4; ++i) c.put<uint32_t>(0);  // roi x_offset, y_offset, height, width
    c.put<uint8_t>(0);  // roi.do_rectify
  } else {
    throw std::invalid_argument("unknown kind " + m.kind);
  }
  return c.b;
}

void write_db3(const fs::path& path, const BagSpec& spec) {
  sqlite3* db = nullptr;
  if (sqlite3_open(path.c_str(), &db) != SQLITE_OK) throw std::runtime_error("sqlite3_open " + path.string());
  auto exec = [&](const std::string& sql) {
    char* err = nullptr;
    if (sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &err) != SQLITE_OK)
      throw std::runtime_error(std::string("sqlite: ") + (err ? err : "?"));
  };
  exec("CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT NOT NULL);"
       "INSERT INTO schema VALUES (3, 'humble');"
       "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL, "
       "serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL);"
       "CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, timestamp INTEGER NOT NULL, "
       "data BLOB NOT NULL);"
       "CREATE INDEX timestamp_idx ON messages (timestamp ASC);"
       "BEGIN;");
  std::map<std::string, int> ids;
  for (const auto& [name, type] : spec.topics()) {
    ids[name] = int(ids.size()) + 1;
    exec("INSERT INTO topics VALUES (" + std::to_string(ids[name]) + ", '" + name + "', '" + type + "', 'cdr', '');");
  }
  sqlite3_stmt* st = nullptr;
  sqlite3_prepare_v2(db, "INSERT INTO messages (topic_id, timestamp, data) VALUES (?, ?, ?)", -1, &st, nullptr);
  for (const auto& m : spec.messages) {
    const auto cdr = encode_cdr(m);
    sqlite3_bind_int(st, 1, ids[m.topic]);
    sqlite3_bind_int64(st, 2, m.log_ns);
    sqlite3_bind_blob(st, 3, cdr.data(), int(cdr.size()), SQLITE_TRANSIENT);
    if (sqlite3_step(st) != SQLITE_DONE) throw std::runtime_error("sqlite insert");
    sqlite3_reset(st);
  }
  sqlite3_finalize(st);
  exec("COMMIT;");
  sqlite3_close(db);
}

void write_mcap(const fs::path& path, const BagSpec& spec, const McapOptions& o) {
  static const uint8_t magic[8] = {0x89, 'M', 'C', 'A', 'P', '0', '\r', '\n'};
  std::vector<uint8_t> f(magic, magic + 8);
  {
    std::vector<uint8_t> c;
    le_str(c, "ros2");
    le_str(c, "binocle-test-writer");
    record(f, 0x01, c);
  }
  const auto topics = spec.topics();
  std::vector<uint8_t> schemas, channels;  // records, repeated in the summary
  std::map<std::string, uint16_t> chan;
  for (size_t i = 0; i < topics.size(); ++i) {
    const uint16_t id = uint16_t(i + 1);
    chan[topics[i].first] = id;
    std::vector<uint8_t> s;
    le(s, id, 2);
    le_str(s, topics[i].second);
    le_str(s, "ros2msg");
    le_str(s, "# definition omitted in the test fixture");
    record(schemas, 0x03, s);
    std::vector<uint8_t> c;
    le(c, id, 2);
    le(c, id, 2);
    le_str(c, topics[i].first);
    le_str(c, "cdr");
    std::vector<uint8_t> meta;
    le_str(meta, "offered_qos_profiles");
    le_str(meta, "");
    le(c, meta.size(), 4);
    c.insert(c.end(), meta.begin(), meta.end());
    record(channels, 0x04, c);
  }
  f.insert(f.end(), schemas.begin(), schemas.end());
  f.insert(f.end(), channels.begin(), channels.end());

  std::vector<uint8_t> chunk_indexes;
  std::map<uint16_t, uint64_t> counts;
  uint64_t t_min = UINT64_MAX, t_max = 0, chunk_count = 0;
  std::vector<uint8_t> chunk;  // records of the open chunk
  uint64_t c_min = UINT64_MAX, c_max = 0;
  std::map<uint16_t, std::vector<std::pair<uint64_t, uint64_t>>> index;  // channel -> (log time, offset in chunk)
  auto flush = [&]() {
    if (chunk.empty()) return;
    std::vector<uint8_t> compressed;
    std::string comp;
    if (o.compression == McapCompression::zstd) {
      comp = "zstd";
      compressed.resize(ZSTD_compressBound(chunk.size()));
      compressed.resize(ZSTD_compress(compressed.data(), compressed.size(), chunk.data(), chunk.size(), 3));
    } else if (o.compression == McapCompression::lz4) {
      comp = "lz4";
      compressed.resize(LZ4F_compressFrameBound(chunk.size(), nullptr));
      compressed.resize(LZ4F_compressFrame(compressed.data(), compressed.size(), chunk.data(), chunk.size(), nullptr));
    } else {
      compressed = chunk;
    }
    const uint32_t crc = o.crc ? uint32_t(crc32(crc32(0L, Z_NULL, 0), chunk.data(), uInt(chunk.size()))) : 0;
    std::vector<uint8_t> c;
    le(c, c_min, 8);
    le(c, c_max, 8);
    le(c, chunk.size(), 8);
    le(c, crc, 4);
    le_str(c, comp);
    le(c, compressed.size(), 8);
    c.insert(c.end(), compressed.begin(), compressed.end());
    const uint64_t chunk_start = f.size();
    record(f, 0x06, c);
    const uint64_t chunk_len = f.size() - chunk_start;
    const uint64_t mi_start = f.size();
    std::vector<uint8_t> offsets;
    for (const auto& [ch, entries] : index) {
      le(offsets, ch, 2);
      le(offsets, f.size(), 8);
      std::vector<uint8_t> mi;
      le(mi, ch, 2);
      le(mi, entries.size() * 16, 4);
      for (const auto& [t, off] : entries) {
        le(mi, t, 8);
        le(mi, off, 8);
      }
      record(f, 0x07, mi);
    }
    std::vector<uint8_t> ci;
    le(ci, c_min, 8);
    le(ci, c_max, 8);
    le(ci, chunk_start, 8);
    le(ci, chunk_len, 8);
    le(ci, offsets.size(), 4);
    ci.insert(ci.end(), offsets.begin(), offsets.end());
    le(ci, f.size() - mi_start, 8);
    le_str(ci, comp);
    le(ci, compressed.size(), 8);
    le(ci, chunk.size(), 8);
    record(chunk_indexes, 0x08, ci);
    ++chunk_count;
    chunk.clear();
    index.clear();
    c_min = UINT64_MAX;
    c_max = 0;
  };
  uint32_t seq = 0;
  for (const auto& m : spec.messages) {
    const uint16_t id = chan[m.topic];
    std::vector<uint8_t> c;
    le(c, id, 2);
    le(c, seq++, 4);
    le(c, uint64_t(m.log_ns), 8);
    le(c, uint64_t(m.log_ns), 8);
    const auto cdr = encode_cdr(m);
    c.insert(c.end(), cdr.begin(), cdr.end());
    ++counts[id];
    t_min = std::min<uint64_t>(t_min, uint64_t(m.log_ns));
    t_max = std::max<uint64_t>(t_max, uint64_t(m.log_ns));
    if (o.chunked) {
      index[id].emplace_back(uint64_t(m.log_ns), chunk.size());
      record(chunk, 0x05, c);
      c_min = std::min<uint64_t>(c_min, uint64_t(m.log_ns));
      c_max = std::max<uint64_t>(c_max, uint64_t(m.log_ns));
      if (chunk.size() >= o.chunk_bytes) flush();
    } else {
      record(f, 0x05, c);
    }
  }
  flush();
  record(f, 0x0F, std::vector<uint8_t>(4, 0));  // DataEnd, no data CRC
  uint64_t summary_start = 0;
  if (o.summary) {
    summary_start = f.size();
    f.insert(f.end(), schemas.begin(), schemas.end());
    f.insert(f.end(), channels.begin(), channels.end());
    std::vector<uint8_t> s;
    le(s, spec.messages.size(), 8);
    le(s, topics.size(), 2);
    le(s, topics.size(), 4);
    le(s, 0, 4);
    le(s, 0, 4);
    le(s, chunk_count, 4);
    le(s, spec.messages.empty() ? 0 : t_min, 8);
    le(s, t_max, 8);
    std::vector<uint8_t> mc;
    for (const auto& [ch, n] : counts) {
      le(mc, ch, 2);
      le(mc, n, 8);
    }
    le(s, mc.size(), 4);
    s.insert(s.end(), mc.begin(), mc.end());
    record(f, 0x0B, s);
    f.insert(f.end(), chunk_indexes.begin(), chunk_indexes.end());
  }
  std::vector<uint8_t> footer;
  le(footer, summary_start, 8);
  le(footer, 0, 8);  // no summary offsets
  le(footer, 0, 4);  // no summary CRC
  record(f, 0x02, footer);
  f.insert(f.end(), magic, magic + 8);
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(f.data()), std::streamsize(f.size()));
  if (!out) throw std::runtime_error("write " + path.string());
}

bool write_ros1_bag(const fs::path& path, const BagSpec& spec, std::string* why) {
  const fs::path py = "/usr/bin/python3";
  if (!fs::exists(py)) {
    *why = "no /usr/bin/python3";
    return false;
  }
  // Manifest: one JSON object per message; pixel/compressed data in side files.
  const fs::path dir = path.string() + ".src";
  fs::create_directories(dir);
  json manifest = json::array();
  for (size_t i = 0; i < spec.messages.size(); ++i) {
    const auto& m = spec.messages[i];
    json j = {{"topic", m.topic}, {"kind", m.kind}, {"sec", m.sec}, {"nanosec", m.nanosec}, {"log_ns", m.log_ns},
              {"frame_id", m.frame_id}};
    if (!m.data.empty() || m.kind != "CameraInfo") {
      const fs::path data = dir / (std::to_string(i) + ".bin");
      std::ofstream(data, std::ios::binary).write(reinterpret_cast<const char*>(m.data.data()), std::streamsize(m.data.size()));
      j["data_file"] = data.string();
    }
    if (m.kind == "Image")
      j.update({{"height", m.height}, {"width", m.width}, {"step", m.step}, {"encoding", m.encoding},
                {"is_bigendian", m.is_bigendian}});
    if (m.kind == "CompressedImage") j["format"] = m.format;
    if (m.kind == "CameraInfo")
      j.update({{"height", m.height}, {"width", m.width}, {"distortion_model", m.distortion_model}, {"d", m.d},
                {"k", m.k}, {"r", m.r}, {"p", m.p}});
    manifest.push_back(j);
  }
  const fs::path mf = dir / "manifest.json";
  std::ofstream(mf) << manifest.dump();
  const auto script = source_dir() / "tests/support/write_ros1_bag.py";
  const pid_t pid = fork();
  if (pid == 0) {
    execl(py.c_str(), py.c_str(), script.c_str(), mf.c_str(), path.c_str(), nullptr);
    _exit(127);
  }
  int status = 0;
  waitpid(pid, &status, 0);
  fs::remove_all(dir);
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    *why = WIFEXITED(status) && WEXITSTATUS(status) == 77 ? "python3-rosbag / python3-sensor-msgs missing"
                                                         : "write_ros1_bag.py failed (exit " + std::to_string(WEXITSTATUS(status)) + ")";
    return false;
  }
  return true;
}

}  // namespace binocle::testing
