#include "binocle/bag.hpp"

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <map>

#include <fcntl.h>
#include <lz4frame.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>
#include <sqlite3.h>
#include <zlib.h>
#include <zstd.h>

#include "binocle/error.hpp"

namespace binocle {
namespace fs = std::filesystem;

void throw_bad_bag(const std::string& file, uint64_t offset, const std::string& expected) {
  throw_bad_input(file, "byte " + std::to_string(offset) + ": expected " + expected);
}

const char* to_string(BagFormat f) {
  switch (f) {
    case BagFormat::db3: return "db3";
    case BagFormat::mcap: return "mcap";
    case BagFormat::ros1: return "ros1";
  }
  return "?";
}

namespace {

const uint8_t kMcapMagic[8] = {0x89, 'M', 'C', 'A', 'P', '0', '\r', '\n'};
const char kSqliteMagic[16] = "SQLite format 3";  // 15 chars + NUL
const char kRos1Magic[] = "#ROSBAG V2.0\n";
// Recorders write chunks of a few MiB; a larger declared size is corruption, not a chunk to allocate.
constexpr uint64_t kMaxChunkBytes = uint64_t(1) << 30;

std::string read_prefix(const fs::path& p, size_t n) {
  std::ifstream in(p, std::ios::binary);
  std::string s(n, '\0');
  in.read(s.data(), std::streamsize(n));
  s.resize(size_t(in.gcount()));
  return s;
}

// A read-only memory map of a whole file (bags are often larger than memory).
class MappedFile {
 public:
  explicit MappedFile(const fs::path& p) {
    const int fd = ::open(p.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0) throw_bad_input(p.string(), std::string("cannot open: ") + std::strerror(errno));
    struct stat sb {};
    if (::fstat(fd, &sb) != 0) {
      ::close(fd);
      throw_bad_input(p.string(), "cannot stat");
    }
    size_ = size_t(sb.st_size);
    if (size_ > 0) {
      void* m = ::mmap(nullptr, size_, PROT_READ, MAP_PRIVATE, fd, 0);
      if (m == MAP_FAILED) {
        ::close(fd);
        throw_bad_input(p.string(), std::string("cannot map: ") + std::strerror(errno));
      }
      data_ = static_cast<const uint8_t*>(m);
    }
    ::close(fd);
  }
  ~MappedFile() {
    if (data_) ::munmap(const_cast<uint8_t*>(data_), size_);
  }
  MappedFile(const MappedFile&) = delete;
  MappedFile& operator=(const MappedFile&) = delete;
  const uint8_t* data() const { return data_; }
  size_t size() const { return size_; }

 private:
  const uint8_t* data_ = nullptr;
  size_t size_ = 0;
};

[[noreturn]] void fail_at(const std::string& file, uint64_t offset, const std::string& expected) {
  throw_bad_bag(file, offset, expected);
}

// --- sqlite3 (.db3) ----------------------------------------------------------------------------

// A truncated SQLite file can still open and answer its first queries; its header says how many
// pages it has, so compare that with the file before trusting it.
void check_sqlite_header(const fs::path& p) {
  const std::string h = read_prefix(p, 100);
  if (h.size() < 100 || std::memcmp(h.data(), kSqliteMagic, 16) != 0)
    fail_at(p.string(), 0, "the 100-byte SQLite header \"SQLite format 3\"");
  auto be = [&](size_t at, int n) {
    uint64_t v = 0;
    for (int i = 0; i < n; ++i) v = v << 8 | uint8_t(h[at + size_t(i)]);
    return v;
  };
  uint64_t page = be(16, 2);
  if (page == 1) page = 65536;
  const uint64_t pages = be(28, 4), size = fs::file_size(p);
  // The page count is valid when the change counter matches the version-valid-for number.
  if (be(24, 4) == be(92, 4) && pages > 0 && size < page * pages)
    fail_at(p.string(), size, std::to_string(page * pages) + " bytes (" + std::to_string(pages) + " pages of " +
                                  std::to_string(page) + "), the file ends (truncated)");
  if (page < 512 || (page & (page - 1)) != 0 || size % page != 0)
    fail_at(p.string(), size, "a whole number of " + std::to_string(page) + "-byte SQLite pages, the file ends (truncated)");
}

class Db3Reader : public BagReader {
 public:
  explicit Db3Reader(std::vector<fs::path> files) : files_(std::move(files)) {
    for (const auto& f : files_) check_sqlite_header(f);
  }
  BagFormat format() const override { return BagFormat::db3; }

