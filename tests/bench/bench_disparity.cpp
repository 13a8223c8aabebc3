// binocle-disparity beside its peer, OpenCV SGBM with the tuned settings of issue 4 (called
// directly here, not through our wrapper), on the same pairs in one run.
//
//   build/bin/bench_disparity                      # everything
//   build/bin/bench_disparity --benchmark_filter=Aloe
//
// Aloe (Middlebury, opencv-doc): error counters bad2 / filled / valid_only (shares of GT-valid
// pixels, threshold 2 px) and the time ratio ours / peer printed at the end. 640×480 and 1280×720
// (crops of aloe, 128 disparities): frames per second per method. Ours runs its portable Highway
// kernels at the best target of the CPU ("default", "census-sgm"), and for comparison in the same
// run: Highway forced to its AVX2 target ("hwy-avx2", "census-sgm-hwy-avx2") and the hand-written
// kernels ("avx512", "avx2", "census-sgm-avx512", "census-sgm-avx2": BINOCLE_SIMD); "accurate" is
// accurate_preset() (AD term, hole-border median). Kernel/<stage>/<kernels> times each row stage
// alone (one thread, 640×240, 128 disparities); the ratios new / old are printed at the end.
// Aloe_HoleMedian times the hole-border median alone (one thread) on the accurate disparity before it
// (portable kernel; "avx2": the hand-written one).
#include <benchmark/benchmark.h>

#include <cstdio>
#include <cstdlib>
#include <map>
#include <set>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <hwy/targets.h>

#include "binocle/disparity.hpp"
#include "binocle/disparity_census_kernels.hpp"
#include "binocle/simd.hpp"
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

// The census-sgm kernels of one benchmark: "" the default (Highway, best target), "hwy-avx2"
// Highway at its AVX2 target, "avx512" / "avx2" the hand-written ones (BINOCLE_SIMD).
struct UseKernels {
  std::string which;
  explicit UseKernels(std::string k) : which(std::move(k)) {
    if (which == "hwy-avx2") hwy::SetSupportedTargetsForTest(HWY_AVX2);
    else if (!which.empty()) setenv("BINOCLE_SIMD", which.c_str(), 1);
  }
  ~UseKernels() {
    hwy::SetSupportedTargetsForTest(0);
    unsetenv("BINOCLE_SIMD");
  }
};

