// binocle-calibrate (the real binary) on rendered calibration sets, against the simulator's true
// rig (issue #3 acceptance, simulated part): chessboard_stereo, charuco_stereo (with partial
// views), circles_stereo (asymmetric grid), and the laser plane on laser_board. Each set is
// rendered once (4 x 4 samples, sensor noise on) and calibrated once.
#include <gtest/gtest.h>

#include <cmath>
#include <iostream>
#include <map>
#include <memory>

#include <opencv2/calib3d.hpp>
#include <opencv2/core/utility.hpp>

#include "binocle/calibration.hpp"
#include "binocle/dataset.hpp"
#include "binocle/rig.hpp"
#include "binocle/synth.hpp"
#include "testing.hpp"

using namespace binocle;
using binocle::testing::run_tool;
using binocle::testing::TempDir;

namespace {

// A rendered scene, kept for the whole test program (rendered on first use).
const fs::path& rendered(const std::string& scene, int frames = -1) {
  static std::map<std::string, std::unique_ptr<TempDir>> sets;
  auto& dir = sets[scene];
  if (!dir) {
    cv::setNumThreads(2);
    dir = std::make_unique<TempDir>();
    const auto sim = synth::Simulator::from_file(
        binocle::testing::source_dir() / "data" / "scenes" / (scene + ".yaml"), 1);
    const auto t0 = cv::getTickCount();
    sim.write_dataset(dir->path(), frames);
    std::cout << "[ measured ] rendered " << scene << " (" << (frames < 0 ? sim.frame_count() : frames) << " frames) in "
              << double(cv::getTickCount() - t0) / cv::getTickFrequency() << " s\n";
  }
  return dir->path();
}

struct StereoRun {
  int exit_code = -1;
  std::string err;
  json report;
  Rig truth, got;
};

StereoRun calibrate_stereo(const std::string& scene, const std::vector<std::string>& board_args, int frames = -1) {
  const fs::path& d = rendered(scene, frames);
  static int n = 0;
  const fs::path out = d / ("calibrated" + std::to_string(n++) + ".yaml");
  std::vector<std::string> args{"stereo", "--left", (d / "left").string(), "--right", (d / "right").string(),
                                "-o", out.string()};
  args.insert(args.end(), board_args.begin(), board_args.end());
  const auto r = run_tool("binocle-calibrate", args);
  StereoRun s;
  s.exit_code = r.exit_code;
  s.err = r.err;
  if (r.exit_code != 0) return s;
  s.report = json::parse(r.out);
  s.truth = load_rig(d / "rig.yaml");
  s.got = load_rig(out);
  return s;
}

// The issue's figures: fx, fy within 0.2 %, cx, cy within 0.5 px, baseline within 0.2 %,
// rotation within 0.05 deg, corner-distance validation within 0.3 %.
void expect_issue_targets(const StereoRun& s, const std::string& what) {
  ASSERT_EQ(s.exit_code, 0) << s.err;
  const Camera* cams[2][2] = {{&s.truth.left, &*s.truth.right}, {&s.got.left, &*s.got.right}};
  for (int c = 0; c < 2; ++c) {
    const Camera &t = *cams[0][c], &g = *cams[1][c];
    const char* name = c == 0 ? "left" : "right";
    const double efx = (g.fx() / t.fx() - 1) * 100, efy = (g.fy() / t.fy() - 1) * 100;
    const double ecx = g.cx() - t.cx(), ecy = g.cy() - t.cy();
    EXPECT_LT(std::abs(efx), 0.2) << what << " " << name << " fx";
    EXPECT_LT(std::abs(efy), 0.2) << what << " " << name << " fy";
    EXPECT_LT(std::abs(ecx), 0.5) << what << " " << name << " cx";
    EXPECT_LT(std::abs(ecy), 0.5) << what << " " << name << " cy";
    std::cout << "[ measured ] " << what << " " << name << ": fx " << efx << " %, fy " << efy << " %, cx " << ecx
              << " px, cy " << ecy << " px\n";
  }
  const double eb = (s.got.baseline_mm() / s.truth.baseline_mm() - 1) * 100;
  const double er = binocle::testing::rotation_angle_deg(s.got.R, s.truth.R);
  const json& cv = s.report["calibration_views"];
  const double sp = cv["spacing_error_pct"].get<double>();
  EXPECT_LT(std::abs(eb), 0.2) << what << " baseline";
  EXPECT_LT(er, 0.05) << what << " rotation";
  EXPECT_LE(std::abs(sp), 0.3) << what << " corner-distance validation";
  std::cout << "[ measured ] " << what << ": baseline " << eb << " %, rotation " << er << " deg, corner spacing "
            << sp << " %, RMS " << s.report["rms_px"] << " px over " << cv["views"] << " views\n";
}

}  // namespace