  std::vector<BagTopic> topics() override {
    std::map<std::string, BagTopic> all;
    for (const auto& f : files_) {
      Db db(f);
      Stmt st(db, "SELECT t.name, t.type, t.serialization_format, COUNT(m.id) FROM topics t LEFT JOIN messages m ON "
                  "m.topic_id = t.id GROUP BY t.id");
      while (st.step()) {
        BagTopic& t = all[st.text(0)];
        t.name = st.text(0);
        t.type = st.text(1);
        t.serialization = st.text(2);
        t.count += uint64_t(sqlite3_column_int64(st.s, 3));
      }
    }
    std::vector<BagTopic> out;
    for (auto& [k, t] : all) out.push_back(t);
    return out;
  }

  void read(const std::set<std::string>& topics, const std::function<void(const BagMessage&)>& fn) override {
    for (const auto& f : files_) {
      Db db(f);
      Stmt st(db, "SELECT t.name, t.type, t.serialization_format, m.timestamp, m.data, m.id FROM messages m JOIN topics t "
                  "ON m.topic_id = t.id ORDER BY m.timestamp, m.id");
      while (st.step()) {
        BagMessage m;
        m.topic = st.text(0);
        if (!topics.empty() && !topics.count(m.topic)) continue;
        m.log_time_ns = sqlite3_column_int64(st.s, 3);
        const auto kind = ros::kind_of(st.text(1));
        if (kind != ros::Kind::unknown) {
          if (st.text(2) != "cdr")
            throw_bad_input(f.string(), "topic " + m.topic + ": serialization '" + st.text(2) + "', expected cdr");
          const auto* blob = static_cast<const uint8_t*>(sqlite3_column_blob(st.s, 4));
          const int n = sqlite3_column_bytes(st.s, 4);
          m.msg = ros::decode_cdr(kind, blob, size_t(n), f.string() + ": message " + std::to_string(sqlite3_column_int64(st.s, 5)));
        }
        fn(m);
      }
    }
  }

 private:
  struct Db {
    explicit Db(const fs::path& p) : name(p.string()) {
      if (sqlite3_open_v2(name.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) fail("cannot open");
    }
    ~Db() { sqlite3_close(db); }
    [[noreturn]] void fail(const std::string& what) const {
      const int code = db ? sqlite3_errcode(db) & 0xFF : SQLITE_NOMEM;
      if (code == SQLITE_CORRUPT || code == SQLITE_NOTADB) corrupt();
      throw_bad_input(name, "sqlite3: " + what + ": " + (db ? sqlite3_errmsg(db) : "out of memory") +
                                " (expected a rosbag2 database with topics and messages tables)");
    }
    // SQLite names no offset for a corrupt page; its integrity check names the page.
    [[noreturn]] void corrupt() const {
      std::string report = "database disk image is malformed";
      uint64_t page = 0;
      sqlite3_stmt* st = nullptr;
      if (sqlite3_prepare_v2(db, "PRAGMA integrity_check(1)", -1, &st, nullptr) == SQLITE_OK && sqlite3_step(st) == SQLITE_ROW) {
        if (const auto* t = sqlite3_column_text(st, 0)) report = reinterpret_cast<const char*>(t);
        size_t at = report.find("page ");
        if (at == std::string::npos) at = report.find("Page ");
        if (at != std::string::npos) page = std::strtoull(report.c_str() + at + 5, nullptr, 10);
      }
      sqlite3_finalize(st);
      const std::string h = read_prefix(name, 18);
      uint64_t size = h.size() == 18 ? (uint64_t(uint8_t(h[16])) << 8 | uint8_t(h[17])) : 0;
      if (size == 1) size = 65536;
      if (page > 0 && size > 0)
        fail_at(name, (page - 1) * size, "an intact SQLite page " + std::to_string(page) + " (" + one_line(report, 200) + ")");
      fail_at(name, 0, "an intact SQLite database (" + one_line(report, 200) + ")");
    }
    sqlite3* db = nullptr;
    std::string name;
  };
  struct Stmt {
    Stmt(Db& d, const char* sql) : db(d) {
      if (sqlite3_prepare_v2(db.db, sql, -1, &s, nullptr) != SQLITE_OK) db.fail("query");
    }
    ~Stmt() { sqlite3_finalize(s); }
    bool step() {
      const int rc = sqlite3_step(s);
      if (rc == SQLITE_ROW) return true;
      if (rc == SQLITE_DONE) return false;
      db.fail("read");
    }
    std::string text(int i) const {
      const auto* t = sqlite3_column_text(s, i);
      return t ? reinterpret_cast<const char*>(t) : "";
    }
    Db& db;
    sqlite3_stmt* s = nullptr;
  };
  std::vector<fs::path> files_;
};

// --- MCAP ----------------------------------------------------------------------------------------

// Little-endian field reader over one record's content; offsets in errors are file offsets.
class McapFields {
 public:
  McapFields(const uint8_t* p, size_t n, uint64_t file_offset, const std::string& name, const char* record)
      : p_(p), n_(n), base_(file_offset), name_(name), record_(record) {}
  template <typename T>
  T get(const char* what) {
    need(sizeof(T), what);
    T v = 0;
    for (size_t i = 0; i < sizeof(T); ++i) v = T(v | T(T(p_[pos_ + i]) << (8 * i)));
    pos_ += sizeof(T);
    return v;
  }
  std::string string(const char* what) {
    const uint32_t n = get<uint32_t>(what);
    need(n, what);
    std::string s(reinterpret_cast<const char*>(p_ + pos_), n);
    pos_ += n;
    return s;
  }
  // A uint32- or uint64-length-prefixed byte run, returned in place.
  std::pair<const uint8_t*, size_t> bytes32(const char* what) {
    const uint32_t n = get<uint32_t>(what);
    need(n, what);
    pos_ += n;
    return {p_ + pos_ - n, n};
  }
  std::pair<const uint8_t*, size_t> bytes64(const char* what) {
    const uint64_t n = get<uint64_t>(what);
    need(n, what);
    pos_ += size_t(n);
    return {p_ + pos_ - n, size_t(n)};
  }
  std::pair<const uint8_t*, size_t> rest() const { return {p_ + pos_, n_ - pos_}; }
  uint64_t offset() const { return base_ + pos_; }

