// Side-by-side stereo cameras (one device, both eyes in one frame) and the V4L2 controls that matter
// for measurement: the split, the capture, the controls' set/read-back against a fake device, and
// binocle-avoid live --stereo sbs:FILE end to end against the two-source run on the same frames.
#include <gtest/gtest.h>

#include <map>
#include <thread>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include "binocle/camera_controls.hpp"
#include "binocle/error.hpp"
#include "binocle/live.hpp"
#include "schema.hpp"
#include "testing.hpp"

using namespace binocle;
using binocle::testing::parse_records;
using binocle::testing::read_text;
using binocle::testing::run_tool;
using namespace std::chrono_literals;

namespace {

cv::Mat noise_image(cv::Size size, int type, uint64_t seed) {
  cv::Mat m(size, type);
  cv::RNG rng(seed);
  rng.fill(m, cv::RNG::UNIFORM, 0, 256);
  return m;
}

// A live side-by-side camera: frame k is noise of seed k.
class FakeSbsCamera : public CameraSource {
 public:
  explicit FakeSbsCamera(int frames) : frames_(frames) {}
  std::optional<StampedImage> read() override {
    if (seq_ >= frames_) {
      std::this_thread::sleep_for(20ms);
      return std::nullopt;
    }
    std::this_thread::sleep_for(10ms);
    StampedImage s{noise_image({16, 6}, CV_8UC3, uint64_t(seq_)), Clock::now(), seq_};
    ++seq_;
    return s;
  }
  std::string name() const override { return "fake-sbs"; }
  bool is_live() const override { return true; }

 private:
  int frames_;
  int64_t seq_ = 0;
};

// A V4L2 device's controls as a map; `refuse` rejects a property, `clamp` stores another value
// than asked (as a driver clamping to its range does).
class FakeDevice : public ControlDevice {
 public:
  std::map<int, double> values{{cv::CAP_PROP_FRAME_WIDTH, 640},  {cv::CAP_PROP_FRAME_HEIGHT, 480},
                               {cv::CAP_PROP_FPS, 30},           {cv::CAP_PROP_FOURCC, cv::VideoWriter::fourcc('Y', 'U', 'Y', 'V')},
                               {cv::CAP_PROP_AUTO_EXPOSURE, 3},  {cv::CAP_PROP_EXPOSURE, 156},
                               {cv::CAP_PROP_GAIN, 0},           {cv::CAP_PROP_AUTO_WB, 1},
                               {cv::CAP_PROP_WB_TEMPERATURE, 4000}};
  int refuse = -1;
  std::map<int, double> clamp;
  std::vector<int> order;
  bool set(int p, double v) override {
    if (p == refuse) return false;
    order.push_back(p);
    values[p] = clamp.count(p) ? clamp[p] : v;
    return true;
  }
  double get(int p) const override { return values.count(p) ? values.at(p) : -1; }
  std::string name() const override { return "/dev/video7"; }
};

CameraSettings measurement_settings() {
  CameraSettings s;
  s.size = {2560, 720};
  s.fps = 30;
  s.fourcc = "MJPG";
  s.exposure = 100;
  s.gain = 16;
  s.white_balance_k = 4600;
  return s;
}

std::vector<json> decisions(const std::string& out) {
  std::vector<json> d;
  for (const auto& r : parse_records(out))
    if (r.contains("frame_index")) d.push_back(r);
  return d;
}

void expect_same_decisions(const std::vector<json>& a, const std::vector<json>& b, const std::string& what) {
  ASSERT_EQ(a.size(), b.size()) << what;
  for (size_t i = 0; i < a.size(); ++i)
    for (const char* k : {"action", "turn_percent", "speed", "reason", "obstacles", "valid_fraction"})
      EXPECT_EQ(a[i][k], b[i][k]) << what << ": frame " << i << " field " << k;
}

// The simulator's avoid_right_obstacle pair, `frames` frames, into `ds`.
void render_scene(const fs::path& ds, int frames) {
  const auto synth = run_tool("binocle-synth", {(binocle::testing::source_dir() / "data/scenes/avoid_right_obstacle.yaml").string(),
                                                "-o", ds.string(), "--frames", std::to_string(frames), "--supersample", "1"});
  ASSERT_EQ(synth.exit_code, 0) << synth.err;
}

}  // namespace