void Aloe_Ours(benchmark::State& state, std::string kernels, bool accurate) {
  const UseKernels use(kernels);
  state.SetLabel(detail::census::active_kernels().name);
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
void Aloe_HoleMedian(benchmark::State& state, std::string kernels) {
  const UseKernels use(kernels);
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
  const std::string census = "census-sgm-";
  const bool kernels = method.rfind(census, 0) == 0;  // ours with the kernels named after census-sgm-
  const UseKernels use(kernels ? method.substr(census.size()) : "");
  if (method == "realtime") o = realtime_preset();
  else if (kernels) o.method = DisparityMethod::census_sgm;
  else if (method != "tuned-sgbm") o.method = disparity_method_from_string(method);
  o.max_disp = 128;
  compute_disparity(p.left, p.right, o);  // warm-up
  for (auto _ : state) {
    if (method == "tuned-sgbm") benchmark::DoNotOptimize(tuned_sgbm(p.left, p.right, 128));
    else benchmark::DoNotOptimize(compute_disparity(p.left, p.right, o));
  }
  state.counters["fps"] = benchmark::Counter(double(state.iterations()), benchmark::Counter::kIsRate);
}


// One row stage of census-sgm alone, on Aloe's centre 640×240 (128 disparities, 8 paths), with the
// kernels named as for UseKernels: the census rows of one image, the matching costs of every row
// (census Hamming distance; "ad-box": plus the AD term, 3×3 box), the forward pass's aggregation
// (store) or the backward pass's (add to the stored sums, then finalize the row).
void Kernel(benchmark::State& state, const std::string& stage, const std::string& which) {
  namespace cs = detail::census;
  const UseKernels use(which);
  const cs::Kernels& k = cs::active_kernels();
  state.SetLabel(k.name);
  const Pair p = crop(640, 240);
  const int W = p.left.cols, H = p.left.rows, D = 128;
  cv::Mat lp, rp;
  cv::copyMakeBorder(p.left, lp, 3, 3, 4, 4, cv::BORDER_REPLICATE);
  cv::copyMakeBorder(p.right, rp, 3, 3, 4, 4, cv::BORDER_REPLICATE);
  std::vector<uint64_t> cl(size_t(W) * H), cr(size_t(W) * H);
  for (int y = 0; y < H; ++y) {
    k.census_row(lp.ptr<uint8_t>(y + 3) + 4, lp.step[0], W, cl.data() + size_t(y) * W);
    k.census_row(rp.ptr<uint8_t>(y + 3) + 4, rp.step[0], W, cr.data() + size_t(y) * W);
  }
  const size_t row = size_t(W) * D;
  std::vector<uint8_t> costs(row * H + 64), ham(row), grev(size_t(W) + D + 64);
  std::vector<uint64_t> rrev(size_t(W) + D + 16);
  std::vector<uint16_t> volume(row * H), local(row), buf[3], mins[3], hsum[3], h(D), zero(D), acc(D);
  std::vector<uint16_t> rmin(size_t(W) + D + 16, 0xFFFF), bmin(W);
  for (int i = 0; i < 3; ++i) buf[i].assign(row, 0), mins[i].assign(W, 0), hsum[i].assign(row, 0);
  int hsum_row[3] = {-1, -1, -1};
  cs::Ctx c;
  c.W = W, c.H = H, c.D = D, c.P1 = 8, c.P2 = 96;
  for (int i = 0; i < 256; ++i) c.p2_lut[i] = c.P2;
  c.census_l = cl.data(), c.census_r = cr.data();
  c.grey = p.left.data, c.grey_r = p.right.data, c.grey_step = p.left.step[0], c.grey_r_step = p.right.step[0];
  c.costs = costs.data();
  if (stage == "costs-ad-box") c.cost_window = 3, c.ad_cap = 40;
  cs::PassView v{};
  for (int i = 0; i < 3; ++i) v.buf[i] = buf[i].data(), v.mins[i] = mins[i].data(), v.hsum[i] = hsum[i].data();
  v.h = h.data(), v.acc = acc.data(), v.zero = zero.data(), v.ham = ham.data(), v.rrev = rrev.data();
  v.grev = grev.data(), v.hsum_row = hsum_row, v.rmin = rmin.data(), v.bmin = bmin.data();
  std::vector<float> disp(size_t(W) * H), conf(size_t(W) * H);
  cs::Finish f;
  f.disparity = disp.data(), f.confidence = conf.data(), f.disparity_step = W, f.confidence_step = W;
  for (int y = 0; y < H; ++y) k.row_costs(c, v, y, costs.data() + row * y);
  for (int i = 0; i < H; ++i) k.aggregate_row[1][0](c, v, i, i, volume.data() + row * i, nullptr);
  std::vector<uint64_t> out(static_cast<size_t>(W));
  for (auto _ : state) {
    if (stage == "census") {
      for (int y = 0; y < H; ++y) k.census_row(lp.ptr<uint8_t>(y + 3) + 4, lp.step[0], W, out.data());
    } else if (stage == "costs" || stage == "costs-ad-box") {
      for (int& r : hsum_row) r = -1;
      for (int y = 0; y < H; ++y) k.row_costs(c, v, y, costs.data() + row * y);
    } else if (stage == "aggregate") {
      for (int i = 0; i < H; ++i) k.aggregate_row[1][0](c, v, i, i, volume.data() + row * i, nullptr);
    } else {  // aggregate-finalize
      for (int i = 0; i < H; ++i) {
        const int y = H - 1 - i;
        std::fill(rmin.begin(), rmin.end(), uint16_t(0xFFFF));
        k.aggregate_row[0][1](c, v, i, y, local.data(), volume.data() + row * y);
        k.finalize_row(c, f, y, local.data(), v.bmin, v.rmin);
      }
    }
    benchmark::ClobberMemory();
  }
  state.counters["Mpix/s"] =
      benchmark::Counter(double(W) * H * double(state.iterations()) / 1e6, benchmark::Counter::kIsRate);
}

// Collects real times so the ratios can be printed after the table: with --benchmark_repetitions the
// median of the repetitions (the machine is shared: one slow repetition must not decide the ratio).
class RatioReporter : public benchmark::ConsoleReporter {
 public:
  std::map<std::string, double> ms, cpu_ms;  // real time; CPU time of the benchmark's thread
  void ReportRuns(const std::vector<Run>& runs) override {
    for (const auto& r : runs) {
      if (r.run_type == Run::RT_Iteration && !medians_.count(r.run_name.str())) {
        ms[r.run_name.str()] = r.GetAdjustedRealTime();
        cpu_ms[r.run_name.str()] = r.GetAdjustedCPUTime();
      }
      if (r.run_type == Run::RT_Aggregate && r.aggregate_name == "median") {
        medians_.insert(r.run_name.str());
        ms[r.run_name.str()] = r.GetAdjustedRealTime();
        cpu_ms[r.run_name.str()] = r.GetAdjustedCPUTime();
      }
    }
    ConsoleReporter::ReportRuns(runs);
  }

 private:
  std::set<std::string> medians_;
};

}  // namespace

