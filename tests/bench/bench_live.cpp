// The live loop of `binocle-avoid live` at 640x480 (issue #8: >= 30 fps, latency <= 50 ms), the
// simulator's render time excluded: frames of `avoid_right_obstacle` are rendered once, then fed
// to StereoCapture + run_live_loop + LivePipeline with dry-run actuators.
//   BM_LiveLoopThroughput/<method>  sources read in lockstep, as fast as the loop goes: fps and
//                                   latency (capture stamp -> decision) of back-to-back frames.
//   BM_LiveLoopAtCameraRate/<method> two live sources in their own threads, each delivering a frame
//                                   every 1/30 s: processed fps, dropped frames, and the latency a
//                                   robot sees (grab -> decision).
// Methods: realtime (our default preset) beside the peer, seed 001's pipeline with OpenCV's
// StereoSGBM (tuned settings of issue #4) and seed 002's block matcher, in the same loop.
#include <benchmark/benchmark.h>

#include <map>
#include <string>
#include <thread>

#include <opencv2/core.hpp>
#include <spdlog/spdlog.h>

#include "binocle/live.hpp"
#include "binocle/actuators.hpp"
#include "binocle/live_pipeline.hpp"
#include "binocle/synth.hpp"
#include "testing.hpp"

using namespace binocle;

namespace {

struct Frames {
  Rig rig;
  std::vector<std::pair<cv::Mat, cv::Mat>> pairs;
};

const Frames& frames() {
  static const Frames f = [] {
    Frames out;
    const auto sim = synth::Simulator::from_file(testing::source_dir() / "data/scenes/avoid_right_obstacle.yaml", 1);
    out.rig = sim.rig();
    for (int i = 0; i < 6; ++i) {
      const auto r = sim.render(sim.default_state(i));
      out.pairs.emplace_back(r.left, r.right);
    }
    return out;
  }();
  return f;
}

// Pre-rendered frames; `period` > 0 paces a live source (its own thread, newest frame wins).
class ReplaySource : public CameraSource {
 public:
  ReplaySource(bool left, int count, std::chrono::microseconds period) : left_(left), count_(count), period_(period) {}
  std::optional<StampedImage> read() override {
    if (seq_ >= count_) return std::nullopt;
    if (period_.count() > 0) {
      if (seq_ == 0) next_ = Clock::now();
      std::this_thread::sleep_until(next_);
      next_ += period_;
    }
    const auto& p = frames().pairs[size_t(seq_) % frames().pairs.size()];
    StampedImage s{left_ ? p.first : p.second, Clock::now(), seq_++};
    return s;
  }
  std::string name() const override { return left_ ? "bench:left" : "bench:right"; }
  bool is_live() const override { return period_.count() > 0; }

 private:
  bool left_;
  int count_;
  std::chrono::microseconds period_;
  int64_t seq_ = 0;
  Clock::time_point next_;
};

LivePipelineOptions options_for(int method) {
  LivePipelineOptions o;
  if (method == 1) o.disparity.method = DisparityMethod::sgbm;
  if (method == 2) o.disparity.method = DisparityMethod::bm;
  o.disparity.max_disp = 128;
  return o;
}

const char* method_name(int method) { return method == 0 ? "realtime" : method == 1 ? "opencv-sgbm-tuned" : "opencv-bm"; }

void run(benchmark::State& state, std::chrono::microseconds period, int pairs) {
  spdlog::set_level(spdlog::level::err);  // the loop's "STOP: ended" at the end of each run
  const int method = int(state.range(0));
  state.SetLabel(method_name(method));
  const Frames& f = frames();
  LiveSummary last;
  int64_t dropped = 0;
  double fps = 0, mean_lat = 0, max_lat = 0;
  int runs = 0;
  std::map<std::string, double> stage_sum;  // per-stage time of the processed frames, ms
  double process_sum = 0;
  int64_t records = 0;
  for (auto _ : state) {
    LivePipeline pipeline(f.rig, options_for(method));
    StereoCapture capture(std::make_unique<ReplaySource>(true, pairs, period),
                          std::make_unique<ReplaySource>(false, pairs, period), 20.0);
    DryRunActuators act;
    LiveOptions lo;
    lo.stale_timeout_ms = 1000;
    auto sink = [&](const json& rec) {
      if (!rec.contains("stage_ms")) return;
      for (const auto& [stage, ms] : rec["stage_ms"].items()) stage_sum[stage] += ms.get<double>();
      process_sum += rec.value("process_ms", 0.0), ++records;
    };
    last = run_live_loop(
        capture, [&](const StereoPair& p, int64_t i) { return pipeline.process(p, i); }, act, sink, lo);
    fps += last.fps, mean_lat += last.mean_latency_ms, max_lat = std::max(max_lat, last.max_latency_ms);
    dropped += capture.dropped();
    ++runs;
  }
  state.counters["fps"] = fps / runs;
  state.counters["latency_mean_ms"] = mean_lat / runs;
  state.counters["latency_max_ms"] = max_lat;
  state.counters["frames"] = double(last.frames);
  state.counters["stops"] = double(last.stops);
  if (period.count() > 0) state.counters["dropped"] = double(dropped) / runs;
  // Where a frame's time goes: the stages of LivePipeline::process, and the rest of the loop.
  if (records > 0) {
    for (const auto& [stage, ms] : stage_sum) state.counters[stage + "_ms"] = ms / double(records);
    state.counters["process_ms"] = process_sum / double(records);
  }
}

void BM_LiveLoopThroughput(benchmark::State& state) { run(state, std::chrono::microseconds(0), 60); }
BENCHMARK(BM_LiveLoopThroughput)->Arg(0)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->Iterations(3)->UseRealTime();

void BM_LiveLoopAtCameraRate(benchmark::State& state) { run(state, std::chrono::microseconds(33333), 90); }
BENCHMARK(BM_LiveLoopAtCameraRate)->Arg(0)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->Iterations(2)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