TEST(SideBySide, SplitGivesBothHalvesWithTheFramesStamp) {
  const cv::Mat left = noise_image({8, 5}, CV_8UC3, 1), right = noise_image({8, 5}, CV_8UC3, 2);
  cv::Mat frame;
  cv::hconcat(left, right, frame);
  const StampedImage f{frame, Clock::now(), 42};
  const StereoPair p = split_side_by_side(f);
  EXPECT_EQ(cv::norm(p.left.image, left, cv::NORM_INF), 0);
  EXPECT_EQ(cv::norm(p.right.image, right, cv::NORM_INF), 0);
  EXPECT_TRUE(p.left.image.isContinuous() && p.right.image.isContinuous());
  EXPECT_EQ(p.left.stamp, f.stamp);
  EXPECT_EQ(p.right.stamp, f.stamp);
  EXPECT_EQ(p.left.seq, 42);
  EXPECT_EQ(p.skew_ms(), 0.0);
  // An odd width: the right eye is a column wider (the pipeline's size check refuses it).
  const StereoPair odd = split_side_by_side({noise_image({9, 5}, CV_8UC1, 3), Clock::now(), 0});
  EXPECT_EQ(odd.left.image.cols, 4);
  EXPECT_EQ(odd.right.image.cols, 5);
}

// A live side-by-side source is read in its own thread; every pair is one frame, skew 0.
TEST(SideBySide, LiveCaptureDeliversSynchronisedHalves) {
  StereoCapture capture(std::make_unique<FakeSbsCamera>(8), 20.0);
  int pairs = 0;
  int64_t last = -1;
  for (int tries = 0; tries < 200 && !capture.ended(); ++tries) {
    auto p = capture.next(50ms);
    if (!p) continue;
    ++pairs;
    EXPECT_GT(p->left.seq, last);
    last = p->left.seq;
    EXPECT_EQ(p->skew_ms(), 0.0);
    cv::Mat expect = noise_image({16, 6}, CV_8UC3, uint64_t(p->left.seq));
    EXPECT_EQ(cv::norm(p->left.image, expect.colRange(0, 8), cv::NORM_INF), 0);
    EXPECT_EQ(cv::norm(p->right.image, expect.colRange(8, 16), cv::NORM_INF), 0);
  }
  EXPECT_TRUE(capture.ended());
  EXPECT_GE(pairs, 4);
  EXPECT_EQ(capture.rejected(), 0);
}

TEST(CameraControls, AllSetThenReadBackAndRecorded) {
  FakeDevice dev;
  const json r = apply_camera_settings(dev, measurement_settings());
  // Format and size before the rate; automatic modes off before their manual values.
  const std::vector<int> order{cv::CAP_PROP_FOURCC, cv::CAP_PROP_FRAME_WIDTH, cv::CAP_PROP_FRAME_HEIGHT,
                               cv::CAP_PROP_FPS, cv::CAP_PROP_AUTO_EXPOSURE, cv::CAP_PROP_EXPOSURE,
                               cv::CAP_PROP_GAIN, cv::CAP_PROP_AUTO_WB, cv::CAP_PROP_WB_TEMPERATURE};
  EXPECT_EQ(dev.order, order);
  EXPECT_EQ(dev.values[cv::CAP_PROP_AUTO_EXPOSURE], 1);  // V4L2_EXPOSURE_MANUAL
  EXPECT_EQ(dev.values[cv::CAP_PROP_AUTO_WB], 0);
  const json& b = r["read_back"];
  EXPECT_EQ(b["width"], 2560);
  EXPECT_EQ(b["height"], 720);
  EXPECT_EQ(b["fps"], 30);
  EXPECT_EQ(b["fourcc"], "MJPG");
  EXPECT_EQ(b["exposure"], 100);
  EXPECT_EQ(b["gain"], 16);
  EXPECT_EQ(b["white_balance_k"], 4600);
  EXPECT_EQ(r["requested"]["exposure"], 100);
  EXPECT_FALSE(r["requested"].contains("brightness"));
  // Nothing asked: nothing set, everything read back.
  FakeDevice untouched;
  const json u = apply_camera_settings(untouched, {});
  EXPECT_TRUE(untouched.order.empty());
  EXPECT_TRUE(u["requested"].empty());
  EXPECT_EQ(u["read_back"]["exposure"], 156);
  EXPECT_EQ(u["read_back"]["fourcc"], "YUYV");
}

