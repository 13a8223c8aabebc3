#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "binocle/heading.hpp"
#include "schema.hpp"
#include "testing.hpp"

using namespace binocle;

namespace {

Camera test_camera() {
  Camera c;
  c.K = cv::Matx33d(600, 0, 320, 0, 600, 240, 0, 0, 1);
  return c;
}

// Projects a world point (corridor frame: x right, y down, z along the corridor) seen by a camera
// yawed by `yaw_deg` (positive = camera turned left, so the corridor end appears to the right)
// and pitched down by `pitch_deg`.
cv::Point2d project(const Camera& cam, double yaw_deg, double pitch_deg, cv::Point3d p) {
  const double y = -yaw_deg * M_PI / 180, t = pitch_deg * M_PI / 180;
  // world -> camera: yaw about y, then pitch about x.
  const cv::Matx33d Ry(std::cos(y), 0, -std::sin(y), 0, 1, 0, std::sin(y), 0, std::cos(y));
  const cv::Matx33d Rx(1, 0, 0, 0, std::cos(t), -std::sin(t), 0, std::sin(t), std::cos(t));
  const cv::Vec3d c = Rx * Ry * cv::Vec3d(p.x, p.y, p.z);
  return {cam.fx() * c[0] / c[2] + cam.cx(), cam.fy() * c[1] / c[2] + cam.cy()};
}

// Segments of a corridor (walls at x = ±1000, floor at y = 300, ceiling at y = -1700): its four long
// edges and tile joints on floor and walls, cut into pieces, all between z = 1500 and 12000.
std::vector<Segment> corridor_segments(const Camera& cam, double yaw_deg, double pitch_deg) {
  std::vector<Segment> segs;
  const double xs[] = {-1000, -600, -200, 200, 600, 1000};
  for (double x : xs)
    for (double z = 1500; z < 12000; z += 1500) {
      segs.push_back({project(cam, yaw_deg, pitch_deg, {x, 300, z}), project(cam, yaw_deg, pitch_deg, {x, 300, z + 1200})});
      segs.push_back({project(cam, yaw_deg, pitch_deg, {x, -1700, z}), project(cam, yaw_deg, pitch_deg, {x, -1700, z + 1200})});
    }
  for (double yy : {-1200.0, -700.0, -200.0})
    for (double x : {-1000.0, 1000.0})
      for (double z = 1500; z < 12000; z += 1500)
        segs.push_back({project(cam, yaw_deg, pitch_deg, {x, yy, z}), project(cam, yaw_deg, pitch_deg, {x, yy, z + 1200})});
  return segs;
}

}  // namespace

TEST(Heading, ExactSegmentsGiveTheYawFromMinus20To20Degrees) {
  const Camera cam = test_camera();
  for (double pitch : {0.0, 8.0}) {
    HeadingEstimator est(cam, DistortionModel::plumb_bob, {640, 480}, {}, pitch);
    for (double yaw = -20; yaw <= 20; yaw += 5) {
      const HeadingResult r = est.estimate_from_segments(corridor_segments(cam, yaw, pitch));
      ASSERT_TRUE(r.found) << yaw;
      EXPECT_NEAR(r.heading_deg, yaw, 1e-6) << "yaw " << yaw << " pitch " << pitch;
      EXPECT_GT(r.confidence, 0.8);
    }
  }
}

TEST(Heading, ClutterSegmentsDoNotMoveTheVanishingPoint) {
  const Camera cam = test_camera();
  HeadingEstimator est(cam, DistortionModel::plumb_bob, {640, 480});
  auto segs = corridor_segments(cam, 12.0, 0);
  cv::RNG rng(7);
  for (int i = 0; i < 40; ++i) {  // random clutter edges (boxes, posters)
    const cv::Point2d a(rng.uniform(0.0, 640.0), rng.uniform(0.0, 480.0));
    const double ang = rng.uniform(0.0, M_PI), len = rng.uniform(20.0, 80.0);
    segs.push_back({a, a + cv::Point2d(len * std::cos(ang), len * std::sin(ang))});
  }
  const HeadingResult r = est.estimate_from_segments(segs);
  ASSERT_TRUE(r.found);
  EXPECT_NEAR(r.heading_deg, 12.0, 1e-3);
}

