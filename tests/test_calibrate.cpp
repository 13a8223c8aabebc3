// binocle-calibrate: synthetic truth (analytic projection of a known rig), the real opencv-doc
// chessboards with held-out pairs (issue #3 acceptance), CLI runs and bad input.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <iostream>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "binocle/calibration.hpp"
#include "binocle/camera_info.hpp"
#include "binocle/error.hpp"
#include "binocle/rig.hpp"
#include "testing.hpp"

using namespace binocle;
using binocle::testing::opencv_data_dir;
using binocle::testing::run_tool;
using binocle::testing::TempDir;

namespace {

struct TrueRig {
  Camera left, right;
  cv::Matx33d R;
  cv::Vec3d T;
  cv::Size size{640, 480};
};

TrueRig true_rig() {
  TrueRig t;
  t.left.K = cv::Matx33d(540, 0, 322, 0, 538, 241, 0, 0, 1);
  t.left.D = (cv::Mat_<double>(1, 5) << -0.28, 0.10, 0.001, -0.0005, -0.02);
  t.right.K = cv::Matx33d(545, 0, 318, 0, 544, 245, 0, 0, 1);
  t.right.D = (cv::Mat_<double>(1, 5) << -0.27, 0.09, -0.0008, 0.0004, -0.01);
  cv::Rodrigues(cv::Vec3d(0.5, -1.0, 0.3) / binocle::testing::kDeg, t.R);
  t.T = cv::Vec3d(-60.0, 0.5, 1.0);
  return t;
}

// Views of a 9x6 board (25 mm squares) seen by the true rig, with Gaussian corner noise.
std::vector<calib::View> synthetic_views(const TrueRig& t, int count, double noise_px, uint64_t seed,
                                         bool stereo = true) {
  calib::Board board;
  board.square = 25;
  const auto obj = board.object_points();
  cv::RNG rng(seed);
  std::vector<calib::View> views;
  const cv::Vec3d centre(4 * board.square, 2.5 * board.square, 0);
  for (int attempt = 0; int(views.size()) < count && attempt < 5000; ++attempt) {
    // Board centre aimed at a random pixel, tilted up to ~40 deg about a random axis in the board
    // plane, 300..650 mm away: the spread of views a careful person collects.
    const double tilt = rng.uniform(0.15, 0.7), dir = rng.uniform(0.0, 2 * 3.14159265358979323846);
    const cv::Vec3d rvec(tilt * std::cos(dir), tilt * std::sin(dir), rng.uniform(-0.3, 0.3));
    const double z = rng.uniform(300.0, 650.0);
    const cv::Vec3d ray = t.left.K.inv() * cv::Vec3d(rng.uniform(80.0, t.size.width - 80.0),
                                                     rng.uniform(60.0, t.size.height - 60.0), 1.0);
    cv::Matx33d Rc;
    cv::Rodrigues(rvec, Rc);
    const cv::Vec3d tvec = z * ray - Rc * centre;
    cv::Matx33d Rb;
    cv::Rodrigues(rvec, Rb);
    std::vector<cv::Point3d> cl, cr;
    for (const auto& p : obj) {
      const cv::Vec3d xl = Rb * cv::Vec3d(p.x, p.y, p.z) + tvec;
      cl.emplace_back(xl);
      cr.emplace_back(t.R * xl + t.T);
    }
    const auto pl = project_points(t.left, DistortionModel::plumb_bob, cl);
    const auto pr = project_points(t.right, DistortionModel::plumb_bob, cr);
    auto inside = [&](const std::vector<cv::Point2d>& p) {
      return std::all_of(p.begin(), p.end(), [&](const cv::Point2d& q) {
        return q.x > 10 && q.y > 10 && q.x < t.size.width - 10 && q.y < t.size.height - 10;
      });
    };
    if (!inside(pl) || (stereo && !inside(pr))) continue;
    calib::View v;
    v.name = std::to_string(views.size());
    v.object = obj;
    for (size_t k = 0; k < obj.size(); ++k) {
      v.left.emplace_back(float(pl[k].x + rng.gaussian(noise_px)), float(pl[k].y + rng.gaussian(noise_px)));
      if (stereo)
        v.right.emplace_back(float(pr[k].x + rng.gaussian(noise_px)), float(pr[k].y + rng.gaussian(noise_px)));
    }
    views.push_back(std::move(v));
  }
  return views;
}

calib::CalibrateOptions synthetic_options() {
  calib::CalibrateOptions o;
  o.board.square = 25;
  return o;
}

std::string data(const std::string& name) { return (opencv_data_dir() / name).string(); }

// The 13 opencv-doc pairs copied into left/ right/ folders of `dir`.
void copy_opencv_pairs(const fs::path& dir, const std::vector<std::string>& ids) {
  fs::create_directories(dir / "left");
  fs::create_directories(dir / "right");
  for (const auto& id : ids) {
    fs::copy_file(data("left" + id + ".jpg"), dir / "left" / ("left" + id + ".jpg"));
    fs::copy_file(data("right" + id + ".jpg"), dir / "right" / ("right" + id + ".jpg"));
  }
}

int count_lines(const std::string& s) { return int(std::count(s.begin(), s.end(), '\n')); }

}  // namespace