BENCHMARK(Aloe_TunedSGBM)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(1.0);
BENCHMARK_CAPTURE(Aloe_Ours, default, "", false)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(1.0);
BENCHMARK_CAPTURE(Aloe_Ours, avx512, "avx512", false)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(1.0);
BENCHMARK_CAPTURE(Aloe_Ours, hwy-avx2, "hwy-avx2", false)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(1.0);
BENCHMARK_CAPTURE(Aloe_Ours, avx2, "avx2", false)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(1.0);
BENCHMARK_CAPTURE(Aloe_HoleMedian, default, "")->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(1.0);
BENCHMARK_CAPTURE(Aloe_HoleMedian, avx2, "avx2")->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(1.0);
BENCHMARK_CAPTURE(Aloe_Ours, accurate, "", true)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(1.0);
BENCHMARK_CAPTURE(Aloe_Ours, accurate-avx512, "avx512", true)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(1.0);

int main(int argc, char** argv) {
  for (const char* stage : {"census", "costs", "costs-ad-box", "aggregate", "aggregate-finalize"})
    for (const char* k : {"", "avx512", "hwy-avx2", "avx2"})
      benchmark::RegisterBenchmark(("Kernel/" + std::string(stage) + "/" + (*k ? k : "hwy")).c_str(),
                                   [stage = std::string(stage), k = std::string(k)](benchmark::State& s) {
                                     Kernel(s, stage, k);
                                   })
          ->Unit(benchmark::kMillisecond)
          ->UseRealTime();
  for (const char* m : {"tuned-sgbm", "bm", "sgbm", "census-sgm", "census-sgm-avx512", "census-sgm-hwy-avx2",
                        "census-sgm-avx2", "realtime"})
    for (auto [w, h] : {std::pair{640, 480}, std::pair{1280, 720}})
      benchmark::RegisterBenchmark(("Fps/" + std::string(m) + "/" + std::to_string(w) + "x" + std::to_string(h)).c_str(),
                                   [m = std::string(m), w = w, h = h](benchmark::State& s) { Fps(s, m, w, h); })
          ->Unit(benchmark::kMillisecond)
          ->UseRealTime();
  benchmark::Initialize(&argc, argv);
  RatioReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  for (const char* v : {"default", "avx512", "hwy-avx2", "avx2", "accurate", "accurate-avx512"})
    for (const char* t : {"1", "2"}) {
      const auto a = reporter.ms.find(std::string("Aloe_Ours/") + v + "/" + t + "/min_time:1.000/real_time");
      const auto b = reporter.ms.find(std::string("Aloe_TunedSGBM/") + t + "/min_time:1.000/real_time");
      if (a != reporter.ms.end() && b != reporter.ms.end())
        std::printf("aloe time ratio ours (%s) / tuned SGBM with %s thread(s): %.3f (%.1f ms / %.1f ms)\n", v, t,
                    a->second / b->second, a->second, b->second);
    }
  for (const char* m : {"census-sgm", "census-sgm-avx512", "census-sgm-hwy-avx2", "census-sgm-avx2"})
    for (auto [w, h] : {std::pair{640, 480}, std::pair{1280, 720}}) {
      const std::string s = std::to_string(w) + "x" + std::to_string(h) + "/real_time";
      const auto a = reporter.ms.find(std::string("Fps/") + m + "/" + s), b = reporter.ms.find("Fps/tuned-sgbm/" + s);
      if (a != reporter.ms.end() && b != reporter.ms.end())
        std::printf("%dx%d time ratio %s / tuned SGBM: %.3f\n", w, h, m, a->second / b->second);
    }
  // Speed of the portable kernels against the hand-written ones (time old / time new: > 1 is faster),
  // by real time and by the CPU time of the benchmark's thread (on a loaded machine the latter; with
  // two threads it counts the calling thread's pass only).
  auto speed = [&](const std::string& what, const std::string& hwy, const std::string& old) {
    const auto a = reporter.ms.find(hwy), b = reporter.ms.find(old);
    if (a == reporter.ms.end() || b == reporter.ms.end()) return;
    const double ca = reporter.cpu_ms[hwy], cb = reporter.cpu_ms[old];
    std::printf("speed portable / hand-written, %s: real %.3f (%.2f ms / %.2f ms), cpu %.3f (%.2f ms / %.2f ms)\n",
                what.c_str(), b->second / a->second, a->second, b->second, cb / ca, ca, cb);
  };
  for (const char* stage : {"census", "costs", "costs-ad-box", "aggregate", "aggregate-finalize"}) {
    const std::string k = std::string("Kernel/") + stage + "/";
    speed(std::string(stage) + " (best target vs avx512)", k + "hwy/real_time", k + "avx512/real_time");
    speed(std::string(stage) + " (AVX2 vs avx2)", k + "hwy-avx2/real_time", k + "avx2/real_time");
  }
  for (const char* t : {"1", "2"}) {
    const std::string a = std::string("/") + t + "/min_time:1.000/real_time";
    speed(std::string("aloe ") + t + " thread(s) (best target vs avx512)", "Aloe_Ours/default" + a, "Aloe_Ours/avx512" + a);
    speed(std::string("aloe ") + t + " thread(s) (AVX2 vs avx2)", "Aloe_Ours/hwy-avx2" + a, "Aloe_Ours/avx2" + a);
    speed(std::string("aloe accurate ") + t + " thread(s) (best target vs avx512)", "Aloe_Ours/accurate" + a,
          "Aloe_Ours/accurate-avx512" + a);
  }
  speed("hole-border median (best target vs avx2)", "Aloe_HoleMedian/default/min_time:1.000/real_time",
        "Aloe_HoleMedian/avx2/min_time:1.000/real_time");
  for (const char* size : {"640x480", "1280x720"}) {
    const std::string f = std::string("/") + size + "/real_time";
    speed(std::string(size) + " (best target vs avx512)", "Fps/census-sgm" + f, "Fps/census-sgm-avx512" + f);
    speed(std::string(size) + " (AVX2 vs avx2)", "Fps/census-sgm-hwy-avx2" + f, "Fps/census-sgm-avx2" + f);
  }
  benchmark::Shutdown();
  return 0;
}
