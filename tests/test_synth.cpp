// The simulator against analytic truth and OpenCV: projection of known points, plane depth and
// disparity, laser stripe centre lines, chessboard corners and stereo calibration, bad scenes,
// determinism and the CLI's dataset layout.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <iomanip>
#include <map>
#include <sstream>

#include <opencv2/aruco/charuco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>

#include "binocle/calibration.hpp"
#include "binocle/dataset.hpp"
#include "binocle/error.hpp"
#include "binocle/rectify.hpp"
#include "binocle/rig.hpp"
#include "binocle/synth.hpp"
#include "binocle/synth_scene.hpp"
#include "testing.hpp"

using namespace binocle;
using binocle::testing::TempDir;
using binocle::testing::run_tool;
using synth::Simulator;

namespace {

fs::path scene_path(const std::string& name) { return binocle::testing::source_dir() / "data" / "scenes" / (name + ".yaml"); }

void write_file(const fs::path& p, const std::string& text) { std::ofstream(p) << text; }

double worst_of(const std::vector<double>& v) { return v.empty() ? 0.0 : *std::max_element(v.begin(), v.end()); }

// A small stereo rig with real distortion, shared by the hand-made test scenes.
const char* kRig = R"(
rig:
  image_width: 320
  image_height: 240
  left: { fx: 350.0, fy: 351.0, cx: 161.0, cy: 119.0, dist: [ -0.2, 0.05, 0.001, -0.0005, 0.0 ] }
  right: { fx: 352.0, fy: 352.5, cx: 158.5, cy: 121.0, dist: [ -0.18, 0.04, -0.0008, 0.0006, 0.0 ] }
  baseline_mm: 120.0
  right_rotation_deg: [ 0.5, -1.0, 0.3 ]
  sensor: { noise_sigma: 0.0, shot_gain: 0.0, ambient: 1.0, headlight: 0.0 }
)";

}  // namespace

TEST(Synth, RayTablesReprojectToTheirSamples) {
  TempDir tmp;
  write_file(tmp / "s.yaml", std::string("%YAML:1.0\n---\n") + kRig +
                                 "materials:\n  - { name: m, type: plain }\nobjects:\n"
                                 "  - { kind: quad, name: q, material: m, frame: camera, center_mm: [ 0.0, 0.0, 1000.0 ], "
                                 "size_mm: [ 100.0, 100.0 ] }\n");
  const Simulator sim = Simulator::from_file(tmp / "s.yaml");
  EXPECT_LT(sim.ray_table_error_px(), 1e-4);
}

namespace {

// Small bright Gaussian dots (quads facing the camera) at known 3D points of the left camera
// frame, rendered through `rig`: per dot inside both images, the distance (px) of its intensity
// centroid from the projection of its point through the rig (OpenCV's model).
std::vector<double> dot_centroid_errors(const std::string& rig, const std::vector<cv::Point3d>& points,
                                        double sigma_mm, int* outside, double min_energy = 200) {
  cv::setNumThreads(2);
  TempDir tmp;
  std::ostringstream scene;
  scene << "%YAML:1.0\n---\n" << rig << "render: { supersample: 3 }\nmaterials:\n"
        << "  - { name: dot, type: dot, albedo: 0.1, contrast: 0.8, sigma_mm: " << sigma_mm << " }\n"
        << "  - { name: back, type: plain, albedo: 0.1 }\nobjects:\n"
        << "  - { kind: quad, name: back, material: back, frame: camera, center_mm: [ 0.0, 0.0, 3000.0 ], size_mm: [ 8000.0, 8000.0 ] }\n";
  for (size_t k = 0; k < points.size(); ++k)
    scene << "  - { kind: quad, name: dot" << k << ", material: dot, frame: camera, center_mm: [ " << points[k].x
          << ", " << points[k].y << ", " << points[k].z << " ], size_mm: [ 80.0, 80.0 ] }\n";
  write_file(tmp / "dots.yaml", scene.str());
  const Simulator sim = Simulator::from_file(tmp / "dots.yaml");
  const synth::RenderedFrame f = sim.render(sim.default_state(0));
  const Rig& r = sim.rig();
  std::vector<cv::Point3d> points_right;
  for (const auto& p : points) {
    const cv::Vec3d q = r.R * cv::Vec3d(p.x, p.y, p.z) + r.T;
    points_right.emplace_back(q[0], q[1], q[2]);
  }
  const auto proj_left = project_points(r.left, r.model, points);
  const auto proj_right = project_points(*r.right, r.model, points_right);
  std::vector<double> errors;
  std::vector<cv::Mat> gray(2);
  for (int cam = 0; cam < 2; ++cam) {
    cv::cvtColor(cam == 0 ? f.left : f.right, gray[size_t(cam)], cv::COLOR_BGR2GRAY);
    gray[size_t(cam)].convertTo(gray[size_t(cam)], CV_64F);
  }
  const int rad = 6;
  for (size_t i = 0; i < points.size(); ++i) {
    bool in = true;
    for (const auto* proj : {&proj_left, &proj_right}) {
      const int u0 = int(std::lround((*proj)[i].x)), v0 = int(std::lround((*proj)[i].y));
      in = in && u0 - rad >= 0 && v0 - rad >= 0 && u0 + rad < f.left.cols && v0 + rad < f.left.rows;
    }
    if (!in) {
      ++*outside;
      continue;
    }
    for (int cam = 0; cam < 2; ++cam) {
      const cv::Mat& g = gray[size_t(cam)];
      const cv::Point2d pr = (cam == 0 ? proj_left : proj_right)[i];
      // A small dot (sigma ~0.9 px): the centroid of a larger one is biased by the distortion's
      // curvature across it, which is the measurement's error, not the renderer's.
      const int u0 = int(std::lround(pr.x)), v0 = int(std::lround(pr.y));
      std::vector<double> border;
      for (int k = -rad; k <= rad; ++k)
        for (const cv::Point e : {cv::Point(u0 + k, v0 - rad), cv::Point(u0 + k, v0 + rad), cv::Point(u0 - rad, v0 + k),
                                  cv::Point(u0 + rad, v0 + k)})
          border.push_back(g.at<double>(e));
      std::nth_element(border.begin(), border.begin() + long(border.size() / 2), border.end());
      const double bg = border[border.size() / 2];  // the rendered (rounded) background level
      double sw = 0, su = 0, sv = 0;
      for (int v = v0 - rad; v <= v0 + rad; ++v)
        for (int u = u0 - rad; u <= u0 + rad; ++u) {
          const double w = g.at<double>(v, u) - bg;
          sw += w;
          su += w * u;
          sv += w * v;
        }
      EXPECT_GT(sw, min_energy) << "dot " << i << " not rendered in camera " << cam;
      errors.push_back(std::hypot(su / sw - pr.x, sv / sw - pr.y));
    }
  }
  return errors;
}

}  // namespace

// Dots at known 3D points: their rendered intensity centroids match the projections to < 0.05 px
// in both cameras.
TEST(Synth, ProjectionOfKnownPointsMatchesRenderedDots) {
  std::vector<cv::Point3d> points;
  int k = 0;
  for (double x : {-220.0, 0.0, 200.0})
    for (double y : {-150.0, 10.0, 140.0}) points.emplace_back(x, y, 800 + 40 * k++);
  int outside = 0;
  const auto errors = dot_centroid_errors(kRig, points, 2.0, &outside);
  EXPECT_EQ(outside, 0);
  for (const double e : errors) EXPECT_LT(e, 0.05);
  std::cout << "[ measured ] dot centroid vs projection: worst " << worst_of(errors) << " px\n";
}

// A fronto-parallel plane and a tilted floor: truth depth equals the analytic depth of each pixel's
// ray, and the rectified disparity equals f*B/Z of the rectified ray.
TEST(Synth, PlaneDepthAndDisparityAreAnalytic) {
  cv::setNumThreads(2);
  TempDir tmp;
  write_file(tmp / "plane.yaml", std::string("%YAML:1.0\n---\n") + kRig +
                                     "render: { supersample: 1 }\nrig_pose: { position_mm: [ 0.0, 400.0, 0.0 ], pitch_deg: 20.0 }\n"
                                     "materials:\n  - { name: m, type: texture }\nobjects:\n"
                                     "  - { kind: floor, name: floor, material: m }\n"
                                     "  - { kind: quad, name: wall, material: m, frame: camera, center_mm: [ 0.0, -1000.0, 1500.0 ], "
                                     "size_mm: [ 6000.0, 2000.0 ] }\n");
  const Simulator sim = Simulator::from_file(tmp / "plane.yaml");
  const synth::RenderedFrame f = sim.render(sim.default_state(0));
  const Rig& rig = sim.rig();
  // Floor plane in the camera frame: camera 400 mm up, pitched 20 deg down.
  const double p = 20 * CV_PI / 180;
  const cv::Vec3d n_floor(0, std::cos(p), std::sin(p));  // the world's down direction in the camera frame
  const double d_floor = 400;
  std::vector<cv::Point2d> px;
  for (int v = 0; v < f.depth_left.rows; v += 3)
    for (int u = 0; u < f.depth_left.cols; u += 3) px.emplace_back(u, v);
  const auto rays = undistort_to_normalized(rig.left, rig.model, px);
  double worst = 0;
  int n_wall = 0, n_floor_px = 0;
  for (size_t i = 0; i < px.size(); ++i) {
    const cv::Vec3d d(rays[i].x, rays[i].y, 1);
    double z = 1500;  // the wall, where its quad is hit
    const double y_wall = d[1] * 1500;
    const bool on_wall = y_wall > -2000 && y_wall < 0 && std::abs(d[0] * 1500) < 3000;
    const double t_floor = n_floor.dot(d) > 0 ? d_floor / n_floor.dot(d) : INFINITY;
    if (!on_wall || t_floor < 1500) z = t_floor;
    const float got = f.depth_left.at<float>(int(px[i].y), int(px[i].x));
    if (!std::isfinite(z)) {
      EXPECT_FALSE(std::isfinite(got));
      continue;
    }
    (z == 1500 ? n_wall : n_floor_px)++;
    const double err = std::abs(got - z) / z;
    // Pixels whose ray grazes the wall/floor crease can legitimately pick either surface.
    if (std::abs(t_floor - 1500) < 5) continue;
    EXPECT_LT(err, 2e-6) << "pixel " << px[i] << " depth " << got << " vs " << z;
    worst = std::max(worst, err);
  }
  EXPECT_GT(n_wall, 100);
  EXPECT_GT(n_floor_px, 100);
  std::cout << "[ measured ] depth vs analytic: worst relative error " << worst << "\n";

  // Disparity on the rectified grid: Z_rect of each rectified ray on the wall, d = -P2(0,3) / Z_rect.
  const cv::Matx33d R1(rig.R1);
  const cv::Matx34d P1(rig.P1), P2(rig.P2);
  double worst_d = 0;
  for (int y = 0; y < f.disparity_rect.rows; y += 4)
    for (int x = 0; x < f.disparity_rect.cols; x += 4) {
      const cv::Vec3d r_rect((x - P1(0, 2)) / P1(0, 0), (y - P1(1, 2)) / P1(1, 1), 1);
      const cv::Vec3d r_left = R1.t() * r_rect;
      const double t = 1500 / r_left[2];
      const cv::Vec3d X = t * r_left;
      if (!(X[1] > -1950 && X[1] < -50 && std::abs(X[0]) < 2900)) continue;
      if (n_floor.dot(r_left) > 0 && d_floor / n_floor.dot(r_left) < t + 5) continue;
      const double expect = -P2(0, 3) / (R1 * X)[2];
      const double got = f.disparity_rect.at<float>(y, x);
      EXPECT_NEAR(got, expect, 1e-3) << x << "," << y;
      worst_d = std::max(worst_d, std::abs(got - expect));
      EXPECT_NEAR(rig.depth_from_disparity(got), (R1 * X)[2], 0.05);
    }
  std::cout << "[ measured ] disparity vs analytic: worst " << worst_d << " px\n";
}

