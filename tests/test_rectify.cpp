// binocle-rectify: the drift check against a physically rotated right camera, and the CLI.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "binocle/calibration.hpp"
#include "binocle/error.hpp"
#include "binocle/rectify.hpp"
#include "binocle/rig.hpp"
#include "testing.hpp"

using namespace binocle;
using binocle::testing::opencv_data_dir;
using binocle::testing::run_tool;
using binocle::testing::TempDir;

namespace {

std::string data(const std::string& name) { return (opencv_data_dir() / name).string(); }

// The image the camera would have taken after rotating by `rot` about its centre
// (X_new = rot * X_old): exact for any scene depth, distortion included.
cv::Mat rotate_camera(const cv::Mat& img, const Camera& cam, DistortionModel model, const cv::Matx33d& rot) {
  std::vector<cv::Point2d> px;
  for (int y = 0; y < img.rows; ++y)
    for (int x = 0; x < img.cols; ++x) px.emplace_back(x, y);
  const auto n = undistort_to_normalized(cam, model, px);
  std::vector<cv::Point3d> old_rays;
  for (const auto& p : n) old_rays.emplace_back(rot.t() * cv::Vec3d(p.x, p.y, 1.0));
  const auto src = project_points(cam, model, old_rays);
  cv::Mat mx(img.size(), CV_32F), my(img.size(), CV_32F);
  for (int y = 0, i = 0; y < img.rows; ++y)
    for (int x = 0; x < img.cols; ++x, ++i) {
      mx.at<float>(y, x) = float(src[size_t(i)].x);
      my.at<float>(y, x) = float(src[size_t(i)].y);
    }
  cv::Mat out;
  cv::remap(img, out, mx, my, cv::INTER_CUBIC, cv::BORDER_CONSTANT);
  return out;
}

class RectifyReal : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (!binocle::testing::have_opencv_data()) return;
    cv::setNumThreads(1);
    calib::CalibrateOptions o;
    o.board = {calib::Pattern::chessboard, 9, 6, 1.0};
    o.hold_out = {"03", "08", "13"};  // the check runs on pairs the calibration never saw
    std::vector<fs::path> l, r;
    for (int i = 1; i <= 14; ++i) {
      if (i == 10) continue;
      char id[8];
      std::snprintf(id, sizeof id, "%02d", i);
      l.push_back(data(std::string("left") + id + ".jpg"));
      r.push_back(data(std::string("right") + id + ".jpg"));
    }
    rig_ = new Rig(calib::run_stereo(l, r, o).rig);
  }
  static void TearDownTestSuite() {
    delete rig_;
    rig_ = nullptr;
  }
  void SetUp() override {
    if (!rig_) GTEST_SKIP() << "opencv-doc data not installed";
  }
  static rectify::CheckResult check(const std::string& id, const cv::Matx33d& right_rotation) {
    const RectifyMaps maps = make_rectify_maps(*rig_);
    const cv::Mat l = cv::imread(data("left" + id + ".jpg"));
    cv::Mat r = cv::imread(data("right" + id + ".jpg"));
    r = rotate_camera(r, *rig_->right, rig_->model, right_rotation);
    cv::Mat lr, rr;
    rectify_pair(maps, l, r, lr, rr);
    return rectify::check_vertical_disparity(lr, rr, {});
  }
  static Rig* rig_;
};
Rig* RectifyReal::rig_ = nullptr;

cv::Matx33d rotation(cv::Vec3d axis, double deg) {
  cv::Matx33d R;
  cv::Rodrigues(axis * (deg / binocle::testing::kDeg / cv::norm(axis)), R);
  return R;
}

}  // namespace

TEST_F(RectifyReal, CheckPassesTheCorrectRig) {
  for (const char* id : {"03", "08", "13"}) {
    const auto c = check(id, cv::Matx33d::eye());
    EXPECT_TRUE(c.conclusive) << id << " matches " << c.matches;
    EXPECT_FALSE(c.drifted) << id << " median |dy| " << c.median_abs_dy_px;
    EXPECT_LT(c.median_abs_dy_px, 0.5) << id;
    std::cout << "pair " << id << " correct rig: median |dy| " << c.median_abs_dy_px << " px over " << c.matches
              << " matches\n";
  }
}

