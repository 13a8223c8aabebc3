#include "binocle/live_record.hpp"

#include <opencv2/imgcodecs.hpp>
#include <spdlog/spdlog.h>

#include "binocle/run_context.hpp"
#include "binocle/dataset.hpp"
#include "binocle/error.hpp"

namespace binocle {

bool RecordOptions::validate(std::string* why) const {
  auto fail = [&](const char* w) {
    if (why) *why = w;
    return false;
  };
  if (png_compression < 0 || png_compression > 9) return fail("png_compression must be in 0..9");
  if (max_queue < 1) return fail("max_queue must be >= 1");
  return true;
}

namespace {
std::string frame_name(int64_t index) { return cv::format("%06lld", static_cast<long long>(index)); }
}  // namespace

LiveRecorder::LiveRecorder(const fs::path& dir, const Rig& rig, RecordOptions options)
    : dir_(dir), options_(options) {
  std::string why;
  if (!options_.validate(&why)) throw Error(ExitCode::usage, "record: " + why);
  std::error_code ec;
  if (fs::exists(dir_, ec) && !(fs::is_directory(dir_, ec) && fs::is_empty(dir_, ec)))
    throw_bad_input(dir_.string(), "exists and is not an empty directory (a recording never overwrites)");
  partial_ = dir_;
  partial_ += ".partial";
  fs::remove_all(partial_, ec);
  fs::create_directories(partial_ / "left", ec);
  if (!ec) fs::create_directories(partial_ / "right", ec);
  if (ec) throw_bad_input(partial_.string(), "cannot create the recording directory: " + ec.message());
  save_rig(partial_ / "rig.yaml", rig, provenance().to_line() + " (rig of this recording)");
  frames_.open(partial_ / "frames.jsonl");
  events_.open(partial_ / "events.jsonl");
  if (!frames_ || !events_) throw_bad_input(partial_.string(), "cannot write frames.jsonl / events.jsonl");
  writer_ = std::thread([this] { run(); });
}

LiveRecorder::~LiveRecorder() {
  {
    std::lock_guard l(m_);
    stopping_ = true;
  }
  cv_.notify_all();
  if (writer_.joinable()) writer_.join();
}

void LiveRecorder::add_frame(int64_t index, const StereoPair& pair, const json& decision) {
  json rec;
  rec["frame"] = frame_name(index);
  {
    std::lock_guard l(m_);
    if (!first_stamp_) first_stamp_ = pair.left.stamp;
    rec["t"] = std::chrono::duration<double>(pair.left.stamp - *first_stamp_).count();
  }
  rec["skew_ms"] = pair.skew_ms();
  if (decision.contains("servo_deg")) rec["servo_deg"] = decision["servo_deg"];
  rec["decision"] = decision;
  Item item{index, pair.left.image.clone(), pair.right.image.clone(), std::move(rec)};
  {
    std::lock_guard l(m_);
    if (closed_) return;
    if (queue_.size() >= options_.max_queue) {
      ++dropped_;
      return;
    }
    queue_.push_back(std::move(item));
  }
  cv_.notify_one();
}

void LiveRecorder::add_event(const json& event) {
  std::lock_guard l(m_);
  if (closed_) return;
  events_ << event.dump() << '\n';
  events_.flush();
}

void LiveRecorder::set_camera(const json& camera) {
  json j = camera;
  j["format"] = "binocle.camera/1";
  j["meta"] = meta_json({});
  std::lock_guard l(m_);
  if (closed_) return;
  write_text_atomically(partial_ / "camera.json", j.dump(2) + "\n");
}

void LiveRecorder::run() {
  const std::vector<int> params{cv::IMWRITE_PNG_COMPRESSION, options_.png_compression};
  for (;;) {
    Item item;
    {
      std::unique_lock l(m_);
      cv_.wait(l, [&] { return stopping_ || !queue_.empty(); });
      if (queue_.empty()) return;
      item = std::move(queue_.front());
      queue_.pop_front();
    }
    // Images first, then the frames.jsonl line: every line names complete images.
    const std::string name = item.record["frame"].get<std::string>() + ".png";
    try {
      for (const auto& eye : {std::pair{"left", &item.left}, std::pair{"right", &item.right}}) {
        const cv::Mat* img = eye.second;  // not a structured binding: the lambda captures it (clang < 16)
        const fs::path path = partial_ / eye.first / name;
        write_atomically(path, [&](const fs::path& tmp) {
          if (!cv::imwrite(tmp.string(), *img, params)) throw_bad_input(path.string(), "cannot write image");
        });
      }
    } catch (const std::exception& e) {
      std::lock_guard l(m_);
      if (write_error_.empty()) spdlog::error("record: {}", e.what());
      write_error_ = e.what();
      ++dropped_;
      continue;
    }
    std::lock_guard l(m_);
    frames_ << item.record.dump() << '\n';
    frames_.flush();
    ++written_;
  }
}

int64_t LiveRecorder::close() {
  {
    std::lock_guard l(m_);
    stopping_ = true;
  }
  cv_.notify_all();
  if (writer_.joinable()) writer_.join();
  std::lock_guard l(m_);
  if (closed_) return written_;
  closed_ = true;
  frames_.close();
  events_.close();
  std::error_code ec;
  if (fs::exists(dir_, ec)) fs::remove(dir_, ec);  // an empty directory (checked in the constructor)
  fs::rename(partial_, dir_, ec);
  if (ec) throw_bad_input(dir_.string(), "cannot move the recording into place: " + ec.message());
  if (dropped_) spdlog::warn("record: {} frame(s) dropped (disk slower than the loop)", dropped_);
  return written_;
}

int64_t LiveRecorder::dropped() const {
  std::lock_guard l(m_);
  return dropped_;
}

Replay open_replay(const fs::path& dir) {
  const Dataset ds = open_dataset(dir);
  if (!ds.stereo) throw_bad_input(dir.string(), "a replay needs left/ and right/ images");
  if (!ds.rig_path) throw_bad_input(dir.string(), "a replay needs the recording's rig.yaml");
  Replay r;
  r.rig = load_rig(*ds.rig_path);
  r.left = open_camera_source((dir / "left").string());
  r.right = open_camera_source((dir / "right").string());
  for (const auto& f : ds.frames) r.frames.push_back(f.record);
  return r;
}

}  // namespace binocle
