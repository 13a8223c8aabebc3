// ROS camera_info in: a rig exported as a camera_info pair and imported again is the same rig
// (intrinsics, distortion, extrinsics recovered from R and P, rectification maps), for plumb_bob and
// rational_polynomial, horizontal and vertical pairs; pairs without extrinsics are refused.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "binocle/calibration.hpp"
#include "binocle/camera_info.hpp"
#include "binocle/error.hpp"
#include "binocle/rig.hpp"
#include "schema.hpp"
#include "testing.hpp"

using namespace binocle;
using binocle::testing::run_tool;

namespace {

// A rig as a calibration gives it: different intrinsics per camera, distortion, a rotation of a
// few degrees between the cameras and a baseline with off-axis components.
Rig drawn_rig(DistortionModel model, bool vertical) {
  Rig rig;
  rig.image_size = {640, 480};
  rig.model = model;
  rig.left.K = cv::Matx33d(702.3, 0, 318.4, 0, 699.8, 243.1, 0, 0, 1);
  rig.right = Camera{cv::Matx33d(695.1, 0, 325.9, 0, 693.7, 236.2, 0, 0, 1), {}};
  if (model == DistortionModel::rational) {
    rig.left.D = (cv::Mat_<double>(1, 8) << -0.21, 0.08, 0.0011, -0.0007, 0.01, 0.02, -0.005, 0.003);
    rig.right->D = (cv::Mat_<double>(1, 8) << -0.19, 0.06, -0.0004, 0.0009, -0.004, 0.015, 0.002, -0.001);
  } else {
    rig.left.D = (cv::Mat_<double>(1, 5) << -0.21, 0.08, 0.0011, -0.0007, 0.01);
    rig.right->D = (cv::Mat_<double>(1, 5) << -0.19, 0.06, -0.0004, 0.0009, -0.004);
  }
  cv::Mat R;
  cv::Rodrigues(cv::Vec3d(0.021, -0.034, 0.012), R);  // 2.3 deg
  rig.R = cv::Matx33d(R);
  rig.T = vertical ? cv::Vec3d(1.7, -98.5, 2.2) : cv::Vec3d(-119.6, 2.4, -1.5);
  rig.update_essential();
  rig.compute_rectification(0);
  return rig;
}

void write(const fs::path& p, const std::string& text) { std::ofstream(p) << text; }

double rotation_deg(const cv::Matx33d& a, const cv::Matx33d& b) { return binocle::testing::rotation_angle_deg(a, b); }

// Maps of the rectification (float, px): the largest difference in units of the float's last place
// (the maps are computed in double and rounded to float: 12-digit files may flip a rounding).
double max_map_difference_ulp(const Rig& a, const Rig& b) {
  double worst = 0;
  for (int side = 0; side < 2; ++side) {
    cv::Mat ma[2], mb[2];
    const Camera& ca = side ? *a.right : a.left;
    const Camera& cb = side ? *b.right : b.left;
    cv::initUndistortRectifyMap(cv::Mat(ca.K), ca.D, side ? a.R2 : a.R1, side ? a.P2 : a.P1, a.image_size, CV_32FC1,
                                ma[0], ma[1]);
    cv::initUndistortRectifyMap(cv::Mat(cb.K), cb.D, side ? b.R2 : b.R1, side ? b.P2 : b.P1, b.image_size, CV_32FC1,
                                mb[0], mb[1]);
    for (int k = 0; k < 2; ++k)
      for (int i = 0; i < int(ma[k].total()); ++i) {
        const float x = ma[k].at<float>(i), y = mb[k].at<float>(i);
        const float ulp = std::nextafter(std::abs(x), INFINITY) - std::abs(x);
        worst = std::max(worst, double(std::abs(x - y)) / ulp);
      }
  }
  return worst;
}

void expect_same_rig(const Rig& a, const Rig& b) {
  ASSERT_TRUE(b.is_stereo());
  EXPECT_EQ(b.image_size, a.image_size);
  EXPECT_EQ(b.model, a.model);
  // The files keep 12 significant digits.
  for (const auto& [ca, cb] : {std::pair{a.left, b.left}, std::pair{*a.right, *b.right}}) {
    EXPECT_LT(cv::norm(ca.K - cb.K, cv::NORM_INF), 1e-8);
    ASSERT_EQ(ca.D.total(), cb.D.total());
    EXPECT_LT(cv::norm(ca.D, cb.D, cv::NORM_INF), 1e-12);
  }
  EXPECT_LT(rotation_deg(a.R, b.R), 1e-8);
  EXPECT_LT(cv::norm(a.T - b.T), 1e-7) << "T " << b.T << " vs " << a.T;
  EXPECT_NEAR(b.baseline_mm(), a.baseline_mm(), 1e-7);
  for (const auto& [ma, mb] : {std::pair{a.R1, b.R1}, std::pair{a.R2, b.R2}, std::pair{a.P1, b.P1},
                               std::pair{a.P2, b.P2}})
    EXPECT_LT(cv::norm(ma, mb, cv::NORM_INF), 1e-7);
  // Q as cv::stereoRectify's (relative: its last row is ~1/B).
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j)
      EXPECT_NEAR(b.Q.at<double>(i, j), a.Q.at<double>(i, j), 1e-9 * std::max(1.0, std::abs(a.Q.at<double>(i, j))))
          << "Q(" << i << "," << j << ")";
  EXPECT_LE(max_map_difference_ulp(a, b), 1.0);
  // The extrinsics are recovered, not only copied: rectifying the imported R, T gives the files' R1, R2.
  Rig again = b;
  again.compute_rectification(0);
  EXPECT_LT(rotation_deg(cv::Matx33d(again.R1), cv::Matx33d(a.R1)), 1e-7);
  EXPECT_LT(rotation_deg(cv::Matx33d(again.R2), cv::Matx33d(a.R2)), 1e-7);
}

}  // namespace