 private:
  void need(uint64_t k, const char* what) const {
    if (n_ - pos_ < k)
      fail_at(name_, base_ + pos_,
              std::string(record_) + " field " + what + " (" + std::to_string(k) + " bytes), the record ends");
  }
  const uint8_t* p_;
  size_t n_, pos_ = 0;
  uint64_t base_;
  const std::string& name_;
  const char* record_;
};

enum : uint8_t {
  kHeader = 0x01, kFooter = 0x02, kSchema = 0x03, kChannel = 0x04, kMessage = 0x05, kChunk = 0x06,
  kMessageIndex = 0x07, kChunkIndex = 0x08, kAttachment = 0x09, kAttachmentIndex = 0x0A, kStatistics = 0x0B,
  kMetadata = 0x0C, kMetadataIndex = 0x0D, kSummaryOffset = 0x0E, kDataEnd = 0x0F
};

struct McapState {
  std::map<uint16_t, std::string> schema_names;
  struct Channel {
    std::string topic, encoding;
    uint16_t schema = 0;
  };
  std::map<uint16_t, Channel> channels;
  bool footer = false;
};

// The output grows with what the codec actually produces (up to the declared size), so a
// corrupt size costs no more than the data behind it (a 1 KiB chunk cannot make us zero 1 GiB).
std::vector<uint8_t> decompress_chunk(const std::string& compression, const uint8_t* p, size_t n, uint64_t size,
                                      const std::string& name, uint64_t at) {
  if (size > kMaxChunkBytes) fail_at(name, at, "a chunk of at most 1 GiB uncompressed, it declares " + std::to_string(size));
  std::vector<uint8_t> out;
  if (compression.empty()) {
    if (n != size) fail_at(name, at, "an uncompressed chunk of " + std::to_string(size) + " bytes, it holds " + std::to_string(n));
    out.assign(p, p + n);
    return out;
  }
  if (compression != "zstd" && compression != "lz4")
    fail_at(name, at, "chunk compression '', zstd or lz4, found '" + compression + "'");
  if (compression == "zstd") {
    const unsigned long long declared = ZSTD_getFrameContentSize(p, n);
    if (declared == ZSTD_CONTENTSIZE_ERROR) fail_at(name, at, "a zstd frame");
    if (declared != ZSTD_CONTENTSIZE_UNKNOWN && declared != size)
      fail_at(name, at, "a zstd frame of " + std::to_string(size) + " bytes, it declares " + std::to_string(declared));
  }
  auto grow = [&](size_t used) {  // room for more output, false when the declared size is reached
    if (used < out.size()) return true;
    if (out.size() >= size) return false;
    out.resize(size_t(std::min<uint64_t>(size, std::max<uint64_t>(uint64_t(out.size()) * 2, uint64_t(1) << 20))));
    return true;
  };
  size_t in_pos = 0, out_pos = 0;
  bool complete = false;
  if (compression == "zstd") {
    std::unique_ptr<ZSTD_DCtx, size_t (*)(ZSTD_DCtx*)> ctx(ZSTD_createDCtx(), ZSTD_freeDCtx);
    if (!ctx) throw std::bad_alloc();
    size_t r = 1;
    while (in_pos < n || r != 0) {
      if (!grow(out_pos)) break;
      ZSTD_inBuffer in{p, n, in_pos};
      ZSTD_outBuffer o{out.data(), out.size(), out_pos};
      r = ZSTD_decompressStream(ctx.get(), &o, &in);
      if (ZSTD_isError(r)) fail_at(name, at, std::string("zstd chunk data (") + ZSTD_getErrorName(r) + ")");
      const bool stalled = in.pos == in_pos && o.pos == out_pos;
      in_pos = in.pos;
      out_pos = o.pos;
      if (stalled && out_pos < out.size()) break;  // the input ends inside a frame
    }
    complete = r == 0 && in_pos == n;
  } else {
    std::unique_ptr<LZ4F_dctx, LZ4F_errorCode_t (*)(LZ4F_dctx*)> ctx(nullptr, LZ4F_freeDecompressionContext);
    LZ4F_dctx* raw = nullptr;
    if (LZ4F_isError(LZ4F_createDecompressionContext(&raw, LZ4F_VERSION))) throw std::bad_alloc();
    ctx.reset(raw);
    size_t r = 1;
    while (r != 0 && in_pos < n) {
      if (!grow(out_pos)) break;
      size_t in_n = n - in_pos, out_n = out.size() - out_pos;
      r = LZ4F_decompress(ctx.get(), out.data() + out_pos, &out_n, p + in_pos, &in_n, nullptr);
      if (LZ4F_isError(r)) fail_at(name, at, std::string("lz4 frame chunk data (") + LZ4F_getErrorName(r) + ")");
      in_pos += in_n;
      out_pos += out_n;
      if (in_n == 0 && out_n == 0) break;
    }
    complete = r == 0;
  }
  if (!complete || out_pos != size)
    fail_at(name, at, std::to_string(size) + " bytes from a complete " + compression + " chunk, got " + std::to_string(out_pos) +
                          (complete ? "" : " before its data ended or stopped decoding"));
  out.resize(out_pos);
  return out;
}

const char* record_name(uint8_t op) {
  static const char* names[] = {"an unknown", "a Header", "a Footer", "a Schema", "a Channel", "a Message", "a Chunk",
                                "a MessageIndex", "a ChunkIndex", "an Attachment", "an AttachmentIndex", "a Statistics",
                                "a Metadata", "a MetadataIndex", "a SummaryOffset", "a DataEnd"};
  return op < 16 ? names[op] : names[0];
}

// Walks the records of `p[0, n)`: the file (top = true) or one decompressed chunk.
void walk_records(const uint8_t* p, size_t n, uint64_t base, bool top, McapState& st, const std::string& name,
                  const std::function<void(const McapMessageView&)>& fn) {
  size_t pos = 0;
  while (pos < n) {
    const uint64_t at = base + pos;
    if (n - pos < 9) fail_at(name, at, "a record header (opcode and 8-byte length), the " + std::string(top ? "file" : "chunk") + " ends");
    const uint8_t op = p[pos];
    uint64_t len = 0;
    for (int i = 0; i < 8; ++i) len |= uint64_t(p[pos + 1 + size_t(i)]) << (8 * i);
    if (len > n - pos - 9)
      fail_at(name, at, std::string(record_name(op)) + " record of " + std::to_string(len) + " bytes, the " +
                            std::string(top ? "file" : "chunk") + " ends " + std::to_string(n - pos - 9) +
                            " bytes into it (truncated)");
    const uint8_t* c = p + pos + 9;
    const uint64_t c_at = at + 9;
    pos += 9 + size_t(len);
    switch (op) {
      case kSchema: {
        McapFields f(c, size_t(len), c_at, name, "Schema");
        const uint16_t id = f.get<uint16_t>("id");
        st.schema_names[id] = f.string("name");
        f.string("encoding");
        f.bytes32("data");
        break;
      }
      case kChannel: {
        McapFields f(c, size_t(len), c_at, name, "Channel");
        const uint16_t id = f.get<uint16_t>("id");
        McapState::Channel ch;
        ch.schema = f.get<uint16_t>("schema_id");
        ch.topic = f.string("topic");
        ch.encoding = f.string("message_encoding");
        f.bytes32("metadata");
        st.channels[id] = ch;
        break;
      }
      case kMessage: {
        McapFields f(c, size_t(len), c_at, name, "Message");
        const uint16_t ch = f.get<uint16_t>("channel_id");
        f.get<uint32_t>("sequence");
        const uint64_t log_time = f.get<uint64_t>("log_time");
        f.get<uint64_t>("publish_time");
        const auto it = st.channels.find(ch);
        if (it == st.channels.end()) fail_at(name, at, "a Channel record for channel " + std::to_string(ch) + " before its first Message");
        static const std::string none;
        const auto s = st.schema_names.find(it->second.schema);
        const auto [d, dn] = f.rest();
        fn(McapMessageView{&it->second.topic, s == st.schema_names.end() ? &none : &s->second, &it->second.encoding,
                           int64_t(log_time), d, dn, at});
        break;
      }
      case kChunk: {
        if (!top) fail_at(name, at, "no Chunk inside a chunk");
        McapFields f(c, size_t(len), c_at, name, "Chunk");
        f.get<uint64_t>("message_start_time");
        f.get<uint64_t>("message_end_time");
        const uint64_t usize = f.get<uint64_t>("uncompressed_size");
        const uint32_t crc = f.get<uint32_t>("uncompressed_crc");
        const std::string comp = f.string("compression");
        const uint64_t data_at = f.offset() + 8;
        const auto [d, dn] = f.bytes64("records");
        const auto records = decompress_chunk(comp, d, dn, usize, name, data_at);
        if (crc != 0) {
          uLong z = crc32(0L, Z_NULL, 0);
          for (size_t off = 0; off < records.size();) {  // zlib takes uInt lengths
            const size_t k = std::min<size_t>(records.size() - off, 1u << 30);
            z = crc32(z, records.data() + off, uInt(k));
            off += k;
          }
          if (uint32_t(z) != crc)
            fail_at(name, data_at, "chunk records with CRC-32 " + std::to_string(crc) + ", they have " + std::to_string(uint32_t(z)) + " (corrupt)");
        }
        // Offsets inside a compressed chunk do not exist in the file: name the chunk's data.
        walk_records(records.data(), records.size(), data_at, false, st, name, [&](const McapMessageView& m) {
          McapMessageView v = m;
          v.file_offset = at;
          fn(v);
        });
        break;
      }
      case kFooter:
        if (!top) fail_at(name, at, "no Footer inside a chunk");
        st.footer = true;
        if (n - pos != 8 || std::memcmp(p + pos, kMcapMagic, 8) != 0)
          fail_at(name, base + pos, "the closing 8-byte MCAP magic right after the Footer");
        return;
      case kHeader: case kMessageIndex: case kChunkIndex: case kAttachment: case kAttachmentIndex:
      case kStatistics: case kMetadata: case kMetadataIndex: case kSummaryOffset: case kDataEnd:
      default:  // unknown opcodes are skipped, as the specification asks
        break;
    }
  }
  if (top) fail_at(name, base + n, "a Footer record and the closing magic, the file ends (truncated)");
}

class McapReader : public BagReader {
 public:
  explicit McapReader(std::vector<fs::path> files) : files_(std::move(files)) {}
  BagFormat format() const override { return BagFormat::mcap; }

