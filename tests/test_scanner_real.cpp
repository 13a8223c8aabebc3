// The mono scanner on real frames (../shared/realdata/laser/redline_floor, its README: the source's
// calibration): one red laser plane fixed to the camera over a carpet with wooden blocks, the
// platform advancing 20 mm a frame. binocle-stripes' job, then laser::analyze_scanner, as
// `binocle-stripes DIR | binocle-measure -` chains them. BINOCLE_OVERLAY_DIR=/tmp/x writes each
// frame with the line's points (green: floor, red: inside a reported obstacle's extent).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "binocle/laser_scanner.hpp"
#include "binocle/rig.hpp"
#include "binocle/stats.hpp"
#include "binocle/stripes_job.hpp"
#include "testing.hpp"

using namespace binocle;
namespace fs = std::filesystem;

namespace {

fs::path frame_path(int i) {
  char name[32];
  std::snprintf(name, sizeof name, "img%04d.jpg", i);
  return binocle::testing::realdata_dir() / "laser" / "redline_floor" / "images" / name;
}

struct Frame {
  int index = 0;
  laser::ScanResult scan;
  std::vector<cv::Vec3d> points;
  std::vector<cv::Point2d> pixels;  // the points projected into the raw image
};

Frame run_frame(const Rig& rig, int i) {
  Frame f;
  f.index = i;
  StripesFrame sf;
  sf.left = cv::imread(frame_path(i).string(), cv::IMREAD_COLOR);
  sf.left_path = frame_path(i).string();
  const StripesFrameResult r = run_stripes_frame(&rig, sf, StripesJobOptions{});
  const std::string name = frame_path(i).filename().string();
  f.scan = laser::analyze_scanner(laser::scan_stripes_from_json(r.record, name), laser::planes_from_json(r.record, name),
                                  std::nullopt, laser::ScannerOptions{});
  for (const auto& p : r.record["points3d"]) f.points.emplace_back(p[0].get<double>(), p[1].get<double>(), p[2].get<double>());
  if (!f.points.empty())
    cv::projectPoints(f.points, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), cv::Mat(rig.left.K), rig.left.D, f.pixels);
  if (const char* dir = std::getenv("BINOCLE_OVERLAY_DIR")) {
    cv::Mat img = sf.left.clone();
    for (size_t k = 0; k < f.points.size(); ++k) {
      bool in = false;
      for (const auto& o : f.scan.obstacles) {
        const auto& ob = o.obstacle;
        in = in || (std::abs(f.points[k][0] - ob.centroid_mm[0]) <= ob.width_mm / 2 + 1 && f.points[k][2] < ob.distance_mm + 20);
      }
      cv::circle(img, f.pixels[k], 1, in ? cv::Scalar(0, 0, 255) : cv::Scalar(0, 255, 0), -1);
    }
    for (int u = 0; u < img.cols; u += 50) cv::line(img, {u, 0}, {u, 10}, cv::Scalar(255, 255, 255));
    cv::imwrite(std::string(dir) + "/" + std::to_string(i) + ".png", img);
    cv::Mat zoom;
    cv::resize(sf.left(cv::Rect(100, 180, 320, 140)), zoom, {}, 2, 2, cv::INTER_NEAREST);
    cv::imwrite(std::string(dir) + "/raw_" + std::to_string(i) + ".png", zoom);
  }
  return f;
}

}  // namespace

// The image columns of a reported obstacle's extent (its points' projections).
std::pair<double, double> columns(const Frame& f, const laser::ScanObstacle& o) {
  double u0 = 1e9, u1 = -1e9;
  for (size_t k = 0; k < f.points.size(); ++k)
    if (std::abs(f.points[k][0] - o.obstacle.centroid_mm[0]) <= o.obstacle.width_mm / 2 + 1 &&
        f.points[k][2] < o.obstacle.distance_mm + 20)
      u0 = std::min(u0, f.pixels[k].x), u1 = std::max(u1, f.pixels[k].x);
  return {u0, u1};
}