TEST_F(RectifyReal, CheckFlagsRightCameraRotatedByPointTwoDegrees) {
  // A tilt (about x) shifts the right image vertically by f * 0.2 deg ~ 1.9 px.
  for (const char* id : {"03", "08", "13"}) {
    const auto c = check(id, rotation({1, 0, 0}, 0.2));
    EXPECT_TRUE(c.conclusive) << id;
    EXPECT_TRUE(c.drifted) << id << " median |dy| " << c.median_abs_dy_px;
    EXPECT_NEAR(std::abs(c.median_dy_px), rig_->rectified_focal_px() * 0.2 / binocle::testing::kDeg, 0.5) << id;
    std::cout << "pair " << id << " tilted 0.2 deg: median |dy| " << c.median_abs_dy_px << " px\n";
  }
  // An oblique 0.2 deg rotation (equal parts about x, y and z) is flagged too.
  const auto c = check("03", rotation({1, 1, 1}, 0.2));
  EXPECT_TRUE(c.drifted) << "median |dy| " << c.median_abs_dy_px;
  std::cout << "pair 03 oblique 0.2 deg: median |dy| " << c.median_abs_dy_px << " px\n";
  const auto roll = check("03", rotation({0, 0, 1}, 0.2));
  std::cout << "pair 03 roll 0.2 deg (not asserted): median |dy| " << roll.median_abs_dy_px << " px\n";
}

