#include "binocle/live.hpp"

#include <filesystem>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>
#include <spdlog/spdlog.h>

#include "binocle/interrupt.hpp"
#include "binocle/run_context.hpp"
#include "binocle/dataset.hpp"
#include "binocle/error.hpp"
#include "binocle/image_size.hpp"

namespace binocle {
namespace {

double ms_between(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

class VideoCaptureSource : public CameraSource, public ControlDevice {
 public:
  VideoCaptureSource(std::string spec, bool live) : spec_(std::move(spec)), live_(live) {}
  bool open(int index, int api) {
    device_ = api == cv::CAP_V4L2;
    return index >= 0 ? cap_.open(index, api) : cap_.open(spec_, api);
  }
  std::optional<StampedImage> read() override {
    StampedImage s;
    if (!cap_.read(s.image) || s.image.empty()) return std::nullopt;
    s.stamp = Clock::now();
    s.seq = seq_++;
    return s;
  }
  std::string name() const override { return spec_; }
  bool is_live() const override { return live_; }
  cv::Size frame_size() const override {
    return {int(cap_.get(cv::CAP_PROP_FRAME_WIDTH)), int(cap_.get(cv::CAP_PROP_FRAME_HEIGHT))};
  }
  ControlDevice* controls() override { return device_ ? this : nullptr; }
  bool set(int property, double value) override { return cap_.set(property, value); }
  double get(int property) const override { return cap_.get(property); }

 private:
  std::string spec_;
  bool live_;
  bool device_ = false;
  cv::VideoCapture cap_;
  int64_t seq_ = 0;
};

class ImageFolderSource : public CameraSource {
 public:
  explicit ImageFolderSource(std::string dir) : dir_(std::move(dir)), files_(list_images(dir_)) {}
  std::optional<StampedImage> read() override {
    if (next_ >= files_.size()) return std::nullopt;
    StampedImage s;
    s.image = read_image(files_[next_], cv::IMREAD_COLOR);
    s.stamp = Clock::now();
    s.seq = int64_t(next_++);
    return s;
  }
  std::string name() const override { return dir_; }
  bool is_live() const override { return false; }
  cv::Size frame_size() const override {
    return files_.empty() ? cv::Size() : read_image(files_.front(), cv::IMREAD_UNCHANGED).size();
  }

 private:
  std::string dir_;
  std::vector<fs::path> files_;
  size_t next_ = 0;
};

}  // namespace

std::unique_ptr<CameraSource> open_camera_source(const std::string& spec) {
  if (spec.empty()) throw_device("<camera>", "empty source string");
  if (spec.rfind("gst:", 0) == 0) {
    auto s = std::make_unique<VideoCaptureSource>(spec.substr(4), true);
    if (!s->open(-1, cv::CAP_GSTREAMER)) throw_device(spec, "cannot open GStreamer pipeline");
    return s;
  }
  const bool all_digits = std::all_of(spec.begin(), spec.end(), [](unsigned char c) { return std::isdigit(c); });
  if (all_digits || spec.rfind("/dev/video", 0) == 0) {
    const int index = all_digits ? std::stoi(spec) : std::atoi(spec.c_str() + 10);
    if (!all_digits && !fs::exists(spec)) throw_device(spec, "no such camera device");
    auto s = std::make_unique<VideoCaptureSource>(spec, true);
    if (!s->open(index, cv::CAP_V4L2)) throw_device(spec, "cannot open camera (V4L2)");
    return s;
  }
  if (fs::is_directory(spec)) {
    try {
      return std::make_unique<ImageFolderSource>(spec);
    } catch (const Error& e) {
      throw_device(spec, e.what());
    }
  }
  if (spec.find('%') != std::string::npos) {
    auto s = std::make_unique<VideoCaptureSource>(spec, false);
    if (!s->open(-1, cv::CAP_IMAGES)) throw_device(spec, "image sequence pattern matches no readable image");
    return s;
  }
  if (fs::is_regular_file(spec)) {
    auto s = std::make_unique<VideoCaptureSource>(spec, false);
    if (!s->open(-1, cv::CAP_ANY)) throw_device(spec, "cannot open video file");
    return s;
  }
  throw_device(spec, "unknown camera source (expected /dev/videoN, N, gst:PIPELINE, a video file, "
                     "an image pattern with %d, a directory, or sim:SCENE.yaml)");
}

StereoPair split_side_by_side(const StampedImage& frame) {
  const int half = frame.image.cols / 2;
  StereoPair p;
  p.left = StampedImage{frame.image.colRange(0, half).clone(), frame.stamp, frame.seq};
  p.right = StampedImage{frame.image.colRange(half, frame.image.cols).clone(), frame.stamp, frame.seq};
  return p;
}

namespace {
json size_json(cv::Size s) { return json::array({s.width, s.height}); }
}  // namespace

StereoCameras open_stereo_cameras(const std::string& stereo, const std::string& left, const std::string& right,
                                  const CameraSettings& settings, const std::function<cv::Size()>& eye_size,
                                  double max_skew_ms) {
  std::string why;
  if (!settings.validate(&why)) throw Error(ExitCode::usage, why);
  const bool sbs = !stereo.empty();
  if (sbs && stereo.rfind("sbs:", 0) != 0)
    throw Error(ExitCode::usage, "--stereo '" + stereo + "': expected sbs:SOURCE (both eyes side by side in one frame)");
  std::vector<std::unique_ptr<CameraSource>> sources;
  if (sbs) {
    sources.push_back(open_camera_source(stereo.substr(4)));
  } else {
    sources.push_back(open_camera_source(left));
    sources.push_back(open_camera_source(right));
  }
  const cv::Size eye = eye_size();
  StereoCameras out;
  out.camera = json{{"layout", sbs ? "side_by_side" : "two_sources"}, {"eye_size", size_json(eye)}};
  json& cams = out.camera["sources"] = json::array();
  for (auto& src : sources) {
    json c{{"source", src->name()}, {"device", src->controls() != nullptr}};
    if (ControlDevice* dev = src->controls()) {
      c["controls"] = apply_camera_settings(*dev, settings);
    } else if (settings.any()) {
      throw Error(ExitCode::usage, src->name() + ": camera controls (--camera-size, --camera-fps, --camera-fourcc, "
                                                 "--exposure, --gain, --white-balance) apply to V4L2 devices only");
    }
    const cv::Size f = src->frame_size();
    c["frame_size"] = size_json(f);
    cams.push_back(c);
    if (f.area() <= 0) continue;  // unknown before the first frame: the pipeline checks every pair
    auto refuse = [&](const std::string& problem) {
      if (src->is_live()) throw_device(src->name(), problem);
      throw_bad_input(src->name(), problem);
    };
    const cv::Size want = sbs ? cv::Size(2 * eye.width, eye.height) : eye;
    if (sbs && f.width % 2)
      refuse("side-by-side frame is " + size_text(f) + ": an odd width does not split into two eyes");
    if (f != want)
      refuse((sbs ? "side-by-side frame is " : "frame is ") + size_text(f) + " but the rig's " +
             (sbs ? "two eyes make " : "image is ") + size_text(want) +
             (src->controls() ? " (set --camera-size " + size_text(want) + ")" : ""));
  }
  if (sbs) {
    out.capture = std::make_unique<StereoCapture>(std::move(sources[0]), max_skew_ms);
  } else {
    out.capture = std::make_unique<StereoCapture>(std::move(sources[0]), std::move(sources[1]), max_skew_ms);
  }
  return out;
}

double StereoPair::skew_ms() const { return std::abs(ms_between(left.stamp, right.stamp)); }

StereoCapture::StereoCapture(std::unique_ptr<CameraSource> left, std::unique_ptr<CameraSource> right,
                             double max_skew_ms)
    : left_(std::move(left)), right_(std::move(right)), max_skew_ms_(max_skew_ms) {
  lockstep_ = !left_->is_live() && !right_->is_live();
  start_threads();
}

StereoCapture::StereoCapture(std::unique_ptr<CameraSource> side_by_side, double max_skew_ms)
    : left_(std::move(side_by_side)), side_by_side_(true), max_skew_ms_(max_skew_ms) {
  lockstep_ = !left_->is_live();
  start_threads();
}

void StereoCapture::start_threads() {
  if (lockstep_) return;
  for (int i = 0; i < (side_by_side_ ? 1 : 2); ++i)
    threads_[i] = std::thread([this, i] {
      run((i == 0 ? left_ : right_).get(), &slots_[i]);
      finished_[i] = true;
    });
}

StereoCapture::~StereoCapture() {
  stop_ = true;
  cv_.notify_all();
  // A read() blocked on a dead device cannot be interrupted portably: wait a little, then
  // detach that thread and leak its source rather than hang or free it under the thread.
  const auto deadline = Clock::now() + std::chrono::milliseconds(500);
  for (int i = 0; i < 2; ++i) {
    if (!threads_[i].joinable()) continue;
    while (!finished_[i] && Clock::now() < deadline) std::this_thread::sleep_for(std::chrono::milliseconds(2));
    if (finished_[i]) {
      threads_[i].join();
    } else {
      threads_[i].detach();
      (void)(i == 0 ? left_ : right_).release();
    }
  }
}

void StereoCapture::run(CameraSource* src, Slot* slot) {
  while (!stop_) {
    std::optional<StampedImage> frame;
    try {
      frame = src->read();
    } catch (const std::exception& e) {
      spdlog::warn("{}: capture failed: {}", src->name(), e.what());
    }
    {
      std::lock_guard lock(slot->m);
      if (!frame) {
        slot->ended = true;
      } else {
        if (slot->newest && slot->newest->seq != slot->taken_seq) ++dropped_;  // never processed
        slot->newest = std::move(frame);
      }
    }
    cv_.notify_all();
    if (!frame) return;
  }
}

std::optional<StereoPair> StereoCapture::next(std::chrono::milliseconds timeout) {
  if (lockstep_ && side_by_side_) {
    auto f = left_->read();
    if (!f) {
      ended_ = true;
      return std::nullopt;
    }
    return split_side_by_side(*f);
  }
  if (lockstep_) {
    auto l = left_->read();
    auto r = right_->read();
    if (!l || !r) {
      ended_ = true;
      return std::nullopt;
    }
    // Finite sources carry no capture timing of their own: they are synchronised by index.
    r->stamp = l->stamp;
    return StereoPair{std::move(*l), std::move(*r)};
  }
  const auto deadline = Clock::now() + timeout;
  std::unique_lock lock(cv_m_);
  for (;;) {
    StereoPair pair;
    if (side_by_side_) {
      std::optional<StampedImage> f;
      {
        std::lock_guard g(slots_[0].m);
        if (slots_[0].ended) ended_ = true;
        if (slots_[0].newest && slots_[0].newest->seq != last_seq_[0]) f = *slots_[0].newest;
        if (f) slots_[0].taken_seq = last_seq_[0] = f->seq;
      }
      if (ended_) return std::nullopt;
      if (f) return split_side_by_side(*f);
      if (cv_.wait_until(lock, deadline) == std::cv_status::timeout) return std::nullopt;
      continue;
    }
    bool have[2] = {false, false};
    for (int i = 0; i < 2; ++i) {
      std::lock_guard g(slots_[i].m);
      if (slots_[i].ended) ended_ = true;
      if (slots_[i].newest && slots_[i].newest->seq != last_seq_[i]) {
        (i == 0 ? pair.left : pair.right) = *slots_[i].newest;
        have[i] = true;
      }
    }
    if (ended_) return std::nullopt;
    if (have[0] && have[1]) {
      last_seq_[0] = pair.left.seq;
      last_seq_[1] = pair.right.seq;
      for (int i = 0; i < 2; ++i) {
        std::lock_guard g(slots_[i].m);
        slots_[i].taken_seq = last_seq_[i];
      }
      if (pair.skew_ms() > max_skew_ms_) {
        ++rejected_;
        return std::nullopt;
      }
      return pair;
    }
    if (cv_.wait_until(lock, deadline) == std::cv_status::timeout) return std::nullopt;
  }
}

bool LiveOptions::validate(std::string* why) const {
  auto fail = [&](const char* w) {
    if (why) *why = w;
    return false;
  };
  if (!(max_skew_ms > 0)) return fail("max_skew_ms must be > 0");
  if (!(stale_timeout_ms > 0)) return fail("stale_timeout_ms must be > 0");
  return true;
}

json LiveSummary::to_json() const {
  return json{{"frames", frames},         {"stops", stops},
              {"stale", stale},           {"stage_errors", stage_errors},
              {"device_errors", device_errors}, {"rejected_pairs", rejected},
              {"mean_latency_ms", mean_latency_ms}, {"max_latency_ms", max_latency_ms},
              {"fps", fps}};
}

std::vector<LaserAim> aims_from_json(const json& d) {
  std::vector<LaserAim> out;
  if (!d.is_object() || !d.contains("servo_deg") || !d["servo_deg"].is_array()) return out;
  for (const auto& a : d["servo_deg"]) {
    if (!a.is_array() || a.size() != 2 || !a[0].is_number() || !a[1].is_number()) return {};
    out.push_back({a[0].get<double>(), a[1].get<double>()});
  }
  return out;
}

LiveSummary run_live_loop(StereoCapture& capture, const LiveStage& stage, Actuators& actuators,
                          const LiveSink& sink, const LiveOptions& options) {
  LiveSummary summary;
  const auto start = Clock::now();
  std::mutex act_m;  // actuators and sink are used by the loop and the watchdog
  bool held_stop = false;  // the robot is held at STOP by a safety event
  Clock::time_point last_ok = start;
  double latency_sum = 0;

  auto safety_stop = [&](const std::string& event, const std::string& detail) {  // act_m held
    actuators.stop();
    actuators.park_lasers();
    ++summary.stops;
    held_stop = true;
    spdlog::warn("STOP: {}{}{}", event, detail.empty() ? "" : ": ", detail);
    sink(json{{"event", event}, {"action", "stop"}, {"speed", 0.0}, {"turn_percent", 0.0},
              {"detail", detail}, {"t_ms", ms_between(start, Clock::now())}});
  };

  // The watchdog: no completed decision within stale_timeout_ms -> STOP, whatever the loop is
  // doing (waiting for a dead camera, or stuck in a stage).
  std::atomic<bool> done{false};
  std::thread watchdog([&] {
    const auto tick = std::chrono::milliseconds(int64_t(std::clamp(options.stale_timeout_ms / 10, 1.0, 10.0)));
    while (!done) {
      std::this_thread::sleep_for(tick);
      std::lock_guard lock(act_m);
      const double since = ms_between(last_ok, Clock::now());
      if (!held_stop && since > options.stale_timeout_ms) {
        ++summary.stale;
        safety_stop("stale", "no fresh synchronised pair processed for " + std::to_string(int(since)) + " ms");
      }
    }
  });

  const auto wait = std::chrono::milliseconds(int64_t(std::clamp(options.stale_timeout_ms / 4, 1.0, 25.0)));
  while (!interrupted()) {
    if (options.max_frames >= 0 && summary.frames >= options.max_frames) break;
    if (options.max_seconds > 0 && ms_between(start, Clock::now()) > options.max_seconds * 1000) break;
    std::optional<StereoPair> pair = capture.next(wait);
    if (!pair) {
      if (capture.ended()) break;
      continue;
    }
    json decision;
    std::string error;
    try {
      decision = stage(*pair, summary.frames);
    } catch (const std::exception& e) {
      error = e.what();
    }
    std::lock_guard lock(act_m);
    ++summary.frames;
    if (!error.empty()) {
      ++summary.stage_errors;
      safety_stop("stage_error", error);
      continue;
    }
    const double latency = ms_between(std::min(pair->left.stamp, pair->right.stamp), Clock::now());
    latency_sum += latency;
    summary.max_latency_ms = std::max(summary.max_latency_ms, latency);
    const std::string action = decision.value("action", "stop");
    try {
      if (action == "stop") {
        actuators.stop();
      } else {
        const double sign = action == "left" ? -1.0 : 1.0;
        actuators.drive(decision.value("speed", 0.0), sign * std::abs(decision.value("turn_percent", 0.0)));
      }
      if (const auto aims = aims_from_json(decision); !aims.empty()) actuators.aim_lasers(aims);
      held_stop = false;
      last_ok = Clock::now();
    } catch (const std::exception& e) {
      ++summary.device_errors;
      safety_stop("device_error", e.what());
    }
    decision["frame_index"] = summary.frames - 1;
    decision["latency_ms"] = latency;
    decision["skew_ms"] = pair->skew_ms();
    sink(decision);
  }
  done = true;
  watchdog.join();
  const double elapsed_s = ms_between(start, Clock::now()) / 1000.0;
  summary.rejected = capture.rejected();
  summary.mean_latency_ms = summary.frames ? latency_sum / double(summary.frames) : 0;
  summary.fps = elapsed_s > 0 ? double(summary.frames) / elapsed_s : 0;
  std::lock_guard lock(act_m);
  safety_stop(interrupted() ? "interrupted" : "ended", "");
  return summary;
}

}  // namespace binocle