TEST(CameraControls, RefusedOrIgnoredControlIsOneDeviceErrorNamingDeviceAndControl) {
  struct Case {
    int refuse;
    std::map<int, double> clamp;
    std::string expect;
  };
  const std::vector<Case> cases{
      {cv::CAP_PROP_GAIN, {}, "/dev/video7: gain: the device refused 16"},
      {-1, {{cv::CAP_PROP_EXPOSURE, 50}}, "/dev/video7: exposure: the device ignored it (asked 100, reads back 50)"},
      {-1, {{cv::CAP_PROP_FRAME_WIDTH, 1280}}, "/dev/video7: width: the device ignored it (asked 2560, reads back 1280)"},
      {-1, {{cv::CAP_PROP_FPS, 15}}, "/dev/video7: fps: the device ignored it (asked 30, reads back 15)"},
      {-1, {{cv::CAP_PROP_FOURCC, cv::VideoWriter::fourcc('Y', 'U', 'Y', 'V')}},
       "/dev/video7: fourcc: the device ignored it (asked MJPG, reads back YUYV)"},
      {-1, {{cv::CAP_PROP_AUTO_EXPOSURE, 3}}, "/dev/video7: auto_exposure: the device ignored it (asked 1, reads back 3)"},
  };
  for (const auto& c : cases) {
    FakeDevice dev;
    dev.refuse = c.refuse;
    dev.clamp = c.clamp;
    try {
      apply_camera_settings(dev, measurement_settings());
      ADD_FAILURE() << c.expect;
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ExitCode::device);
      EXPECT_EQ(std::string(e.what()), c.expect);
    }
  }
  // A rate the driver rounds within 1 % is the rate asked (30 -> 29.97).
  FakeDevice ntsc;
  ntsc.clamp[cv::CAP_PROP_FPS] = 29.97;
  EXPECT_NO_THROW(apply_camera_settings(ntsc, measurement_settings()));
  CameraSettings bad;
  bad.fourcc = "MJPEG";
  EXPECT_THROW(apply_camera_settings(ntsc, bad), Error);
  EXPECT_EQ(parse_frame_size("2560x720", "--camera-size"), cv::Size(2560, 720));
  EXPECT_THROW(parse_frame_size("2560x", "--camera-size"), Error);
}

// The acceptance line of #24: a side-by-side file of the simulator's pair gives the same decisions
// as the two-source run on the same frames; recorded and replayed, it gives them again.
TEST(SideBySideCli, FileOfTheSimulatorsPairDecidesAsTheTwoSourceRunAndRecordsAndReplays) {
  binocle::testing::TempDir tmp;
  const fs::path ds = tmp / "ds";
  ASSERT_NO_FATAL_FAILURE(render_scene(ds, 3));
  const std::string rig = (ds / "rig.yaml").string();
  // FFV1 in Matroska through Debian's OpenCV/FFmpeg: lossless, read back bit-exactly (checked).
  const fs::path video = tmp / "sbs.mkv";
  std::vector<cv::Mat> frames;
  {
    cv::VideoWriter w(video.string(), cv::CAP_FFMPEG, cv::VideoWriter::fourcc('F', 'F', 'V', '1'), 10, {1280, 480});
    ASSERT_TRUE(w.isOpened());
    for (const char* n : {"000000.png", "000001.png", "000002.png"}) {
      cv::Mat f;
      cv::hconcat(cv::imread((ds / "left" / n).string()), cv::imread((ds / "right" / n).string()), f);
      frames.push_back(f);
      w.write(f);
    }
  }
  {
    cv::VideoCapture cap(video.string());
    cv::Mat f;
    for (const auto& expect : frames) {
      ASSERT_TRUE(cap.read(f));
      ASSERT_EQ(cv::norm(f, expect, cv::NORM_INF), 0) << "FFV1 round trip not exact";
    }
  }
  const std::vector<std::string> common{"--max-disp", "256", "--dry-run"};
  auto args = [&](std::vector<std::string> a) {
    a.insert(a.begin(), "live");
    a.insert(a.end(), common.begin(), common.end());
    return a;
  };
  const auto two = run_tool("binocle-avoid", args({"--left", (ds / "left").string(), "--right", (ds / "right").string(), "--rig", rig}));
  ASSERT_EQ(two.exit_code, 0) << two.err;
  const fs::path rec = tmp / "rec";
  const auto sbs = run_tool("binocle-avoid", args({"--stereo", "sbs:" + video.string(), "--rig", rig, "--record", rec.string()}));
  ASSERT_EQ(sbs.exit_code, 0) << sbs.err;
  const auto a = decisions(two.out), b = decisions(sbs.out);
  ASSERT_EQ(a.size(), 3u);
  expect_same_decisions(a, b, "sbs file vs two sources");
  for (const auto& d : b) EXPECT_EQ(d["skew_ms"], 0.0);
  const auto first = parse_records(sbs.out).front();
  EXPECT_EQ(first["camera"]["layout"], "side_by_side");

  // The recording holds the split eyes, bit-exact, and what the cameras were.
  for (const char* n : {"000000.png", "000002.png"}) {
    EXPECT_EQ(cv::norm(cv::imread((rec / "left" / n).string()), cv::imread((ds / "left" / n).string()), cv::NORM_INF), 0) << n;
    EXPECT_EQ(cv::norm(cv::imread((rec / "right" / n).string()), cv::imread((ds / "right" / n).string()), cv::NORM_INF), 0) << n;
  }
  const json camera = json::parse(read_text(rec / "camera.json"));
  EXPECT_EQ(camera["format"], "binocle.camera/1");
  const auto problems = binocle::testing::schema_problems(binocle::testing::load_schema("camera"), camera);
  EXPECT_TRUE(problems.empty()) << problems.front();
  EXPECT_EQ(camera["layout"], "side_by_side");
  EXPECT_EQ(camera["eye_size"], json::array({640, 480}));
  ASSERT_EQ(camera["sources"].size(), 1u);
  EXPECT_EQ(camera["sources"][0]["source"], video.string());
  EXPECT_EQ(camera["sources"][0]["frame_size"], json::array({1280, 480}));
  EXPECT_EQ(camera["sources"][0]["device"], false);
  const auto replay = run_tool("binocle-avoid", {"live", "--replay", rec.string(), "--max-disp", "256"});
  ASSERT_EQ(replay.exit_code, 0) << replay.err;
  expect_same_decisions(b, decisions(replay.out), "sbs run vs its replay");
}