TEST(Heading, DrawnCorridorImageWithinTheIssueTarget) {
  const Camera cam = test_camera();
  HeadingEstimator est(cam, DistortionModel::plumb_bob, {640, 480});
  for (double yaw : {-15.0, 0.0, 9.0}) {
    cv::Mat img(480, 640, CV_8UC1, cv::Scalar(90));
    for (const auto& s : corridor_segments(cam, yaw, 0))
      cv::line(img, s.a * 16, s.b * 16, cv::Scalar(220), 3, cv::LINE_AA, 4);  // sub-pixel drawing
    const HeadingResult r = est.estimate(img);
    ASSERT_TRUE(r.found) << yaw;
    EXPECT_NEAR(r.heading_deg, yaw, 0.3) << yaw;  // issue #10: <= 0.3 deg on clean renders
  }
}

TEST(Heading, PhotosWithoutACorridorGiveLowConfidence) {
  if (!binocle::testing::have_opencv_data()) GTEST_SKIP() << "opencv-doc not installed";
  int confident = 0, total = 0;
  for (const char* name : {"baboon.jpg", "fruits.jpg", "lena.jpg", "messi5.jpg", "HappyFish.jpg", "orange.jpg"}) {
    const auto path = binocle::testing::opencv_data_dir() / name;
    if (!fs::exists(path)) continue;
    cv::Mat img = cv::imread(path.string(), cv::IMREAD_GRAYSCALE);
    Camera cam = test_camera();
    cam.K = cv::Matx33d(img.cols, 0, img.cols / 2.0, 0, img.cols, img.rows / 2.0, 0, 0, 1);
    HeadingEstimator est(cam, DistortionModel::plumb_bob, img.size());
    const HeadingResult r = est.estimate(img);
    ++total;
    if (r.found) ++confident;
    EXPECT_LT(r.confidence, 0.5) << name;
  }
  EXPECT_GE(total, 4);
  EXPECT_EQ(confident, 0);
}

TEST(HeadingCli, RecordsAndBadInput) {
  using binocle::testing::run_tool;
  binocle::testing::TempDir tmp;
  const Camera cam = test_camera();
  cv::Mat img(480, 640, CV_8UC1, cv::Scalar(90));
  for (const auto& s : corridor_segments(cam, 6.0, 0)) cv::line(img, s.a * 16, s.b * 16, cv::Scalar(220), 3, cv::LINE_AA, 4);
  cv::imwrite((tmp / "c.png").string(), img);
  // No rig: a 2*atan(320/600) = 56.14 deg field of view gives the same f = 600.
  auto r = run_tool("binocle-heading", {(tmp / "c.png").string(), "--fov", "56.1455", "--overlay", tmp.path().string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json j = json::parse(r.out);
  EXPECT_EQ(j["format"], "binocle.heading/1");
  const auto problems = binocle::testing::schema_problems(binocle::testing::load_schema("heading"), j);
  EXPECT_TRUE(problems.empty()) << problems.front();
  EXPECT_FALSE(binocle::testing::schema_problems(binocle::testing::load_schema("heading"), json{{"format", "x"}}).empty());
  EXPECT_TRUE(j["heading"]["found"].get<bool>());
  EXPECT_NEAR(j["heading"]["heading_deg"].get<double>(), 6.0, 0.3);
  EXPECT_TRUE(fs::exists(tmp / "c_heading.png"));
  EXPECT_EQ(j["meta"]["tool"], "binocle-heading");

  r = run_tool("binocle-heading", {(tmp / "missing.png").string()});
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("missing.png: no such file"), std::string::npos) << r.err;
  { std::ofstream(tmp / "junk.png") << "not a png"; }
  r = run_tool("binocle-heading", {(tmp / "junk.png").string()});
  EXPECT_EQ(r.exit_code, 3);
  r = run_tool("binocle-heading", {"-"}, "{\"frame\": \"a\"}\n");
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("line 1"), std::string::npos) << r.err;
  r = run_tool("binocle-heading", {});
  EXPECT_EQ(r.exit_code, 2);
}