TEST_F(RectifyReal, CliRectifiesChecksAndDrawsEpilines) {
  TempDir tmp;
  save_rig(tmp / "rig.yaml", *rig_);
  const auto r = run_tool("binocle-rectify", {"--rig", (tmp / "rig.yaml").string(), data("left03.jpg"),
                                              data("right03.jpg"), "-o", (tmp / "out").string(), "--check",
                                              "--epilines"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json rec = json::parse(r.out);
  EXPECT_EQ(rec["format"], "binocle.rectify/1");
  EXPECT_EQ(rec["frame"], "left03");
  EXPECT_EQ(rec["meta"]["tool"], "binocle-rectify");
  EXPECT_FALSE(rec["check"]["drifted"].get<bool>());
  const cv::Mat lr = cv::imread(rec["left"].get<std::string>()), rr = cv::imread(rec["right"].get<std::string>());
  EXPECT_EQ(lr.size(), cv::Size(640, 480));
  EXPECT_EQ(rr.size(), cv::Size(640, 480));
  const cv::Mat e = cv::imread(rec["epilines"].get<std::string>());
  EXPECT_EQ(e.size(), cv::Size(1280, 480));
  EXPECT_TRUE(load_rig(tmp / "out" / "rig.yaml").has_rectification());
  // The rectified images are the rig's maps applied to the inputs.
  const RectifyMaps maps = make_rectify_maps(*rig_);
  cv::Mat el, er;
  rectify_pair(maps, cv::imread(data("left03.jpg")), cv::imread(data("right03.jpg")), el, er);
  EXPECT_EQ(cv::norm(el, lr, cv::NORM_INF), 0.0);
}

TEST_F(RectifyReal, CliFlagsDriftedRigAndFailsOnRequest) {
  TempDir tmp;
  save_rig(tmp / "moved.yaml", *rig_);
  // The right camera tilted by 0.2 deg after calibration; its image rectified with the old rig.
  cv::imwrite((tmp / "r.png").string(),
              rotate_camera(cv::imread(data("right08.jpg")), *rig_->right, rig_->model, rotation({1, 0, 0}, 0.2)));
  const auto r = run_tool("binocle-rectify", {"--rig", (tmp / "moved.yaml").string(), data("left08.jpg"),
                                              (tmp / "r.png").string(), "-o", (tmp / "out").string(), "--check",
                                              "--fail-on-drift"});
  EXPECT_EQ(r.exit_code, 4) << r.err;
  EXPECT_NE(r.err.find("the rig has moved, recalibrate it"), std::string::npos) << r.err;
  EXPECT_TRUE(json::parse(r.out)["check"]["drifted"].get<bool>());
}

TEST_F(RectifyReal, CliReadsRecordsFromStdin) {
  TempDir tmp;
  save_rig(tmp / "rig.yaml", *rig_);
  const std::string in = json{{"frame", "a"}, {"left", data("left01.jpg")}, {"right", data("right01.jpg")}, {"t", 1.5}}
                             .dump() + "\n" +
                         json{{"frame", "b"}, {"left", data("left02.jpg")}, {"right", data("right02.jpg")}}.dump() +
                         "\n";
  const auto r = run_tool("binocle-rectify", {"--rig", (tmp / "rig.yaml").string(), "-", "-o", (tmp / "o").string()},
                          in);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::vector<json> recs = binocle::testing::parse_records(r.out);
  ASSERT_EQ(recs.size(), 2u);
  EXPECT_EQ(recs[0]["frame"], "a");
  EXPECT_EQ(recs[0]["t"], 1.5);  // other fields pass through
  EXPECT_TRUE(fs::exists(recs[1]["left"].get<std::string>()));
}

// A laser dataset's off frames are rectified with the pair, so that the stages after it
// (binocle-stripes' difference segmentation) see one geometry; the raw paths are kept.
TEST(RectifySim, LaserOffFramesAreRectifiedWithThePair) {
  TempDir tmp;
  const auto s = run_tool("binocle-synth", {(binocle::testing::source_dir() / "data/scenes/corridor_door.yaml").string(),
                                            "--frames", "1", "--supersample", "1", "-o", (tmp / "ds").string()});
  ASSERT_EQ(s.exit_code, 0) << s.err;
  const auto r = run_tool("binocle-rectify", {"--rig", (tmp / "ds" / "rig.yaml").string(), (tmp / "ds").string(), "-o",
                                              (tmp / "rect").string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto recs = binocle::testing::parse_records(r.out);
  ASSERT_EQ(recs.size(), 1u);
  ASSERT_TRUE(recs[0].contains("left_off")) << recs[0].dump();
  EXPECT_EQ(fs::path(recs[0]["left_off"].get<std::string>()), tmp / "rect" / "left_off" / "000000.png");
  EXPECT_EQ(fs::path(recs[0]["right_off_raw"].get<std::string>()), tmp / "ds" / "right_off" / "000000.png");
  const Rig rig = load_rig(tmp / "ds" / "rig.yaml");
  const RectifyMaps maps = make_rectify_maps(rig);
  cv::Mat l, rr;
  rectify_pair(maps, cv::imread((tmp / "ds" / "left_off" / "000000.png").string()),
               cv::imread((tmp / "ds" / "right_off" / "000000.png").string()), l, rr);
  EXPECT_EQ(cv::norm(l, cv::imread(recs[0]["left_off"].get<std::string>()), cv::NORM_INF), 0);
  EXPECT_EQ(cv::norm(rr, cv::imread(recs[0]["right_off"].get<std::string>()), cv::NORM_INF), 0);
}

// binocle-rectify | binocle-stripes -: the stripes stage takes the records' pair as rectified (it
// must not rectify it a second time), so the pipeline gives the points of the dataset mode.
TEST(RectifySim, StripesAfterRectifyMatchTheDatasetMode) {
  TempDir tmp;
  const auto s = run_tool("binocle-synth", {(binocle::testing::source_dir() / "data/scenes/corridor_door.yaml").string(),
                                            "--frames", "1", "--supersample", "1", "-o", (tmp / "ds").string()});
  ASSERT_EQ(s.exit_code, 0) << s.err;
  const auto direct = run_tool("binocle-stripes", {(tmp / "ds").string()});
  ASSERT_EQ(direct.exit_code, 0) << direct.err;
  const auto rect = run_tool("binocle-rectify", {"--rig", (tmp / "ds" / "rig.yaml").string(), (tmp / "ds").string(), "-o",
                                                 (tmp / "rect").string()});
  ASSERT_EQ(rect.exit_code, 0) << rect.err;
  const auto piped = run_tool("binocle-stripes", {"-"}, rect.out);
  ASSERT_EQ(piped.exit_code, 0) << piped.err;
  const json a = binocle::testing::parse_records(direct.out).at(0), b = binocle::testing::parse_records(piped.out).at(0);
  ASSERT_GT(a["points3d"].size(), 100u);
  EXPECT_GE(b["points3d"].size(), a["points3d"].size() * 9 / 10) << "piped " << b["points3d"].size() << " of "
                                                                   << a["points3d"].size();
  // As close to the truth stripes as the dataset mode's: median 3D distance to the nearest truth
  // point (left camera frame; the sampling along the stripe differs between the two).
  const json truth = read_json(tmp / "ds" / "truth" / "000000.json");
  std::vector<cv::Point3d> T;
  for (const auto& st : truth["stripes"])
    if (st["camera"] == "left")
      for (const auto& p : st["points"]) T.emplace_back(p[2].get<double>(), p[3].get<double>(), p[4].get<double>());
  const Rig rig = load_rig(tmp / "ds" / "rig.yaml");
  cv::Mat r1;
  rig.R1.convertTo(r1, CV_64F);
  const cv::Matx33d R1(r1.ptr<double>());
  auto median_to_truth = [&](const json& pts) {
    std::vector<double> d;
    for (const auto& p : pts) {
      const cv::Point3d c = R1.t() * cv::Point3d(p[0].get<double>(), p[1].get<double>(), p[2].get<double>());
      double best = 1e18;
      for (const auto& q : T) best = std::min(best, cv::norm(c - q));
      d.push_back(best);
    }
    std::nth_element(d.begin(), d.begin() + long(d.size() / 2), d.end());
    return d[d.size() / 2];
  };
  const double da = median_to_truth(a["points3d"]), db = median_to_truth(b["points3d"]);
  EXPECT_LE(db, 1.1 * da + 0.2) << "dataset mode " << da << " mm, after rectify " << db << " mm";
}

TEST_F(RectifyReal, CliSizeMismatchIsOneLineBadInput) {
  TempDir tmp;
  save_rig(tmp / "rig.yaml", *rig_);
  cv::Mat small;
  cv::resize(cv::imread(data("right01.jpg")), small, {320, 240});
  cv::imwrite((tmp / "small.png").string(), small);
  const auto r = run_tool("binocle-rectify", {"--rig", (tmp / "rig.yaml").string(), data("left01.jpg"),
                                              (tmp / "small.png").string(), "-o", (tmp / "o").string()});
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_NE(r.err.find("small.png: is 320x240 but"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(tmp / "o" / "left" / "left01.png"));
}

TEST(RectifyCli, MonoOrMissingRigIsBadInput) {
  TempDir tmp;
  Rig mono;
  mono.image_size = {640, 480};
  mono.left.K = cv::Matx33d(500, 0, 320, 0, 500, 240, 0, 0, 1);
  save_rig(tmp / "mono.yaml", mono);
  auto r = run_tool("binocle-rectify", {"--rig", (tmp / "mono.yaml").string(), "a.png", "b.png", "-o",
                                        (tmp / "o").string()});
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("mono.yaml: rectification needs a stereo rig"), std::string::npos) << r.err;
  r = run_tool("binocle-rectify", {"--rig", (tmp / "none.yaml").string(), "a.png", "b.png", "-o", (tmp / "o").string()});
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("none.yaml: no such file"), std::string::npos) << r.err;
}

TEST(RectifyCheck, SyntheticShiftIsMeasured) {
  // A textured image and a copy shifted down by 1.25 px: dy must come out as 1.25.
  cv::Mat base(240, 320, CV_8U);
  cv::RNG rng(4);
  rng.fill(base, cv::RNG::UNIFORM, 0, 255);
  cv::GaussianBlur(base, base, {0, 0}, 1.5);
  cv::Mat shifted;
  const cv::Matx23d A(1, 0, -6.0, 0, 1, 1.25);  // 6 px disparity, 1.25 px down
  cv::warpAffine(base, shifted, A, base.size(), cv::INTER_CUBIC, cv::BORDER_REFLECT);
  const auto c = rectify::check_vertical_disparity(base, shifted, {});
  ASSERT_TRUE(c.conclusive) << c.matches;
  EXPECT_NEAR(c.median_dy_px, 1.25, 0.05);
  EXPECT_TRUE(c.drifted);
  const auto same = rectify::check_vertical_disparity(base, base, {});
  EXPECT_NEAR(same.median_abs_dy_px, 0.0, 0.02);
  EXPECT_FALSE(same.drifted);
}