const std::vector<std::string> kChessboardArgs{"--cols", "9", "--rows", "6", "--square", "25"};

// Corner error against the truth pixels over a rendered chessboard or ChArUco set (both cameras;
// ChArUco corners matched by id).
struct CornerError {
  double rms = 0;      // px
  double locking = 0;  // mean x error at sub-pixel phase 1/8..3/8 minus that at 5/8..7/8, px
  int corners = 0;
};
CornerError corner_error(const fs::path& dir, const calib::Board& board, const calib::DetectOptions& o) {
  const bool charuco = board.pattern == calib::Pattern::charuco;
  double se = 0, lo = 0, hi = 0;
  int nlo = 0, nhi = 0;
  CornerError c;
  for (const auto& left_file : list_images((dir / "left").string())) {
    const json t = read_json(dir / "truth" / (left_file.stem().string() + ".json"));
    for (const char* cam : {"left", "right"}) {
      calib::Detection d = calib::detect_board(read_image(dir / cam / left_file.filename(), 1), board, o);
      EXPECT_TRUE(d.found) << left_file << " " << cam;
      if (!d.found) continue;
      std::map<int, cv::Point2d> truth;  // id -> pixel
      int k = 0;
      for (const auto& p : t[charuco ? "charuco" : "chessboard"][cam]) {
        if (charuco) truth[p[0].get<int>()] = {p[1].get<double>(), p[2].get<double>()};
        else truth[k++] = {p[0].get<double>(), p[1].get<double>()};
      }
      // OpenCV may return the chessboard corners in reverse order.
      if (!charuco && cv::norm(cv::Point2d(d.points.front()) - truth[0]) >
                          cv::norm(cv::Point2d(d.points.back()) - truth[0]))
        std::reverse(d.points.begin(), d.points.end());
      for (size_t j = 0; j < d.points.size(); ++j) {
        const auto it = truth.find(d.ids[j]);
        EXPECT_NE(it, truth.end()) << "corner id " << d.ids[j] << " is not inside " << left_file << " " << cam;
        if (it == truth.end()) continue;
        const cv::Point2d e = cv::Point2d(d.points[j]) - it->second;
        se += e.dot(e);
        ++c.corners;
        const double phase = it->second.x - std::floor(it->second.x);
        if (phase >= 0.125 && phase < 0.375) lo += e.x, ++nlo;
        if (phase >= 0.625 && phase < 0.875) hi += e.x, ++nhi;
      }
    }
  }
  if (c.corners) c.rms = std::sqrt(se / c.corners);
  if (nlo && nhi) c.locking = lo / nlo - hi / nhi;
  return c;
}

void print_corner_error(const std::string& what, const CornerError& c) {
  std::cout << "[ measured ] " << what << " corners vs truth: " << c.rms << " px RMS, locking " << c.locking
            << " px over " << c.corners << " corners\n";
}

// Corners on chessboard_stereo's 40 rendered images against the truth pixels. cornerSubPix on the
// raw image is pixel-locked (corners pulled towards pixel boundaries; 0.067 px RMS, the same with
// sensor noise off, so not noise, and zero-mean in every view, so not a tilt bias); on the 1.5 px
// blurred image 0.036 px; with the saddle-model fit (the default) 0.015 px.
TEST(CalibrateRendered, ChessboardCornersMatchTruthWithoutPixelLocking) {
  const fs::path& d = rendered("chessboard_stereo");
  const calib::Board board{calib::Pattern::chessboard, 9, 6, 25.0};
  calib::DetectOptions raw, blurred;
  raw.subpix_blur_sigma = 0;
  raw.saddle_fit = blurred.saddle_fit = false;
  const CornerError r = corner_error(d, board, raw), b = corner_error(d, board, blurred), f = corner_error(d, board, {});
  print_corner_error("chessboard raw cornerSubPix", r);
  print_corner_error("chessboard blurred cornerSubPix", b);
  print_corner_error("chessboard saddle fit (default)", f);
  EXPECT_EQ(f.corners, 40 * 54);
  EXPECT_LT(b.rms, 0.7 * r.rms);
  EXPECT_LT(f.rms, 0.025);
  EXPECT_LT(std::abs(f.locking), 0.1 * std::abs(r.locking));
}

// The same on charuco_stereo (partial views included; ids matched to the truth ids): OpenCV's
// corners re-refined by cornerSubPix 0.078 px RMS, pixel-locked; with the saddle fit 0.022 px.
TEST(CalibrateRendered, CharucoCornersMatchTruthWithoutPixelLocking) {
  const fs::path& d = rendered("charuco_stereo");
  calib::Board board{calib::Pattern::charuco, 8, 6, 30.0};
  board.marker = 18.0;
  calib::DetectOptions no_fit;
  no_fit.saddle_fit = false;
  const CornerError n = corner_error(d, board, no_fit), f = corner_error(d, board, {});
  print_corner_error("charuco cornerSubPix", n);
  print_corner_error("charuco saddle fit (default)", f);
  EXPECT_EQ(f.corners, n.corners);
  EXPECT_LT(f.rms, 0.03);
  EXPECT_LT(std::abs(f.locking), 0.1 * std::abs(n.locking));
}