TEST(ImportRos, ExportedPairImportsToTheSameRig) {
  binocle::testing::TempDir tmp;
  for (const auto model : {DistortionModel::plumb_bob, DistortionModel::rational})
    for (const bool vertical : {false, true}) {
      SCOPED_TRACE(to_string(model) + (vertical ? " vertical" : " horizontal"));
      const Rig rig = drawn_rig(model, vertical);
      write(tmp / "l.yaml", ros_camera_info(rig, false, "left"));
      write(tmp / "r.yaml", ros_camera_info(rig, true, "right"));
      const auto l = load_ros_camera_info(tmp / "l.yaml");
      EXPECT_EQ(l.camera_name, "left");
      EXPECT_EQ(l.distortion_model, model == DistortionModel::rational ? "rational_polynomial" : "plumb_bob");
      expect_same_rig(rig, rig_from_ros_camera_info(l, load_ros_camera_info(tmp / "r.yaml")));
    }
}

// A file as ROS's camera_calibration_parsers writes it (no comment, no %YAML directive, 4 plumb_bob
// coefficients): the rectified pair of the file, hand-checked: R identity, Tx = -fx' * 0.1 m.
TEST(ImportRos, PlainRosFilesAndTheirAnalyticExtrinsics) {
  binocle::testing::TempDir tmp;
  auto info = [](const std::string& name, double tx) {
    return "image_width: 640\nimage_height: 480\ncamera_name: " + name +
           "\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [700, 0, 320, 0, 700, 240, 0, 0, 1]\n"
           "distortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 4\n  data: [0.1, -0.2, 0, 0]\n"
           "rectification_matrix:\n  rows: 3\n  cols: 3\n  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n"
           "projection_matrix:\n  rows: 3\n  cols: 4\n  data: [700, 0, 320, " +
           std::to_string(tx) + ", 0, 700, 240, 0, 0, 0, 1, 0]\n";
  };
  write(tmp / "l.yaml", info("narrow_stereo/left", 0));
  write(tmp / "r.yaml", info("narrow_stereo/right", -70));
  const Rig rig = rig_from_ros_camera_info(load_ros_camera_info(tmp / "l.yaml"),
                                                  load_ros_camera_info(tmp / "r.yaml"));
  EXPECT_EQ(rig.left.D.total(), 5u);  // k3 = 0 added
  EXPECT_EQ(rig.left.D.at<double>(4), 0);
  EXPECT_LT(rotation_deg(rig.R, cv::Matx33d::eye()), 1e-12);
  EXPECT_NEAR(rig.T[0], -100.0, 1e-9);  // mm
  EXPECT_NEAR(rig.T[1], 0, 1e-12);
  EXPECT_NEAR(rig.depth_from_disparity(70.0), 1000.0, 1e-9);  // Z = f B / d
}

