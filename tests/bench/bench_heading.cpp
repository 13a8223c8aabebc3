// Heading per 640x480 frame: ours (undistort + FastLineDetector + RANSAC) beside the seed-001 style
// peer (Canny + probabilistic Hough), on the same drawn corridor image.
#include <benchmark/benchmark.h>

#include <opencv2/imgproc.hpp>

#include "binocle/heading.hpp"

using namespace binocle;

namespace {
cv::Mat corridor_image() {
  cv::Mat img(480, 640, CV_8UC1, cv::Scalar(90));
  cv::RNG rng(3);
  for (int i = 0; i < 24; ++i) {  // lines converging at (380, 230), plus clutter
    const double a = rng.uniform(0.0, 2 * M_PI), r0 = rng.uniform(40.0, 120.0), r1 = r0 + rng.uniform(60.0, 200.0);
    cv::line(img, {int(380 + r0 * std::cos(a)), int(230 + r0 * std::sin(a))},
             {int(380 + r1 * std::cos(a)), int(230 + r1 * std::sin(a))}, cv::Scalar(220), 2, cv::LINE_AA);
  }
  cv::randn(img, 0, 4);
  img += cv::Scalar(90);
  return img;
}
Camera cam() {
  Camera c;
  c.K = cv::Matx33d(600, 0, 320, 0, 600, 240, 0, 0, 1);
  c.D = (cv::Mat_<double>(1, 5) << -0.2, 0.05, 0, 0, 0);
  return c;
}
}  // namespace

static void BM_HeadingOurs(benchmark::State& state) {
  cv::setNumThreads(1);
  const cv::Mat img = corridor_image();
  HeadingEstimator est(cam(), DistortionModel::plumb_bob, img.size());
  for (auto _ : state) benchmark::DoNotOptimize(est.estimate(img));
}
BENCHMARK(BM_HeadingOurs)->Unit(benchmark::kMillisecond);

static void BM_HeadingPeerCannyHough(benchmark::State& state) {
  cv::setNumThreads(1);
  const cv::Mat img = corridor_image();
  for (auto _ : state) {
    cv::Mat edges;
    cv::Canny(img, edges, 50, 150);
    std::vector<cv::Vec4i> lines;
    cv::HoughLinesP(edges, lines, 1, CV_PI / 180, 50, 30, 10);
    benchmark::DoNotOptimize(lines);
  }
}
BENCHMARK(BM_HeadingPeerCannyHough)->Unit(benchmark::kMillisecond);

BENCHMARK_MAIN();