// Every figure from chessboard_stereo (20 views), principal point included. With cornerSubPix on
// the raw image cx, cy missed 0.5 px (left cx +0.54, right cy +0.62 px), from pixel locking (see
// above), not a tilt bias. Measured now: cx +0.05 / -0.01 px, cy -0.04 / +0.00 px (left / right).
// These are statistical at heart: 25 calibrations from the truth corners plus i.i.d. noise of the
// raw 0.067 px RMS scatter cx by 0.70 / 0.62 px RMS (0.38 / 0.33 px at the blurred 0.036 px).
TEST(CalibrateRendered, ChessboardStereoMeetsAllIssueTargets) {
  const StereoRun s = calibrate_stereo("chessboard_stereo", kChessboardArgs);
  expect_issue_targets(s, "chessboard");
  if (s.exit_code == 0) {
    EXPECT_EQ(s.report["images"]["pairs_used"], 20);
  }
}

const std::vector<std::string> kCharucoArgs{"--pattern", "charuco", "--cols",   "8",           "--rows", "6",
                                            "--square",  "30",      "--marker", "18", "--dict", "DICT_4X4_50"};

// Every figure from charuco_stereo (partial views included, not dropped). Before the saddle fit
// cx missed by -2.11 / -1.84 px: no id -> board-point mistake and no pixel-centre offset (corners
// matched by id are zero-mean against the truth in every view), but pixel-locked corners (0.078 px
// RMS), whose spatially structured error weighs far more than noise would: frame 8 (tilt 12 deg)
// alone moved cx by 1.3 px. Measured now: cx -0.02 / -0.14 px, cy -0.15 / -0.38 px, rotation
// 0.021 deg; the report's own 1-sigma of cx is ~0.4 px, so the margin in cy is statistical.
TEST(CalibrateRendered, CharucoStereoMeetsAllIssueTargets) {
  const StereoRun s = calibrate_stereo("charuco_stereo", kCharucoArgs);
  expect_issue_targets(s, "charuco");
  if (s.exit_code == 0) {
    EXPECT_GE(s.report["images"]["pairs_used"].get<int>(), 19);  // partial views are used, not dropped
  }
}

// Circle centres are located to ~0.02 px (blob centroids), so 12 of the 20 views suffice.
TEST(CalibrateRendered, CirclesStereoMeetsIssueTargets) {
  const StereoRun s =
      calibrate_stereo("circles_stereo", {"--pattern", "circles", "--cols", "4", "--rows", "11", "--square", "20"}, 12);
  expect_issue_targets(s, "circles");
  if (s.exit_code == 0) {
    EXPECT_EQ(s.report["images"]["pairs_used"], 12);
  }
}

// binocle-calibrate laser on the rendered laser_board images (laser on; board pose from the same
// images, the scene's true rig) recovers the scene's laser plane: normal within 0.1 deg, offset
// within 0.2 mm.
TEST(CalibrateRendered, LaserBoardPlaneMeetsIssueTargets) {
  const fs::path& d = rendered("laser_board");
  const Rig truth = load_rig(d / "rig.yaml");
  ASSERT_EQ(truth.laser_planes.rows, 1);
  const auto r = run_tool("binocle-calibrate", {"laser", "--rig", (d / "rig.yaml").string(), "--images",
                                                (d / "left").string(), "--cols", "9", "--rows", "6", "--square",
                                                "25", "-o", (d / "laser_rig.yaml").string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const Rig got = load_rig(d / "laser_rig.yaml");
  ASSERT_EQ(got.laser_planes.rows, 1);
  const cv::Vec3d nt(truth.laser_planes.ptr<double>(0)), ng(got.laser_planes.ptr<double>(0));
  const double angle = std::acos(std::min(1.0, std::abs(nt.dot(ng)) / (cv::norm(nt) * cv::norm(ng)))) * binocle::testing::kDeg;
  const double offset = got.laser_planes.at<double>(0, 3) - truth.laser_planes.at<double>(0, 3);
  EXPECT_LT(angle, 0.1);
  EXPECT_LT(std::abs(offset), 0.2);
  const json rep = json::parse(r.out);
  EXPECT_GE(rep["poses"].get<int>(), 6);
  std::cout << "[ measured ] laser plane: normal " << angle << " deg, offset " << offset << " mm, " << rep["inliers"]
            << " of " << rep["points"] << " points inliers over " << rep["poses"] << " poses, RMS " << rep["rms"]
            << " mm\n";
}