// --- Synthetic truth -------------------------------------------------------------------------

TEST(CalibrateSynthetic, MonoRecoversIntrinsics) {
  const TrueRig t = true_rig();
  // 0.05 px corner noise: the sector-based detector on a sharp board. At 0.1 px the spread of cx
  // over seeds is ~0.45 px (1 sigma) for 30 mono views, too wide for a 0.5 px check.
  const auto views = synthetic_views(t, 30, 0.05, 7, false);
  ASSERT_EQ(views.size(), 30u);
  const auto res = calib::calibrate_mono(views, t.size, synthetic_options());
  const Camera& c = res.rig.left;
  EXPECT_NEAR(c.fx() / t.left.fx() - 1, 0, 0.002);
  EXPECT_NEAR(c.fy() / t.left.fy() - 1, 0, 0.002);
  EXPECT_NEAR(c.cx(), t.left.cx(), 0.5);
  EXPECT_NEAR(c.cy(), t.left.cy(), 0.5);
  EXPECT_LT(res.report["rms_px"].get<double>(), 0.08);  // noise is 0.05 px per coordinate
  // The reported 1-sigma agrees with the actual error (within 4 sigma) and is not inflated.
  const double sfx = res.report["uncertainty"]["camera"]["fx_px"].get<double>();
  EXPECT_GT(sfx, 0);
  EXPECT_LT(std::abs(c.fx() - t.left.fx()), 4 * sfx);
  const double scx = res.report["uncertainty"]["camera"]["cx_px"].get<double>();
  EXPECT_LT(std::abs(c.cx() - t.left.cx()), 4 * scx) << "sigma cx " << scx;
  EXPECT_LT(scx, 0.5);
}

TEST(CalibrateSynthetic, StereoRecoversRigWithinIssueTargets) {
  const TrueRig t = true_rig();
  const auto views = synthetic_views(t, 20, 0.1, 11);
  const auto res = calib::calibrate_stereo(views, t.size, synthetic_options());
  const Rig& r = res.rig;
  ASSERT_TRUE(r.is_stereo());
  ASSERT_TRUE(r.has_rectification());
  for (const auto& [est, truth] : {std::pair{r.left, t.left}, std::pair{*r.right, t.right}}) {
    EXPECT_NEAR(est.fx() / truth.fx() - 1, 0, 0.002);
    EXPECT_NEAR(est.fy() / truth.fy() - 1, 0, 0.002);
    EXPECT_NEAR(est.cx(), truth.cx(), 0.5);
    EXPECT_NEAR(est.cy(), truth.cy(), 0.5);
  }
  EXPECT_NEAR(r.baseline_mm() / cv::norm(t.T) - 1, 0, 0.002);
  EXPECT_LT(binocle::testing::rotation_angle_deg(r.R, t.R), 0.05);
  // Corner-distance validation on the calibration views: <= 0.3 % (seed 000 had 4.54 %).
  EXPECT_LT(std::abs(res.report["calibration_views"]["spacing_error_pct"].get<double>()), 0.3);
  EXPECT_LT(res.report["calibration_views"]["epipolar_rms_px"].get<double>(), 0.2);
  EXPECT_TRUE(res.report["rejected_views"].empty());
  // Depth uncertainty table is there and grows with distance.
  const auto& depth = res.report["uncertainty"]["depth"];
  ASSERT_EQ(depth.size(), 4u);
  EXPECT_LT(depth[0]["sigma"].get<double>(), depth[3]["sigma"].get<double>());
}

TEST(CalibrateSynthetic, OutlierViewIsRejectedWithReason) {
  const TrueRig t = true_rig();
  auto views = synthetic_views(t, 20, 0.1, 5);
  // View 4: the right corners shifted like a mis-ordered detection (a row off by 2 px).
  cv::RNG rng(3);
  for (auto& p : views[4].right) p += cv::Point2f(float(rng.gaussian(2.0)), float(rng.gaussian(2.0)));
  const auto res = calib::calibrate_stereo(views, t.size, synthetic_options());
  const auto& rej = res.report["rejected_views"];
  ASSERT_EQ(rej.size(), 1u);
  EXPECT_EQ(rej[0]["name"], views[4].name);
  EXPECT_GT(rej[0]["rms_px"].get<double>(), rej[0]["threshold_px"].get<double>());
  EXPECT_FALSE(rej[0]["reason"].get<std::string>().empty());
  EXPECT_EQ(res.report["per_view"].size(), 19u);
  EXPECT_LT(binocle::testing::rotation_angle_deg(res.rig.R, t.R), 0.05);
}

