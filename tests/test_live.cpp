#include <gtest/gtest.h>

#include <mutex>
#include <thread>

#include "binocle/run_context.hpp"
#include "binocle/error.hpp"
#include "binocle/live.hpp"

using namespace binocle;
using namespace std::chrono_literals;

namespace {

// A live camera at a given rate, that can stall (stop delivering) after some frames.
class FakeCamera : public CameraSource {
 public:
  FakeCamera(std::chrono::milliseconds period, int frames_before_stall, std::chrono::milliseconds offset = 0ms)
      : period_(period), stall_after_(frames_before_stall), offset_(offset) {}
  std::optional<StampedImage> read() override {
    if (seq_ == 0) std::this_thread::sleep_for(offset_);
    if (stall_after_ >= 0 && seq_ >= stall_after_) {
      // Stalled: blocks (like a dead USB camera) but wakes now and then so the test can end.
      std::this_thread::sleep_for(300ms);
      return std::nullopt;
    }
    std::this_thread::sleep_for(period_);
    StampedImage s;
    s.image = cv::Mat(4, 4, CV_8UC3, cv::Scalar::all(double(seq_ % 255)));
    s.stamp = Clock::now() - offset_ * 0;
    s.seq = seq_++;
    return s;
  }
  std::string name() const override { return "fake"; }
  bool is_live() const override { return true; }

 private:
  std::chrono::milliseconds period_;
  int stall_after_;
  std::chrono::milliseconds offset_;
  int64_t seq_ = 0;
};

class FiniteCamera : public CameraSource {
 public:
  explicit FiniteCamera(int n) : n_(n) {}
  std::optional<StampedImage> read() override {
    if (seq_ >= n_) return std::nullopt;
    StampedImage s;
    s.image = cv::Mat(4, 4, CV_8UC1, cv::Scalar(double(seq_)));
    s.stamp = Clock::now();
    s.seq = seq_++;
    return s;
  }
  std::string name() const override { return "finite"; }
  bool is_live() const override { return false; }

 private:
  int n_;
  int64_t seq_ = 0;
};

struct Event {
  std::string what;
  Clock::time_point t;
};

class RecordingActuators : public Actuators {
 public:
  void stop() override { add("stop"); }
  void drive(double, double) override {
    if (fail_drive) throw Error(ExitCode::device, "motor port vanished");
    add("drive");
  }
  void park_lasers() override { add("park"); }
  std::vector<Event> events() {
    std::lock_guard l(m_);
    return events_;
  }
  bool fail_drive = false;

 private:
  void add(const std::string& w) {
    std::lock_guard l(m_);
    events_.push_back({w, Clock::now()});
  }
  std::mutex m_;
  std::vector<Event> events_;
};

json forward(const StereoPair&, int64_t) { return json{{"action", "forward"}, {"speed", 0.5}, {"turn_percent", 0}}; }

}  // namespace

TEST(LiveLoop, CameraThatStopsDeliveringIsAnsweredWithStopWithin100ms) {
  StereoCapture capture(std::make_unique<FakeCamera>(20ms, 10), std::make_unique<FakeCamera>(20ms, 10), 20.0);
  RecordingActuators act;
  std::vector<json> records;
  Clock::time_point last_decision;
  LiveOptions opt;
  opt.max_seconds = 0.8;
  auto summary = run_live_loop(
      capture,
      [&](const StereoPair& p, int64_t f) {
        last_decision = Clock::now();
        return forward(p, f);
      },
      act, [&](const json& r) { records.push_back(r); }, opt);
  EXPECT_GE(summary.frames, 5);
  EXPECT_GE(summary.stale, 1);
  const auto events = act.events();
  auto it = std::find_if(events.begin(), events.end(),
                         [&](const Event& e) { return e.what == "stop" && e.t > last_decision; });
  ASSERT_NE(it, events.end());
  const double ms = std::chrono::duration<double, std::milli>(it->t - last_decision).count();
  EXPECT_LE(ms, 100.0);
  EXPECT_TRUE(std::any_of(records.begin(), records.end(), [](const json& r) { return r.value("event", "") == "stale"; }));
  EXPECT_EQ(events.back().what, "park");  // ends stopped with the lasers parked
}