namespace {

struct PeakCheck {
  int checked = 0, skipped = 0;
  std::vector<double> errors;       // |centroid - truth| per checked point, px
};

// Every truth stripe point of `f` (one laser on, noise free) against the rendered intensity peak:
// the centroid of the laser-on minus laser-off profile in `channel` (BGR index) along the point's
// scan column (row), where the surface is locally planar.
PeakCheck stripe_truth_on_peak(const synth::RenderedFrame& f, int laser, int channel) {
  PeakCheck out;
  for (const auto& stripe : f.truth["stripes"]) {
    const bool left = stripe["camera"] == "left";
    EXPECT_EQ(stripe["laser"].get<int>(), laser);
    cv::Mat on, off, diff;
    (left ? f.left : f.right).convertTo(on, CV_64FC3);
    (left ? f.left_off : f.right_off).convertTo(off, CV_64FC3);
    diff = on - off;
    std::vector<cv::Mat> ch;
    cv::split(diff, ch);
    const cv::Mat& img = ch[size_t(channel)];
    const bool columns = stripe["scan"] == "columns";
    EXPECT_GT(stripe["points"].size(), 100u);
    for (const auto& p : stripe["points"]) {
      const double u = p[0], v = p[1];
      const double q = columns ? v : u;     // the coordinate along the scan line
      const int line = int(std::lround(columns ? u : v));
      // The window grows from +-3 px until the profile's tails are < 3 % of the peak (a stripe on
      // the floor, seen at a grazing angle, is several pixels wide); narrower adds rounding noise.
      const int c = int(std::lround(q)), len = columns ? img.rows : img.cols;
      auto at = [&](int k) {
        k = std::clamp(k, 0, len - 1);
        return columns ? img.at<double>(k, line) : img.at<double>(line, k);
      };
      double peak = 0;
      for (int k = c - 1; k <= c + 1; ++k) peak = std::max(peak, at(k));
      int r = 3;
      while (r < 12 && (at(c - r) > 0.03 * peak || at(c + r) > 0.03 * peak)) ++r;
      if (c - r < 0 || c + r >= len) {
        ++out.skipped;
        continue;
      }
      double sw = 0, sq = 0;
      for (int k = c - r; k <= c + r; ++k) {
        sw += at(k);
        sq += at(k) * k;
      }
      // locally planar surface along the scan line (not at the floor/wall crease)
      if (left) {
        auto z = [&](int k) {
          return double(columns ? f.depth_left.at<float>(std::clamp(k, 0, len - 1), line)
                                : f.depth_left.at<float>(line, std::clamp(k, 0, len - 1)));
        };
        const double curv = std::abs(z(c - r) - 2 * z(c) + z(c + r));
        if (!(curv < 1e-3 * z(c))) {
          ++out.skipped;
          continue;
        }
      } else if (std::abs(at(c - r)) > 0.02 * peak || std::abs(at(c + r)) > 0.02 * peak) {
        ++out.skipped;
        continue;
      }
      if (peak < 60) {  // grazing, dim stripe (on the far floor): 8-bit rounding limits its centroid
        ++out.skipped;
        continue;
      }
      out.errors.push_back(std::abs(sq / sw - q));
      ++out.checked;
    }
  }
  return out;
}


}  // namespace

// Every truth stripe point lies on the rendered intensity peak (laser-on minus laser-off, noise
// free) within 0.05 px, along its scan column (row), where the surface is locally planar.
TEST(Synth, TruthStripePointsLieOnTheRenderedPeak) {
  cv::setNumThreads(2);
  synth::SimOptions opt;
  opt.noise_free = true;
  const Simulator sim = Simulator::from_file(scene_path("textureless"), opt);
  ASSERT_TRUE(sim.has_lasers());
  int checked = 0, skipped = 0;
  double worst = 0;
  for (int laser = 0; laser < 2; ++laser) {
    synth::FrameState st = sim.default_state(0);
    st.lasers[size_t(1 - laser)].on = false;  // one laser at a time: no crossing in the profile
    const PeakCheck pc = stripe_truth_on_peak(sim.render(st), laser, 2);
    for (const double e : pc.errors) EXPECT_LT(e, 0.05) << "laser " << laser;
    worst = std::max(worst, worst_of(pc.errors));
    checked += pc.checked;
    skipped += pc.skipped;
  }
  EXPECT_GT(checked, 1500);
  EXPECT_LT(skipped, checked / 3);  // the crease, dim grazing floor stripes and the image border
  std::cout << "[ measured ] stripe truth vs rendered peak: " << checked << " points, worst " << worst
            << " px (" << skipped << " at the crease or the image border skipped)\n";
}

namespace {

struct Detected {
  std::vector<cv::Point2f> left, right;
  std::vector<cv::Point2f> truth_left, truth_right;
  bool ok = false;
};

std::vector<cv::Point2f> truth_points(const json& a) {
  std::vector<cv::Point2f> out;
  for (const auto& p : a) out.emplace_back(float(p[0].get<double>()), float(p[1].get<double>()));
  return out;
}

// OpenCV may return the grid starting from either end; put it in the truth's order.
void align(std::vector<cv::Point2f>& found, const std::vector<cv::Point2f>& truth) {
  if (cv::norm(found.front() - truth.front()) > cv::norm(found.back() - truth.front()))
    std::reverse(found.begin(), found.end());
}

Detected detect(const synth::RenderedFrame& f, cv::Size pattern) {
  Detected d;
  d.truth_left = truth_points(f.truth["chessboard"]["left"]);
  d.truth_right = truth_points(f.truth["chessboard"]["right"]);
  for (int cam = 0; cam < 2; ++cam) {
    cv::Mat gray;
    cv::cvtColor(cam == 0 ? f.left : f.right, gray, cv::COLOR_BGR2GRAY);
    std::vector<cv::Point2f> c;
    if (!cv::findChessboardCorners(gray, pattern, c, cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE))
      return d;
    cv::cornerSubPix(gray, c, {5, 5}, {-1, -1},
                     cv::TermCriteria(cv::TermCriteria::EPS | cv::TermCriteria::COUNT, 100, 1e-4));
    align(c, cam == 0 ? d.truth_left : d.truth_right);
    (cam == 0 ? d.left : d.right) = c;
  }
  d.ok = true;
  return d;
}

double rms(const std::vector<cv::Point2f>& a, const std::vector<cv::Point2f>& b) {
  double s = 0;
  for (size_t i = 0; i < a.size(); ++i) s += std::pow(cv::norm(a[i] - b[i]), 2);
  return std::sqrt(s / double(a.size()));
}

}  // namespace

// Corners found by OpenCV (findChessboardCorners + cornerSubPix) on rendered views of
// chessboard_stereo (its own 4 x 4 supersampling, sensor noise on) match the truth to < 0.1 px RMS.
TEST(Synth, ChessboardCornersMatchTruth) {
  cv::setNumThreads(2);
  const Simulator sim = Simulator::from_file(scene_path("chessboard_stereo"), 3);
  double worst_rms = 0;
  for (int i = 0; i < 6; ++i) {
    const synth::RenderedFrame f = sim.render(sim.default_state(i));
    ASSERT_TRUE(f.truth["chessboard"]["visible"].get<bool>());
    const Detected d = detect(f, {9, 6});
    ASSERT_TRUE(d.ok) << "frame " << i << ": board not found";
    const double e = std::max(rms(d.left, d.truth_left), rms(d.right, d.truth_right));
    EXPECT_LT(e, 0.1) << "frame " << i;
    worst_rms = std::max(worst_rms, e);
  }
  std::cout << "[ measured ] corner RMS vs truth: worst of 6 frames " << worst_rms << " px\n";
}

namespace {

// ChArUco corners {id: pixel} in one image: OpenCV's own detector alone (detectMarkers +
// interpolateCornersCharuco, default parameters) or binocle's (the same, then re-refined).
std::map<int, cv::Point2f> charuco_corners(const cv::Mat& bgr, const calib::Board& b, bool opencv_only) {
  std::map<int, cv::Point2f> out;
  if (!opencv_only) {
    const calib::Detection d = calib::detect_board(bgr, b, {});
    for (size_t k = 0; k < d.ids.size(); ++k) out[d.ids[k]] = d.points[k];
    return out;
  }
  const auto board = cv::aruco::CharucoBoard::create(b.cols, b.rows, float(b.square), float(b.marker),
                                                     cv::aruco::getPredefinedDictionary(calib::aruco_dictionary_id(b.dict)));
  cv::Mat gray;
  cv::cvtColor(bgr, gray, cv::COLOR_BGR2GRAY);
  std::vector<std::vector<cv::Point2f>> mc;
  std::vector<int> mid;
  cv::aruco::detectMarkers(gray, board->dictionary, mc, mid);
  if (mid.empty()) return out;
  std::vector<cv::Point2f> cc;
  std::vector<int> cid;
  cv::aruco::interpolateCornersCharuco(mc, mid, gray, board, cc, cid);
  for (size_t k = 0; k < cid.size(); ++k) out[cid[k]] = cc[k];
  return out;
}

struct CornerErrors {
  int found = 0, truth = 0, without_truth = 0;
  double rms = 0, worst = 0;
  cv::Point2d mean;
};

CornerErrors compare_charuco(const std::map<int, cv::Point2f>& found, const json& truth) {
  CornerErrors c;
  double s = 0;
  for (const auto& p : truth) {
    ++c.truth;
    const auto it = found.find(p[0].get<int>());
    if (it == found.end()) continue;
    const cv::Point2d e = cv::Point2d(it->second) - cv::Point2d(p[1].get<double>(), p[2].get<double>());
    s += e.dot(e);
    c.mean += e;
    c.worst = std::max(c.worst, cv::norm(e));
    ++c.found;
  }
  c.without_truth = int(found.size()) - c.found;
  if (c.found) {
    c.rms = std::sqrt(s / c.found);
    c.mean *= 1.0 / c.found;
  }
  return c;
}

}  // namespace