TEST(CalibrateSynthetic, TooFewViewsIsJobFailed) {
  const TrueRig t = true_rig();
  const auto views = synthetic_views(t, 2, 0.1, 5);
  try {
    calib::calibrate_stereo(views, t.size, synthetic_options());
    FAIL() << "expected job_failed";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ExitCode::job_failed);
    EXPECT_NE(std::string(e.what()).find("at least 3"), std::string::npos);
  }
}

TEST(CalibrateSynthetic, OptionsValidateNamesTheField) {
  calib::CalibrateOptions o;
  std::string why;
  o.board.square = 0;
  EXPECT_FALSE(o.validate(&why));
  EXPECT_NE(why.find("square"), std::string::npos);
  o = {};
  o.min_views = 1;
  EXPECT_FALSE(o.validate(&why));
  EXPECT_NE(why.find("min_views"), std::string::npos);
  o = {};
  o.detect.subpix_blur_sigma = -1;
  EXPECT_FALSE(o.validate(&why));
  EXPECT_NE(why.find("subpix_blur_sigma"), std::string::npos);
  o = {};
  EXPECT_TRUE(o.validate(&why));
}

// --- Real images: opencv-doc chessboards, held-out acceptance ---------------------------------

class OpenCvPairs : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (!binocle::testing::have_opencv_data()) return;
    cv::setNumThreads(1);
    calib::CalibrateOptions o;
    o.board = {calib::Pattern::chessboard, 9, 6, 1.0};
    o.hold_out = {"03", "08", "13"};
    std::vector<fs::path> l, r;
    for (int i = 1; i <= 14; ++i) {
      if (i == 10) continue;  // not shipped
      char id[8];
      std::snprintf(id, sizeof id, "%02d", i);
      l.push_back(data(std::string("left") + id + ".jpg"));
      r.push_back(data(std::string("right") + id + ".jpg"));
    }
    result_ = new calib::Result(calib::run_stereo(l, r, o));
  }
  static void TearDownTestSuite() {
    delete result_;
    result_ = nullptr;
  }
  void SetUp() override {
    if (!result_) GTEST_SKIP() << "opencv-doc data not installed";
  }
  static calib::Result* result_;
};
calib::Result* OpenCvPairs::result_ = nullptr;

TEST_F(OpenCvPairs, HeldOutMeetsIssueTargets) {
  const json& h = result_->report["held_out"];
  ASSERT_EQ(h["views"], 3);
  EXPECT_EQ(h["points"], 3 * 54);
  // Issue #3: epipolar <= 0.22 px RMS, transfer <= 0.45 px RMS, |corner spacing| <= 0.25 %
  // (OpenCV's stereo_calib sample: 0.349 / 0.888 / -0.48 %; mrcal: 0.238 / 0.475 / -0.24 %).
  std::cout << "[ measured ] held out: epipolar " << h["epipolar_rms_px"] << " px RMS, transfer "
            << h["transfer_rms_px"] << " px RMS, spacing " << h["spacing_error_pct"] << " %, rejected views "
            << result_->report["rejected_views"].size() << "\n";
  EXPECT_LE(h["epipolar_rms_px"].get<double>(), 0.22);
  EXPECT_LE(h["transfer_rms_px"].get<double>(), 0.45);
  EXPECT_LE(std::abs(h["spacing_error_pct"].get<double>()), 0.25);
}

TEST_F(OpenCvPairs, CalibratesOnTenPairsAndReportsUncertainty) {
  const json& r = result_->report;
  EXPECT_EQ(r["format"], "binocle.calibration/1");
  EXPECT_EQ(r["images"]["pairs"], 13);
  EXPECT_EQ(r["images"]["held_out"], 3);
  EXPECT_EQ(r["per_view"].size() + r["rejected_views"].size(), 10u);
  EXPECT_LT(r["rms_px"].get<double>(), 0.3);
  for (const char* cam : {"left", "right"})
    for (const char* k : {"fx_px", "fy_px", "cx_px", "cy_px"}) {
      const double s = r["uncertainty"][cam][k].get<double>();
      EXPECT_GT(s, 0) << cam << " " << k;
      EXPECT_LT(s, 5) << cam << " " << k;
    }
  EXPECT_EQ(r["uncertainty"]["left"]["distortion"].size(), 5u);
  EXPECT_EQ(r["uncertainty"]["depth"].size(), 4u);
  EXPECT_GT(r["coverage"]["left_fraction"].get<double>(), 0.3);
  EXPECT_GT(r["tilt"]["max_deg"].get<double>(), r["tilt"]["min_deg"].get<double>());
  EXPECT_LT(r["calibration_views"]["planarity_rms"].get<double>(), 0.05);  // square units
  // The rig is rectified and T points left (right camera to the right of the left one).
  const Rig& rig = result_->rig;
  EXPECT_TRUE(rig.has_rectification());
  EXPECT_LT(rig.T[0], 0);
  EXPECT_NEAR(rig.baseline_mm(), 3.3, 0.3);  // ~3.3 squares, as OpenCV's sample finds
}

