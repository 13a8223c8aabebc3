// binocle-disparity beside its peer, OpenCV SGBM with the tuned settings of issue 4 (called
// directly here, not through our wrapper), on the same pairs in one run.
//
//   build/bin/bench_disparity                      # everything
//   build/bin/bench_disparity --benchmark_filter=Aloe
//
// Aloe (Middlebury, opencv-doc): error counters bad2 / filled / valid_only (shares of GT-valid
// pixels, threshold 2 px) and the time ratio ours / peer printed at the end. 640×480 and 1280×720
// (crops of aloe, 128 disparities): frames per second per method. Ours runs its AVX-512 kernels
// where the CPU has them ("default", "census-sgm") and, for comparison, forced to AVX2 ("avx2",
// "census-sgm-avx2": BINOCLE_SIMD=avx2); "accurate" is accurate_preset() (AD term, hole-border median).
// Aloe_HoleMedian times the hole-border median alone (one thread) on the accurate disparity before it.
#include <benchmark/benchmark.h>

#include <cstdio>
#include <cstdlib>
#include <map>
#include <set>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "binocle/disparity.hpp"
#include "testing.hpp"

using namespace binocle;

namespace {

struct Pair {
  cv::Mat left, right, truth;  // grey; truth CV_32F (inf unknown)
};

const Pair& aloe() {
  static Pair p = [] {
    Pair q;
    const auto dir = binocle::testing::opencv_data_dir();
    q.left = cv::imread((dir / "aloeL.jpg").string(), cv::IMREAD_GRAYSCALE);
    q.right = cv::imread((dir / "aloeR.jpg").string(), cv::IMREAD_GRAYSCALE);
    cv::Mat gt = cv::imread((dir / "aloeGT.png").string(), cv::IMREAD_GRAYSCALE);
    gt.convertTo(q.truth, CV_32F);
    q.truth.setTo(std::numeric_limits<float>::infinity(), gt == 0);
    return q;
  }();
  return p;
}

// A W×H crop of aloe (the scene fits 640×480 / 1280×720 robot cameras).
Pair crop(int w, int h) {
  const Pair& a = aloe();
  Pair c;
  cv::Mat l = a.left, r = a.right;
  if (w > l.cols || h > l.rows) {
    cv::resize(l, l, {w, h});
    cv::resize(r, r, {w, h});
  }
  const cv::Rect rc((l.cols - w) / 2, (l.rows - h) / 2, w, h);
  c.left = l(rc).clone();
  c.right = r(rc).clone();
  return c;
}

// The peer: OpenCV SGBM, MODE_SGBM_3WAY, grey, block 5, P1 8·25, P2 32·25, uniqueness 5,
// speckle 100 / 2, disp12MaxDiff 1, preFilterCap 63, padded on the left by the range.
cv::Mat tuned_sgbm(const cv::Mat& left, const cv::Mat& right, int num_disp) {
  cv::Mat l, r, fixed;
  cv::copyMakeBorder(left, l, 0, 0, num_disp, 0, cv::BORDER_REPLICATE);
  cv::copyMakeBorder(right, r, 0, 0, num_disp, 0, cv::BORDER_REPLICATE);
  auto sgbm = cv::StereoSGBM::create(0, num_disp, 5, 8 * 25, 32 * 25, 1, 63, 5, 100, 2, cv::StereoSGBM::MODE_SGBM_3WAY);
  sgbm->compute(l, r, fixed);
  cv::Mat out(left.size(), CV_32F);
  const cv::Mat f = fixed(cv::Rect(num_disp, 0, left.cols, left.rows));
  for (int y = 0; y < out.rows; ++y)
    for (int x = 0; x < out.cols; ++x) {
      const int16_t v = f.at<int16_t>(y, x);
      out.at<float>(y, x) = v < 0 ? std::numeric_limits<float>::infinity() : v / 16.0f;
    }
  return out;
}

constexpr int kAloeDisp = 224;

void set_error_counters(benchmark::State& state, const cv::Mat& est) {
  const DisparityErrors e = evaluate_disparity(est, aloe().truth, 2.0);
  state.counters["bad2_pct"] = 100 * e.bad;
  state.counters["filled_pct"] = 100 * e.bad_filled;
  state.counters["valid_only_pct"] = 100 * e.bad_valid;
  state.counters["density_pct"] = 100 * e.density;
}

void Aloe_TunedSGBM(benchmark::State& state) {
  cv::setNumThreads(int(state.range(0)));
  const Pair& a = aloe();
  cv::Mat d = tuned_sgbm(a.left, a.right, kAloeDisp);  // warm-up (allocations), as for ours
  for (auto _ : state) d = tuned_sgbm(a.left, a.right, kAloeDisp);
  set_error_counters(state, d);
  cv::setNumThreads(-1);
}

// BINOCLE_SIMD=avx2 for the duration of one benchmark: our matcher's AVX2 kernels on an AVX-512 CPU.
struct ForceAvx2 {
  bool on;
  explicit ForceAvx2(bool force) : on(force) {
    if (on) setenv("BINOCLE_SIMD", "avx2", 1);
  }
  ~ForceAvx2() {
    if (on) unsetenv("BINOCLE_SIMD");
  }
};

void Aloe_Ours(benchmark::State& state, bool avx2, bool accurate) {
  const ForceAvx2 force(avx2);
  const Pair& a = aloe();
  DisparityOptions o = accurate ? accurate_preset() : DisparityOptions{};
  o.max_disp = kAloeDisp;
  o.threads = int(state.range(0));
  cv::setNumThreads(int(state.range(0)));
  DisparityResult r = compute_disparity(a.left, a.right, o);  // warm-up: the cost volume is reused
  for (auto _ : state) r = compute_disparity(a.left, a.right, o);
  set_error_counters(state, r.disparity);
  cv::setNumThreads(-1);
}

// The hole-border median alone (accurate_preset()'s post-filter), one thread, on Aloe's accurate
// disparity before it.
void Aloe_HoleMedian(benchmark::State& state) {
  const Pair& a = aloe();
  DisparityOptions o = accurate_preset();
  o.max_disp = kAloeDisp;
  const int radius = o.hole_median, border = o.hole_border;
  o.hole_median = 0;
  cv::setNumThreads(1);
  const cv::Mat before = compute_disparity(a.left, a.right, o).disparity;
  cv::Mat d;
  for (auto _ : state) {
    before.copyTo(d);
    detail::median_at_hole_borders(d, radius, border, kAloeDisp);
  }
  cv::setNumThreads(-1);
}

void Fps(benchmark::State& state, const std::string& method, int w, int h) {
  const Pair p = crop(w, h);
  DisparityOptions o;
  const bool avx2 = method == "census-sgm-avx2";  // ours, forced to the AVX2 kernels
  const ForceAvx2 force(avx2);
  if (method == "realtime") o = realtime_preset();
  else if (avx2) o.method = DisparityMethod::census_sgm;
  else if (method != "tuned-sgbm") o.method = disparity_method_from_string(method);
  o.max_disp = 128;
  compute_disparity(p.left, p.right, o);  // warm-up
  for (auto _ : state) {
    if (method == "tuned-sgbm") benchmark::DoNotOptimize(tuned_sgbm(p.left, p.right, 128));
    else benchmark::DoNotOptimize(compute_disparity(p.left, p.right, o));
  }
  state.counters["fps"] = benchmark::Counter(double(state.iterations()), benchmark::Counter::kIsRate);
}

// Collects real times so the ratios can be printed after the table: with --benchmark_repetitions the
// median of the repetitions (the machine is shared: one slow repetition must not decide the ratio).
class RatioReporter : public benchmark::ConsoleReporter {
 public:
  std::map<std::string, double> ms;
  void ReportRuns(const std::vector<Run>& runs) override {
    for (const auto& r : runs) {
      if (r.run_type == Run::RT_Iteration && !medians_.count(r.run_name.str())) ms[r.run_name.str()] = r.GetAdjustedRealTime();
      if (r.run_type == Run::RT_Aggregate && r.aggregate_name == "median") {
        medians_.insert(r.run_name.str());
        ms[r.run_name.str()] = r.GetAdjustedRealTime();
      }
    }
    ConsoleReporter::ReportRuns(runs);
  }