void print_frame(const Frame& f) {
  std::printf("frame %2d: faces", f.index);
  for (const auto& fc : f.scan.faces) std::printf(" [%s %.1f mm, %d/%d]", fc.kind.c_str(), fc.distance_mm, fc.inliers, fc.points);
  std::printf("; obstacles");
  for (const auto& o : f.scan.obstacles) {
    const auto [u0, u1] = columns(f, o);
    std::printf(" [Z %.0f w %.1f h %.0f u %.0f-%.0f]", o.obstacle.distance_mm, o.obstacle.width_mm, o.protrusion_mm, u0, u1);
  }
  std::printf("\n");
}

// Truth read off the frames by eye (BINOCLE_OVERLAY_DIR overlays): the raw image columns where the
// line lies on a block's top. Frame 9: two touching blocks of one height (one continuous run, one
// obstacle), u 185-352; frame 20: two blocks, u 143-187 and 328-377; frame 38: the line breaks at
// two blocks standing in front of it and lies on the carpet elsewhere (no block crossed).
struct Truth {
  int frame;
  std::vector<std::pair<double, double>> blocks;
};

TEST(ScannerReal, BlocksTheLineCrossesAndNothingElse) {
  if (!fs::exists(frame_path(2))) GTEST_SKIP() << "no real data at " << frame_path(2);
  const Rig rig = binocle::testing::redline_floor_rig();
  const std::vector<Truth> truth{{9, {{185, 352}}}, {20, {{143, 187}, {328, 377}}}, {38, {}}};
  constexpr double kSlackPx = 10;  // the by-eye columns' precision
  for (const auto& t : truth) {
    const Frame f = run_frame(rig, t.frame);
    print_frame(f);
    for (const auto& [b0, b1] : t.blocks) {
      bool found = false;
      for (const auto& o : f.scan.obstacles) {
        const auto [u0, u1] = columns(f, o);
        found = found || (u0 <= b1 && u1 >= b0 && o.obstacle.width_mm > 0 && o.obstacle.distance_mm > 0);
      }
      EXPECT_TRUE(found) << "frame " << t.frame << ": no obstacle on the block at u " << b0 << "-" << b1;
    }
    // Nothing outside the blocks: the floor is never an obstacle.
    for (const auto& o : f.scan.obstacles) {
      const auto [u0, u1] = columns(f, o);
      bool on_block = false;
      for (const auto& [b0, b1] : t.blocks) on_block = on_block || (u0 >= b0 - kSlackPx && u1 <= b1 + kSlackPx);
      EXPECT_TRUE(on_block) << "frame " << t.frame << ": an obstacle at u " << u0 << "-" << u1 << " off the blocks";
    }
  }
}

// Every frame, printed; the floor line's depth (the dominant face's Z at the image centre) against
// its median over the frames, reported (median / p95 / worst), asserted only as what holds today.
TEST(ScannerReal, FloorLineDepthOverFrames) {
  if (!fs::exists(frame_path(2))) GTEST_SKIP() << "no real data at " << frame_path(2);
  const Rig rig = binocle::testing::redline_floor_rig();
  std::vector<double> z;
  for (int i = 2; i <= 43; ++i) {
    const Frame f = run_frame(rig, i);
    print_frame(f);
    ASSERT_FALSE(f.scan.faces.empty()) << "frame " << i;
    const auto dominant = std::max_element(f.scan.faces.begin(), f.scan.faces.end(),
                                           [](const auto& a, const auto& b) { return a.inliers < b.inliers; });
    z.push_back(dominant->distance_mm);
  }
  const double m = median_or(z, 0);
  std::vector<double> dev;
  for (double v : z) dev.push_back(std::abs(v - m));
  std::sort(dev.begin(), dev.end());
  std::printf("floor line depth: median %.1f mm; |off the median| median %.2f p95 %.2f worst %.2f mm over %zu frames\n", m,
              dev[dev.size() / 2], dev[size_t(0.95 * double(dev.size() - 1))], dev.back(), dev.size());
  EXPECT_LE(dev[dev.size() / 2], 3.0);
}
