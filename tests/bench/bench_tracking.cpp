// binocle-track speed (issue #9: >= 60 fps at 640x480 with 300 tracked points on one core), beside
// the peer: a straightforward cv::calcOpticalFlowPyrLK forward-backward loop (each call builds
// both pyramids) with the same window, levels, 3 px check and re-detection policy.
// Compare items_per_second (= frames per second) of the two in one run.
#include <benchmark/benchmark.h>

#include <cmath>

#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

#include "binocle/tracking.hpp"

using namespace binocle::tracking;

namespace {

const cv::Size kSize(640, 480);

cv::Mat texture(cv::Size size, uint64_t seed) {
  cv::RNG rng(seed);
  cv::Mat a(size, CV_32F), out;
  rng.fill(a, cv::RNG::NORMAL, 0, 1);
  cv::GaussianBlur(a, a, {0, 0}, 2.0);
  cv::normalize(a, a, 10, 245, cv::NORM_MINMAX);
  a.convertTo(out, CV_8U);
  return out;
}

// 32 frames: a textured scene panning 0.8 px/frame to the right and back (ping-pong, so the
// sequence loops without a jump).
struct Sequence {
  std::vector<cv::Mat> left, right;
  Sequence() {
    const cv::Mat big = texture({800, 600}, 1);
    for (int k = 0; k < 32; ++k) {
      const double s = 0.8 * (k < 16 ? k : 31 - k);
      cv::Mat l, r;
      cv::warpAffine(big, l, cv::Matx23d(1, 0, 40 + s, 0, 1, 40), kSize, cv::INTER_LINEAR | cv::WARP_INVERSE_MAP);
      cv::warpAffine(big, r, cv::Matx23d(1, 0, 40 + s + 30, 0, 1, 40), kSize,
                     cv::INTER_LINEAR | cv::WARP_INVERSE_MAP);  // 30 px disparity
      left.push_back(l);
      right.push_back(r);
    }
  }
};
const Sequence& sequence() {
  static const Sequence s;
  return s;
}

void BM_Binocle_Mono(benchmark::State& state) {
  cv::setNumThreads(1);
  const auto& seq = sequence();
  TrackOptions opt;
  opt.max_points = 300;
  TargetTracker tracker(opt, std::nullopt, cv::Rect2f(40, 40, 560, 400));
  size_t k = 0;
  long points = 0;
  for (auto _ : state) {
    FrameInput in;
    in.left = seq.left[k % seq.left.size()];
    in.t_s = double(k) / 30;
    const FrameResult r = tracker.process(in);
    points += r.targets[0].points;
    ++k;
  }
  state.SetItemsProcessed(int64_t(state.iterations()));
  state.counters["points"] = double(points) / double(state.iterations());
}

void BM_Binocle_Stereo(benchmark::State& state) {
  cv::setNumThreads(1);
  const auto& seq = sequence();
  TrackOptions opt;
  opt.max_points = 300;
  StereoGeometry g;
  g.f_px = 700;
  g.cx = 319.5;
  g.cy = 239.5;
  g.baseline_mm = 120;
  TargetTracker tracker(opt, g, cv::Rect2f(60, 40, 540, 400));
  size_t k = 0;
  long points = 0;
  for (auto _ : state) {
    FrameInput in;
    in.left = seq.left[k % seq.left.size()];
    in.right = seq.right[k % seq.right.size()];
    in.t_s = double(k) / 30;
    const FrameResult r = tracker.process(in);
    points += r.targets[0].points_3d;
    ++k;
  }
  state.SetItemsProcessed(int64_t(state.iterations()));
  state.counters["points_3d"] = double(points) / double(state.iterations());
}

// The peer: the textbook loop.
void BM_OpenCV_PyrLK_ForwardBackward(benchmark::State& state) {
  cv::setNumThreads(1);
  const auto& seq = sequence();
  const cv::Size win(21, 21);
  const cv::Mat roi_mask = [] {
    cv::Mat m = cv::Mat::zeros(kSize, CV_8U);
    m(cv::Rect(96, 80, 448, 320)).setTo(255);
    return m;
  }();
  std::vector<cv::Point2f> pts;
  cv::Mat prev;
  size_t k = 0;
  int since = 0;
  long points = 0;
  for (auto _ : state) {
    const cv::Mat& cur = seq.left[k % seq.left.size()];
    if (!prev.empty() && !pts.empty()) {
      std::vector<cv::Point2f> next, back;
      std::vector<uchar> s1, s2;
      std::vector<float> err;
      cv::calcOpticalFlowPyrLK(prev, cur, pts, next, s1, err, win, 3);
      cv::calcOpticalFlowPyrLK(cur, prev, next, back, s2, err, win, 3);
      std::vector<cv::Point2f> kept;
      for (size_t i = 0; i < pts.size(); ++i)
        if (s1[i] && s2[i] && cv::norm(back[i] - pts[i]) <= 3.0) kept.push_back(next[i]);
      pts.swap(kept);
    }
    if (prev.empty() || ++since >= 10 || pts.size() < 180) {
      cv::Mat mask = roi_mask.clone();
      for (const auto& p : pts) cv::circle(mask, p, 6, 0, -1);
      std::vector<cv::Point2f> more;
      if (pts.size() < 300) cv::goodFeaturesToTrack(cur, more, int(300 - pts.size()), 0.01, 6, mask, 3);
      pts.insert(pts.end(), more.begin(), more.end());
      since = 0;
    }
    points += long(pts.size());
    prev = cur;
    ++k;
  }
  state.SetItemsProcessed(int64_t(state.iterations()));
  state.counters["points"] = double(points) / double(state.iterations());
}

}  // namespace

BENCHMARK(BM_Binocle_Mono)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK(BM_OpenCV_PyrLK_ForwardBackward)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK(BM_Binocle_Stereo)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK_MAIN();