 private:
  std::set<std::string> medians_;
};

}  // namespace

BENCHMARK(Aloe_TunedSGBM)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(1.0);
BENCHMARK_CAPTURE(Aloe_Ours, default, false, false)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(1.0);
BENCHMARK_CAPTURE(Aloe_Ours, avx2, true, false)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(1.0);
BENCHMARK(Aloe_HoleMedian)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(1.0);
BENCHMARK_CAPTURE(Aloe_Ours, accurate, false, true)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(1.0);

int main(int argc, char** argv) {
  for (const char* m : {"tuned-sgbm", "bm", "sgbm", "census-sgm", "census-sgm-avx2", "realtime"})
    for (auto [w, h] : {std::pair{640, 480}, std::pair{1280, 720}})
      benchmark::RegisterBenchmark(("Fps/" + std::string(m) + "/" + std::to_string(w) + "x" + std::to_string(h)).c_str(),
                                   [m = std::string(m), w = w, h = h](benchmark::State& s) { Fps(s, m, w, h); })
          ->Unit(benchmark::kMillisecond)
          ->UseRealTime();
  benchmark::Initialize(&argc, argv);
  RatioReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  for (const char* v : {"default", "avx2", "accurate"})
    for (const char* t : {"1", "2"}) {
      const auto a = reporter.ms.find(std::string("Aloe_Ours/") + v + "/" + t + "/min_time:1.000/real_time");
      const auto b = reporter.ms.find(std::string("Aloe_TunedSGBM/") + t + "/min_time:1.000/real_time");
      if (a != reporter.ms.end() && b != reporter.ms.end())
        std::printf("aloe time ratio ours (%s) / tuned SGBM with %s thread(s): %.3f (%.1f ms / %.1f ms)\n", v, t,
                    a->second / b->second, a->second, b->second);
    }
  for (const char* m : {"census-sgm", "census-sgm-avx2"})
    for (auto [w, h] : {std::pair{640, 480}, std::pair{1280, 720}}) {
      const std::string s = std::to_string(w) + "x" + std::to_string(h) + "/real_time";
      const auto a = reporter.ms.find(std::string("Fps/") + m + "/" + s), b = reporter.ms.find("Fps/tuned-sgbm/" + s);
      if (a != reporter.ms.end() && b != reporter.ms.end())
        std::printf("%dx%d time ratio %s / tuned SGBM: %.3f\n", w, h, m, a->second / b->second);
    }
  benchmark::Shutdown();
  return 0;
}