  std::vector<BagTopic> topics() override {
    std::map<std::string, BagTopic> all;
    for (const auto& f : files_) {
      // Counting walks every record: the summary is optional, so it is not relied on.
      const MappedFile bytes(f);
      read_mcap_bytes(bytes.data(), bytes.size(), f.string(), [&](const McapMessageView& m) {
        BagTopic& t = all[*m.topic];
        t.name = *m.topic;
        t.type = *m.schema_name;
        t.serialization = *m.message_encoding;
        ++t.count;
      });
    }
    std::vector<BagTopic> out;
    for (auto& [k, t] : all) out.push_back(t);
    return out;
  }

  void read(const std::set<std::string>& topics, const std::function<void(const BagMessage&)>& fn) override {
    for (const auto& f : files_) {
      const MappedFile bytes(f);
      const std::string name = f.string();
      read_mcap_bytes(bytes.data(), bytes.size(), name, [&](const McapMessageView& v) {
        if (!topics.empty() && !topics.count(*v.topic)) return;
        BagMessage m;
        m.topic = *v.topic;
        m.log_time_ns = v.log_time_ns;
        const auto kind = ros::kind_of(*v.schema_name);
        if (kind != ros::Kind::unknown) {
          if (*v.message_encoding != "cdr")
            fail_at(name, v.file_offset, "message encoding cdr on topic " + m.topic + ", found '" + *v.message_encoding + "'");
          const bool in_file = v.data >= bytes.data() && v.data < bytes.data() + bytes.size();
          if (in_file)
            m.msg = ros::decode_cdr(kind, v.data, v.size, name, uint64_t(v.data - bytes.data()));
          else  // inside a decompressed chunk: offsets count from the message's first byte
            m.msg = ros::decode_cdr(kind, v.data, v.size,
                                    name + ": chunk at byte " + std::to_string(v.file_offset) + ": message on " + m.topic);
        }
        fn(m);
      });
    }
  }