TEST(SideBySideCli, FramesThatDoNotSplitIntoTheRigsEyesAreExit3AndControlsOnAFileExit2) {
  binocle::testing::TempDir tmp;
  const fs::path ds = tmp / "ds";
  ASSERT_NO_FATAL_FAILURE(render_scene(ds, 1));
  const std::string rig = (ds / "rig.yaml").string();
  const cv::Mat l = cv::imread((ds / "left/000000.png").string()), r = cv::imread((ds / "right/000000.png").string());
  struct Case {
    std::string name;
    cv::Mat frame;
    std::string expect;
  };
  cv::Mat sbs, odd;
  cv::hconcat(l, r, sbs);
  cv::hconcat(sbs, cv::Mat(480, 1, CV_8UC3, cv::Scalar::all(0)), odd);
  const std::vector<Case> cases{
      {"odd", odd, "side-by-side frame is 1281x480: an odd width does not split into two eyes"},
      {"one_eye", l, "side-by-side frame is 640x480 but the rig's two eyes make 1280x480"},
      {"short", sbs.rowRange(0, 240), "side-by-side frame is 1280x240 but the rig's two eyes make 1280x480"},
  };
  for (const auto& c : cases) {
    const fs::path dir = tmp / c.name;
    fs::create_directories(dir);
    ASSERT_TRUE(cv::imwrite((dir / "000000.png").string(), c.frame));
    const auto run = run_tool("binocle-avoid", {"live", "--stereo", "sbs:" + dir.string(), "--rig", rig, "--dry-run"});
    EXPECT_EQ(run.exit_code, 3) << c.name << ": " << run.err;
    EXPECT_NE(run.err.find(dir.string() + ": " + c.expect), std::string::npos) << run.err;
    EXPECT_EQ(std::count(run.err.begin(), run.err.end(), '\n'), 1) << run.err;
    EXPECT_TRUE(run.out.empty()) << run.out;
  }
  // The same as an image-sequence pattern (OpenCV's FFmpeg writer rounds odd widths down, so no
  // video file of an odd width can be written here).
  auto run = run_tool("binocle-avoid", {"live", "--stereo", "sbs:" + (tmp / "odd" / "%06d.png").string(), "--rig", rig,
                                        "--dry-run"});
  EXPECT_EQ(run.exit_code, 3) << run.err;
  EXPECT_NE(run.err.find("odd width"), std::string::npos) << run.err;
  // Two sources whose frames are not the rig's size: refused before any frame too.
  run = run_tool("binocle-avoid", {"live", "--left", (tmp / "one_eye").string(), "--right", (tmp / "odd").string(),
                                   "--rig", rig, "--dry-run"});
  EXPECT_EQ(run.exit_code, 3) << run.err;
  EXPECT_NE(run.err.find("frame is 1281x480 but the rig's image is 640x480"), std::string::npos) << run.err;
  // Controls are for devices; --stereo takes sbs: only, and excludes --left/--right.
  run = run_tool("binocle-avoid", {"live", "--stereo", "sbs:" + (ds / "left").string(), "--rig", rig, "--exposure", "100"});
  EXPECT_EQ(run.exit_code, 2) << run.err;
  EXPECT_NE(run.err.find("apply to V4L2 devices only"), std::string::npos) << run.err;
  run = run_tool("binocle-avoid", {"live", "--stereo", (ds / "left").string(), "--rig", rig});
  EXPECT_EQ(run.exit_code, 2) << run.err;
  run = run_tool("binocle-avoid", {"live", "--stereo", "sbs:x", "--left", "y", "--rig", rig});
  EXPECT_EQ(run.exit_code, 2) << run.err;
  // A missing device is a device error naming it.
  run = run_tool("binocle-avoid", {"live", "--stereo", "sbs:/dev/video97", "--rig", rig, "--camera-size", "1280x480"});
  EXPECT_EQ(run.exit_code, 5) << run.err;
  EXPECT_NE(run.err.find("/dev/video97"), std::string::npos) << run.err;
}