// ChArUco corners found by OpenCV's ArUco detector on rendered views of charuco_stereo (4 x 4
// samples, sensor noise on; frame 3 is one of its partial views) match the truth by id to
// < 0.1 px RMS. OpenCV 4.6's interpolateCornersCharuco alone is biased by about (+0.5, +0.5) px
// (printed below); calib::detect_board re-refines its corners, and that is what is asserted.
TEST(Synth, CharucoCornersMatchTruth) {
  cv::setNumThreads(2);
  const Simulator sim = Simulator::from_file(scene_path("charuco_stereo"), 3);
  calib::Board b;
  b.pattern = calib::Pattern::charuco;
  b.cols = 8;
  b.rows = 6;
  b.square = 30;
  b.marker = 18;
  b.dict = "DICT_4X4_50";
  double worst_rms = 0;
  bool saw_partial = false;
  for (int i : {0, 1, 3}) {
    const synth::RenderedFrame f = sim.render(sim.default_state(i));
    const json& t = f.truth["charuco"];
    saw_partial = saw_partial || !t["visible"].get<bool>();
    for (const char* cam : {"left", "right"}) {
      const cv::Mat& img = std::string(cam) == "left" ? f.left : f.right;
      const CornerErrors raw = compare_charuco(charuco_corners(img, b, true), t[cam]);
      const CornerErrors c = compare_charuco(charuco_corners(img, b, false), t[cam]);
      EXPECT_EQ(c.without_truth, 0) << "frame " << i << " " << cam << ": a corner outside the image";
      ASSERT_GE(c.found, c.truth / 2) << "frame " << i << " " << cam << ": too few corners found";
      EXPECT_LT(c.rms, 0.1) << "frame " << i << " " << cam << " (worst corner " << c.worst << " px)";
      worst_rms = std::max(worst_rms, c.rms);
      std::cout << "[ measured ] frame " << i << " " << cam << ": " << c.found << " of " << c.truth
                << " corners, RMS " << c.rms << " px (worst " << c.worst << "); OpenCV alone RMS " << raw.rms
                << " px, mean offset " << raw.mean << "\n";
    }
  }
  EXPECT_TRUE(saw_partial) << "frame 3 of charuco_stereo should be a partial view";
  std::cout << "[ measured ] ChArUco corner RMS vs truth: worst " << worst_rms << " px\n";
}

// Circle-grid truth is the projection of the 3D circle centres (rvec, tvec through the rig), and
// OpenCV's findCirclesGrid (blob centroids) on rendered views of circles_stereo lands within
// 0.1 px RMS of it: the ellipse-centre offset of 12 mm discs at these distances is far smaller.
TEST(Synth, CircleCentresMatchTruth) {
  cv::setNumThreads(2);
  const Simulator sim = Simulator::from_file(scene_path("circles_stereo"), 3);
  double worst = 0;
  for (int i = 0; i < 2; ++i) {
    const synth::RenderedFrame f = sim.render(sim.default_state(i));
    const json& t = f.truth["circles"];
    ASSERT_TRUE(t["visible"].get<bool>());
    cv::Vec3d rvec, tvec;
    for (int k = 0; k < 3; ++k) {
      rvec[k] = t["rvec"][k].get<double>();
      tvec[k] = t["tvec"][k].get<double>();
    }
    cv::Matx33d R;
    cv::Rodrigues(rvec, R);
    std::vector<cv::Point3d> X;
    for (int r = 0; r < 11; ++r)
      for (int c = 0; c < 4; ++c) X.emplace_back(R * cv::Vec3d((2 * c + r % 2) * 20.0, r * 20.0, 0) + tvec);
    for (int cam = 0; cam < 2; ++cam) {
      const auto truth = truth_points(t[cam == 0 ? "left" : "right"]);
      const auto proj = sim.project(cam, X);
      ASSERT_EQ(truth.size(), proj.size());
      for (size_t k = 0; k < proj.size(); ++k) EXPECT_LT(cv::norm(cv::Point2d(truth[k]) - proj[k]), 1e-3);
      cv::Mat gray;
      cv::cvtColor(cam == 0 ? f.left : f.right, gray, cv::COLOR_BGR2GRAY);
      std::vector<cv::Point2f> c;
      ASSERT_TRUE(cv::findCirclesGrid(gray, {4, 11}, c, cv::CALIB_CB_ASYMMETRIC_GRID)) << "frame " << i;
      align(c, truth);
      const double e = rms(c, truth);
      EXPECT_LT(e, 0.1) << "frame " << i << " camera " << cam;
      worst = std::max(worst, e);
    }
  }
  std::cout << "[ measured ] circle centres (findCirclesGrid) vs truth: worst RMS " << worst << " px\n";
}

// cv::stereoCalibrate on the whole rendered chessboard_stereo set (20 poses; 3 x 3 samples to keep
// the test short) recovers fx, fy of both cameras and the baseline within 0.2 %.
TEST(Synth, StereoCalibrateOnRenderedSetRecoversTheRig) {
  cv::setNumThreads(2);
  synth::SimOptions opt;
  opt.seed = 4;
  opt.supersample = 3;
  const Simulator sim = Simulator::from_file(scene_path("chessboard_stereo"), opt);
  const Rig& rig = sim.rig();
  const cv::Size pattern(9, 6);
  std::vector<std::vector<cv::Point3f>> object;
  std::vector<std::vector<cv::Point2f>> img_l, img_r;
  std::vector<cv::Point3f> board;
  for (int r = 0; r < pattern.height; ++r)
    for (int c = 0; c < pattern.width; ++c) board.emplace_back(float(c * 25.0), float(r * 25.0), 0.f);
  for (int i = 0; i < sim.frame_count(); ++i) {
    const synth::RenderedFrame f = sim.render(sim.default_state(i));
    const Detected d = detect(f, pattern);
    EXPECT_TRUE(d.ok) << "frame " << i << ": board not found";
    if (!d.ok) continue;
    object.push_back(board);
    img_l.push_back(d.left);
    img_r.push_back(d.right);
  }
  ASSERT_GE(object.size(), 18u);
  cv::Mat K1, D1, K2, D2, R, T, E, F;
  std::vector<cv::Mat> rv, tv;
  const int flags = cv::CALIB_FIX_K3;
  cv::calibrateCamera(object, img_l, rig.image_size, K1, D1, rv, tv, flags);
  cv::calibrateCamera(object, img_r, rig.image_size, K2, D2, rv, tv, flags);
  const double rms_stereo = cv::stereoCalibrate(
      object, img_l, img_r, K1, D1, K2, D2, rig.image_size, R, T, E, F, flags | cv::CALIB_USE_INTRINSIC_GUESS,
      cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 200, 1e-10));
  auto rel = [](double got, double want) { return std::abs(got - want) / want; };
  const double e_fx1 = rel(K1.at<double>(0, 0), rig.left.fx()), e_fy1 = rel(K1.at<double>(1, 1), rig.left.fy());
  const double e_fx2 = rel(K2.at<double>(0, 0), rig.right->fx()), e_fy2 = rel(K2.at<double>(1, 1), rig.right->fy());
  const double e_b = rel(cv::norm(T), rig.baseline_mm());
  EXPECT_LT(e_fx1, 0.002);
  EXPECT_LT(e_fy1, 0.002);
  EXPECT_LT(e_fx2, 0.002);
  EXPECT_LT(e_fy2, 0.002);
  EXPECT_LT(e_b, 0.002);
  std::cout << "[ measured ] stereoCalibrate rms " << rms_stereo << " px; relative errors fx1 " << e_fx1 << " fy1 "
            << e_fy1 << " fx2 " << e_fx2 << " fy2 " << e_fy2 << " baseline " << e_b << "\n";
}

