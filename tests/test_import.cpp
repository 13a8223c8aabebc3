// binocle-import: bags written independently of the reader (tests/support/bag_writer: the MCAP and
// CDR specifications, rosbag2's sqlite3 schema; ROS 1 through Debian's python3-rosbag) from a
// simulator dataset import back to the same images, stamps, rig and pipeline output.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <fstream>
#include <map>
#include <random>
#include <regex>
#include <sstream>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "bag_writer.hpp"
#include "schema.hpp"
#include "binocle/bag.hpp"
#include "binocle/bag_import.hpp"
#include "binocle/dataset.hpp"
#include "binocle/error.hpp"
#include "binocle/rig.hpp"
#include "binocle/synth.hpp"
#include "testing.hpp"

namespace binocle {
namespace {

using testing::BagSpec;
using testing::McapCompression;
using testing::McapOptions;
using testing::run_tool;
using testing::SpecMessage;
using testing::TempDir;

constexpr int kFrames = 4;
constexpr int32_t kSec0 = 1700000000;
constexpr int64_t kPeriodNs = 33333333;  // 30 fps

std::vector<uint8_t> file_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void put_file(const fs::path& p, const std::vector<uint8_t>& b) {
  std::ofstream(p, std::ios::binary).write(reinterpret_cast<const char*>(b.data()), std::streamsize(b.size()));
}

// The boxes scene at 160x120, rendered once for every test of this file.
const fs::path& sim_dataset() {
  static TempDir dir;
  static const fs::path ds = [] {
    std::ifstream in(testing::source_dir() / "data/scenes/boxes.yaml");
    std::string yaml((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    auto replace = [&](const std::string& a, const std::string& b) {
      const auto pos = yaml.find(a);
      if (pos == std::string::npos) throw std::runtime_error("boxes.yaml lacks " + a);
      yaml.replace(pos, a.size(), b);
    };
    replace("image_width: 640", "image_width: 160");
    replace("image_height: 480", "image_height: 120");
    replace("fx: 700.0, fy: 700.0, cx: 319.5, cy: 239.5", "fx: 175.0, fy: 175.0, cx: 79.5, cy: 59.5");
    replace("frames: 1", "frames: " + std::to_string(kFrames));
    const fs::path scene = dir / "boxes_small.yaml";
    std::ofstream(scene) << yaml;
    synth::SimOptions o;
    o.supersample = 1;
    o.seed = 5;
    const auto sim = synth::Simulator::from_file(scene, o);
    sim.write_dataset(dir / "ds", kFrames);
    return dir / "ds";
  }();
  return ds;
}

// How a recording carries the images.
enum class Carry { raw_bgr_rgb, raw_mono, raw_mono16_be, compressed_png, compressed_jpeg, jpeg_left_png_right };

// The JPEG a camera driver would send for an image (quality 90).
std::vector<uint8_t> jpeg_of(const cv::Mat& img) {
  std::vector<uint8_t> buf;
  cv::imencode(".jpg", img, buf, {cv::IMWRITE_JPEG_QUALITY, 90});
  return buf;
}

struct SpecOptions {
  Carry carry = Carry::raw_bgr_rgb;
  bool camera_info = true;
  int64_t jitter_ns = 0;       // right stamp = left stamp + uniform(-j, j) (and the left one jitters too)
  bool extra_frames = false;   // unpaired right frames between pairs, one unpaired left frame at the end
  int step_pad = 0;            // bytes of padding after each raw image row
  uint64_t seed = 1;
};

SpecMessage image_message(const std::string& topic, const cv::Mat& img, Carry carry, bool right, int step_pad,
                          const fs::path& file) {
  SpecMessage m;
  m.topic = topic;
  if (carry == Carry::jpeg_left_png_right) carry = right ? Carry::compressed_png : Carry::compressed_jpeg;
  if (carry == Carry::compressed_png) {
    m.kind = "CompressedImage";
    m.format = "png";
    m.data = file_bytes(file);
    return m;
  }
  if (carry == Carry::compressed_jpeg) {
    m.kind = "CompressedImage";
    m.format = "bgr8; jpeg compressed bgr8";  // image_transport's format string
    m.data = jpeg_of(img);
    return m;
  }
  m.kind = "Image";
  cv::Mat pix = img;
  if (carry == Carry::raw_mono || carry == Carry::raw_mono16_be) {
    if (pix.channels() == 3) cv::cvtColor(pix, pix, cv::COLOR_BGR2GRAY);
    m.encoding = "mono8";
    if (carry == Carry::raw_mono16_be) {
      // 16 bits: grey * 257 + x, stored big endian.
      cv::Mat wide(pix.size(), CV_16UC1);
      for (int y = 0; y < pix.rows; ++y)
        for (int x = 0; x < pix.cols; ++x) {
          const uint16_t v = uint16_t(pix.at<uint8_t>(y, x) * 257 + x);
          const uint8_t be[2] = {uint8_t(v >> 8), uint8_t(v & 0xFF)};
          std::memcpy(&wide.at<uint16_t>(y, x), be, 2);
        }
      pix = wide;
      m.encoding = "mono16";
      m.is_bigendian = 1;
    }
  } else {
    EXPECT_EQ(pix.channels(), 3);
    m.encoding = right ? "rgb8" : "bgr8";
    if (right) cv::cvtColor(pix, pix, cv::COLOR_BGR2RGB);
  }
  m.height = uint32_t(pix.rows);
  m.width = uint32_t(pix.cols);
  const size_t row = size_t(pix.cols) * pix.elemSize();
  m.step = uint32_t(row + size_t(step_pad));
  m.data.assign(size_t(m.step) * size_t(pix.rows), 0xAB);
  for (int y = 0; y < pix.rows; ++y) std::memcpy(m.data.data() + size_t(y) * m.step, pix.ptr(y), row);
  return m;
}

SpecMessage camera_info_message(const std::string& topic, const Rig& rig, bool right) {
  SpecMessage m;
  m.topic = topic;
  m.kind = "CameraInfo";
  const Camera& c = right ? *rig.right : rig.left;
  m.width = uint32_t(rig.image_size.width);
  m.height = uint32_t(rig.image_size.height);
  m.distortion_model = "plumb_bob";
  m.d.assign(c.D.begin<double>(), c.D.end<double>());
  for (int i = 0; i < 9; ++i) m.k.push_back(c.K(i / 3, i % 3));
  const cv::Mat& R = right ? rig.R2 : rig.R1;
  const cv::Mat& P = right ? rig.P2 : rig.P1;
  for (int i = 0; i < 9; ++i) m.r.push_back(R.at<double>(i / 3, i % 3));
  for (int i = 0; i < 12; ++i) m.p.push_back(P.at<double>(i / 4, i % 4) * (i % 4 == 3 ? 1e-3 : 1.0));
  return m;
}

struct Expected {
  std::vector<int64_t> left_ns, right_ns;  // stamps of the frames that must pair, by original frame
  size_t unpaired_left = 0, unpaired_right = 0;
};

void stamp(SpecMessage& m, int64_t ns) {
  m.sec = int32_t(ns / 1000000000);
  m.nanosec = uint32_t(ns % 1000000000);
}

// Messages in log order: per frame left, right (and their camera_info); log time = stamp + 2 ms.
BagSpec spec_from_dataset(const fs::path& ds_root, const SpecOptions& o, Expected* ex) {
  const Dataset ds = open_dataset(ds_root);
  const Rig rig = load_rig(ds_root / "rig.yaml");
  std::mt19937_64 rng(o.seed);
  std::uniform_int_distribution<int64_t> jit(-o.jitter_ns, o.jitter_ns);
  std::vector<SpecMessage> msgs;
  const int64_t t0 = int64_t(kSec0) * 1000000000 + 123456789;
  auto add = [&](SpecMessage m, int64_t ns) {
    stamp(m, ns);
    m.log_ns = ns + 2000000;
    msgs.push_back(std::move(m));
  };
  for (size_t i = 0; i < ds.frames.size(); ++i) {
    const auto& f = ds.frames[i];
    const int64_t base = t0 + int64_t(i) * kPeriodNs;
    const int64_t tl = base + (o.jitter_ns ? jit(rng) : 0);
    const int64_t tr = tl + (o.jitter_ns ? jit(rng) : 0);
    add(image_message("/stereo/left/image", read_image(f.left), o.carry, false, o.step_pad, f.left), tl);
    add(image_message("/stereo/right/image", read_image(f.right), o.carry, true, o.step_pad, f.right), tr);
    if (o.camera_info) {
      add(camera_info_message("/stereo/left/camera_info", rig, false), tl);
      add(camera_info_message("/stereo/right/camera_info", rig, true), tr);
    }
    ex->left_ns.push_back(tl);
    ex->right_ns.push_back(tr);
    if (o.extra_frames) {
      // Half a period after the pair: 16.7 ms from every left stamp, beyond the 10 ms default.
      add(image_message("/stereo/right/image", read_image(f.right), o.carry, true, o.step_pad, f.right),
          tl + kPeriodNs / 2);
      ++ex->unpaired_right;
    }
  }
  if (o.extra_frames) {
    const auto& f = ds.frames.front();
    add(image_message("/stereo/left/image", read_image(f.left), o.carry, false, o.step_pad, f.left),
        t0 + int64_t(ds.frames.size()) * kPeriodNs + kPeriodNs / 2);
    ++ex->unpaired_left;
  }
  std::stable_sort(msgs.begin(), msgs.end(), [](const auto& a, const auto& b) { return a.log_ns < b.log_ns; });
  BagSpec spec;
  spec.messages = std::move(msgs);
  return spec;
}

enum class Storage { db3, db3_dir, mcap_plain, mcap_unchunked_nosummary, mcap_zstd, mcap_lz4, ros1 };
const char* name_of(Storage s) {
  switch (s) {
    case Storage::db3: return "db3";
    case Storage::db3_dir: return "db3_dir";
    case Storage::mcap_plain: return "mcap_plain";
    case Storage::mcap_unchunked_nosummary: return "mcap_unchunked_nosummary";
    case Storage::mcap_zstd: return "mcap_zstd";
    case Storage::mcap_lz4: return "mcap_lz4";
    case Storage::ros1: return "ros1";
  }
  return "?";
}

// Writes the bag; returns the path to import, or "" with GTEST_SKIP-worthy `why` for ROS 1.
fs::path write_bag(const fs::path& dir, Storage s, const BagSpec& spec, std::string* why) {
  fs::create_directories(dir);
  McapOptions mo;
  mo.chunk_bytes = 40000;  // a few chunks per bag: pairs and camera_info cross chunk boundaries
  switch (s) {
    case Storage::db3: {
      const fs::path p = dir / "run.db3";
      testing::write_db3(p, spec);
      return p;
    }
    case Storage::db3_dir: {
      const fs::path bag = dir / "run_bag";
      fs::create_directories(bag);
      testing::write_db3(bag / "run_bag_0.db3", spec);
      std::ofstream(bag / "metadata.yaml") << "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: sqlite3\n"
                                              "  relative_file_paths:\n    - run_bag_0.db3\n";
      return bag;
    }
    case Storage::mcap_plain: mo.compression = McapCompression::none; break;
    case Storage::mcap_unchunked_nosummary:
      mo.chunked = false;
      mo.summary = false;
      break;
    case Storage::mcap_zstd: mo.compression = McapCompression::zstd; break;
    case Storage::mcap_lz4: mo.compression = McapCompression::lz4; break;
    case Storage::ros1: {
      const fs::path p = dir / "run.bag";
      if (!testing::write_ros1_bag(p, spec, why)) return {};
      return p;
    }
  }
  const fs::path p = dir / "run.mcap";
  testing::write_mcap(p, spec, mo);
  return p;
}

std::vector<std::string> import_args(const fs::path& bag, const fs::path& out, bool camera_info = true) {
  std::vector<std::string> a = {bag.string(), "--left", "/stereo/left/image", "--right", "/stereo/right/image", "-o",
                                out.string()};
  if (camera_info)
    a.insert(a.end(), {"--camera-info-left", "/stereo/left/camera_info", "--camera-info-right", "/stereo/right/camera_info"});
  return a;
}

// The simulator dataset recorded as `s` with `so`, imported into tmp/out (with camera_info topics).
testing::RunResult import_recording(const TempDir& tmp, Storage s, const SpecOptions& so) {
  Expected ex;
  std::string why;
  const fs::path bag = write_bag(tmp / "bag", s, spec_from_dataset(sim_dataset(), so, &ex), &why);
  EXPECT_FALSE(bag.empty()) << why;
  return run_tool("binocle-import", import_args(bag, tmp / "out"));
}

bool same_pixels(const cv::Mat& a, const cv::Mat& b) {
  if (a.size() != b.size() || a.type() != b.type()) return false;
  for (int y = 0; y < a.rows; ++y)
    if (std::memcmp(a.ptr(y), b.ptr(y), size_t(a.cols) * a.elemSize()) != 0) return false;
  return true;
}

bool same_file(const fs::path& a, const fs::path& b) { return file_bytes(a) == file_bytes(b); }

// PFMs compared bit for bit (+inf included).
bool same_pfm(const fs::path& a, const fs::path& b) { return same_pixels(read_pfm(a), read_pfm(b)); }

// binocle-rectify | binocle-disparity over a dataset: the rectified images and disparity maps.
struct PipelineOut {
  std::vector<fs::path> files;  // in frame order: rect left, rect right, disparity
};
PipelineOut run_pipeline(const fs::path& ds, const fs::path& work) {
  const auto r = run_tool("binocle-rectify", {"--rig", (ds / "rig.yaml").string(), ds.string(), "-o", (work / "rect").string()});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  const auto d = run_tool("binocle-disparity", {"-", "-o", (work / "disp").string(), "--max-disp", "32"}, r.out);
  EXPECT_EQ(d.exit_code, 0) << d.err;
  PipelineOut out;
  for (const auto& rec : testing::parse_records(d.out)) {
    out.files.push_back(rec.at("left").get<std::string>());
    out.files.push_back(rec.at("right").get<std::string>());
    out.files.push_back(rec.at("disparity").get<std::string>());
  }
  return out;
}

// The parent of an import output holds nothing but what the test put there (no temporary left).
size_t entries_in(const fs::path& dir) {
  size_t n = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(dir)) ++n;
  return n;
}

class ImportRoundTrip : public ::testing::TestWithParam<Storage> {};

// Each storage: images pixel-identical, stamps exact, rig equal to the simulator's, pipeline
// output identical to the original dataset's.
TEST_P(ImportRoundTrip, ImagesStampsRigAndPipelineMatchTheOriginal) {
  const fs::path& orig = sim_dataset();
  TempDir tmp;
  Expected ex;
  const BagSpec spec = spec_from_dataset(orig, {}, &ex);
  std::string why;
  const fs::path bag = write_bag(tmp / "bag", GetParam(), spec, &why);
  if (bag.empty()) GTEST_SKIP() << why;
  const fs::path out = tmp / "imported";
  const auto res = run_tool("binocle-import", import_args(bag, out));
  ASSERT_EQ(res.exit_code, 0) << res.err;
  const auto summary = testing::parse_records(res.out).at(0);
  EXPECT_EQ(summary["pairs"], kFrames);
  EXPECT_EQ(summary["unpaired_left"], 0);
  EXPECT_EQ(summary["unpaired_right"], 0);
  EXPECT_EQ(summary["rig"], true);
  EXPECT_EQ(summary["storage"], GetParam() == Storage::ros1 ? "ros1" : GetParam() <= Storage::db3_dir ? "db3" : "mcap");
  const auto problems = testing::schema_problems(testing::load_schema("import"), summary);
  EXPECT_TRUE(problems.empty()) << problems.front();

  const Dataset a = open_dataset(orig), b = open_dataset(out);
  ASSERT_EQ(b.frames.size(), a.frames.size());
  ASSERT_TRUE(b.stereo);
  for (size_t i = 0; i < a.frames.size(); ++i) {
    EXPECT_TRUE(same_pixels(read_image(a.frames[i].left), read_image(b.frames[i].left))) << i;
    EXPECT_TRUE(same_pixels(read_image(a.frames[i].right), read_image(b.frames[i].right))) << i;
    EXPECT_EQ(b.frames[i].record.at("stamp_left_ns").get<int64_t>(), ex.left_ns[i]);
    EXPECT_EQ(b.frames[i].record.at("stamp_right_ns").get<int64_t>(), ex.right_ns[i]);
    EXPECT_EQ(b.frames[i].record.at("log_time_left_ns").get<int64_t>(), ex.left_ns[i] + 2000000);
    EXPECT_DOUBLE_EQ(b.frames[i].record.at("t").get<double>(), double(ex.left_ns[i] - ex.left_ns[0]) / 1e9);
    const auto fp = testing::schema_problems(testing::load_schema("import").at("$defs").at("frame"), b.frames[i].record);
    EXPECT_TRUE(fp.empty()) << fp.front();
  }
  const Rig ra = load_rig(orig / "rig.yaml"), rb = load_rig(out / "rig.yaml");
  EXPECT_EQ(rb.image_size, ra.image_size);
  EXPECT_EQ(cv::norm(cv::Mat(ra.left.K), cv::Mat(rb.left.K), cv::NORM_INF), 0);
  EXPECT_EQ(cv::norm(cv::Mat(ra.right->K), cv::Mat(rb.right->K), cv::NORM_INF), 0);
  EXPECT_EQ(cv::norm(ra.left.D, rb.left.D, cv::NORM_INF), 0);
  EXPECT_EQ(cv::norm(ra.right->D, rb.right->D, cv::NORM_INF), 0);
  EXPECT_EQ(cv::norm(ra.R1, rb.R1, cv::NORM_INF), 0);
  EXPECT_EQ(cv::norm(ra.R2, rb.R2, cv::NORM_INF), 0);
  EXPECT_LT(cv::norm(ra.P1, rb.P1, cv::NORM_INF), 1e-9);
  EXPECT_LT(cv::norm(ra.P2, rb.P2, cv::NORM_INF), 1e-9);
  EXPECT_LT(cv::norm(ra.Q, rb.Q, cv::NORM_INF), 1e-9);
  EXPECT_LT(testing::rotation_angle_deg(ra.R, rb.R), 1e-9);
  EXPECT_LT(cv::norm(ra.T - rb.T), 1e-9);

  const auto pa = run_pipeline(orig, tmp / "pipe_orig"), pb = run_pipeline(out, tmp / "pipe_imported");
  ASSERT_EQ(pa.files.size(), size_t(3 * kFrames));
  ASSERT_EQ(pb.files.size(), pa.files.size());
  for (size_t i = 0; i < pa.files.size(); ++i) {
    if (pa.files[i].extension() == ".pfm")
      EXPECT_TRUE(same_pfm(pa.files[i], pb.files[i])) << pa.files[i];
    else
      EXPECT_TRUE(same_pixels(read_image(pa.files[i]), read_image(pb.files[i]))) << pa.files[i];
  }
}

INSTANTIATE_TEST_SUITE_P(Storages, ImportRoundTrip,
                         ::testing::Values(Storage::db3, Storage::db3_dir, Storage::mcap_plain,
                                           Storage::mcap_unchunked_nosummary, Storage::mcap_zstd, Storage::mcap_lz4,
                                           Storage::ros1),
                         [](const auto& info) { return std::string(name_of(info.param)); });

// CompressedImage PNGs are stored as they came: the dataset's files are the recorded bytes.
TEST(Import, CompressedPngBytesAreKept) {
  const fs::path& orig = sim_dataset();
  for (Storage s : {Storage::mcap_zstd, Storage::db3, Storage::ros1}) {
    TempDir tmp;
    Expected ex;
    SpecOptions so;
    so.carry = Carry::compressed_png;
    std::string why;
    const fs::path bag = write_bag(tmp / "bag", s, spec_from_dataset(orig, so, &ex), &why);
    if (bag.empty()) continue;  // ROS 1 writer missing
    const auto res = run_tool("binocle-import", import_args(bag, tmp / "out"));
    ASSERT_EQ(res.exit_code, 0) << name_of(s) << res.err;
    EXPECT_EQ(testing::parse_records(res.out).at(0)["image_storage"], "png");
    const Dataset a = open_dataset(orig), b = open_dataset(tmp / "out");
    ASSERT_EQ(b.frames.size(), a.frames.size());
    for (size_t i = 0; i < a.frames.size(); ++i) {
      EXPECT_TRUE(same_file(a.frames[i].left, b.frames[i].left)) << name_of(s) << " " << i;
      EXPECT_TRUE(same_file(a.frames[i].right, b.frames[i].right)) << name_of(s) << " " << i;
    }
  }
}

// JPEGs (image_transport's format string) are kept byte for byte; a pair with a JPEG left and a
// PNG right is stored as PNG on both sides (datasets pair by file name), the JPEG decoded.
TEST(Import, CompressedJpegBytesAreKeptAndMixedPairsBecomePng) {
  const fs::path& orig = sim_dataset();
  const Dataset a = open_dataset(orig);
  for (Carry carry : {Carry::compressed_jpeg, Carry::jpeg_left_png_right}) {
    TempDir tmp;
    SpecOptions so;
    so.carry = carry;
    const auto res = import_recording(tmp, Storage::mcap_zstd, so);
    ASSERT_EQ(res.exit_code, 0) << res.err;
    const Dataset b = open_dataset(tmp / "out");
    ASSERT_EQ(b.frames.size(), a.frames.size());
    for (size_t i = 0; i < a.frames.size(); ++i) {
      const auto jl = jpeg_of(read_image(a.frames[i].left));
      if (carry == Carry::compressed_jpeg) {
        EXPECT_EQ(testing::parse_records(res.out).at(0)["image_storage"], "jpeg");
        EXPECT_EQ(b.frames[i].left.extension(), ".jpg");
        EXPECT_EQ(file_bytes(b.frames[i].left), jl) << i;
        EXPECT_EQ(file_bytes(b.frames[i].right), jpeg_of(read_image(a.frames[i].right))) << i;
      } else {
        EXPECT_EQ(b.frames[i].left.extension(), ".png");
        EXPECT_TRUE(same_pixels(read_image(b.frames[i].left), cv::imdecode(jl, cv::IMREAD_UNCHANGED))) << i;
        EXPECT_TRUE(same_file(b.frames[i].right, a.frames[i].right)) << i;
      }
    }
  }
}

// mono16 (big endian here) becomes a 16-bit PNG with the same values.
TEST(Import, Mono16BecomesA16BitPng) {
  const fs::path& orig = sim_dataset();
  TempDir tmp;
  SpecOptions so;
  so.carry = Carry::raw_mono16_be;
  const auto res = import_recording(tmp, Storage::db3, so);
  ASSERT_EQ(res.exit_code, 0) << res.err;
  const Dataset a = open_dataset(orig), b = open_dataset(tmp / "out");
  for (size_t i = 0; i < a.frames.size(); ++i) {
    cv::Mat gray;
    cv::cvtColor(read_image(a.frames[i].left), gray, cv::COLOR_BGR2GRAY);
    const cv::Mat got = read_image(b.frames[i].left, cv::IMREAD_UNCHANGED);
    ASSERT_EQ(got.type(), CV_16UC1);
    int wrong = 0;
    for (int y = 0; y < gray.rows; ++y)
      for (int x = 0; x < gray.cols; ++x) wrong += got.at<uint16_t>(y, x) != uint16_t(gray.at<uint8_t>(y, x) * 257 + x);
    EXPECT_EQ(wrong, 0) << i;
  }
}

// Raw mono8 with padded rows (step > width): rows are read `step` apart.
TEST(Import, Mono8WithPaddedStep) {
  const fs::path& orig = sim_dataset();
  TempDir tmp;
  SpecOptions so;
  so.carry = Carry::raw_mono;
  so.step_pad = 13;
  const auto res = import_recording(tmp, Storage::mcap_lz4, so);
  ASSERT_EQ(res.exit_code, 0) << res.err;
  const Dataset a = open_dataset(orig), b = open_dataset(tmp / "out");
  for (size_t i = 0; i < a.frames.size(); ++i) {
    cv::Mat gray;
    cv::cvtColor(read_image(a.frames[i].left), gray, cv::COLOR_BGR2GRAY);
    EXPECT_TRUE(same_pixels(gray, read_image(b.frames[i].left, cv::IMREAD_UNCHANGED))) << i;
  }
}

// ±5 ms jitter on both stamps (so a pair is up to 10 ms apart), unpaired right frames between
// the pairs and an unpaired left frame at the end: every pair is the original pair, the extras
// are counted, reported on stderr, and left out.
TEST(Import, JitteredStampsPairAndExtrasAreCounted) {
  const fs::path& orig = sim_dataset();
  const Dataset a = open_dataset(orig);
  for (Storage s : {Storage::mcap_zstd, Storage::db3, Storage::ros1}) {
    for (uint64_t seed : {1u, 2u, 3u}) {
      TempDir tmp;
      Expected ex;
      SpecOptions so;
      so.jitter_ns = 5000000;
      so.extra_frames = true;
      so.seed = seed;
      std::string why;
      const fs::path bag = write_bag(tmp / "bag", s, spec_from_dataset(orig, so, &ex), &why);
      if (bag.empty()) continue;
      // Largest pair difference of this draw: the tolerance must cover it (default 10 ms does).
      const auto res = run_tool("binocle-import", import_args(bag, tmp / "out"));
      ASSERT_EQ(res.exit_code, 0) << res.err;
      const auto sum = testing::parse_records(res.out).at(0);
      EXPECT_EQ(sum["pairs"], kFrames) << name_of(s) << seed;
      EXPECT_EQ(sum["unpaired_left"], ex.unpaired_left);
      EXPECT_EQ(sum["unpaired_right"], ex.unpaired_right);
      EXPECT_EQ(sum["right_messages"], kFrames + ex.unpaired_right);
      EXPECT_NE(res.err.find(std::to_string(ex.unpaired_right) + " right image(s) without a partner"), std::string::npos)
          << res.err;
      const Dataset b = open_dataset(tmp / "out");
      ASSERT_EQ(b.frames.size(), a.frames.size());
      for (size_t i = 0; i < a.frames.size(); ++i) {
        EXPECT_EQ(b.frames[i].record.at("stamp_left_ns").get<int64_t>(), ex.left_ns[i]);
        EXPECT_EQ(b.frames[i].record.at("stamp_right_ns").get<int64_t>(), ex.right_ns[i]);
        EXPECT_TRUE(same_pixels(read_image(a.frames[i].right), read_image(b.frames[i].right))) << i;
      }
      // A tolerance below the pairs' differences leaves them unpaired, never paired wrongly.
      int64_t max_dt = 0;
      for (size_t i = 0; i < ex.left_ns.size(); ++i) max_dt = std::max<int64_t>(max_dt, std::llabs(ex.right_ns[i] - ex.left_ns[i]));
      if (max_dt > 1000000) {
        auto args = import_args(bag, tmp / "tight");
        args.insert(args.end(), {"--sync-tolerance-ms", "0.5"});
        const auto tight = run_tool("binocle-import", args);
        if (tight.exit_code == 0) {
          const auto t = testing::parse_records(tight.out).at(0);
          EXPECT_LT(t["pairs"].get<int>(), kFrames);
          const Dataset c = open_dataset(tmp / "tight");
          for (const auto& f : c.frames)
            EXPECT_LE(std::llabs(f.record.at("stamp_right_ns").get<int64_t>() - f.record.at("stamp_left_ns").get<int64_t>()),
                      500000);
        } else {
          EXPECT_EQ(tight.exit_code, 4) << tight.err;  // no pair at all
          EXPECT_FALSE(fs::exists(tmp / "tight"));
        }
      }
    }
  }
}

// No camera_info in the bag: a dataset without rig.yaml, and a warning.
TEST(Import, MissingCameraInfoGivesNoRigAndAWarning) {
  const fs::path& orig = sim_dataset();
  for (Storage s : {Storage::mcap_plain, Storage::db3, Storage::ros1}) {
    TempDir tmp;
    Expected ex;
    SpecOptions so;
    so.camera_info = false;
    std::string why;
    const fs::path bag = write_bag(tmp / "bag", s, spec_from_dataset(orig, so, &ex), &why);
    if (bag.empty()) continue;
    const auto res = run_tool("binocle-import", import_args(bag, tmp / "out"));
    ASSERT_EQ(res.exit_code, 0) << res.err;
    EXPECT_NE(res.err.find("warning"), std::string::npos) << res.err;
    EXPECT_NE(res.err.find("/stereo/left/camera_info"), std::string::npos) << res.err;
    EXPECT_EQ(testing::parse_records(res.out).at(0)["rig"], false);
    EXPECT_FALSE(fs::exists(tmp / "out" / "rig.yaml"));
    EXPECT_EQ(open_dataset(tmp / "out").frames.size(), size_t(kFrames));
  }
}

// A driver that leaves header stamps at 0: refused with the hint, and paired by receive time with
// --sync-on log (log times keep the original pairs 0..10 ms apart).
TEST(Import, ZeroHeaderStampsNeedSyncOnLog) {
  const fs::path& orig = sim_dataset();
  TempDir tmp;
  Expected ex;
  SpecOptions so;
  so.jitter_ns = 5000000;
  BagSpec spec = spec_from_dataset(orig, so, &ex);
  for (auto& m : spec.messages) m.sec = 0, m.nanosec = 0;
  std::string why;
  const fs::path bag = write_bag(tmp / "bag", Storage::db3, spec, &why);
  const auto res = run_tool("binocle-import", import_args(bag, tmp / "out"));
  EXPECT_EQ(res.exit_code, 3) << res.err;
  EXPECT_NE(res.err.find("header stamp is 0"), std::string::npos) << res.err;
  EXPECT_NE(res.err.find("--sync-on log"), std::string::npos) << res.err;
  EXPECT_FALSE(fs::exists(tmp / "out"));
  auto args = import_args(bag, tmp / "out");
  args.insert(args.end(), {"--sync-on", "log"});
  const auto log = run_tool("binocle-import", args);
  ASSERT_EQ(log.exit_code, 0) << log.err;
  EXPECT_EQ(testing::parse_records(log.out).at(0)["pairs"], kFrames);
  const Dataset a = open_dataset(orig), b = open_dataset(tmp / "out");
  ASSERT_EQ(b.frames.size(), a.frames.size());
  for (size_t i = 0; i < a.frames.size(); ++i) {
    EXPECT_EQ(b.frames[i].record.at("log_time_right_ns").get<int64_t>(), ex.right_ns[i] + 2000000);
    EXPECT_TRUE(same_pixels(read_image(a.frames[i].right), read_image(b.frames[i].right))) << i;
  }
}

// A camera_info that changes mid-recording: the rig comes from the first message, with a warning.
TEST(Import, ChangingCameraInfoUsesTheFirstAndWarns) {
  const fs::path& orig = sim_dataset();
  TempDir tmp;
  Expected ex;
  BagSpec spec = spec_from_dataset(orig, {}, &ex);
  for (auto it = spec.messages.rbegin(); it != spec.messages.rend(); ++it)
    if (it->topic == "/stereo/right/camera_info") {
      it->k[0] += 3.0;
      break;
    }
  std::string why;
  const fs::path bag = write_bag(tmp / "bag", Storage::mcap_zstd, spec, &why);
  const auto res = run_tool("binocle-import", import_args(bag, tmp / "out"));
  ASSERT_EQ(res.exit_code, 0) << res.err;
  EXPECT_NE(res.err.find("/stereo/right/camera_info changes during the recording"), std::string::npos) << res.err;
  const Rig a = load_rig(orig / "rig.yaml"), b = load_rig(tmp / "out" / "rig.yaml");
  EXPECT_EQ(b.right->K(0, 0), a.right->K(0, 0));
}

// --list: topics, types and counts as JSON, the same for every storage.
TEST(Import, ListPrintsTopicsTypesAndCounts) {
  const fs::path& orig = sim_dataset();
  for (Storage s : {Storage::db3, Storage::mcap_lz4, Storage::mcap_unchunked_nosummary, Storage::ros1}) {
    TempDir tmp;
    Expected ex;
    SpecOptions so;
    so.extra_frames = true;
    std::string why;
    const fs::path bag = write_bag(tmp / "bag", s, spec_from_dataset(orig, so, &ex), &why);
    if (bag.empty()) continue;
    const auto res = run_tool("binocle-import", {bag.string(), "--list"});
    ASSERT_EQ(res.exit_code, 0) << res.err;
    const auto j = testing::parse_records(res.out).at(0);
    EXPECT_EQ(j["format"], "binocle.import-list/1");
    EXPECT_EQ(j["storage"], s == Storage::ros1 ? "ros1" : s == Storage::db3 ? "db3" : "mcap");
    const std::string ns = s == Storage::ros1 ? "sensor_msgs/" : "sensor_msgs/msg/";
    ASSERT_EQ(j["topics"].size(), 4u) << j.dump();
    std::map<std::string, std::pair<std::string, uint64_t>> got;
    for (const auto& t : j["topics"]) got[t["name"]] = {t["type"], t["count"]};
    EXPECT_EQ(got["/stereo/left/image"], std::make_pair(ns + "Image", uint64_t(kFrames + 1)));
    EXPECT_EQ(got["/stereo/right/image"], std::make_pair(ns + "Image", uint64_t(2 * kFrames)));
    EXPECT_EQ(got["/stereo/left/camera_info"], std::make_pair(ns + "CameraInfo", uint64_t(kFrames)));
    EXPECT_EQ(got["/stereo/right/camera_info"], std::make_pair(ns + "CameraInfo", uint64_t(kFrames)));
  }
}

// Finds the first Chunk record of an MCAP file (own walk over opcode + length).
std::pair<size_t, size_t> first_chunk(const std::vector<uint8_t>& f) {
  size_t pos = 8;
  while (pos + 9 <= f.size()) {
    uint64_t len = 0;
    for (int i = 0; i < 8; ++i) len |= uint64_t(f[pos + 1 + size_t(i)]) << (8 * i);
    if (f[pos] == 0x06) return {pos, size_t(len)};
    pos += 9 + size_t(len);
  }
  return {0, 0};
}

void expect_bad_input(const fs::path& bag, const fs::path& out, const std::string& what) {
  const auto res = run_tool("binocle-import", import_args(bag, out));
  EXPECT_EQ(res.exit_code, 3) << what << ": " << res.err;
  // One line naming the file and a byte offset.
  EXPECT_EQ(std::count(res.err.begin(), res.err.end(), '\n'), 1) << what << ": " << res.err;
  EXPECT_NE(res.err.find(bag.filename().string()), std::string::npos) << what << ": " << res.err;
  EXPECT_TRUE(std::regex_search(res.err, std::regex("byte [0-9]+: expected"))) << what << ": " << res.err;
  EXPECT_FALSE(fs::exists(out)) << what;
  EXPECT_TRUE(res.out.empty()) << what;
}

// Truncated files (cut at several offsets) and flipped bytes inside a chunk: exit 3, one line with
// the byte offset, no output directory, no temporary left beside it.
TEST(Import, TruncatedOrCorruptBagsExit3WithNoOutput) {
  const fs::path& orig = sim_dataset();
  Expected ex;
  const BagSpec spec = spec_from_dataset(orig, {}, &ex);
  for (Storage s : {Storage::db3, Storage::mcap_plain, Storage::mcap_zstd, Storage::mcap_lz4,
                    Storage::mcap_unchunked_nosummary, Storage::ros1}) {
    TempDir tmp;
    std::string why;
    const fs::path bag = write_bag(tmp / "bag", s, spec, &why);
    if (bag.empty()) continue;
    const auto bytes = file_bytes(bag);
    const fs::path work = tmp / "cuts";
    fs::create_directories(work);
    for (double frac : {0.0005, 0.1, 0.37, 0.5, 0.81, 0.999}) {
      const size_t cut = std::max<size_t>(1, size_t(double(bytes.size()) * frac));
      const fs::path cut_bag = work / ("cut" + bag.extension().string());
      put_file(cut_bag, std::vector<uint8_t>(bytes.begin(), bytes.begin() + long(cut)));
      expect_bad_input(cut_bag, work / "out", std::string(name_of(s)) + " cut at " + std::to_string(cut));
      fs::remove(cut_bag);
      EXPECT_EQ(entries_in(work), 0u) << name_of(s);
    }
    if (s == Storage::db3) {
      // The b-tree root pages of the topics and messages tables (pages 3 and 4: the writer creates
      // schema, topics, messages in that order): SQLite reports them malformed.
      const size_t page = size_t(bytes[16]) << 8 | bytes[17];
      for (size_t p : {3u, 4u}) {
        auto bad = bytes;
        for (size_t i = 0; i < 16; ++i) bad[(p - 1) * page + i] ^= 0xFF;
        const fs::path bad_bag = work / "flipped.db3";
        put_file(bad_bag, bad);
        expect_bad_input(bad_bag, work / "out", "db3 page " + std::to_string(p) + " flipped");
        fs::remove(bad_bag);
      }
    }
    if (bag.extension() == ".mcap" && s != Storage::mcap_unchunked_nosummary) {
      const auto [at, len] = first_chunk(bytes);
      ASSERT_GT(len, 100u);
      for (double frac : {0.5, 0.9}) {
        auto bad = bytes;
        const size_t k = at + 9 + size_t(double(len) * frac);
        bad[k] ^= 0x5A;
        bad[k + 1] ^= 0xFF;
        const fs::path bad_bag = work / "flipped.mcap";
        put_file(bad_bag, bad);
        expect_bad_input(bad_bag, work / "out", std::string(name_of(s)) + " flipped at " + std::to_string(k));
        fs::remove(bad_bag);
      }
    }
  }
}

// The importer never leaves a half dataset: an existing non-empty -o is refused.
TEST(Import, RefusesANonEmptyOutput) {
  TempDir tmp;
  Expected ex;
  std::string why;
  const fs::path bag = write_bag(tmp / "bag", Storage::mcap_plain, spec_from_dataset(sim_dataset(), {}, &ex), &why);
  fs::create_directories(tmp / "out");
  std::ofstream(tmp / "out" / "keep.txt") << "x";
  const auto res = run_tool("binocle-import", import_args(bag, tmp / "out"));
  EXPECT_EQ(res.exit_code, 3) << res.err;
  EXPECT_TRUE(fs::exists(tmp / "out" / "keep.txt"));
  const auto usage = run_tool("binocle-import", {bag.string(), "--left", "/a", "-o", (tmp / "o2").string()});
  EXPECT_EQ(usage.exit_code, 2) << usage.err;
  const auto missing = run_tool("binocle-import", {bag.string(), "--left", "/nope", "--right", "/stereo/right/image", "-o",
                                                   (tmp / "o3").string()});
  EXPECT_EQ(missing.exit_code, 3) << missing.err;
  EXPECT_NE(missing.err.find("/nope"), std::string::npos);
  EXPECT_FALSE(fs::exists(tmp / "o3"));
  const auto wrong = run_tool("binocle-import", {bag.string(), "--left", "/stereo/left/camera_info", "--right",
                                                 "/stereo/right/image", "-o", (tmp / "o4").string()});
  EXPECT_EQ(wrong.exit_code, 3) << wrong.err;
  EXPECT_NE(wrong.err.find("has type sensor_msgs/msg/CameraInfo, expected sensor_msgs/Image"), std::string::npos) << wrong.err;
  EXPECT_FALSE(fs::exists(tmp / "o4"));
  // A trailing slash names the same directory; a failure leaves no parent it created.
  const auto slash = run_tool("binocle-import", import_args(bag, (tmp / "o6").string() + "/"));
  EXPECT_EQ(slash.exit_code, 0) << slash.err;
  EXPECT_EQ(open_dataset(tmp / "o6").frames.size(), size_t(kFrames));
  {  // refused after the images are read (zero header stamps): the work directory exists by then
    BagSpec zero = spec_from_dataset(sim_dataset(), {}, &ex);
    for (auto& m : zero.messages) m.sec = 0, m.nanosec = 0;
    const fs::path zbag = write_bag(tmp / "zbag", Storage::mcap_plain, zero, &why);
    const auto nested = run_tool("binocle-import", import_args(zbag, tmp / "new" / "deeper" / "o7"));
    EXPECT_EQ(nested.exit_code, 3) << nested.err;
    EXPECT_NE(nested.err.find("header stamp is 0"), std::string::npos) << nested.err;
  }
  EXPECT_FALSE(fs::exists(tmp / "new"));
  const auto one_info = run_tool("binocle-import", {bag.string(), "--left", "/stereo/left/image", "--right", "/stereo/right/image",
                                                    "--camera-info-left", "/stereo/left/camera_info", "-o", (tmp / "o5").string()});
  EXPECT_EQ(one_info.exit_code, 2) << one_info.err;
  EXPECT_NE(one_info.err.find("--camera-info-right"), std::string::npos) << one_info.err;
}

// Files that are no recording at all: exit 3, one line naming the file.
TEST(Import, NonBagsAreRefusedByContent) {
  TempDir tmp;
  std::ofstream(tmp / "empty.mcap") << "";
  std::ofstream(tmp / "text.db3") << "hello, not a database\n";
  std::ofstream(tmp / "old.bag") << "#ROSBAG V1.2\n" << std::string(100, 'x');
  fs::create_directories(tmp / "not_a_bag");
  std::ofstream(tmp / "magic_only.mcap", std::ios::binary) << std::string("\x89MCAP0\r\n", 8);
  for (const auto& [file, want] : std::vector<std::pair<std::string, std::string>>{
           {"empty.mcap", "byte 0: expected the magic"},
           {"text.db3", "byte 0: expected the magic"},
           {"old.bag", "byte 0: expected \"#ROSBAG V2.0\""},
           {"not_a_bag", "without metadata.yaml"},
           {"magic_only.mcap", "byte 8: expected a Footer record"},
           {"missing.mcap", "no such file"}}) {
    const auto res = run_tool("binocle-import", import_args(tmp / file, tmp / "out"));
    EXPECT_EQ(res.exit_code, 3) << file << ": " << res.err;
    EXPECT_NE(res.err.find(file + ": "), std::string::npos) << res.err;
    EXPECT_NE(res.err.find(want), std::string::npos) << res.err;
    EXPECT_EQ(std::count(res.err.begin(), res.err.end(), '\n'), 1) << res.err;
    EXPECT_FALSE(fs::exists(tmp / "out"));
  }
}

// --- library units ---------------------------------------------------------------------------

// Approximate sync against drawn truth: true pairs with |dt| <= 4 ms, distractors >= 12 ms away
// from every stamp of the other side: all true pairs found, every stamp used at most once.
TEST(PairStamps, FindsTheTruePairsAndUsesEachStampOnce) {
  std::mt19937_64 rng(7);
  for (int draw = 0; draw < 50; ++draw) {
    std::vector<int64_t> left, right;
    std::vector<std::pair<size_t, size_t>> truth;
    std::uniform_int_distribution<int64_t> jit(-4000000, 4000000);
    const int n = 5 + draw % 20;
    for (int i = 0; i < n; ++i) {
      const int64_t t = int64_t(i) * 50000000;
      left.push_back(t);
      right.push_back(t + jit(rng));
      truth.emplace_back(left.size() - 1, right.size() - 1);
      if (rng() % 3 == 0) right.push_back(t + 25000000);  // distractor, unpaired
      if (rng() % 4 == 0) left.push_back(t + 25000000 + 12000000 + int64_t(rng() % 1000000));
    }
    // Shuffle the right side: pairing must not depend on message order.
    std::vector<size_t> perm(right.size());
    for (size_t i = 0; i < perm.size(); ++i) perm[i] = i;
    std::shuffle(perm.begin(), perm.end(), rng);
    std::vector<int64_t> rs(right.size());
    std::vector<size_t> inv(right.size());
    for (size_t i = 0; i < perm.size(); ++i) {
      rs[i] = right[perm[i]];
      inv[perm[i]] = i;
    }
    const auto pairs = bag_import::pair_stamps(left, rs, 10000000);
    std::set<size_t> lu, ru;
    for (const auto& [l, r] : pairs) {
      EXPECT_TRUE(lu.insert(l).second);
      EXPECT_TRUE(ru.insert(r).second);
      EXPECT_LE(std::llabs(left[l] - rs[r]), 10000000);
    }
    for (const auto& [l, r] : truth) {
      const auto it = std::find(pairs.begin(), pairs.end(), std::make_pair(l, inv[r]));
      EXPECT_NE(it, pairs.end()) << "draw " << draw << " left " << l;
    }
    // Distractors: stamps at 25 ms past a pair are > 10 ms from the nearest true stamps on the other
    // side only if no extra left stamp sits near them; pairs beyond the truth are only those.
    EXPECT_GE(pairs.size(), truth.size());
  }
  EXPECT_TRUE(bag_import::pair_stamps({}, {1, 2}, 5).empty());
}

// mono16 in either byte order and bayer patterns decode to the known pixels.
TEST(ImageToMat, Mono16ByteOrderAndBayerPatterns) {
  ros::Image m;
  m.width = 3;
  m.height = 2;
  m.encoding = "mono16";
  m.step = 8;  // 6 bytes of pixels + 2 of padding
  const uint16_t v[6] = {1, 258, 65535, 4096, 0, 513};
  for (int big = 0; big < 2; ++big) {
    m.is_bigendian = uint8_t(big);
    m.data.assign(16, 0xEE);
    for (int i = 0; i < 6; ++i) {
      const size_t at = size_t(i / 3) * 8 + size_t(i % 3) * 2;
      m.data[at + (big ? 1 : 0)] = uint8_t(v[i] & 0xFF);
      m.data[at + (big ? 0 : 1)] = uint8_t(v[i] >> 8);
    }
    const cv::Mat out = bag_import::image_to_mat(m, "t");
    ASSERT_EQ(out.type(), CV_16UC1);
    for (int i = 0; i < 6; ++i) EXPECT_EQ(out.at<uint16_t>(i / 3, i % 3), v[i]) << big << " " << i;
  }
  // A flat colour mosaicked with each ROS pattern demosaics back to that colour (interior pixels).
  const cv::Vec3b bgr(40, 120, 220);
  for (const auto& [enc, layout] : std::vector<std::pair<std::string, std::string>>{
           {"bayer_rggb8", "RGGB"}, {"bayer_bggr8", "BGGR"}, {"bayer_gbrg8", "GBRG"}, {"bayer_grbg8", "GRBG"}}) {
    ros::Image b;
    b.width = b.height = b.step = 8;
    b.encoding = enc;
    b.data.resize(64);
    for (int y = 0; y < 8; ++y)
      for (int x = 0; x < 8; ++x) {
        const char c = layout[size_t((y % 2) * 2 + x % 2)];
        b.data[size_t(y * 8 + x)] = c == 'B' ? bgr[0] : c == 'G' ? bgr[1] : bgr[2];
      }
    const cv::Mat out = bag_import::image_to_mat(b, "t");
    ASSERT_EQ(out.type(), CV_8UC3);
    for (int y = 2; y < 6; ++y)
      for (int x = 2; x < 6; ++x) EXPECT_EQ(out.at<cv::Vec3b>(y, x), bgr) << enc << " " << x << "," << y;
  }
  ros::Image bad;
  bad.width = 4;
  bad.height = 4;
  bad.step = 4;
  bad.encoding = "yuv422";
  bad.data.resize(16);
  EXPECT_THROW(bag_import::image_to_mat(bad, "t"), Error);
  bad.encoding = "mono8";
  bad.data.resize(15);
  EXPECT_THROW(bag_import::image_to_mat(bad, "t"), Error);
}

// Every prefix of a CDR message is refused with bad_input naming a byte offset, never a crash;
// the full message decodes to what was encoded.
TEST(Cdr, DecodesWhatTheSpecWriterEncodesAndRefusesEveryPrefix) {
  const Rig rig = load_rig(sim_dataset() / "rig.yaml");
  SpecMessage ci = camera_info_message("/ci", rig, true);
  stamp(ci, int64_t(kSec0) * 1000000000 + 999999999);
  ci.frame_id = "right_optical";
  const auto bytes = testing::encode_cdr(ci);
  const auto msg = ros::decode_cdr(ros::Kind::camera_info, bytes.data(), bytes.size(), "ci");
  const auto& d = std::get<ros::CameraInfo>(msg);
  EXPECT_EQ(d.header.stamp.sec, kSec0);
  EXPECT_EQ(d.header.stamp.nanosec, 999999999u);
  EXPECT_EQ(d.header.frame_id, "right_optical");
  EXPECT_EQ(d.d, ci.d);
  EXPECT_TRUE(std::equal(d.p.begin(), d.p.end(), ci.p.begin()));
  EXPECT_TRUE(std::equal(d.k.begin(), d.k.end(), ci.k.begin()));
  // The same message big endian (encapsulation 00 00) decodes to the same values.
  const auto be = testing::encode_cdr(ci, true);
  ASSERT_NE(be, bytes);
  const auto msg_be = ros::decode_cdr(ros::Kind::camera_info, be.data(), be.size(), "ci");
  const auto& dbe = std::get<ros::CameraInfo>(msg_be);
  EXPECT_EQ(dbe.header.stamp, d.header.stamp);
  EXPECT_EQ(dbe.header.frame_id, d.header.frame_id);
  EXPECT_EQ(dbe.width, d.width);
  EXPECT_EQ(dbe.d, d.d);
  EXPECT_EQ(dbe.k, d.k);
  EXPECT_EQ(dbe.p, d.p);
  SpecMessage im;
  im.kind = "Image";
  im.height = 2;
  im.width = 3;
  im.step = 3;
  im.encoding = "mono8";
  im.data = {1, 2, 3, 4, 5, 6};
  stamp(im, 1234567890123456789);
  for (bool big : {false, true}) {
    const auto b = testing::encode_cdr(im, big);
    const auto msg_im = ros::decode_cdr(ros::Kind::image, b.data(), b.size(), "im");
    const auto& img = std::get<ros::Image>(msg_im);
    EXPECT_EQ(img.header.stamp.ns(), 1234567890123456789);
    EXPECT_EQ(img.width, 3u);
    EXPECT_EQ(img.step, 3u);
    EXPECT_EQ(img.encoding, "mono8");
    EXPECT_EQ(img.data, im.data);
  }
  for (size_t n = 0; n < bytes.size(); ++n) {
    try {
      ros::decode_cdr(ros::Kind::camera_info, bytes.data(), n, "ci", 1000);
      ADD_FAILURE() << "prefix " << n << " decoded";
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ExitCode::bad_input);
      EXPECT_TRUE(std::regex_search(e.what(), std::regex("ci: byte [0-9]+: expected"))) << e.what();
    }
  }
}

// camera_info of the simulator's rig -> the same rig (the conversion the importer uses).
TEST(RigFromCameraInfo, RecoversTheSimulatorRig) {
  const Rig a = load_rig(sim_dataset() / "rig.yaml");
  auto to_info = [&](bool right) {
    const SpecMessage m = camera_info_message("/x", a, right);
    const auto cdr = testing::encode_cdr(m);
    return std::get<ros::CameraInfo>(ros::decode_cdr(ros::Kind::camera_info, cdr.data(), cdr.size(), "x"));
  };
  const Rig b = bag_import::rig_from_camera_info(to_info(false), to_info(true), "x");
  EXPECT_LT(testing::rotation_angle_deg(a.R, b.R), 1e-9);
  EXPECT_LT(cv::norm(a.T - b.T), 1e-9);
  EXPECT_NEAR(b.baseline_mm(), a.baseline_mm(), 1e-9);
  EXPECT_LT(cv::norm(a.Q, b.Q, cv::NORM_INF), 1e-9);
  EXPECT_NEAR(b.depth_from_disparity(10.0), a.depth_from_disparity(10.0), 1e-6);
}


// --dump-config with non-default flags, fed back with --config, imports the same dataset as the
// flags did; a flag given beside --config wins; an unknown key is bad input naming file and key.
TEST(ImportCli, DumpedConfigReplaysToTheSameDataset) {
  TempDir tmp;
  Expected ex;
  SpecOptions so;
  so.jitter_ns = 2'000'000;
  std::string why;
  const fs::path bag = write_bag(tmp / "bag", Storage::mcap_plain, spec_from_dataset(sim_dataset(), so, &ex), &why);
  ASSERT_FALSE(bag.empty()) << why;
  auto args = import_args(bag, tmp / "a");
  args.insert(args.end(), {"--sync-tolerance-ms", "7.5"});
  auto dump_args = args;
  dump_args.push_back("--dump-config");
  const auto dump = run_tool("binocle-import", dump_args);
  ASSERT_EQ(dump.exit_code, 0) << dump.err;
  EXPECT_EQ(json::parse(dump.out)["sync_tolerance_ms"], 7.5);
  const fs::path cfg = tmp / "import.json";
  {
    json j = json::parse(dump.out);
    j["output"] = (tmp / "b").string();  // the same options into another directory
    std::ofstream(cfg) << j.dump(2);
  }
  const auto flags = run_tool("binocle-import", args);
  const auto replayed = run_tool("binocle-import", {bag.string(), "--config", cfg.string()});
  ASSERT_EQ(flags.exit_code, 0) << flags.err;
  ASSERT_EQ(replayed.exit_code, 0) << replayed.err;
  json a = json::parse(flags.out), b = json::parse(replayed.out);
  EXPECT_GT(a["pairs"].get<int>(), 0) << flags.out;
  a.erase("meta");
  b.erase("meta");
  a.erase("output");
  b.erase("output");
  EXPECT_EQ(a.dump(), b.dump());
  const auto fa = testing::files_without_run_names(tmp / "a"), fb = testing::files_without_run_names(tmp / "b");
  EXPECT_GT(fa.size(), 3u);
  EXPECT_TRUE(fa == fb) << fa.size() << " vs " << fb.size() << " files";

  // A flag beside --config wins over the file's value.
  const auto wins = run_tool("binocle-import", {bag.string(), "--config", cfg.string(), "--sync-tolerance-ms", "3", "--dump-config"});
  ASSERT_EQ(wins.exit_code, 0) << wins.err;
  EXPECT_EQ(json::parse(wins.out)["sync_tolerance_ms"], 3.0);
  EXPECT_EQ(json::parse(wins.out)["output"], (tmp / "b").string());
  std::ofstream(cfg) << R"({"sync_tolerance": 1})";
  const auto bad = run_tool("binocle-import", {bag.string(), "--config", cfg.string()});
  EXPECT_EQ(bad.exit_code, 3);
  EXPECT_NE(bad.err.find(cfg.string() + ": unknown key 'sync_tolerance'"), std::string::npos) << bad.err;
}

}  // namespace
}  // namespace binocle
