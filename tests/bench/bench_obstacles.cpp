// binocle::obstacles::detect on a 640x480 disparity (floor + boxes, 0.3 px noise), one thread,
// beside the peer: OpenCV's cv::reprojectImageTo3D of the same map (the 3D step alone).
// BM_BinocleObstaclesWithLeft also passes a left image (the widths' silhouette-edge search);
// BM_BinocleObstaclesWithLeftAndRight a right image too, with the left disparity's occlusion bands
// invalid (the occluding contours from both images).
// BM_BinocleObstaclesSim*: frame 0 of a simulator scene (data/scenes/), rendered, rectified, our
// census-SGM disparity (default options, max_disp as tests/test_obstacles_sim.cpp uses), then detect
// on one thread: disparity only, and with the rectified left and right images.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <string>
#include <vector>

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include "binocle/disparity.hpp"
#include "binocle/jamb_edges.hpp"
#include "binocle/obstacles.hpp"
#include "binocle/rig.hpp"
#include "binocle/synth.hpp"
#include "testing.hpp"

namespace {
constexpr double kF = 500, kCx = 320, kCy = 240, kB = 120, kH = 400;

binocle::Rig rig() {
  binocle::Rig r;
  r.image_size = {640, 480};
  r.left.K = cv::Matx33d(kF, 0, kCx, 0, kF, kCy, 0, 0, 1);
  r.right = r.left;
  r.T = cv::Vec3d(-kB, 0, 0);
  r.P1 = (cv::Mat_<double>(3, 4) << kF, 0, kCx, 0, 0, kF, kCy, 0, 0, 0, 1, 0);
  r.P2 = (cv::Mat_<double>(3, 4) << kF, 0, kCx, -kF * kB, 0, kF, kCy, 0, 0, 0, 1, 0);
  r.Q = (cv::Mat_<double>(4, 4) << 1, 0, 0, -kCx, 0, 1, 0, -kCy, 0, 0, 0, kF, 0, 0, 1.0 / kB, 0);
  r.mount_height_mm = kH;
  r.mount_pitch_deg = 0;
  return r;
}

// Level camera: floor rows below the horizon at Z = f*h/(v-cy); three boxes as fronto-parallel patches.
cv::Mat disparity() {
  cv::Mat d(480, 640, CV_32F, cv::Scalar(INFINITY));
  cv::RNG rng(1);
  for (int v = 0; v < 480; ++v)
    for (int u = 0; u < 640; ++u) {
      double z = v > kCy + 1 ? kF * kH / (v - kCy) : INFINITY;
      const struct { double x0, x1, top, z; } boxes[] = {{-600, -300, 200, 1500}, {200, 600, 300, 2500}, {-100, 100, 100, 1000}};
      for (const auto& b : boxes) {
        const double x = (u - kCx) * b.z / kF, y = (v - kCy) * b.z / kF;  // y down from the camera
        if (x >= b.x0 && x <= b.x1 && y <= kH && y >= kH - b.top && b.z < z) z = b.z;
      }
      if (std::isfinite(z)) d.at<float>(v, u) = float(kF * kB / z + rng.gaussian(0.3));
    }
  return d;
}

void BM_BinocleObstacles(benchmark::State& state) {
  cv::setNumThreads(1);
  const auto r = rig();
  const cv::Mat d = disparity();
  size_t n = 0;
  for (auto _ : state) {
    auto res = binocle::obstacles::detect(d, r, {});
    n = res.obstacles.size();
    benchmark::DoNotOptimize(res);
  }
  state.counters["obstacles"] = double(n);
}
BENCHMARK(BM_BinocleObstacles)->Unit(benchmark::kMillisecond);

// A left image of the same scene: boxes 60 grey levels over a noisy floor, so edges are found.
cv::Mat left_image(const cv::Mat& d) {
  cv::Mat img(d.size(), CV_8U);
  cv::RNG rng(2);
  for (int v = 0; v < d.rows; ++v)
    for (int u = 0; u < d.cols; ++u) {
      const float x = d.at<float>(v, u);
      const double floor_d = v > kCy + 1 ? kB * (v - kCy) / kH : 0;
      const bool box = std::isfinite(x) && x > floor_d + 2;
      img.at<uchar>(v, u) = cv::saturate_cast<uchar>((box ? 150 : 90) + rng.gaussian(4));
    }
  return img;
}

void BM_BinocleObstaclesWithLeft(benchmark::State& state) {
  cv::setNumThreads(1);
  const auto r = rig();
  const cv::Mat d = disparity();
  const cv::Mat left = left_image(d);
  size_t n = 0;
  for (auto _ : state) {
    auto res = binocle::obstacles::detect(d, r, {}, {}, left);
    n = res.obstacles.size();
    benchmark::DoNotOptimize(res);
  }
  state.counters["obstacles"] = double(n);
}
BENCHMARK(BM_BinocleObstaclesWithLeft)->Unit(benchmark::kMillisecond);

// The right view of the same scene (the left image forward-warped by the disparity, the nearer
// surface winning), and the left disparity with its occluded pixels invalid.
void right_view(const cv::Mat& left, cv::Mat& d, cv::Mat& right) {
  right = cv::Mat(left.size(), CV_8U);
  cv::RNG rng(3);
  std::vector<float> best(size_t(left.cols));
  std::vector<int> from(size_t(left.cols));
  for (int v = 0; v < left.rows; ++v) {
    std::fill(best.begin(), best.end(), 0.f);
    std::fill(from.begin(), from.end(), -1);
    for (int u = 0; u < left.cols; ++u) {
      const float x = d.at<float>(v, u);
      const int ur = std::isfinite(x) ? int(std::lround(u - x)) : -1;
      if (ur >= 0 && ur < left.cols && x > best[size_t(ur)]) best[size_t(ur)] = x, from[size_t(ur)] = u;
    }
    for (int u = 0; u < left.cols; ++u) {
      const float x = d.at<float>(v, u);
      const int ur = std::isfinite(x) ? int(std::lround(u - x)) : -1;
      if (ur >= 0 && ur < left.cols && x < best[size_t(ur)] - 1) d.at<float>(v, u) = INFINITY;
      right.at<uchar>(v, u) = from[size_t(u)] >= 0 ? left.at<uchar>(v, from[size_t(u)])
                                                   : cv::saturate_cast<uchar>(90 + rng.gaussian(4));
    }
  }
}

void BM_BinocleObstaclesWithLeftAndRight(benchmark::State& state) {
  cv::setNumThreads(1);
  const auto r = rig();
  cv::Mat d = disparity();
  const cv::Mat left = left_image(d);
  cv::Mat right;
  right_view(left, d, right);
  size_t n = 0;
  for (auto _ : state) {
    auto res = binocle::obstacles::detect(d, r, {}, {}, left, right);
    n = res.obstacles.size();
    benchmark::DoNotOptimize(res);
  }
  state.counters["obstacles"] = double(n);
}
BENCHMARK(BM_BinocleObstaclesWithLeftAndRight)->Unit(benchmark::kMillisecond);

struct SimScene {
  binocle::Rig rig;
  cv::Mat disparity, left, right;  // rectified left grid
};

// Rendered once per scene and kept (seed 7, as the tests'); the matcher's threads are not timed.
const SimScene& sim_scene(const std::string& name, int max_disp) {
  static std::map<std::string, SimScene> cache;
  auto it = cache.find(name);
  if (it != cache.end()) return it->second;
  const auto scene = binocle::testing::source_dir() / "data/scenes" / (name + ".yaml");
  const auto sim = binocle::synth::Simulator::from_file(scene, 7);
  SimScene s{sim.rig(), {}, {}, {}};
  const auto frame = sim.render(sim.default_state(0));
  binocle::rectify_pair(binocle::make_rectify_maps(s.rig), frame.left, frame.right, s.left, s.right);
  binocle::DisparityOptions o;
  o.max_disp = max_disp;
  s.disparity = binocle::compute_disparity(s.left, s.right, o).disparity;
  return cache.emplace(name, std::move(s)).first->second;
}

void sim_detect(benchmark::State& state, const std::string& name, int max_disp, bool images) {
  const SimScene& s = sim_scene(name, max_disp);
  cv::setNumThreads(1);
  size_t n = 0;
  for (auto _ : state) {
    auto res = images ? binocle::obstacles::detect(s.disparity, s.rig, {}, {}, s.left, s.right)
                      : binocle::obstacles::detect(s.disparity, s.rig, {});
    n = res.obstacles.size();
    benchmark::DoNotOptimize(res);
  }
  state.counters["obstacles"] = double(n);
}

void BM_BinocleObstaclesSimBoxes(benchmark::State& state) { sim_detect(state, "boxes", 256, false); }
BENCHMARK(BM_BinocleObstaclesSimBoxes)->Unit(benchmark::kMillisecond);
void BM_BinocleObstaclesSimBoxesWithLeftAndRight(benchmark::State& state) { sim_detect(state, "boxes", 256, true); }
BENCHMARK(BM_BinocleObstaclesSimBoxesWithLeftAndRight)->Unit(benchmark::kMillisecond);
void BM_BinocleObstaclesSimAvoidLeft(benchmark::State& state) { sim_detect(state, "avoid_left_obstacle", 128, false); }
BENCHMARK(BM_BinocleObstaclesSimAvoidLeft)->Unit(benchmark::kMillisecond);
void BM_BinocleObstaclesSimAvoidLeftWithLeftAndRight(benchmark::State& state) {
  sim_detect(state, "avoid_left_obstacle", 128, true);
}
BENCHMARK(BM_BinocleObstaclesSimAvoidLeftWithLeftAndRight)->Unit(benchmark::kMillisecond);

void BM_OpenCvReprojectImageTo3D(benchmark::State& state) {
  cv::setNumThreads(1);
  const auto r = rig();
  const cv::Mat d = disparity();
  cv::Mat xyz;
  for (auto _ : state) {
    cv::reprojectImageTo3D(d, xyz, r.Q, true);
    benchmark::DoNotOptimize(xyz.data);
  }
}
BENCHMARK(BM_OpenCvReprojectImageTo3D)->Unit(benchmark::kMillisecond);
}  // namespace

// laser::fit_row_edges, the jamb image fit's per-row two-edge fit (measure_jambs runs it on every
// row of both jambs): a 30-px profile, the corner searched over +-3 px and the back edge over the
// 10-px face, as for a 20 mm reveal at ~1.1 m.
void BM_JambRowEdgeFit(benchmark::State& state) {
  std::vector<double> p(30);
  const double e0 = 11.3, e1 = 15.8;
  for (size_t k = 0; k < p.size(); ++k) {  // levels 150 / 100 / 65, each pixel's box integral
    const double lo = double(k) - 0.5, hi = double(k) + 0.5;
    auto part = [](double a, double b) { return std::max(0.0, b - a); };
    p[k] = 150 * part(lo, std::min(hi, e0)) + 100 * part(std::max(lo, e0), std::min(hi, e1)) +
           65 * part(std::max(lo, e1), hi);
  }
  for (auto _ : state) {
    auto r = binocle::laser::fit_row_edges(p, e0 - 3, e0 + 3, e0 - 3, e0 + 10);
    benchmark::DoNotOptimize(r);
  }
}
BENCHMARK(BM_JambRowEdgeFit)->Unit(benchmark::kMicrosecond);

BENCHMARK_MAIN();