TEST(Synth, SameSeedSameImagesDifferentSeedDifferentNoise) {
  TempDir tmp;
  write_file(tmp / "s.yaml", std::string("%YAML:1.0\n---\n") + kRig +
                                 "render: { supersample: 1 }\nmaterials:\n  - { name: m, type: texture }\nobjects:\n"
                                 "  - { kind: quad, name: q, material: m, frame: camera, center_mm: [ 0.0, 0.0, 1000.0 ], "
                                 "size_mm: [ 3000.0, 3000.0 ] }\n");
  // the test rig is noise free; add noise for this test
  std::string text;
  {
    std::ifstream in(tmp / "s.yaml");
    text.assign(std::istreambuf_iterator<char>(in), {});
  }
  text.replace(text.find("noise_sigma: 0.0"), 16, "noise_sigma: 2.0");
  write_file(tmp / "s.yaml", text);
  cv::setNumThreads(2);
  const synth::RenderedFrame a = Simulator::from_file(tmp / "s.yaml", 7).render({});
  cv::setNumThreads(1);
  const synth::RenderedFrame b = Simulator::from_file(tmp / "s.yaml", 7).render({});
  cv::setNumThreads(2);
  const synth::RenderedFrame c = Simulator::from_file(tmp / "s.yaml", 8).render({});
  EXPECT_EQ(cv::norm(a.left, b.left, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(a.right, b.right, cv::NORM_INF), 0.0);
  EXPECT_GT(cv::norm(a.left, c.left, cv::NORM_L1), 0.5 * double(a.left.total()));
  // the noise has the configured sigma: differences of two seeds have variance 2 sigma^2
  cv::Mat d;
  cv::subtract(a.left, c.left, d, cv::noArray(), CV_32F);
  cv::Scalar mean, sd;
  cv::meanStdDev(d.reshape(1), mean, sd);
  EXPECT_NEAR(sd[0], 2.0 * std::sqrt(2.0), 0.15);
}

TEST(Synth, BundledScenesParse) {
  for (const char* name : {"corridor_door", "boxes", "hole", "textureless", "chessboard_stereo", "charuco_stereo",
                           "circles_stereo", "laser_board", "moving_target", "moving_target_diagonal", "mono_laser", "depth_sweep"}) {
    SCOPED_TRACE(name);
    const synth::Scene s = synth::parse_scene(scene_path(name));
    EXPECT_GE(s.frames, 1);
    EXPECT_FALSE(s.objects.empty());
  }
  const synth::Scene mono = synth::parse_scene(scene_path("mono_laser"));
  EXPECT_FALSE(mono.rig.is_stereo());
  ASSERT_EQ(mono.rig.laser_planes.rows, 4);
  // the top laser meets the floor (86.5 mm below the camera) 130 mm ahead, as in seed 004
  const cv::Mat pl = mono.rig.laser_planes.row(0);
  const double z = (pl.at<double>(3) - pl.at<double>(1) * 86.5) / pl.at<double>(2);
  EXPECT_NEAR(z, 130.0, 0.5);
}

TEST(Synth, TruthObjectsOfTheHoleAndTheDoor) {
  const synth::Scene hole = synth::parse_scene(scene_path("hole"));
  synth::SimOptions opt;
  opt.supersample = 1;
  const Simulator sim = Simulator::from_file(scene_path("hole"), opt);
  const synth::RenderedFrame f = sim.render(sim.default_state(0));
  const json* h = nullptr;
  for (const auto& o : f.truth["objects"])
    if (o["kind"] == "hole") h = &o;
  ASSERT_NE(h, nullptr);
  // camera 300 mm up, pitched 12 deg: the near edge (world Z 1500) has camera Z = 1500 cos + 300 sin
  const double p = 12 * CV_PI / 180;
  EXPECT_NEAR((*h)["near_edge_mm"].get<double>(), 1500 * std::cos(p) + 300 * std::sin(p), 1e-6);
  EXPECT_EQ((*h)["extent_mm"][0].get<double>(), 800.0);
  EXPECT_EQ((*h)["extent_mm"][1].get<double>(), 600.0);
  // truth depth inside the hole is deeper than the floor would be
  const cv::Vec3d n(0, std::cos(p), std::sin(p));
  std::vector<cv::Point2d> px{{319.5 + 700 * 0.02, 0}};
  (void)hole;
  bool deeper = false;
  for (int v = 0; v < f.depth_left.rows; ++v) {
    const auto r = undistort_to_normalized(sim.rig().left, sim.rig().model, {{300.0, double(v)}});
    const cv::Vec3d d(r[0].x, r[0].y, 1);
    if (n.dot(d) <= 0) continue;
    if (f.depth_left.at<float>(v, 300) > 300 / n.dot(d) + 50) deeper = true;
  }
  EXPECT_TRUE(deeper);
}

TEST(SynthCli, WritesTheDocumentedLayout) {
  TempDir tmp;
  const auto out = tmp / "ds";
  const auto r = run_tool("binocle-synth", {scene_path("textureless").string(), "-o", out.string(), "--frames", "2",
                                            "--supersample", "1", "--seed", "3"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::istringstream lines(r.out);
  std::string line;
  int n = 0;
  while (std::getline(lines, line)) {
    const json j = json::parse(line);
    for (const char* k : {"frame", "left", "right", "left_off", "right_off", "rig", "truth"}) EXPECT_TRUE(j.contains(k)) << k;
    EXPECT_TRUE(fs::exists(j["left"].get<std::string>()));
    EXPECT_TRUE(fs::exists(j["truth"].get<std::string>()));
    ++n;
  }
  EXPECT_EQ(n, 2);
  for (const char* f : {"rig.yaml", "frames.jsonl", "left/000000.png", "right/000001.png", "left_off/000000.png",
                        "right_off/000001.png", "truth/000000.json", "truth/000000_depth.pfm", "truth/000000_disp.pfm",
                        "truth/000000_visible.png", "truth/000000_material.png", "truth/000001.json"})
    EXPECT_TRUE(fs::exists(out / f)) << f;
  const Rig rig = load_rig(out / "rig.yaml");
  EXPECT_TRUE(rig.is_stereo());
  EXPECT_TRUE(rig.has_rectification());
  EXPECT_EQ(rig.laser_planes.rows, 2);
  EXPECT_NEAR(rig.baseline_mm(), 120.0, 1e-9);
  ASSERT_TRUE(rig.mount_height_mm.has_value());
  const json truth = read_json(out / "truth" / "000001.json");
  EXPECT_EQ(truth["format"], "binocle.truth/1");
  EXPECT_EQ(truth["frame"], "000001");
  EXPECT_TRUE(truth.contains("meta"));
  EXPECT_EQ(truth["stripes"].size(), 4u);  // 2 lasers x 2 cameras
  JsonLinesReader frames((out / "frames.jsonl").string());
  const auto rec = frames.next();
  ASSERT_TRUE(rec.has_value());
  EXPECT_EQ((*rec)["lasers"].size(), 2u);
  EXPECT_EQ((*rec)["rig_pose_world"].size(), 4u);
  const Dataset ds = open_dataset(out);
  EXPECT_EQ(ds.frames.size(), 2u);
  EXPECT_TRUE(ds.stereo);
  const cv::Mat disp = read_pfm(out / "truth" / "000000_disp.pfm");
  EXPECT_EQ(disp.size(), rig.image_size);
}

TEST(SynthCli, BadScenesExit3NamingFileAndKeyAndWriteNothing) {
  TempDir tmp;
  std::string good;
  {
    std::ifstream in(scene_path("textureless"));
    good.assign(std::istreambuf_iterator<char>(in), {});
  }
  auto replaced = [&](const std::string& from, const std::string& to) {
    std::string s = good;
    const auto pos = s.find(from);
    EXPECT_NE(pos, std::string::npos) << from;
    return s.replace(pos, from.size(), to);
  };
  struct Case {
    std::string name, text, key;
  };
  const std::vector<Case> cases = {
      {"garbage", "%YAML:1.0\n---\nrig: [ 1, 2\n  ]]] {{\n", "YAML"},
      {"missing_fx", replaced("fx: 700.0, ", ""), "rig.left.fx"},
      {"typo", replaced("baseline_mm", "baselin_mm"), "rig.baselin_mm"},
      {"wrong_type", replaced("height_mm: 2500.0", "height_mm: tall"), "objects[1].height_mm"},
      {"bad_material", replaced("material: blank_wall", "material: nothing"), "objects[1].material"},
      {"bad_color", replaced("color: red", "color: blue"), "lasers[0].color"},
      {"short_vector", replaced("origin_mm: [ 60.0, -30.0, 0.0 ]", "origin_mm: [ 60.0, -30.0 ]"), "lasers[0].origin_mm"},
      {"no_rig", "%YAML:1.0\n---\nmaterials: []\nobjects: []\n", "rig"},
      {"negative_noise", replaced("noise_sigma: 1.0", "noise_sigma: -1.0"), "rig.sensor.noise_sigma"},
      {"negative_defocus", replaced("headlight: 0.3 }", "headlight: 0.3, defocus_px: -0.5 }"), "rig.sensor.defocus_px"},
      {"negative_motion", replaced("headlight: 0.3 }", "headlight: 0.3, motion_blur_px: -2.0 }"), "rig.sensor.motion_blur_px"},
      {"jpeg_zero", replaced("headlight: 0.3 }", "headlight: 0.3, jpeg_quality: 0 }"), "rig.sensor.jpeg_quality"},
      {"jpeg_high", replaced("headlight: 0.3 }", "headlight: 0.3, jpeg_quality: 101 }"), "rig.sensor.jpeg_quality"},
      {"gamma_zero", replaced("headlight: 0.3 }", "headlight: 0.3, gamma: 0.0 }"), "rig.sensor.gamma"},
      {"gamma_negative", replaced("headlight: 0.3 }", "headlight: 0.3, gamma: -2.2 }"), "rig.sensor.gamma"},
      {"vignetting", replaced("headlight: 0.3 }", "headlight: 0.3, vignetting: 1.5 }"), "rig.sensor.vignetting"},
      {"specular", replaced("type: plain, albedo: 0.55", "type: plain, albedo: 0.55, specular: 1.5"), "materials[0].specular"},
      {"shininess", replaced("type: plain, albedo: 0.55", "type: plain, albedo: 0.55, shininess: 0.0"), "materials[0].shininess"},
      {"dot_radius", replaced("type: plain, albedo: 0.55", "type: dots, density: 4.0, radius_mm: 3.0"), "materials[0].radius_mm"},
      {"grain", replaced("type: plain, albedo: 0.55", "type: carpet, grain_mm: -1.0"), "materials[0].grain_mm"},
      {"sheet", replaced("color: red", "color: red, sigma_mm: -1.0"), "lasers[0].sigma_mm"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.name);
    const auto file = tmp / (c.name + ".yaml");
    write_file(file, c.text);
    const auto out = tmp / ("out_" + c.name);
    const auto r = run_tool("binocle-synth", {file.string(), "-o", out.string()});
    EXPECT_EQ(r.exit_code, 3) << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_NE(r.err.find("binocle-synth: error: "), std::string::npos) << r.err;
    EXPECT_NE(r.err.find(file.string()), std::string::npos) << r.err;
    EXPECT_NE(r.err.find(c.key), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(out)) << "output written for a bad scene";
    EXPECT_TRUE(r.out.empty());
  }
  const auto r = run_tool("binocle-synth", {(tmp / "missing.yaml").string(), "-o", (tmp / "o").string()});
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("missing.yaml"), std::string::npos);
  EXPECT_EQ(run_tool("binocle-synth", {"--frames", "x"}).exit_code, 2);
  EXPECT_EQ(run_tool("binocle-synth", {scene_path("boxes").string()}).exit_code, 2);  // no -o
}

// Calibration-target keys are checked like every other key (exit 3, one line naming it).
TEST(SynthCli, BadBoardKeysExit3NamingTheKey) {
  TempDir tmp;
  auto read = [](const std::string& scene) {
    std::ifstream in(scene_path(scene));
    return std::string(std::istreambuf_iterator<char>(in), {});
  };
  struct Case {
    std::string scene, from, to, key;
  };
  const std::vector<Case> cases = {
      {"charuco_stereo", "dict: DICT_4X4_50", "dict: DICT_9X9_1", "objects[1].dict"},
      {"charuco_stereo", "marker_mm: 18.0", "marker_mm: 30.0", "objects[1].marker_mm"},
      {"charuco_stereo", "partial_fraction: [ 0.3, 0.85 ]", "partial_fraction: [ 0.5, 1.5 ]",
       "objects[1].random.partial_fraction"},
      {"circles_stereo", "diameter_mm: 12.0", "diameter_mm: 30.0", "objects[1].diameter_mm"},
      {"chessboard_stereo", "center_range: [ 0.1, 0.9 ]", "center_range: [ 0.1, 1.9 ]",
       "objects[1].random.center_range"},
  };
  int n = 0;
  for (const auto& c : cases) {
    SCOPED_TRACE(c.key);
    std::string text = read(c.scene);
    const auto pos = text.find(c.from);
    ASSERT_NE(pos, std::string::npos) << c.from;
    text.replace(pos, c.from.size(), c.to);
    const auto file = tmp / ("bad" + std::to_string(n++) + ".yaml");
    write_file(file, text);
    const auto r = run_tool("binocle-synth", {file.string(), "-o", (tmp / "out").string()});
    EXPECT_EQ(r.exit_code, 3) << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_NE(r.err.find(c.key), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(tmp / "out"));
  }
}

TEST(SynthCli, DumpConfigAndHelp) {
  const auto r = run_tool("binocle-synth", {scene_path("boxes").string(), "-o", "x", "--seed", "5", "--dump-config"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json j = json::parse(r.out);
  EXPECT_EQ(j["seed"], 5);
  const auto h = run_tool("binocle-synth", {"--help"});
  EXPECT_EQ(h.exit_code, 0);
  EXPECT_NE(h.out.find("binocle-synth data/scenes/"), std::string::npos);
}

// ---------------------------------------------------------------- appearance and sensor effects
namespace {

// A pinhole stereo rig (no distortion, fx = fy = 200, 320 x 240, 120 mm baseline), noise free,
// lit by ambient light only unless `sensor` says otherwise; `sensor` adds keys to rig.sensor.
std::string flat_rig(const std::string& sensor = "", const std::string& lighting = "ambient: 1.0, headlight: 0.0") {
  return "rig:\n  image_width: 320\n  image_height: 240\n"
         "  left: { fx: 200.0, fy: 200.0, cx: 159.5, cy: 119.5, dist: [ 0.0, 0.0, 0.0, 0.0, 0.0 ] }\n"
         "  baseline_mm: 120.0\n  sensor: { noise_sigma: 0.0, shot_gain: 0.0, " +
         lighting + (sensor.empty() ? "" : ", " + sensor) + " }\n";
}

// A scene of one camera-frame quad of material `material` (a YAML flow map without the name)
// facing the camera at depth z_mm, large enough to fill the view.
synth::RenderedFrame render_wall(const std::string& rig, const std::string& material, double z_mm, int supersample = 3,
                                 const std::string& quad_extra = "") {
  TempDir tmp;
  std::ostringstream s;
  s << "%YAML:1.0\n---\n" << rig << "render: { supersample: " << supersample << " }\n"
    << "materials:\n  - { name: m, " << material << " }\nobjects:\n"
    << "  - { kind: quad, name: q, material: m, frame: camera, center_mm: [ 0.0, 0.0, " << z_mm
    << " ], size_mm: [ " << 5 * z_mm << ", " << 5 * z_mm << " ]" << quad_extra << " }\n";
  write_file(tmp / "s.yaml", s.str());
  const Simulator sim = Simulator::from_file(tmp / "s.yaml");
  return sim.render(sim.default_state(0));
}

cv::Mat gray64(const cv::Mat& bgr) {
  cv::Mat g;
  cv::cvtColor(bgr, g, cv::COLOR_BGR2GRAY);
  g.convertTo(g, CV_64F);
  return g;
}

// Amplitude of the sinusoid of period T px along x, over a window spanning whole periods.
double amplitude_along_x(const cv::Mat& g, double T, const cv::Rect& r) {
  const double mean = cv::mean(g(r))[0];
  double c = 0, sn = 0;
  for (int y = r.y; y < r.y + r.height; ++y)
    for (int x = r.x; x < r.x + r.width; ++x) {
      const double v = g.at<double>(y, x) - mean;
      c += v * std::cos(2 * CV_PI * x / T);
      sn += v * std::sin(2 * CV_PI * x / T);
    }
  return 2 * std::hypot(c, sn) / double(r.area());
}

double gradient_energy_x(const cv::Mat& g, const cv::Rect& r) {
  double e = 0;
  for (int y = r.y; y < r.y + r.height; ++y)
    for (int x = r.x; x < r.x + r.width; ++x) {
      const double d = 0.5 * (g.at<double>(y, x + 1) - g.at<double>(y, x - 1));
      e += d * d;
    }
  return e / double(r.area());
}

double sinc(double x) { return x == 0 ? 1.0 : std::sin(CV_PI * x) / (CV_PI * x); }

double psnr(const cv::Mat& a, const cv::Mat& b) { return cv::PSNR(a, b); }

}  // namespace

// Gamma encoding of a plain patch: 255 (albedo)^(1/gamma), to the 8-bit rounding.
TEST(SynthSensor, GammaEncodesAPlainPatch) {
  cv::setNumThreads(2);
  for (const double gamma : {0.8, 1.8, 2.2})
    for (const double albedo : {0.1, 0.45, 0.9}) {
      std::ostringstream k;
      k << "gamma: " << gamma;
      std::ostringstream m;
      m << "type: plain, albedo: " << albedo;
      const cv::Mat g = gray64(render_wall(flat_rig(k.str()), m.str(), 1000).left);
      const double expect = 255 * std::pow(albedo, 1 / gamma);
      double lo, hi;
      cv::minMaxLoc(g, &lo, &hi);
      EXPECT_LE(std::abs(lo - expect), 0.5 + 1e-6) << "gamma " << gamma << " albedo " << albedo;
      EXPECT_LE(std::abs(hi - expect), 0.5 + 1e-6) << "gamma " << gamma << " albedo " << albedo;
    }
}

// Vignetting: every pixel of a plain patch is 1 - v (r / r_corner)^2 of the centre, so the
// corner / centre ratio is 1 - v.
TEST(SynthSensor, VignettingFallsOffToTheCorners) {
  cv::setNumThreads(2);
  const double v = 0.4, level = 255 * 0.8;
  const cv::Mat g = gray64(render_wall(flat_rig("vignetting: 0.4"), "type: plain, albedo: 0.8", 1000).left);
  const double rc2 = 159.5 * 159.5 + 119.5 * 119.5;
  double worst = 0;
  for (int y = 0; y < g.rows; ++y)
    for (int x = 0; x < g.cols; ++x) {
      const double r2 = (x - 159.5) * (x - 159.5) + (y - 119.5) * (y - 119.5);
      worst = std::max(worst, std::abs(g.at<double>(y, x) - level * (1 - v * r2 / rc2)));
    }
  EXPECT_LE(worst, 0.5 + 1e-6);
  const double centre = 0.25 * (g.at<double>(119, 159) + g.at<double>(120, 160) + g.at<double>(119, 160) + g.at<double>(120, 159));
  for (const cv::Point c : {cv::Point(0, 0), cv::Point(319, 0), cv::Point(0, 239), cv::Point(319, 239)})
    EXPECT_NEAR(g.at<double>(c) / centre, 1 - v, 1.0 / level) << c;
  std::cout << "[ measured ] vignetting 0.4: corner/centre " << g.at<double>(0, 0) / centre << ", worst pixel "
            << worst << " DN from the model\n";
}

// Defocus and motion blur of a sinusoidal grating (period T = 40 px): the mean stays, the
// amplitude falls as the blur's transfer function at 1/T (Gaussian exp(-2 pi^2 sigma^2 / T^2),
// a line of length L along theta sinc(L cos(theta) / T)) and the gradient energy as its square.
TEST(SynthSensor, BlurKeepsTheMeanAndAttenuatesAsItsTransferFunction) {
  cv::setNumThreads(2);
  const std::string grating = "type: stripes, square: 0, albedo: 0.5, contrast: 0.6, period_mm: 200.0";
  const double T = 40;  // 200 mm at 1000 mm with f = 200 px
  const cv::Rect r(40, 40, 240, 160);
  const cv::Mat sharp = gray64(render_wall(flat_rig(), grating, 1000).left);
  const double a0 = amplitude_along_x(sharp, T, r), e0 = gradient_energy_x(sharp, r), m0 = cv::mean(sharp(r))[0];
  ASSERT_GT(a0, 60.0);
  struct Case {
    std::string keys;
    double expect;
  };
  const std::vector<Case> cases = {
      {"defocus_px: 6.0", std::exp(-2 * CV_PI * CV_PI * 36 / (T * T))},
      {"defocus_px: 3.0", std::exp(-2 * CV_PI * CV_PI * 9 / (T * T))},
      {"motion_blur_px: 20.0", sinc(20 / T)},
      {"motion_blur_px: 20.0, motion_blur_deg: 60.0", sinc(20 * 0.5 / T)},
      {"motion_blur_px: 20.0, motion_blur_deg: 90.0", 1.0},
  };
  for (const auto& c : cases) {
    const cv::Mat img = render_wall(flat_rig(c.keys), grating, 1000).left;
    cv::setNumThreads(1);  // large kernels (OpenCV's DFT path) are as deterministic as small ones
    EXPECT_EQ(cv::norm(img, render_wall(flat_rig(c.keys), grating, 1000).left, cv::NORM_INF), 0.0) << c.keys;
    cv::setNumThreads(2);
    const cv::Mat g = gray64(img);
    const double a = amplitude_along_x(g, T, r) / a0, e = gradient_energy_x(g, r) / e0;
    EXPECT_NEAR(cv::mean(g(r))[0], m0, 0.1) << c.keys;
    // 8-bit rounding and the kernels' sampling (a 1 px bilinear splat: sinc^2(1/T) = 0.998) are < 1 %
    EXPECT_NEAR(a, c.expect, 0.01) << c.keys;
    EXPECT_NEAR(e, c.expect * c.expect, 0.02) << c.keys;
    std::cout << "[ measured ] " << c.keys << ": amplitude ratio " << a << " (analytic " << c.expect
              << "), gradient energy ratio " << e << "\n";
  }
}

// Depth-dependent defocus: sigma(Z) = defocus_px |1 - focus_mm / Z|; a grating at the focus
// distance stays sharp, one behind it blurs as its own sigma. Gratings of T = 8 px at every depth.
TEST(SynthSensor, DefocusDependsOnDepthThroughTheFocusDistance) {
  cv::setNumThreads(2);
  const double T = 8, defocus = 2, focus = 1250;
  const cv::Rect r(40, 40, 240, 160);
  for (const double z : {1250.0, 2000.0, 2500.0}) {
    std::ostringstream grating;
    grating << "type: stripes, square: 0, albedo: 0.5, contrast: 0.6, period_mm: " << T * z / 200;
    const cv::Mat sharp = gray64(render_wall(flat_rig(), grating.str(), z).left);
    const cv::Mat g = gray64(render_wall(flat_rig("defocus_px: 2.0, focus_mm: 1250.0"), grating.str(), z).left);
    const double sigma = defocus * std::abs(1 - focus / z);
    const double expect = std::exp(-2 * CV_PI * CV_PI * sigma * sigma / (T * T));
    const double a = amplitude_along_x(g, T, r) / amplitude_along_x(sharp, T, r);
    // the per-pixel blend of blur levels 0.5 px apart deviates from a true Gaussian by < 1.5 %
    EXPECT_NEAR(a, expect, 0.015) << "Z " << z;
    EXPECT_NEAR(cv::mean(g(r))[0], cv::mean(sharp(r))[0], 0.1);
    std::cout << "[ measured ] defocus at Z " << z << " (sigma " << sigma << " px): amplitude ratio " << a
              << " (analytic " << expect << ")\n";
  }
}

// JPEG round trip: quality 95 is closer to the uncompressed image than quality 60, both lossy.
TEST(SynthSensor, JpegQualityOrdersThePsnr) {
  cv::setNumThreads(2);
  const std::string tex = "type: texture, albedo: 0.5, contrast: 0.5, scale_mm: 60.0";
  const cv::Mat raw = render_wall(flat_rig(), tex, 1000).left;
  const cv::Mat q95 = render_wall(flat_rig("jpeg_quality: 95"), tex, 1000).left;
  const cv::Mat q60 = render_wall(flat_rig("jpeg_quality: 60"), tex, 1000).left;
  const double p95 = psnr(raw, q95), p60 = psnr(raw, q60);
  EXPECT_GT(p95, p60 + 3);
  EXPECT_GT(p60, 28.0);  // quality 60 on a smooth texture: visible blocks, not a broken image
  EXPECT_LT(p95, 60.0);  // quality 95 still changes pixels
  EXPECT_GT(cv::norm(raw, q95, cv::NORM_L1), 0.0);
  std::cout << "[ measured ] JPEG PSNR vs uncompressed: quality 95 " << p95 << " dB, quality 60 " << p60 << " dB\n";
}

// Random dots: dark discs covering pi r^2 density of the surface; the mean is albedo (1 - contrast
// coverage) and the fraction of dark pixels the coverage.
TEST(SynthMaterials, DotsCoverTheirArea) {
  cv::setNumThreads(2);
  const double albedo = 0.6, contrast = 0.8, r = 3, density = 1;  // per cm^2
  const double coverage = CV_PI * r * r * density / 100;
  // 250 mm away with f = 200: 0.8 px per mm, disc radius 2.4 px, cells 8 px
  const cv::Mat g = gray64(render_wall(flat_rig(), "type: dots, albedo: 0.6, contrast: 0.8, radius_mm: 3.0, density: 1.0", 250).left);
  const double mean = cv::mean(g)[0], expect = 255 * albedo * (1 - contrast * coverage);
  const double mid = 255 * albedo * (1 - contrast / 2);
  const double dark = double(cv::countNonZero(g < mid)) / double(g.total());
  EXPECT_NEAR(mean / expect, 1.0, 0.01);
  EXPECT_NEAR(dark, coverage, 0.02);
  std::cout << "[ measured ] dots: mean " << mean << " DN (analytic " << expect << "), dark fraction " << dark
            << " (coverage " << coverage << ")\n";
}

// Wallpaper: the motif repeats with its period: the autocorrelation peaks at T = 12 px along both
// image axes (30 mm at 500 mm with f = 200) and is low in between.
TEST(SynthMaterials, WallpaperRepeatsWithItsPeriod) {
  cv::setNumThreads(2);
  const cv::Mat g = gray64(
      render_wall(flat_rig(), "type: wallpaper, albedo: 0.5, contrast: 0.6, period_mm: 30.0, motif_cells: 6", 500).left);
  const cv::Rect r(40, 40, 200, 120);
  for (const bool along_x : {true, false}) {
    const cv::Mat a = g(r) - cv::mean(g(r))[0];
    auto corr = [&](int lag) {
      const cv::Rect s = along_x ? cv::Rect(r.x + lag, r.y, r.width, r.height) : cv::Rect(r.x, r.y + lag, r.width, r.height);
      const cv::Mat b = g(s) - cv::mean(g(s))[0];
      return a.dot(b) / std::sqrt(a.dot(a) * b.dot(b));
    };
    int best = 0;
    double best_c = -2, low = 2;
    for (int lag = 4; lag <= 30; ++lag) {
      const double c = corr(lag);
      if (lag <= 8) low = std::min(low, c);
      if (c > best_c) {
        best_c = c;
        best = lag;
      }
    }
    EXPECT_TRUE(best == 12 || best == 24) << (along_x ? "x" : "y") << " peak at " << best;
    EXPECT_GT(corr(12), 0.95);
    EXPECT_LT(low, 0.3);  // a motif with detail, not a smooth field
    std::cout << "[ measured ] wallpaper autocorrelation along " << (along_x ? "x" : "y") << ": peak at " << best
              << " px (period 12), r(12) " << corr(12) << ", min r(4..8) " << low << "\n";
  }
}

// Carpet grain: independent uniform cells of g px; a pixel's box average has the standard deviation
// sigma phi(g), phi = g (1 - g/3) per axis for g <= 1 and 1 - 1/(3 g) above (random cell phase:
// g irrational), sigma = albedo contrast / sqrt(3) * 255.
TEST(SynthMaterials, CarpetGrainHasItsScale) {
  cv::setNumThreads(2);
  const double albedo = 0.5, contrast = 0.8, sigma = 255 * albedo * contrast / std::sqrt(3.0);
  for (const double g_px : {0.537, 3.71}) {
    std::ostringstream m;
    m << "type: carpet, albedo: 0.5, contrast: 0.8, grain_mm: " << g_px * 1000 / 200;
    const cv::Mat g = gray64(render_wall(flat_rig(), m.str(), 1000, 8).left);
    cv::Scalar mu, sd;
    cv::meanStdDev(g, mu, sd);
    const double phi = g_px <= 1 ? g_px * (1 - g_px / 3) : 1 - 1 / (3 * g_px);
    EXPECT_NEAR(sd[0] / (sigma * phi), 1.0, 0.04) << "grain " << g_px << " px";
    EXPECT_NEAR(mu[0], 255 * albedo, 2.0);
    std::cout << "[ measured ] carpet grain " << g_px << " px: std " << sd[0] << " DN (analytic " << sigma * phi << ")\n";
  }
}

// A glossy plane facing the rig: the headlight (at the left camera) shows its Blinn-Phong highlight
// where the half vector meets the normal: at the foot of the left camera's perpendicular in the left
// image, and below the midpoint of the two cameras in the right one (so the views differ).
TEST(SynthMaterials, SpecularHighlightSitsWhereTheMirrorGeometryPutsIt) {
  cv::setNumThreads(2);
  const std::string lighting = "ambient: 0.2, headlight: 0.5";
  const std::string rig = flat_rig("", lighting);
  const synth::RenderedFrame matte = render_wall(rig, "type: plain, albedo: 0.3", 1000);
  const synth::RenderedFrame glossy = render_wall(rig, "type: plain, albedo: 0.3, specular: 0.8, shininess: 400.0", 1000);
  // expected highlight pixels: left (cx, cy); right: the plane point X = B / 2 seen from X = B
  const cv::Point2d expect[2] = {{159.5, 119.5}, {159.5 - 200 * 60.0 / 1000, 119.5}};
  for (int cam = 0; cam < 2; ++cam) {
    const cv::Mat d = gray64(cam == 0 ? glossy.left : glossy.right) - gray64(cam == 0 ? matte.left : matte.right);
    double hi;
    cv::minMaxLoc(d, nullptr, &hi);
    EXPECT_NEAR(hi, 255 * 0.5 * 0.8, 2.0);  // the full highlight at its peak
    double sw = 0, su = 0, sv = 0;
    for (int v = 0; v < d.rows; ++v)
      for (int u = 0; u < d.cols; ++u) {
        const double w = d.at<double>(v, u) - hi / 2;
        if (w <= 0) continue;
        sw += w;
        su += w * u;
        sv += w * v;
      }
    const cv::Point2d c(su / sw, sv / sw);
    EXPECT_LT(cv::norm(c - expect[cam]), 0.2) << "camera " << cam << " highlight at " << c;
    std::cout << "[ measured ] highlight camera " << cam << " at " << c << " (mirror point " << expect[cam] << ")\n";
  }
}

namespace {

// kRig with the left and right k1 replaced (strong barrel distortion when k1 = -0.35).
std::string rig_with_k1(double k1, double fx = 350) {
  std::string r = kRig;
  std::ostringstream a, b;
  a << std::fixed << std::setprecision(2) << "fx: " << fx << ", fy: " << fx + 1 << ", cx: 161.0, cy: 119.0, dist: [ " << k1 << ",";
  b << std::fixed << std::setprecision(2) << "fx: " << fx + 2 << ", fy: " << fx + 2.5 << ", cx: 158.5, cy: 121.0, dist: [ " << k1 + 0.02 << ",";
  for (const auto& [from, to] : {std::pair<std::string, std::string>{"fx: 350.0, fy: 351.0, cx: 161.0, cy: 119.0, dist: [ -0.2,", a.str()},
                                  {"fx: 352.0, fy: 352.5, cx: 158.5, cy: 121.0, dist: [ -0.18,", b.str()}})
    r.replace(r.find(from), from.size(), to);
  return r;
}

}  // namespace

// Lasers in any orientation: diagonal fans (roll 45 and -60 deg, panned and tilted), red and green,
// thin and thick sheets, through mild and strong (k1 = -0.35) distortion where the stripes curve:
// every truth point lies on the rendered peak of the laser's own colour channel.
TEST(SynthLasers, DiagonalStripesOfAnyColourLieOnTheirTruth) {
  cv::setNumThreads(2);
  struct Laser {
    std::string keys;
    int channel;  // BGR
  };
  const std::vector<Laser> lasers = {
      {"origin_mm: [ 60.0, -30.0, 0.0 ], roll_deg: 45.0, pan_deg: 3.0, tilt_deg: 2.0, color: green, sigma_mm: 1.0, power: 400.0", 1},
      {"origin_mm: [ -50.0, 20.0, 0.0 ], roll_deg: -60.0, pan_deg: -4.0, tilt_deg: -3.0, color: red, sigma_mm: 2.5, "
       "power: 400.0", 2},
  };
  for (const double k1 : {-0.2, -0.35}) {
    TempDir tmp;
    std::ostringstream s;
    s << "%YAML:1.0\n---\n" << rig_with_k1(k1) << "render: { supersample: 3 }\nmaterials:\n"
      << "  - { name: m, type: plain, albedo: 0.35 }\nobjects:\n"  // dark enough that the stripe does not clip
      << "  - { kind: quad, name: wall, material: m, frame: camera, center_mm: [ 0.0, 0.0, 900.0 ], size_mm: [ 5000.0, 5000.0 ] }\n"
      << "lasers:\n";
    for (const auto& l : lasers) s << "  - { " << l.keys << ", half_angle_deg: 60.0 }\n";
    write_file(tmp / "s.yaml", s.str());
    synth::SimOptions opt;
    opt.noise_free = true;
    const Simulator sim = Simulator::from_file(tmp / "s.yaml", opt);
    for (int laser = 0; laser < 2; ++laser) {
      synth::FrameState st = sim.default_state(0);
      st.lasers[size_t(1 - laser)].on = false;
      const PeakCheck pc = stripe_truth_on_peak(sim.render(st), laser, lasers[size_t(laser)].channel);
      EXPECT_GT(pc.checked, 400) << "k1 " << k1 << " laser " << laser;
      EXPECT_LT(pc.skipped, pc.checked / 4);  // the image border, and right-camera profiles with tails
      for (const double e : pc.errors) EXPECT_LT(e, 0.05) << "k1 " << k1 << " laser " << laser;
      std::vector<double> e = pc.errors;
      std::sort(e.begin(), e.end());
      std::cout << "[ measured ] k1 " << k1 << " laser " << laser << ": " << pc.checked << " truth points ("
                << pc.skipped << " skipped), |centroid - truth| median " << e[e.size() / 2] << " p95 "
                << e[e.size() * 95 / 100] << " worst " << e.back() << " px\n";
    }
  }
}

// Strong barrel distortion (k1 = -0.35, k2 = 0.05 with f = 260 px): r -> r (1 + k1 r^2 + k2 r^4)
// folds where its derivative vanishes, beyond which no ray is imaged; pixels outside the fold's image radius stay
// black with no depth, pixels inside are rendered, and known points project onto rendered dots.
TEST(SynthDistortion, StrongBarrelRendersWithCorrectTruth) {
  cv::setNumThreads(2);
  const double k1 = -0.35;
  const std::string rig = rig_with_k1(k1, 260);
  // Points across the image up to its edges (left-camera normalized x in -0.45..0.6, y in +-0.42).
  std::vector<cv::Point3d> points;
  int k = 0;
  for (double x : {-0.45, 0.05, 0.6})
    for (double y : {-0.42, 0.02, 0.42}) {
      const double z = 800 + 40 * k++;
      points.emplace_back(x * z, y * z, z);
    }
  int outside = 0;
  // the lens compresses the image ~2x in area near the fold: less energy per dot
  const auto errors = dot_centroid_errors(rig, points, 2.5, &outside, 100);
  EXPECT_LE(outside, 2);
  for (const double e : errors) EXPECT_LT(e, 0.05);
  std::cout << "[ measured ] k1 -0.35: dot centroid vs projection over " << errors.size() << " views, worst "
            << worst_of(errors) << " px\n";

  // The fold: radius of the distorted image r_d(r_fold) in normalized units.
  TempDir tmp;
  write_file(tmp / "s.yaml", "%YAML:1.0\n---\n" + rig +
                                 "render: { supersample: 3 }\nmaterials:\n  - { name: m, type: plain, albedo: 0.5 }\nobjects:\n"
                                 "  - { kind: quad, name: q, material: m, frame: camera, center_mm: [ 0.0, 0.0, 1000.0 ], "
                                 "size_mm: [ 20000.0, 20000.0 ] }\n");
  const Simulator sim = Simulator::from_file(tmp / "s.yaml");
  EXPECT_LT(sim.ray_table_error_px(), 1e-4);
  const synth::RenderedFrame f = sim.render(sim.default_state(0));
  // the distorted radius r (1 + k1 r^2 + k2 r^4) at its first maximum (kRig's k2 = 0.05)
  double rd_max = 0;
  for (double r = 0; r < 3; r += 1e-5) {
    const double rd = r * (1 + k1 * r * r + 0.05 * r * r * r * r);
    if (rd < rd_max) break;
    rd_max = rd;
  }
  int black = 0, lit = 0;
  for (int v = 0; v < f.left.rows; ++v)
    for (int u = 0; u < f.left.cols; ++u) {
      const double rd = std::hypot((u - 161.0) / 260, (v - 119.0) / 261);
      const int g = f.left.at<cv::Vec3b>(v, u)[1];
      if (rd > 1.02 * rd_max) {
        EXPECT_EQ(g, 0) << u << "," << v;
        EXPECT_FALSE(std::isfinite(f.depth_left.at<float>(v, u))) << u << "," << v;
        ++black;
      } else if (rd < 0.98 * rd_max) {
        EXPECT_NEAR(g, 128, 1) << u << "," << v;
        EXPECT_TRUE(std::isfinite(f.depth_left.at<float>(v, u))) << u << "," << v;
        ++lit;
      }
    }
  EXPECT_GT(black, 100);  // the four corners are beyond the fold
  EXPECT_GT(lit, 50000);
  // the truth disparity of the rectified grid, where defined, is that of the plane at Z = 1000
  const Rig& r = sim.rig();
  const cv::Matx33d R1(r.R1);
  const cv::Matx34d P1(r.P1), P2(r.P2);
  int n = 0;
  for (int y = 0; y < f.disparity_rect.rows; y += 3)
    for (int x = 0; x < f.disparity_rect.cols; x += 3) {
      const float d = f.disparity_rect.at<float>(y, x);
      if (!std::isfinite(d)) continue;
      const cv::Vec3d ray = R1.t() * cv::Vec3d((x - P1(0, 2)) / P1(0, 0), (y - P1(1, 2)) / P1(1, 1), 1);
      const cv::Vec3d X = ray * (1000 / ray[2]);
      EXPECT_NEAR(d, -P2(0, 3) / (R1 * X)[2], 1e-3);
      ++n;
    }
  EXPECT_GT(n, 1000);
  std::cout << "[ measured ] k1 -0.35: " << black << " pixels beyond the fold black, " << lit << " inside lit\n";
}

namespace {

// A textured stereo scene through a distorted 640 x 480 rig with `sensor` keys added to rig.sensor:
// a floor, a back wall and boxes of every new material, one of them glossy, and a diagonal laser.
std::string effects_scene(const std::string& sensor, bool laser) {
  std::string s = R"(%YAML:1.0
---
rig:
  image_width: 640
  image_height: 480
  left: { fx: 700.0, fy: 700.0, cx: 321.0, cy: 238.0, dist: [ -0.2, 0.05, 0.0005, -0.0003, 0.0 ] }
  right: { fx: 702.0, fy: 701.0, cx: 318.5, cy: 241.0, dist: [ -0.19, 0.045, -0.0004, 0.0002, 0.0 ] }
  baseline_mm: 120.0
  right_rotation_deg: [ 0.3, -0.5, 0.2 ]
  sensor: { SENSOR }
rig_pose: { position_mm: [ 0.0, 400.0, 0.0 ], pitch_deg: 10.0 }
materials:
  - { name: floor, type: texture, albedo: 0.45, contrast: 0.5, scale_mm: 60.0, octaves: 6 }
  - { name: wall, type: texture, albedo: 0.55, contrast: 0.5, scale_mm: 80.0, specular: 0.3, shininess: 30.0 }
  - { name: carpet, type: carpet, albedo: 0.4, contrast: 0.7, grain_mm: 4.0 }
  - { name: dots, type: dots, albedo: 0.7, contrast: 0.7, density: 0.3, radius_mm: 5.0 }
  - { name: paper, type: wallpaper, albedo: 0.5, contrast: 0.5, period_mm: 90.0, motif_cells: 5 }
objects:
  - { kind: floor, name: floor, material: floor }
  - { kind: wall, name: back, material: wall, from_mm: [ -4000.0, 2600.0 ], to_mm: [ 4000.0, 2600.0 ], height_mm: 2500.0 }
  - { kind: box, name: b1, material: carpet, center_mm: [ -450.0, 250.0, 1500.0 ], size_mm: [ 400.0, 500.0, 300.0 ], yaw_deg: 20.0 }
  - { kind: box, name: b2, material: dots, center_mm: [ 350.0, 200.0, 1300.0 ], size_mm: [ 300.0, 400.0, 300.0 ], yaw_deg: -15.0 }
  - { kind: box, name: b3, material: paper, center_mm: [ 50.0, 350.0, 2000.0 ], size_mm: [ 500.0, 700.0, 200.0 ] }
)";
  s.replace(s.find("SENSOR"), 6, sensor);
  if (laser)
    s += "lasers:\n  - { origin_mm: [ 60.0, -40.0, 0.0 ], roll_deg: 30.0, tilt_deg: 8.0, color: green, power: 200.0, "
         "sigma_mm: 1.5 }\n";
  return s;
}

}  // namespace

// Every effect on (materials, specular on surfaces and laser, vignetting, depth-dependent defocus,
// motion blur, noise, gamma, JPEG): the same scene and seed give byte-identical images and truth at
// one and at two threads.
TEST(SynthSensor, EveryEffectIsDeterministicAtAnyThreadCount) {
  TempDir tmp;
  write_file(tmp / "s.yaml", effects_scene("noise_sigma: 2.0, shot_gain: 0.05, ambient: 0.5, headlight: 0.4, exposure: 1.1, "
                                           "vignetting: 0.3, defocus_px: 1.5, focus_mm: 1500.0, motion_blur_px: 3.0, "
                                           "motion_blur_deg: 30.0, gamma: 2.2, jpeg_quality: 75",
                                           true));
  cv::setNumThreads(1);
  const Simulator a_sim = Simulator::from_file(tmp / "s.yaml", 5);
  const synth::RenderedFrame a = a_sim.render(a_sim.default_state(0));
  cv::setNumThreads(2);
  const Simulator b_sim = Simulator::from_file(tmp / "s.yaml", 5);
  const synth::RenderedFrame b = b_sim.render(b_sim.default_state(0));
  for (const auto& [x, y] : {std::pair{&a.left, &b.left}, {&a.right, &b.right}, {&a.left_off, &b.left_off},
                             {&a.right_off, &b.right_off}}) {
    ASSERT_FALSE(x->empty());
    EXPECT_EQ(cv::norm(*x, *y, cv::NORM_INF), 0.0);
  }
  EXPECT_EQ(cv::norm(a.disparity_rect, b.disparity_rect, cv::NORM_INF), 0.0);
  EXPECT_EQ(a.truth["stripes"].dump(), b.truth["stripes"].dump());
  EXPECT_GT(a.truth["stripes"].size(), 0u);
}

// Truth check: OpenCV's StereoSGBM on the rectified, moderately degraded textured pair (noise 2 DN,
// gamma 2.2, vignetting 0.3, 0.7 px defocus, JPEG 85) agrees with the truth disparity within 1 px on
// >= 90 % of the textured pixels also visible in the right image and right of the search range;
// pixels SGBM leaves invalid count as disagreeing. SGBM's 5 x 5 window is biased on surfaces slanted
// in y (the floor: disparity grows 0.3 px per row), so those pixels are checked instead by a
// one-row matcher (SSD over 21 px, 1/32 px steps) on the noise-free pair, whose median offset from
// the truth must be ~0 (a truth error would shift it).
TEST(SynthSensor, SgbmOnADegradedPairAgreesWithTheTruthDisparity) {
  cv::setNumThreads(2);
  TempDir tmp;
  write_file(tmp / "s.yaml", effects_scene("noise_sigma: 2.0, shot_gain: 0.02, ambient: 0.6, headlight: 0.3, vignetting: 0.3, "
                                           "defocus_px: 0.7, gamma: 2.2, jpeg_quality: 85",
                                           false));
  const Simulator sim = Simulator::from_file(tmp / "s.yaml", 3);
  const synth::RenderedFrame f = sim.render(sim.default_state(0));
  const RectifyMaps maps = make_rectify_maps(sim.rig());
  cv::Mat lr, rr, lg, rg, disp;
  rectify_pair(maps, f.left, f.right, lr, rr);
  cv::cvtColor(lr, lg, cv::COLOR_BGR2GRAY);
  cv::cvtColor(rr, rg, cv::COLOR_BGR2GRAY);
  const int num = 128, block = 5;
  auto sgbm = cv::StereoSGBM::create(0, num, block, 8 * block * block, 32 * block * block, 1, 0, 10, 100, 2,
                                     cv::StereoSGBM::MODE_SGBM);
  sgbm->compute(lg, rg, disp);
  const cv::Mat& t = f.disparity_rect;
  int n = 0, good = 0, n_all = 0, good_all = 0;
  std::vector<double> slanted;  // one-row matcher - truth on the y-slanted pixels, px
  cv::Mat L, R;
  {
    // the one-row matcher is too weak for the noise: it runs on the same pair without noise
    synth::SimOptions opt;
    opt.noise_free = true;
    const Simulator clean = Simulator::from_file(tmp / "s.yaml", opt);
    const synth::RenderedFrame fc = clean.render(clean.default_state(0));
    cv::Mat a, b;
    rectify_pair(maps, fc.left, fc.right, a, b);
    cv::cvtColor(a, L, cv::COLOR_BGR2GRAY);
    cv::cvtColor(b, R, cv::COLOR_BGR2GRAY);
    L.convertTo(L, CV_64F);
    R.convertTo(R, CV_64F);
  }
  for (int y = 1; y + 1 < disp.rows; ++y)
    for (int x = num; x < disp.cols - 10; ++x) {
      const float d_true = t.at<float>(y, x);
      if (f.material_rect.at<uchar>(y, x) != 1 || f.visible_rect.at<uchar>(y, x) != 255 || !std::isfinite(d_true)) continue;
      const double dy = 0.5 * (t.at<float>(y + 1, x) - t.at<float>(y - 1, x));
      const short d = disp.at<short>(y, x);
      const bool ok = d >= 0 && std::abs(d / 16.0 - d_true) <= 1.0;
      ++n_all;
      good_all += ok;
      if (std::isfinite(dy) && std::abs(dy) < 0.1) {
        ++n;
        good += ok;
      } else if (std::isfinite(dy) && y % 3 == 0 && x % 7 == 0 && x - d_true - 14 >= 0) {
        double best = 1e18, bd = 0;
        for (double dd = d_true - 3; dd <= d_true + 3; dd += 1.0 / 32) {
          double ssd = 0;
          for (int k = -10; k <= 10; ++k) {
            const double xr = x + k - dd;
            const int x0 = int(std::floor(xr));
            const double a = xr - x0;
            const double e = L.at<double>(y, x + k) - ((1 - a) * R.at<double>(y, x0) + a * R.at<double>(y, x0 + 1));
            ssd += e * e;
          }
          if (ssd < best) {
            best = ssd;
            bd = dd;
          }
        }
        slanted.push_back(bd - d_true);
      }
    }
  ASSERT_GT(n, 50000);
  ASSERT_GT(slanted.size(), 500u);
  const double frac = double(good) / n;
  EXPECT_GE(frac, 0.90);
  std::sort(slanted.begin(), slanted.end());
  const double med = slanted[slanted.size() / 2];
  size_t within = 0;
  for (const double e : slanted) within += std::abs(e) <= 1.0;
  EXPECT_LT(std::abs(med), 0.1);
  std::cout << "[ measured ] SGBM vs truth disparity: " << 100 * frac << " % within 1 px on " << n
            << " textured visible pixels not slanted in y (" << 100.0 * good_all / n_all << " % on all " << n_all
            << "); slanted (floor) pixels by a one-row matcher: median " << med << " px, "
            << 100.0 * double(within) / double(slanted.size()) << " % within 1 px of " << slanted.size() << "\n";
}

// A laser line on a glossy plane facing the rig: the laser's own highlight (laser-on minus laser-off,
// glossy minus matte) peaks along the stripe where the half vector between the laser origin
// (X = 100 mm) and the camera meets the normal: the plane point midway between them in X.
TEST(SynthMaterials, LaserHighlightOnAGlossySurfaceFollowsTheMirrorGeometry) {
  cv::setNumThreads(2);
  const std::string rig = flat_rig("", "ambient: 0.3, headlight: 0.0");
  auto render = [&](const std::string& material) {
    TempDir tmp;
    write_file(tmp / "s.yaml", "%YAML:1.0\n---\n" + rig + "render: { supersample: 3 }\nmaterials:\n  - { name: m, " + material +
                                   " }\nobjects:\n  - { kind: quad, name: q, material: m, frame: camera, center_mm: [ 0.0, 0.0, 1000.0 ], "
                                   "size_mm: [ 5000.0, 5000.0 ] }\nlasers:\n  - { origin_mm: [ 100.0, 0.0, 0.0 ], color: green, "
                                   "sigma_mm: 3.0, power: 100.0, half_angle_deg: 60.0 }\n");
    synth::SimOptions opt;
    opt.noise_free = true;
    const Simulator sim = Simulator::from_file(tmp / "s.yaml", opt);
    return sim.render(sim.default_state(0));
  };
  const synth::RenderedFrame matte = render("type: plain, albedo: 0.3");
  const synth::RenderedFrame glossy = render("type: plain, albedo: 0.3, specular: 0.8, shininess: 400.0");
  // left camera at X = 0: mirror point X = 50 -> u = cx + 200 * 50 / 1000; right at X = 120: X = 110 -> -10 in its frame
  const double expect[2] = {159.5 + 10, 159.5 - 2};
  for (int cam = 0; cam < 2; ++cam) {
    auto laser_only = [&](const synth::RenderedFrame& f) {
      cv::Mat on, off;
      (cam == 0 ? f.left : f.right).convertTo(on, CV_64FC3);
      (cam == 0 ? f.left_off : f.right_off).convertTo(off, CV_64FC3);
      std::vector<cv::Mat> ch;
      cv::split(on - off, ch);
      return ch[1];  // green
    };
    const cv::Mat d = laser_only(glossy) - laser_only(matte);
    cv::Mat profile;
    cv::reduce(d.rowRange(112, 128), profile, 0, cv::REDUCE_SUM, CV_64F);  // across the stripe (row 119.5)
    double hi;
    cv::minMaxLoc(profile, nullptr, &hi);
    ASSERT_GT(hi, 100.0) << "no laser highlight in camera " << cam;
    double sw = 0, su = 0;
    for (int u = 0; u < profile.cols; ++u) {
      const double w = profile.at<double>(0, u) - hi / 2;
      if (w <= 0) continue;
      sw += w;
      su += w * u;
    }
    EXPECT_NEAR(su / sw, expect[cam], 0.3) << "camera " << cam;
    std::cout << "[ measured ] laser highlight camera " << cam << " at u " << su / sw << " (mirror point " << expect[cam]
              << ")\n";
  }
}

// --dump-config with non-default flags (a family draw, seed, frames, supersample), fed back with
// --config, renders the same dataset as the flags did (bytes, but for the provenance comments and
// records' meta); a flag beside --config wins; an unknown key is bad input naming file and key.
TEST(SynthCli, DumpedConfigReplaysToTheSameDataset) {
  TempDir tmp;
  const std::string family = (binocle::testing::source_dir() / "data/families/boxes.yaml").string();
  const std::vector<std::string> flags = {family, "-o", (tmp / "a").string(), "--draw", "3", "--frames", "1",
                                          "--supersample", "1"};
  auto dump_args = flags;
  dump_args.push_back("--dump-config");
  const auto dump = run_tool("binocle-synth", dump_args);
  ASSERT_EQ(dump.exit_code, 0) << dump.err;
  json cfg = json::parse(dump.out);
  EXPECT_EQ(cfg["draw"], 3);
  EXPECT_EQ(cfg["seed"], 3);  // --draw N without --seed renders with seed N
  cfg["output"] = (tmp / "b").string();
  const fs::path cfg_file = tmp / "synth.json";
  std::ofstream(cfg_file) << cfg.dump(2);

  const auto a = run_tool("binocle-synth", flags);
  ASSERT_EQ(a.exit_code, 0) << a.err;
  const auto b = run_tool("binocle-synth", {family, "--config", cfg_file.string()});
  ASSERT_EQ(b.exit_code, 0) << b.err;
  std::string out_a = a.out;
  for (size_t p; (p = out_a.find((tmp / "a").string())) != std::string::npos;)
    out_a.replace(p, (tmp / "a").string().size(), (tmp / "b").string());
  EXPECT_EQ(out_a, b.out);
  const auto fa = binocle::testing::files_without_run_names(tmp / "a");
  const auto fb = binocle::testing::files_without_run_names(tmp / "b");
  EXPECT_TRUE(fa.count("left/000000.png") && fa.count("scene_drawn.yaml")) << fa.size();
  EXPECT_TRUE(fa == fb) << fa.size() << " vs " << fb.size() << " files";

  const auto wins = run_tool("binocle-synth", {family, "--config", cfg_file.string(), "--seed", "9", "--dump-config"});
  ASSERT_EQ(wins.exit_code, 0) << wins.err;
  EXPECT_EQ(json::parse(wins.out)["seed"], 9);
  EXPECT_EQ(json::parse(wins.out)["draw"], 3);
  std::ofstream(cfg_file) << R"({"seeds": 1})";
  const auto bad = run_tool("binocle-synth", {family, "--config", cfg_file.string(), "-o", (tmp / "c").string()});
  EXPECT_EQ(bad.exit_code, 3);
  EXPECT_NE(bad.err.find(cfg_file.string() + ": unknown key 'seeds'"), std::string::npos) << bad.err;
  EXPECT_FALSE(fs::exists(tmp / "c"));
}