TEST(LiveLoop, StageThatThrowsStopsAndTheLoopRecovers) {
  StereoCapture capture(std::make_unique<FiniteCamera>(6), std::make_unique<FiniteCamera>(6), 20.0);
  RecordingActuators act;
  std::vector<json> records;
  auto summary = run_live_loop(
      capture,
      [](const StereoPair& p, int64_t f) -> json {
        if (f == 2) throw std::runtime_error("disparity stage crashed");
        return forward(p, f);
      },
      act, [&](const json& r) { records.push_back(r); }, {});
  EXPECT_EQ(summary.frames, 6);
  EXPECT_EQ(summary.stage_errors, 1);
  std::vector<std::string> seq;
  for (const auto& e : act.events()) seq.push_back(e.what);
  // drive, drive, STOP+park (stage error), then driving again, and the final STOP.
  ASSERT_GE(seq.size(), 8u);
  EXPECT_EQ(seq[2], "stop");
  EXPECT_EQ(seq[3], "park");
  EXPECT_EQ(seq[4], "drive");
  EXPECT_EQ(seq[seq.size() - 2], "stop");
  EXPECT_EQ(records[2]["event"], "stage_error");
}

TEST(LiveLoop, FailingMotorPortIsAnsweredWithStop) {
  StereoCapture capture(std::make_unique<FiniteCamera>(3), std::make_unique<FiniteCamera>(3), 20.0);
  RecordingActuators act;
  act.fail_drive = true;
  std::vector<json> records;
  auto summary = run_live_loop(capture, forward, act, [&](const json& r) { records.push_back(r); }, {});
  EXPECT_EQ(summary.device_errors, 3);
  for (const auto& e : act.events()) EXPECT_NE(e.what, "drive");
}

TEST(LiveLoop, UnsynchronisedPairsAreRejected) {
  // The right camera runs 100 ms behind the left (period 200 ms): every pair is far more than
  // 20 ms apart, with margin for scheduling jitter on a loaded machine.
  StereoCapture capture(std::make_unique<FakeCamera>(200ms, 4), std::make_unique<FakeCamera>(200ms, 4, 100ms), 20.0);
  RecordingActuators act;
  LiveOptions opt;
  opt.max_seconds = 1.0;
  auto summary = run_live_loop(capture, forward, act, [](const json&) {}, opt);
  EXPECT_EQ(summary.frames, 0);
  EXPECT_GE(summary.rejected, 2);
  for (const auto& e : act.events()) EXPECT_NE(e.what, "drive");
}

// Newest pair wins: a loop slower than the cameras drops frames (counted), a fast one drops none.
TEST(StereoCaptureTest, FramesNeverProcessedAreCountedAsDropped) {
  for (const bool slow : {false, true}) {
    const auto period = slow ? 10ms : 25ms;
    StereoCapture capture(std::make_unique<FakeCamera>(period, 30), std::make_unique<FakeCamera>(period, 30), 20.0);
    RecordingActuators act;
    LiveOptions opt;
    opt.stale_timeout_ms = 5000;
    opt.max_frames = slow ? 6 : 25;
    auto stage = [&](const StereoPair& p, int64_t f) {
      if (slow) std::this_thread::sleep_for(45ms);
      return forward(p, f);
    };
    auto summary = run_live_loop(capture, stage, act, [](const json&) {}, opt);
    if (slow) {
      EXPECT_GE(capture.dropped(), 2 * 6) << "each eye skips about 3 frames per 45 ms stage";
    } else {
      // Scheduling jitter only (counting every overwritten slot would give about 2 x 25).
      EXPECT_LT(capture.dropped(), 10) << summary.to_json().dump();
    }
  }
}

TEST(CameraSources, UnknownOrMissingSourceIsADeviceError) {
  for (const std::string spec : {"", "/dev/video99", "no-such-file.avi", "bogus:thing"}) {
    try {
      open_camera_source(spec);
      FAIL() << spec;
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ExitCode::device) << spec;
    }
  }
}
