// `binocle-avoid live --record DIR`: the run saved as a dataset directory (docs/formats.md#dataset-directory)
// that the offline tools read and `binocle-avoid live --replay DIR` replays deterministically:
//   left/ right/   the captured (raw) images, NNNNNN.png by processed-frame index
//   rig.yaml       the rig the run used
//   frames.jsonl   one record per frame: frame, t (s since the first frame), skew_ms, servo_deg, decision
//   events.jsonl   safety events (stale, stage_error, device_error, interrupted, ended)
//   camera.json    the cameras the run used: layout, sources, frame size, controls read back
// Images are encoded and written by a background thread so the loop never waits on the disk; the
// directory is built under DIR.partial and renamed onto DIR by close(), so an aborted run leaves no
// half dataset under the final name.
#pragma once
#include <condition_variable>
#include <deque>
#include <fstream>
#include <mutex>
#include <thread>

#include "binocle/io.hpp"
#include "binocle/live.hpp"
#include "binocle/rig.hpp"

namespace binocle {

struct RecordOptions {
  int png_compression = 1;   // 0-9; 1 keeps encoding at a few ms per 640x480 image
  size_t max_queue = 64;     // frames waiting for the disk beyond this are dropped (and counted)
  bool validate(std::string* why) const;
};

class LiveRecorder {
 public:
  // Throws bad_input when DIR exists and is not empty (a recording never overwrites one).
  LiveRecorder(const fs::path& dir, const Rig& rig, RecordOptions options = {});
  ~LiveRecorder();  // without close(): the writer stops, DIR.partial stays as it is
  LiveRecorder(const LiveRecorder&) = delete;
  LiveRecorder& operator=(const LiveRecorder&) = delete;

  // Queues one processed frame (images are copied) and its decision record.
  void add_frame(int64_t index, const StereoPair& pair, const json& decision);
  void add_event(const json& event);
  // Writes camera.json (StereoCameras::camera, with provenance).
  void set_camera(const json& camera);
  // Writes what is queued, then renames DIR.partial onto DIR. Returns the frames written.
  int64_t close();
  int64_t dropped() const;

 private:
  struct Item {
    int64_t index;
    cv::Mat left, right;
    json record;
  };
  void run();

  fs::path dir_, partial_;
  RecordOptions options_;
  std::ofstream frames_, events_;
  mutable std::mutex m_;
  std::condition_variable cv_;
  std::deque<Item> queue_;
  bool stopping_ = false, closed_ = false;
  std::optional<Clock::time_point> first_stamp_;
  int64_t written_ = 0, dropped_ = 0;
  std::string write_error_;
  std::thread writer_;
};

// The sources of a recorded run: left/ and right/ images read in lockstep, and its rig.
struct Replay {
  Rig rig;
  std::unique_ptr<CameraSource> left, right;
  std::vector<json> frames;  // frames.jsonl records, in order (may be empty)
};
Replay open_replay(const fs::path& dir);

}  // namespace binocle