 private:
  std::vector<fs::path> files_;
};

}  // namespace

void read_mcap_bytes(const uint8_t* data, size_t size, const std::string& name,
                     const std::function<void(const McapMessageView&)>& fn) {
  if (size < 8 || std::memcmp(data, kMcapMagic, 8) != 0) fail_at(name, 0, "the 8-byte MCAP magic 89 4D 43 41 50 30 0D 0A");
  McapState st;
  walk_records(data + 8, size - 8, 8, true, st, name, fn);
}

std::unique_ptr<BagReader> open_db3(const std::vector<fs::path>& files) { return std::make_unique<Db3Reader>(files); }
std::unique_ptr<BagReader> open_mcap(const std::vector<fs::path>& files) { return std::make_unique<McapReader>(files); }

#ifndef BINOCLE_HAVE_ROS1
bool ros1_supported() { return false; }
std::unique_ptr<BagReader> open_ros1(const fs::path& file) {
  throw_bad_input(file.string(), "a ROS 1 bag, but this build has no ROS 1 support (install librosbag-dev, libsensor-msgs-dev and rebuild)");
}
#endif

std::unique_ptr<BagReader> open_bag(const fs::path& path) {
  const std::string name = path.string();
  if (fs::is_directory(path)) {
    if (!fs::exists(path / "metadata.yaml")) throw_bad_input(name, "a directory without metadata.yaml is not a ROS 2 bag");
    std::vector<fs::path> db3, mcap;
    for (const auto& e : fs::directory_iterator(path)) {
      if (!e.is_regular_file()) continue;
      if (e.path().extension() == ".db3") db3.push_back(e.path());
      if (e.path().extension() == ".mcap") mcap.push_back(e.path());
    }
    std::sort(db3.begin(), db3.end());
    std::sort(mcap.begin(), mcap.end());
    if (!db3.empty() && !mcap.empty()) throw_bad_input(name, "holds both .db3 and .mcap files; expected one storage");
    if (!db3.empty()) return open_db3(db3);
    if (!mcap.empty()) return open_mcap(mcap);
    for (const auto& e : fs::directory_iterator(path))
      if (e.path().extension() == ".zstd")
        throw_bad_input(e.path().string(), "a file-compressed rosbag2 split (compression_mode FILE): decompress it "
                                           "first (zstd -d), then import the directory");
    throw_bad_input(name, "ROS 2 bag directory without .db3 or .mcap files");
  }
  if (!fs::exists(path)) throw_bad_input(name, "no such file or directory");
  if (!fs::is_regular_file(path)) throw_bad_input(name, "not a regular file");
  const std::string head = read_prefix(path, 16);
  if (head.size() >= 8 && std::memcmp(head.data(), kMcapMagic, 8) == 0) return open_mcap({path});
  if (head.size() >= 16 && std::memcmp(head.data(), kSqliteMagic, 16) == 0) return open_db3({path});
  if (head.rfind(kRos1Magic, 0) == 0) return open_ros1(path);
  if (head.rfind("#ROSBAG", 0) == 0) fail_at(name, 0, "\"#ROSBAG V2.0\" (only version 2.0 bags are read)");
  fail_at(name, 0, "the magic of an MCAP file, an SQLite (.db3) file or a ROS 1 bag (\"#ROSBAG V2.0\")");
}

}  // namespace binocle
