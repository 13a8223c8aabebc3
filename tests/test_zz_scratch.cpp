#include <gtest/gtest.h>
#include <chrono>
#include <cstdio>
#include <limits>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include "binocle/disparity.hpp"
#include "testing.hpp"
using namespace binocle;
static double now() { return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now().time_since_epoch()).count(); }
TEST(Scratch, Speed) {
  const auto dir = binocle::testing::opencv_data_dir();
  cv::Mat l = cv::imread((dir / "aloeL.jpg").string(), cv::IMREAD_GRAYSCALE), r = cv::imread((dir / "aloeR.jpg").string(), cv::IMREAD_GRAYSCALE);
  const cv::Mat gt = cv::imread((dir / "aloeGT.png").string(), cv::IMREAD_GRAYSCALE);
  cv::Mat t; gt.convertTo(t, CV_32F); t.setTo(std::numeric_limits<float>::infinity(), gt == 0);
  const int D = 224;
  auto sg = cv::StereoSGBM::create(0, D, 5, 8 * 25, 32 * 25, 1, 63, 5, 100, 2, cv::StereoSGBM::MODE_SGBM_3WAY);
  cv::Mat lp, rp; cv::copyMakeBorder(l, lp, 0, 0, D, 0, cv::BORDER_REPLICATE); cv::copyMakeBorder(r, rp, 0, 0, D, 0, cv::BORDER_REPLICATE);
  for (int paths : {8, 4}) {
    DisparityOptions o; o.max_disp = D; o.paths = paths;
    double best = 1e9, bs = 1e9; DisparityResult res;
    for (int k = 0; k < 4; ++k) {
      double t0 = now(); res = compute_disparity(l, r, o); best = std::min(best, now() - t0);
      cv::Mat d16; t0 = now(); sg->compute(lp, rp, d16); bs = std::min(bs, now() - t0);
    }
    std::printf("paths %d: %.0f ms, sgbm %.0f ms, ratio %.2f, %s\n", paths, best, bs, best / bs, evaluate_disparity(res.disparity, t, 2.0).to_json().dump().c_str());
  }
}