TEST(ImportRos, PairsWithoutExtrinsicsOrNotOfOnePairAreBadInput) {
  binocle::testing::TempDir tmp;
  const Rig rig = drawn_rig(DistortionModel::plumb_bob, false);
  const std::string l = ros_camera_info(rig, false, "left"), r = ros_camera_info(rig, true, "right");
  write(tmp / "l.yaml", l);
  write(tmp / "r.yaml", r);
  // An unrectified pair (what a mono calibration exports): R = I and P = [K | 0] in both files.
  Rig mono_left = rig, mono_right = rig;
  mono_left.right.reset();
  mono_right.right.reset();
  mono_right.left = *rig.right;
  write(tmp / "ul.yaml", ros_camera_info(mono_left, false, "left"));
  write(tmp / "ur.yaml", ros_camera_info(mono_right, false, "right"));
  auto message = [&](const std::string& a, const std::string& b) -> std::string {
    try {
      rig_from_ros_camera_info(load_ros_camera_info(tmp / a), load_ros_camera_info(tmp / b));
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ExitCode::bad_input);
      return e.what();
    }
    return "no error";
  };
  EXPECT_NE(message("ul.yaml", "ur.yaml").find("extrinsics are missing"), std::string::npos);
  EXPECT_NE(message("ul.yaml", "ur.yaml").find("unrectified"), std::string::npos);
  EXPECT_NE(message("l.yaml", "l.yaml").find("extrinsics are missing"), std::string::npos);
  // A right file of another pair (other rectified intrinsics).
  const Rig other = drawn_rig(DistortionModel::plumb_bob, true);
  write(tmp / "o.yaml", ros_camera_info(other, true, "right"));
  EXPECT_NE(message("l.yaml", "o.yaml").find("not one rectified pair"), std::string::npos);
  // Malformed files name the file and the key.
  auto broken = [&](const std::string& name, const std::string& from, const std::string& to) {
    std::string t = l;
    const size_t at = t.find(from);
    ASSERT_NE(at, std::string::npos) << from;
    t.replace(at, from.size(), to);
    write(tmp / name, t);
  };
  broken("b1.yaml", "projection_matrix", "projection_matrx");
  EXPECT_NE(message("b1.yaml", "r.yaml").find("b1.yaml: missing key 'projection_matrix'"), std::string::npos);
  broken("b2.yaml", "distortion_model: plumb_bob", "distortion_model: kannala");
  EXPECT_NE(message("b2.yaml", "r.yaml").find("b2.yaml: distortion_model 'kannala'"), std::string::npos);
  broken("b3.yaml", "image_width: 640", "image_width: 320");
  EXPECT_NE(message("b3.yaml", "r.yaml").find("image sizes differ"), std::string::npos);
  EXPECT_NE(message("none.yaml", "r.yaml").find("none.yaml: no such file"), std::string::npos);
  // What fuzz_camera_info found: a root that is no mapping (OpenCV asserted), block sequences (some
  // kept OpenCV's parser busy for minutes), garbage its parser throws std:: errors on.
  for (const auto& [text, expect] : std::vector<std::pair<std::string, std::string>>{
           {"-E", "x.yaml: line 1: a block sequence"},
           {"image_width: 640\ndata:\n  - 1\n  - 2\n", "x.yaml: line 3: a block sequence"},
           {"---\n42\n", "x.yaml: malformed YAML: parse"},
           {"[1, 2]\n", "x.yaml: the document is not a map of keys (expected camera_info YAML)"},
           {"", "x.yaml: the document is not a map of keys (expected camera_info YAML)"}}) {
    try {
      parse_ros_camera_info(text, "x.yaml");
      ADD_FAILURE() << text;
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ExitCode::bad_input);
      EXPECT_NE(std::string(e.what()).find(expect), std::string::npos) << e.what();
    }
  }
}

// The tools: export-ros of a rig file, import-ros of the pair, the same rig; errors are exit 3.
TEST(ImportRosCli, ExportThenImportRoundTripAndMissingExtrinsicsExit3) {
  binocle::testing::TempDir tmp;
  const Rig rig = drawn_rig(DistortionModel::rational, false);
  save_rig(tmp / "rig.yaml", rig);
  auto ex = run_tool("binocle-calibrate", {"export-ros", (tmp / "rig.yaml").string(), "-o", (tmp / "ros").string()});
  ASSERT_EQ(ex.exit_code, 0) << ex.err;
  auto im = run_tool("binocle-calibrate", {"import-ros", (tmp / "ros/left.yaml").string(),
                                           (tmp / "ros/right.yaml").string(), "-o", (tmp / "back.yaml").string()});
  ASSERT_EQ(im.exit_code, 0) << im.err;
  const auto rep = binocle::testing::parse_records(im.out);
  ASSERT_EQ(rep.size(), 1u);
  EXPECT_EQ(rep[0]["format"], "binocle.import_ros/1");
  const auto problems = binocle::testing::schema_problems(binocle::testing::load_schema("import_ros"), rep[0]);
  EXPECT_TRUE(problems.empty()) << problems.front();
  EXPECT_NEAR(rep[0]["baseline_mm"].get<double>(), rig.baseline_mm(), 1e-7);
  cv::Vec3d rv;
  cv::Rodrigues(cv::Mat(rig.R), rv);
  EXPECT_NEAR(rep[0]["rotation_deg"].get<double>(), cv::norm(rv) * 180 / M_PI, 1e-7);
  expect_same_rig(rig, load_rig(tmp / "back.yaml"));

  // Both files of one camera: no baseline.
  auto bad = run_tool("binocle-calibrate", {"import-ros", (tmp / "ros/left.yaml").string(),
                                            (tmp / "ros/left.yaml").string(), "-o", (tmp / "bad.yaml").string()});
  EXPECT_EQ(bad.exit_code, 3) << bad.err;
  EXPECT_NE(bad.err.find("extrinsics are missing"), std::string::npos) << bad.err;
  EXPECT_EQ(std::count(bad.err.begin(), bad.err.end(), '\n'), 1) << bad.err;
  EXPECT_FALSE(fs::exists(tmp / "bad.yaml"));
  EXPECT_TRUE(bad.out.empty());
  // A mono rig has nothing to export.
  Rig mono = rig;
  mono.right.reset();
  save_rig(tmp / "mono.yaml", mono);
  auto ex2 = run_tool("binocle-calibrate", {"export-ros", (tmp / "mono.yaml").string(), "-o", (tmp / "ros2").string()});
  EXPECT_EQ(ex2.exit_code, 3) << ex2.err;
}
