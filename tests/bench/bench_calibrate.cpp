// binocle-calibrate's pipeline beside OpenCV's stereo_calib.cpp sample, on the 13 opencv-doc
// chessboard pairs, in one run; prints the wall-time ratio binocle / OpenCV at the end.
//   build/bin/bench_calibrate
#include <benchmark/benchmark.h>

#include <cstdio>
#include <iostream>
#include <map>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <spdlog/spdlog.h>

#include "binocle/calibration.hpp"
#include "binocle/rig.hpp"
#include "testing.hpp"

namespace {

std::vector<std::string> files(const char* side) {
  std::vector<std::string> out;
  for (int i = 1; i <= 14; ++i) {
    if (i == 10) continue;
    char name[32];
    std::snprintf(name, sizeof name, "%s%02d.jpg", side, i);
    out.push_back((binocle::testing::opencv_data_dir() / name).string());
  }
  return out;
}

// The sample's StereoCalib(): findChessboardCorners at scales 1..2, cornerSubPix 11x11,
// initCameraMatrix2D, stereoCalibrate with its flags, the epipolar quality check,
// stereoRectify and the rectification maps.
void BM_OpenCvStereoCalibSample(benchmark::State& state) {
  const auto L = files("left"), R = files("right");
  const cv::Size board(9, 6);
  for (auto _ : state) {
    std::vector<std::vector<cv::Point2f>> pts[2];
    cv::Size size;
    for (size_t i = 0; i < L.size(); ++i) {
      std::vector<cv::Point2f> c[2];
      bool ok = true;
      for (int k = 0; k < 2 && ok; ++k) {
        const cv::Mat img = cv::imread(k == 0 ? L[i] : R[i], 0);
        size = img.size();
        bool found = false;
        for (int scale = 1; scale <= 2 && !found; ++scale) {
          cv::Mat timg = img;
          if (scale > 1) cv::resize(img, timg, cv::Size(), scale, scale, cv::INTER_LINEAR_EXACT);
          found = cv::findChessboardCorners(timg, board, c[k], cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE);
          if (found && scale > 1) for (auto& p : c[k]) p *= 1.0f / float(scale);
        }
        ok = found;
        if (found)
          cv::cornerSubPix(img, c[k], cv::Size(11, 11), cv::Size(-1, -1),
                           cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 30, 0.01));
      }
      if (ok) {
        pts[0].push_back(c[0]);
        pts[1].push_back(c[1]);
      }
    }
    std::vector<cv::Point3f> obj;
    for (int y = 0; y < board.height; ++y)
      for (int x = 0; x < board.width; ++x) obj.emplace_back(float(x), float(y), 0.f);
    const std::vector<std::vector<cv::Point3f>> objs(pts[0].size(), obj);
    cv::Mat K[2], D[2], Rm, T, E, F;
    K[0] = cv::initCameraMatrix2D(objs, pts[0], size, 0);
    K[1] = cv::initCameraMatrix2D(objs, pts[1], size, 0);
    const double rms = cv::stereoCalibrate(
        objs, pts[0], pts[1], K[0], D[0], K[1], D[1], size, Rm, T, E, F,
        cv::CALIB_FIX_ASPECT_RATIO + cv::CALIB_ZERO_TANGENT_DIST + cv::CALIB_USE_INTRINSIC_GUESS +
            cv::CALIB_SAME_FOCAL_LENGTH + cv::CALIB_RATIONAL_MODEL + cv::CALIB_FIX_K3 + cv::CALIB_FIX_K4 +
            cv::CALIB_FIX_K5,
        cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 100, 1e-5));
    double err = 0;
    int npoints = 0;
    for (size_t i = 0; i < pts[0].size(); ++i) {
      std::vector<cv::Point2f> u[2];
      std::vector<cv::Vec3f> lines[2];
      for (int k = 0; k < 2; ++k) {
        cv::undistortPoints(pts[k][i], u[k], K[k], D[k], cv::Mat(), K[k]);
        cv::computeCorrespondEpilines(u[k], k + 1, F, lines[k]);
      }
      for (size_t j = 0; j < u[0].size(); ++j) {
        err += std::abs(u[0][j].x * lines[1][j][0] + u[0][j].y * lines[1][j][1] + lines[1][j][2]) +
               std::abs(u[1][j].x * lines[0][j][0] + u[1][j].y * lines[0][j][1] + lines[0][j][2]);
        npoints++;
      }
    }
    cv::Mat R1, R2, P1, P2, Q, m[4];
    cv::stereoRectify(K[0], D[0], K[1], D[1], size, Rm, T, R1, R2, P1, P2, Q, cv::CALIB_ZERO_DISPARITY, 1, size);
    cv::initUndistortRectifyMap(K[0], D[0], R1, P1, size, CV_16SC2, m[0], m[1]);
    cv::initUndistortRectifyMap(K[1], D[1], R2, P2, size, CV_16SC2, m[2], m[3]);
    benchmark::DoNotOptimize(rms + err / npoints);
    state.counters["pairs"] = double(pts[0].size());
  }
}

// binocle: parallel detection with adaptive sub-pixel windows, mono + stereo calibration, outlier
// rejection, rectification, the full report (evaluation, uncertainty, coverage) and the maps.
void BM_BinocleCalibrateStereo(benchmark::State& state) {
  std::vector<binocle::fs::path> L, R;
  for (const auto& f : files("left")) L.emplace_back(f);
  for (const auto& f : files("right")) R.emplace_back(f);
  binocle::calib::CalibrateOptions o;
  o.board = {binocle::calib::Pattern::chessboard, 9, 6, 1.0};
  for (auto _ : state) {
    const auto res = binocle::calib::run_stereo(L, R, o);
    const auto maps = binocle::make_rectify_maps(res.rig);
    benchmark::DoNotOptimize(maps.map1_left.data);
    state.counters["pairs"] = double(res.report["per_view"].size());
  }
}

BENCHMARK(BM_OpenCvStereoCalibSample)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(3);
BENCHMARK(BM_BinocleCalibrateStereo)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(3);

class RatioReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    for (const auto& r : runs) times_[r.benchmark_name()] = r.GetAdjustedRealTime();
    ConsoleReporter::ReportRuns(runs);
  }
  void Finalize() override {
    ConsoleReporter::Finalize();
    double ours = 0, peer = 0;
    for (const auto& [name, t] : times_) {
      if (name.rfind("BM_BinocleCalibrateStereo", 0) == 0) ours = t;
      if (name.rfind("BM_OpenCvStereoCalibSample", 0) == 0) peer = t;
    }
    if (ours > 0 && peer > 0)
      std::cout << "wall-time ratio binocle / OpenCV stereo_calib sample: " << ours / peer << "\n";
  }

 private:
  std::map<std::string, double> times_;
};

}  // namespace

int main(int argc, char** argv) {
  spdlog::set_level(spdlog::level::warn);  // the per-run rejection notes would drown the table
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  RatioReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  benchmark::Shutdown();
  return 0;
}