TEST_F(OpenCvPairs, RosExportHasCameraInfoFields) {
  const std::string y = ros_camera_info(result_->rig, true, "right");
  for (const char* k : {"image_width: 640", "image_height: 480", "camera_name: right", "camera_matrix:",
                        "distortion_model: plumb_bob", "distortion_coefficients:", "rectification_matrix:",
                        "projection_matrix:"})
    EXPECT_NE(y.find(k), std::string::npos) << k;
  // P of the right camera carries Tx = -f' B (here in metres = units / 1000).
  const double expect = result_->rig.P2.at<double>(0, 3) / 1000.0;
  EXPECT_LT(expect, 0);
}

// --- The real binary ---------------------------------------------------------------------------

TEST(CalibrateCli, StereoWritesRigReportCoverageAndRos) {
  if (!binocle::testing::have_opencv_data()) GTEST_SKIP();
  TempDir tmp;
  copy_opencv_pairs(tmp.path(), {"01", "02", "04", "05", "06", "07", "09"});
  const auto r = run_tool("binocle-calibrate",
                          {"stereo", "--left", (tmp / "left").string(), "--right", (tmp / "right").string(),
                           "--cols", "9", "--rows", "6", "--square", "1", "-o", (tmp / "rig.yaml").string(),
                           "--coverage", (tmp / "cov.png").string(), "--export-ros", (tmp / "ros").string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json rep = json::parse(r.out);
  EXPECT_EQ(rep["format"], "binocle.calibration/1");
  EXPECT_EQ(rep["meta"]["tool"], "binocle-calibrate");
  EXPECT_EQ(rep["images"]["pairs"], 7);
  for (const char* k : {"rms_px", "per_view", "rejected_views", "coverage", "tilt", "calibration_views",
                        "uncertainty", "warnings"})
    EXPECT_TRUE(rep.contains(k)) << k;
  const Rig rig = load_rig(tmp / "rig.yaml");
  EXPECT_TRUE(rig.is_stereo());
  EXPECT_TRUE(rig.has_rectification());
  const cv::Mat cov = cv::imread((tmp / "cov.png").string());
  EXPECT_EQ(cov.size(), cv::Size(1280, 480));
  EXPECT_TRUE(fs::exists(tmp / "ros" / "left.yaml"));
  EXPECT_TRUE(fs::exists(tmp / "ros" / "right.yaml"));
  EXPECT_NE(r.err.find("RMS reprojection error"), std::string::npos);  // summary on stderr
  // The exported camera_info pair of a real calibration imports to the same rig (12-digit files).
  const auto im = run_tool("binocle-calibrate", {"import-ros", (tmp / "ros/left.yaml").string(),
                                                 (tmp / "ros/right.yaml").string(), "-o", (tmp / "back.yaml").string()});
  ASSERT_EQ(im.exit_code, 0) << im.err;
  const Rig back = load_rig(tmp / "back.yaml");
  EXPECT_LT(binocle::testing::rotation_angle_deg(back.R, rig.R), 1e-8);
  EXPECT_LT(cv::norm(back.T - rig.T), 1e-9 * cv::norm(rig.T) + 1e-12);
  EXPECT_LT(cv::norm(back.left.K - rig.left.K, cv::NORM_INF), 1e-8);
  EXPECT_LT(cv::norm(back.right->K - rig.right->K, cv::NORM_INF), 1e-8);
  EXPECT_LT(cv::norm(back.left.D, rig.left.D, cv::NORM_INF), 1e-11);
  EXPECT_LT(cv::norm(back.Q, rig.Q, cv::NORM_INF), 1e-8);
}

TEST(CalibrateCli, MonoWritesCameraYaml) {
  if (!binocle::testing::have_opencv_data()) GTEST_SKIP();
  TempDir tmp;
  const auto r = run_tool("binocle-calibrate", {"mono", "--images", data("left0?.jpg"), "--cols", "9", "--rows", "6",
                                                "--square", "1", "-o", (tmp / "cam.yaml").string(), "--report",
                                                (tmp / "rep.json").string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const Rig cam = load_rig(tmp / "cam.yaml");
  EXPECT_FALSE(cam.is_stereo());
  EXPECT_NEAR(cam.left.fx(), 535, 15);  // the stereo calibration of the same camera gives ~535
  const json rep = read_json(tmp / "rep.json");
  EXPECT_EQ(rep["mode"], "mono");
  EXPECT_EQ(rep["images"]["used"], 9) << rep["images"].dump();
}

TEST(CalibrateCli, DumpConfigPrintsOptions) {
  const auto r = run_tool("binocle-calibrate", {"stereo", "--left", "x", "--right", "y", "--cols", "7", "--rows", "5",
                                                "--square", "30", "-o", "r.yaml", "--dump-config"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json j = json::parse(r.out);
  EXPECT_EQ(j["board"]["cols"], 7);
  EXPECT_EQ(j["board"]["square"], 30.0);
  EXPECT_EQ(j["model"], "plumb_bob");
}

// The common flags work after the subcommand's name as before it (-q once refused there).
TEST(CalibrateCli, CommonFlagsAfterTheSubcommand) {
  for (const char* flag : {"-q", "-v", "--quiet"}) {
    const auto r = run_tool("binocle-calibrate", {"stereo", "--left", "x", "--right", "y", "--cols", "7", "--rows",
                                                  "5", "--square", "30", "-o", "r.yaml", flag, "--dump-config"});
    ASSERT_EQ(r.exit_code, 0) << flag << ": " << r.err;
    EXPECT_EQ(json::parse(r.out)["board"]["cols"], 7) << flag;
  }
}

// --- Bad input: one clear line, documented exit code, no rig.yaml -----------------------------

class CalibrateBadInput : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!binocle::testing::have_opencv_data()) GTEST_SKIP();
  }
  binocle::testing::RunResult run(const std::vector<std::string>& extra = {}, int cols = 9, int rows = 6) {
    std::vector<std::string> a = {"stereo", "--left", (tmp / "left").string(), "--right", (tmp / "right").string(),
                                  "--cols", std::to_string(cols), "--rows", std::to_string(rows), "--square", "1",
                                  "-o", (tmp / "rig.yaml").string(), "--report", (tmp / "rep.json").string()};
    a.insert(a.end(), extra.begin(), extra.end());
    return run_tool("binocle-calibrate", a);
  }
  void expect_error(const binocle::testing::RunResult& r, int code, const std::string& needle) {
    EXPECT_EQ(r.exit_code, code) << r.err;
    EXPECT_EQ(count_lines(r.err), 1) << r.err;
    EXPECT_NE(r.err.find("binocle-calibrate: error: "), std::string::npos) << r.err;
    EXPECT_NE(r.err.find(needle), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(tmp / "rig.yaml"));
    EXPECT_FALSE(fs::exists(tmp / "rep.json"));
    EXPECT_TRUE(r.out.empty());
  }
  TempDir tmp;
};

TEST_F(CalibrateBadInput, EmptyFolder) {
  fs::create_directories(tmp / "left");
  fs::create_directories(tmp / "right");
  expect_error(run(), 3, "no images found");
}

TEST_F(CalibrateBadInput, NoBoardAnywhere) {
  fs::create_directories(tmp / "left");
  fs::create_directories(tmp / "right");
  for (const char* n : {"a.jpg", "b.jpg", "c.jpg"}) {
    fs::copy_file(data("fruits.jpg"), tmp / "left" / n);
    fs::copy_file(data("fruits.jpg"), tmp / "right" / n);
  }
  expect_error(run(), 3, "no chessboard of 9x6 found in any image");
}

TEST_F(CalibrateBadInput, NamesThatDoNotPair) {
  copy_opencv_pairs(tmp.path(), {"01", "02", "04"});
  fs::rename(tmp / "right" / "right04.jpg", tmp / "right" / "right05.jpg");
  expect_error(run(), 3, "has no partner");
}

TEST_F(CalibrateBadInput, MixedImageSizes) {
  copy_opencv_pairs(tmp.path(), {"01", "02", "04", "05"});
  cv::Mat big;
  cv::resize(cv::imread(data("right05.jpg")), big, {800, 600});
  cv::imwrite((tmp / "right" / "right05.jpg").string(), big);
  expect_error(run(), 3, "right05.jpg: is 800x600 but");
}

TEST_F(CalibrateBadInput, CorruptJpegIsSkippedWithWarningAndCounted) {
  copy_opencv_pairs(tmp.path(), {"01", "02", "04", "05", "06"});
  { std::ofstream(tmp / "left" / "left06.jpg", std::ios::trunc) << "\xff\xd8\xff\xe0 this is not a jpeg"; }
  const auto r = run();
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("left06.jpg: skipped: unreadable"), std::string::npos) << r.err;
  const json rep = read_json(tmp / "rep.json");
  EXPECT_EQ(rep["images"]["pairs_used"], 4);
  EXPECT_EQ(rep["images"]["pairs_without_board"], 1);
  ASSERT_GE(rep["images"]["skipped"].size(), 1u);
  EXPECT_NE(rep["images"]["skipped"][0]["file"].get<std::string>().find("left06.jpg"), std::string::npos);
}

TEST_F(CalibrateBadInput, AllCorruptIsBadInput) {
  fs::create_directories(tmp / "left");
  fs::create_directories(tmp / "right");
  for (const char* n : {"a.jpg", "b.jpg"}) {
    std::ofstream(tmp / "left" / n) << "garbage";
    std::ofstream(tmp / "right" / n) << "garbage";
  }
  const auto r = run();
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_NE(r.err.find("none of the images could be read"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(tmp / "rig.yaml"));
}

TEST_F(CalibrateBadInput, WrongPatternSize) {
  copy_opencv_pairs(tmp.path(), {"01", "02", "04"});
  const auto r = run({}, 10, 7);
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_NE(r.err.find("no chessboard of 10x7 found in any image (check --cols/--rows"), std::string::npos)
      << r.err;
  EXPECT_FALSE(fs::exists(tmp / "rig.yaml"));
}

TEST_F(CalibrateBadInput, FewerGoodViewsThanNeeded) {
  copy_opencv_pairs(tmp.path(), {"01", "02"});
  expect_error(run(), 4, "only 2 usable views, at least 3 needed");
}

TEST_F(CalibrateBadInput, UsageErrorForBadPattern) {
  copy_opencv_pairs(tmp.path(), {"01"});
  const auto r = run({"--pattern", "hexagons"});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_FALSE(fs::exists(tmp / "rig.yaml"));
}

// --- Laser planes: a rendered board (exact homography, pinhole) with a Gaussian laser stripe ---

namespace {

struct LaserScene {
  Rig rig;
  cv::Vec4d plane;  // truth, n.X = d
  std::vector<cv::Mat> images;
};

LaserScene laser_scene(size_t max_poses = 5) {
  LaserScene sc;
  sc.rig.image_size = {640, 480};
  sc.rig.left.K = cv::Matx33d(600, 0, 320, 0, 600, 240, 0, 0, 1);
  // A laser 100 mm left of the camera, its fan tilted towards the optical axis.
  cv::Vec3d n(1, 0.05, -0.35);
  n *= 1.0 / cv::norm(n);
  double d = n.dot(cv::Vec3d(-100, 0, 0));
  if (d < 0) {
    n = -n;
    d = -d;
  }
  sc.plane = {n[0], n[1], n[2], d};
  const double s = 4.0, x0 = -40, y0 = -40;  // texture: 4 px per mm, board frame origin offset
  const cv::Size tex_size(int((225 + 15 - x0) * s), int((150 + 15 - y0) * s));
  const std::vector<std::pair<cv::Vec3d, double>> poses = {
      {{0.30, 0.00, 0.00}, 430}, {{-0.30, 0.20, 0.00}, 470}, {{0.00, 0.40, 0.10}, 500},
      {{0.20, -0.30, 0.00}, 540}, {{-0.20, -0.25, 0.05}, 560}};
  for (const auto& [rvec, z] : poses) {
    if (sc.images.size() >= max_poses) break;
    cv::Matx33d Rb;
    cv::Rodrigues(rvec, Rb);
    const cv::Vec3d tb = cv::Vec3d(30, 0, z) - Rb * cv::Vec3d(100, 62.5, 0);
    cv::Mat tex(tex_size, CV_8UC3);
    for (int v = 0; v < tex.rows; ++v)
      for (int u = 0; u < tex.cols; ++u) {
        const double X = u / s + x0, Y = v / s + y0;
        const bool on_squares = X >= -25 && X < 225 && Y >= -25 && Y < 150;
        const int parity = (int(std::floor(X / 25)) + int(std::floor(Y / 25))) & 1;
        const double grey = on_squares && parity == 0 ? 60 : 180;
        const cv::Vec3d P = Rb * cv::Vec3d(X, Y, 0) + tb;
        const double dist = n.dot(P) - d;
        const double add = 70 * std::exp(-dist * dist / (2 * 0.6 * 0.6));
        tex.at<cv::Vec3b>(v, u) = cv::Vec3b(cv::saturate_cast<uchar>(grey), cv::saturate_cast<uchar>(grey),
                                            cv::saturate_cast<uchar>(grey + add));
      }
    cv::GaussianBlur(tex, tex, {0, 0}, 1.5);
    const cv::Matx33d M(Rb(0, 0), Rb(0, 1), tb[0], Rb(1, 0), Rb(1, 1), tb[1], Rb(2, 0), Rb(2, 1), tb[2]);
    const cv::Matx33d A(1 / s, 0, x0, 0, 1 / s, y0, 0, 0, 1);
    cv::Mat img;
    cv::warpPerspective(tex, img, cv::Mat(sc.rig.left.K * M * A), sc.rig.image_size, cv::INTER_LINEAR,
                        cv::BORDER_CONSTANT, cv::Scalar(100, 100, 100));
    sc.images.push_back(img);
  }
  return sc;
}

double normal_angle_deg(const cv::Vec4d& a, const cv::Vec4d& b) {
  const cv::Vec3d na(a[0], a[1], a[2]), nb(b[0], b[1], b[2]);
  return std::acos(std::min(1.0, std::abs(na.dot(nb)) / (cv::norm(na) * cv::norm(nb)))) * binocle::testing::kDeg;
}

}  // namespace

TEST(CalibrateLaser, RecoversRenderedPlaneWithinIssueTargets) {
  const LaserScene sc = laser_scene();
  TempDir tmp;
  std::vector<fs::path> files;
  for (size_t i = 0; i < sc.images.size(); ++i) {
    char name[32];
    std::snprintf(name, sizeof name, "laser%zu.png", i);
    files.push_back(tmp / name);
    cv::imwrite(files.back().string(), sc.images[i]);
  }
  calib::LaserOptions o;
  o.board.square = 25;
  const auto res = calib::calibrate_laser(files, sc.rig, o);
  EXPECT_EQ(res.report["poses"], 5);
  EXPECT_LT(normal_angle_deg(res.fit.plane, sc.plane), 0.1);  // issue #3: normal within 0.1 deg
  EXPECT_NEAR(res.fit.plane[3], sc.plane[3], 0.2);             // offset within 0.2 mm
  EXPECT_GT(res.fit.inliers, int(0.9 * res.fit.points));
  std::cout << "laser plane: normal error " << normal_angle_deg(res.fit.plane, sc.plane) << " deg, offset error "
            << res.fit.plane[3] - sc.plane[3] << " mm, rms " << res.fit.rms << " mm\n";
}

TEST(CalibrateLaser, RobustPlaneFitIgnoresOutliers) {
  cv::RNG rng(9);
  const cv::Vec3d n = cv::normalize(cv::Vec3d(0.2, -0.9, 0.3));
  const double d = 250;
  std::vector<cv::Point3d> pts;
  for (int i = 0; i < 400; ++i) {
    const cv::Vec3d u = cv::normalize(n.cross(cv::Vec3d(0, 0, 1))), v = n.cross(u);
    const cv::Vec3d p = n * d + u * rng.uniform(-200.0, 200.0) + v * rng.uniform(-200.0, 200.0) + n * rng.gaussian(0.05);
    pts.emplace_back(p);
  }
  for (int i = 0; i < 100; ++i) pts.emplace_back(rng.uniform(-300.0, 300.0), rng.uniform(-300.0, 300.0), rng.uniform(0.0, 600.0));
  const auto f = calib::fit_plane_robust(pts, 0.5, 500, 1);
  EXPECT_LT(normal_angle_deg(f.plane, {n[0], n[1], n[2], d}), 0.01);
  EXPECT_NEAR(f.plane[3], d, 0.02);
  EXPECT_GE(f.inliers, 400);
  EXPECT_LT(f.inliers, 410);
}

TEST(CalibrateLaser, CliWritesPlaneIntoRigAndFailsWithoutLine) {
  TempDir tmp;
  const LaserScene sc = laser_scene(3);
  fs::create_directories(tmp / "on");
  fs::create_directories(tmp / "off");
  for (size_t i = 0; i < sc.images.size(); ++i) {
    char name[32];
    std::snprintf(name, sizeof name, "p%zu.png", i);
    cv::imwrite((tmp / "on" / name).string(), sc.images[i]);
    cv::Mat grey;  // the same views without the laser colour
    cv::cvtColor(sc.images[i], grey, cv::COLOR_BGR2GRAY);
    cv::cvtColor(grey, grey, cv::COLOR_GRAY2BGR);
    cv::imwrite((tmp / "off" / name).string(), grey);
  }
  save_rig(tmp / "rig.yaml", sc.rig);
  auto r = run_tool("binocle-calibrate", {"laser", "--rig", (tmp / "rig.yaml").string(), "--images",
                                          (tmp / "on").string(), "--cols", "9", "--rows", "6", "--square", "25",
                                          "-o", (tmp / "out.yaml").string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json rep = json::parse(r.out);
  EXPECT_EQ(rep["format"], "binocle.laser_calibration/1");
  const Rig out = load_rig(tmp / "out.yaml");
  ASSERT_EQ(out.laser_planes.rows, 1);
  const cv::Vec4d pl(out.laser_planes.at<double>(0, 0), out.laser_planes.at<double>(0, 1),
                     out.laser_planes.at<double>(0, 2), out.laser_planes.at<double>(0, 3));
  EXPECT_LT(normal_angle_deg(pl, sc.plane), 0.1);
  r = run_tool("binocle-calibrate", {"-q", "laser", "--rig", (tmp / "rig.yaml").string(), "--images",
                                     (tmp / "off").string(), "--cols", "9", "--rows", "6", "--square", "25", "-o",
                                     (tmp / "bad.yaml").string()});
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_EQ(r.exit_code, 4) << r.err;
  EXPECT_NE(r.err.find("the laser line was found on 0 board poses"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(tmp / "bad.yaml"));
}

// --dump-config with non-default flags, fed back with --config, calibrates to the same rig and
// report as the flags did (but for the rig's provenance and the report's meta); a flag beside
// --config wins; an unknown key is bad input naming the file and the key. (plumb_bob: with
// --model rational two runs of the same command differ in the 9th digit, OpenCV's doing.)
TEST(CalibrateCli, DumpedConfigReplaysToTheSameRigAndReport) {
  if (!binocle::testing::have_opencv_data()) GTEST_SKIP() << "opencv-doc images not installed";
  TempDir tmp;
  copy_opencv_pairs(tmp / "in", {"01", "02", "03", "04", "05", "06"});
  const std::vector<std::string> io = {"stereo", "--left", (tmp / "in" / "left").string(), "--right",
                                       (tmp / "in" / "right").string(), "--cols", "9", "--rows", "6", "--square", "1"};
  const std::vector<std::string> options = {"--no-saddle-fit", "--outlier-k", "2.5", "--hold-out", "03",
                                            "--subpix-blur", "1.0", "--alpha", "0.5", "--min-views", "4"};
  auto flags = io;
  flags.insert(flags.end(), options.begin(), options.end());
  auto dump_args = flags;
  dump_args.insert(dump_args.end(), {"-o", "x.yaml", "--dump-config"});
  const auto dump = run_tool("binocle-calibrate", dump_args);
  ASSERT_EQ(dump.exit_code, 0) << dump.err;
  const json cfg = json::parse(dump.out);
  EXPECT_EQ(cfg["detect"]["subpix_blur_sigma"], 1.0);
  EXPECT_EQ(cfg["hold_out"], json::array({"03"}));
  EXPECT_EQ(cfg["detect"]["saddle_fit"], false);
  const fs::path cfg_file = tmp / "calib.json";
  std::ofstream(cfg_file) << dump.out;

  auto run_a = flags;
  run_a.insert(run_a.end(), {"-o", (tmp / "a" / "rig.yaml").string(), "--report", (tmp / "a" / "report.json").string()});
  auto run_b = io;
  run_b.insert(run_b.end(), {"--config", cfg_file.string(), "-o", (tmp / "b" / "rig.yaml").string(), "--report",
                             (tmp / "b" / "report.json").string()});
  const auto a = run_tool("binocle-calibrate", run_a);
  ASSERT_EQ(a.exit_code, 0) << a.err;
  const auto b = run_tool("binocle-calibrate", run_b);
  ASSERT_EQ(b.exit_code, 0) << b.err;
  auto fa = binocle::testing::files_without_run_names(tmp / "a");
  auto fb = binocle::testing::files_without_run_names(tmp / "b");
  ASSERT_EQ(fa.size(), 2u);
  EXPECT_EQ(fa["rig.yaml"], fb["rig.yaml"]);
  json ra = json::parse(fa["report.json"]), rb = json::parse(fb["report.json"]);
  EXPECT_TRUE(ra.contains("held_out")) << fa["report.json"].substr(0, 300);
  ra.erase("rig");  // the output's name
  rb.erase("rig");
  EXPECT_EQ(ra.dump(), rb.dump());

  auto wins = io;
  wins.insert(wins.end(), {"--config", cfg_file.string(), "--outlier-k", "4", "-o", "x.yaml", "--dump-config"});
  const auto w = run_tool("binocle-calibrate", wins);
  ASSERT_EQ(w.exit_code, 0) << w.err;
  EXPECT_EQ(json::parse(w.out)["outlier_k"], 4.0);
  EXPECT_EQ(json::parse(w.out)["detect"]["subpix_blur_sigma"], 1.0);
  std::ofstream(cfg_file) << R"({"board": {"colz": 9}})";
  auto bad = io;
  bad.insert(bad.end(), {"--config", cfg_file.string(), "-o", (tmp / "c.yaml").string()});
  const auto r = run_tool("binocle-calibrate", bad);
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find(cfg_file.string() + ": unknown key 'board.colz'"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(tmp / "c.yaml"));
}
