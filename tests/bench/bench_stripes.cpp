// Centre-line extraction speed: ours beside a straightforward OpenCV implementation (threshold
// + per-column moments, seed 000's centroid) on the same 8-bit 640x480 image, one thread.
// Compare the Mpixel/s counters; the stereo path (both images + matching + triangulation) per pair.
// The "_avx2" cases run the hand-written AVX2 hit scan (BINOCLE_SIMD=avx2) instead of the portable
// Highway kernel the others dispatch to (its target is the label), for comparison in one run.
#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdlib>

#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>

#include "binocle/simd.hpp"
#include "binocle/stripes.hpp"
#include "binocle/triangulation.hpp"

using namespace binocle;

namespace {

// BINOCLE_SIMD=avx2 for the duration of one benchmark when old is set.
struct HandWritten {
  bool on;
  HandWritten(benchmark::State& state, bool old) : on(old) {
    if (on) setenv("BINOCLE_SIMD", "avx2", 1);
    state.SetLabel(on ? "avx2" : simd_target_name());
  }
  ~HandWritten() {
    if (on) unsetenv("BINOCLE_SIMD");
  }
};

cv::Mat stripe_image(double shift, uint64_t seed) {
  cv::Mat img(480, 640, CV_32F, cv::Scalar(20));
  for (int u = 0; u < img.cols; ++u) {
    const double c = 240.3 + 0.08 * (u - 320) + 9 * std::sin(u / 47.0);
    for (int v = int(c) - 8; v <= int(c) + 8; ++v) img.at<float>(v, u) += float(160 * std::exp(-0.5 * std::pow((v - c) / 1.5, 2)));
  }
  for (int v = 0; v < img.rows; ++v) {
    const double c = 300.6 - shift + 0.1 * (v - 240);
    for (int u = int(c) - 8; u <= int(c) + 8; ++u) img.at<float>(v, u) += float(160 * std::exp(-0.5 * std::pow((u - c) / 1.5, 2)));
  }
  cv::Mat n(img.size(), CV_32F);
  cv::RNG rng(seed);
  rng.fill(n, cv::RNG::NORMAL, 0, 3);
  img += n;
  cv::Mat out;
  img.convertTo(out, CV_8U);
  return out;
}

void BM_Ours(benchmark::State& state, CentreMethod m, int k, bool old = false) {
  const HandWritten hw(state, old);
  cv::setNumThreads(1);
  const cv::Mat img = stripe_image(0, 1);
  StripeOptions o;
  o.method = m;
  o.grid_k = k;
  o.threshold = 80;
  for (auto _ : state) benchmark::DoNotOptimize(extract_stripes(img, {}, o));
  state.counters["Mpix/s"] = benchmark::Counter(double(img.total()) * double(state.iterations()) / 1e6,
                                                benchmark::Counter::kIsRate);
}

// The peer: cv::threshold (to zero) + per-column moments sum(I y) / sum(I), one centre per column.
void BM_OpenCvThresholdMoments(benchmark::State& state) {
  cv::setNumThreads(1);
  const cv::Mat img = stripe_image(0, 1);
  cv::Mat t;
  std::vector<float> s0(size_t(img.cols)), s1(size_t(img.cols)), centre(size_t(img.cols));
  for (auto _ : state) {
    cv::threshold(img, t, 80, 0, cv::THRESH_TOZERO);
    std::fill(s0.begin(), s0.end(), 0.f);
    std::fill(s1.begin(), s1.end(), 0.f);
    for (int y = 0; y < t.rows; ++y) {
      const uint8_t* row = t.ptr<uint8_t>(y);
      for (int x = 0; x < t.cols; ++x) {
        s0[size_t(x)] += row[x];
        s1[size_t(x)] += float(row[x]) * float(y);
      }
    }
    for (size_t x = 0; x < centre.size(); ++x) centre[x] = s0[x] > 0 ? s1[x] / s0[x] : -1.f;
    benchmark::DoNotOptimize(centre.data());
  }
  state.counters["Mpix/s"] = benchmark::Counter(double(img.total()) * double(state.iterations()) / 1e6,
                                                benchmark::Counter::kIsRate);
}

// A colour image: the same stripes in red over a textured, coloured background (the real carpet's
// case), through the default automatic segmentation (the laser colour estimated, chroma detection).
cv::Mat colour_stripe_image() {
  const cv::Mat g = stripe_image(0, 1);
  cv::Mat tex(g.size(), CV_32F);
  cv::RNG rng(7);
  rng.fill(tex, cv::RNG::NORMAL, 0, 12);
  cv::GaussianBlur(tex, tex, {0, 0}, 1.0);
  std::vector<cv::Mat> ch(3);
  cv::Mat gf, laser;
  g.convertTo(gf, CV_32F);
  laser = gf - 20;
  ch[0] = 60 + tex + 0.15 * laser;  // B
  ch[1] = 90 + tex + 0.15 * laser;  // G
  ch[2] = 100 + tex + 0.6 * laser;  // R
  cv::Mat bgr, out;
  cv::merge(ch, bgr);
  bgr.convertTo(out, CV_8UC3);
  return out;
}

void BM_OursColourAuto(benchmark::State& state, bool old) {
  const HandWritten hw(state, old);
  cv::setNumThreads(1);
  const cv::Mat img = colour_stripe_image();
  const StripeOptions o;
  for (auto _ : state) benchmark::DoNotOptimize(extract_stripes(img, {}, o));
  state.counters["Mpix/s"] = benchmark::Counter(double(img.total()) * double(state.iterations()) / 1e6,
                                                benchmark::Counter::kIsRate);
}

// A laser-off frame: the difference response with noise_contrast and hysteresis (binocle-stripes'
// stereo setting), without and with the ridge pass, for its cost in one run.
void BM_OursDifference(benchmark::State& state, bool ridge) {
  cv::setNumThreads(1);
  const cv::Mat img = stripe_image(0, 1);
  cv::Mat off_bg(img.size(), CV_8U);
  cv::RNG rng(3);
  rng.fill(off_bg, cv::RNG::NORMAL, 20, 3);
  StripeOptions o;
  o.segmentation = Segmentation::difference;
  o.noise_contrast = 8;
  o.hysteresis = 1;
  o.ridge = ridge ? 1 : 0;
  state.SetLabel(ridge ? "ridge" : "no ridge");
  for (auto _ : state) benchmark::DoNotOptimize(extract_stripes(img, off_bg, o));
  state.counters["Mpix/s"] = benchmark::Counter(double(img.total()) * double(state.iterations()) / 1e6,
                                                benchmark::Counter::kIsRate);
}

// `plain`: the matching without the steps of issue 21's second pass (smoothing along per-row
// stripes, pieces between turns), for their cost in one run.
void BM_StereoPair640x480(benchmark::State& state, bool old, bool plain = false) {
  const HandWritten hw(state, old);
  StereoMatchOptions so;
  if (plain) so.smooth_rows = false, so.max_turn_deg = 0;
  cv::setNumThreads(1);
  Rig rig;
  rig.image_size = {640, 480};
  rig.left.K = cv::Matx33d(600, 0, 320, 0, 600, 240, 0, 0, 1);
  rig.right = rig.left;
  rig.T = cv::Vec3d(-60, 0, 0);
  rig.compute_rectification(0);
  const cv::Mat l = stripe_image(0, 1), r = stripe_image(72, 2);
  StripeOptions o;
  o.threshold = 80;
  for (auto _ : state) {
    const StripeSet a = extract_stripes(l, {}, o), b = extract_stripes(r, {}, o);
    benchmark::DoNotOptimize(match_stereo(a, b, rig.Q, so));
  }
}

}  // namespace

BENCHMARK_CAPTURE(BM_Ours, gaussian, CentreMethod::gaussian, 1)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Ours, gaussian_avx2, CentreMethod::gaussian, 1, true)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Ours, centroid, CentreMethod::centroid, 1)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Ours, steger, CentreMethod::steger, 1)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Ours, gaussian_grid9, CentreMethod::gaussian, 9)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_OursColourAuto, default, false)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_OursColourAuto, avx2, true)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_OpenCvThresholdMoments)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_OursDifference, no_ridge, false)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_OursDifference, ridge, true)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_StereoPair640x480, default, false)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_StereoPair640x480, avx2, true)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_StereoPair640x480, plain, false, true)->Unit(benchmark::kMicrosecond);
BENCHMARK_MAIN();
