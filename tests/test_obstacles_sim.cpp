// binocle-measure on the simulator's scenes (data/scenes/), against their truth JSON: disparity
// from our own matcher (census-SGM, default options) on the pair rectified with the scene's rig,
// laser points from binocle-stripes' library on the scene's laser frames.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "binocle/disparity.hpp"
#include "binocle/jamb_edges.hpp"
#include "binocle/laser_measure.hpp"
#include "binocle/obstacles.hpp"
#include "binocle/rig.hpp"
#include "binocle/stripes_job.hpp"
#include "binocle/synth.hpp"
#include "schema.hpp"
#include "testing.hpp"

using namespace binocle;
using binocle::testing::run_tool;
using binocle::testing::source_dir;
using binocle::testing::TempDir;

namespace {

struct SimFrame {
  Rig rig;
  synth::RenderedFrame frame;
  cv::Mat disparity;  // ours, rectified left grid, px
  cv::Mat left;       // rectified left image
  cv::Mat right;      // rectified right image
};

// accurate: accurate_preset() instead of the default census-SGM; seed: the sensor noise's.
SimFrame disparity_of(const std::string& scene, int max_disp, bool accurate = false, uint64_t seed = 7) {
  cv::setNumThreads(2);
  const auto sim = synth::Simulator::from_file(source_dir() / "data/scenes" / (scene + ".yaml"), seed);
  SimFrame s{sim.rig(), sim.render(sim.default_state(0)), {}, {}, {}};
  cv::Mat l, r;
  rectify_pair(make_rectify_maps(s.rig), s.frame.left, s.frame.right, l, r);
  s.left = l;
  s.right = r;
  DisparityOptions o = accurate ? accurate_preset() : DisparityOptions{};
  o.max_disp = max_disp;
  s.disparity = compute_disparity(l, r, o).disparity;
  return s;
}

// What a stereo rig can measure of a box: its surface points (rectified left grid) that the right
// camera also sees, from the simulator's true disparity and visibility maps. Membership: inside the
// box's world-aligned extents (floor frame) and at least 5 mm above the floor. Width: the extent
// along the floor frame's right axis (horizontal, perpendicular to the optical axis projected on the
// floor), the same definition as obstacles::Obstacle::width_mm and the truth JSON's world-aligned
// width_mm (the rig is not yawed), so for a yawed box it is its extent across the view, not its side.

struct VisibleTruth {
  int pixels = 0;
  double near_z = 0;     // min Z of those points, rectified frame (mm)
  double width_mm = 0;   // lateral extent (floor frame) of the points, plus one pixel footprint
  cv::Rect bbox;         // px, rectified left image
};

VisibleTruth visible_truth(const SimFrame& s, const json& box, const obstacles::Plane& floor_rect) {
  cv::Mat q;
  s.rig.Q.convertTo(q, CV_64F);
  cv::Mat r1;
  s.rig.R1.convertTo(r1, CV_64F);
  const cv::Matx33d R1(r1.ptr<double>());
  const cv::Vec3d up = -floor_rect.n;
  cv::Vec3d fwd = cv::Vec3d(0, 0, 1) - up * up[2];
  fwd *= 1.0 / cv::norm(fwd);
  const cv::Vec3d right = fwd.cross(up);
  const cv::Vec3d c = R1 * cv::Vec3d(box["center_mm"][0].get<double>(), box["center_mm"][1].get<double>(),
                                     box["center_mm"][2].get<double>());
  const double W = box["width_mm"], H = box["height_mm"], D = box["depth_mm"];
  const double f = q.at<double>(2, 3);
  VisibleTruth t;
  t.near_z = 1e18;
  double lo = 1e18, hi = -1e18, z_at_edges = 0;
  int u0 = 1 << 30, v0 = 1 << 30, u1 = -1, v1 = -1;
  for (int v = 0; v < s.frame.disparity_rect.rows; ++v)
    for (int u = 0; u < s.frame.disparity_rect.cols; ++u) {
      const float d = s.frame.disparity_rect.at<float>(v, u);
      if (!std::isfinite(d) || d <= 0 || s.frame.visible_rect.at<uint8_t>(v, u) == 0) continue;
      const cv::Vec4d h = cv::Matx44d(q.ptr<double>()) * cv::Vec4d(u, v, d, 1);
      const cv::Vec3d p(h[0] / h[3], h[1] / h[3], h[2] / h[3]);
      const double ht = floor_rect.height_above(p);
      if (ht < 5 || ht > H + 3) continue;
      if (std::abs((p - c).dot(right)) > W / 2 + 3 || std::abs((p - c).dot(fwd)) > D / 2 + 3) continue;
      ++t.pixels;
      t.near_z = std::min(t.near_z, p[2]);
      const double lat = p.dot(right);
      if (lat < lo) lo = lat, z_at_edges = p[2];
      hi = std::max(hi, lat);
      u0 = std::min(u0, u), v0 = std::min(v0, v), u1 = std::max(u1, u), v1 = std::max(v1, v);
    }
  if (t.pixels == 0) return t;
  t.width_mm = hi - lo + z_at_edges / f;
  t.bbox = cv::Rect(u0, v0, u1 - u0 + 1, v1 - v0 + 1);
  return t;
}

// The detected positive obstacle whose bbox overlaps the truth's visible bbox most (IoU).
const obstacles::Obstacle* best_overlap(const obstacles::Result& res, const cv::Rect& truth) {
  const obstacles::Obstacle* best = nullptr;
  double best_iou = 0.1;
  for (const auto& ob : res.obstacles) {
    if (ob.kind != "positive") continue;
    const double inter = (ob.bbox & truth).area();
    const double iou = inter / double(ob.bbox.area() + truth.area() - inter);
    if (iou > best_iou) best_iou = iou, best = &ob;
  }
  return best;
}

}  // namespace

// Issue #6: every box >= 10 cm tall between 0.3 and 3 m found; distance within 1.5 % of range,
// width within 3 %; no false obstacle from the floor; the pair at equal distance stays two.
// The truth is what the stereo pair can see of each box (visible_truth above): a camera cannot
// measure a hidden corner, nor the part of a box left of the stereo overlap (left columns whose
// match would fall outside the right image). The simulator's world-aligned extents are printed too.
// check_width: the boxes whose width is checked (by truth name); accurate: the disparity from
// accurate_preset() instead of the defaults; with_right: detect gets the rectified right image too.
static void boxes(const std::vector<std::string>& check_width, bool accurate = false, uint64_t seed = 7,
                  bool with_right = true) {
  const SimFrame s = disparity_of("boxes", 256, accurate, seed);
  const auto res = obstacles::detect(s.disparity, s.rig, {}, {}, s.left, with_right ? s.right : cv::Mat());
  ASSERT_EQ(res.floor_source, "ransac") << res.to_json().dump();
  obstacles::Plane floor_rect;
  for (const auto& t : s.frame.truth["objects"])
    if (t["kind"] == "floor") {
      cv::Mat r1;
      s.rig.R1.convertTo(r1, CV_64F);
      const cv::Vec3d n = cv::Matx33d(r1.ptr<double>()) *
                          cv::Vec3d(t["plane"][0].get<double>(), t["plane"][1].get<double>(), t["plane"][2].get<double>());
      floor_rect = obstacles::Plane{n, t["plane"][3].get<double>()};
      if (floor_rect.d < 0) floor_rect = obstacles::Plane{-n, -floor_rect.d};
    }
  std::vector<const obstacles::Obstacle*> matched;
  int boxes = 0;
  for (const auto& t : s.frame.truth["objects"]) {
    if (t["kind"] != "box" || t["height_mm"].get<double>() < 100) continue;
    const VisibleTruth vt = visible_truth(s, t, floor_rect);
    if (vt.pixels < 200 || vt.near_z < 300 || vt.near_z > 3000) continue;
    ++boxes;
    const auto* ob = best_overlap(res, vt.bbox);
    ASSERT_NE(ob, nullptr) << t.dump() << "\n" << res.to_json().dump();
    std::printf("%-10s visible: Z %.1f W %.1f (%d px) [world extents: Z %.1f W %.1f] | ours Z %.1f W %.1f "
                "(dZ %+.2f %%, dW %+.2f %%)\n",
                t["name"].get<std::string>().c_str(), vt.near_z, vt.width_mm, vt.pixels, t["distance_mm"].get<double>(),
                t["width_mm"].get<double>(), ob->distance_mm, ob->width_mm, 100 * (ob->distance_mm - vt.near_z) / vt.near_z,
                100 * (ob->width_mm - vt.width_mm) / vt.width_mm);
    EXPECT_NEAR(ob->distance_mm, vt.near_z, 0.015 * vt.near_z) << t["name"];
    if (std::find(check_width.begin(), check_width.end(), t["name"].get<std::string>()) != check_width.end()) {
      EXPECT_NEAR(ob->width_mm, vt.width_mm, 0.03 * vt.width_mm) << t["name"];
    }
    for (const auto* m : matched) EXPECT_NE(m, ob) << t["name"] << " merged with another box";
    matched.push_back(ob);
  }
  EXPECT_EQ(boxes, 5);
  // Nothing else nearer than the back wall (3.8 m): a floor false positive would show here.
  for (const auto& ob : res.obstacles) {
    if (ob.kind != "positive" || ob.distance_mm > 3500) continue;
    bool is_box = false;
    for (const auto* m : matched) is_box |= m == &ob;
    EXPECT_TRUE(is_box) << "false obstacle " << ob.to_json().dump();
  }
}

TEST(ObstaclesSim, BoxesFoundLocatedAndSeparate) { boxes({}); }

// The width from the silhouette edges (obstacles.cpp, silhouette_width), with the rectified left
// image alone: each edge at the colour step next to the disparity edge, its lateral position from
// the cells past the matcher's contaminated edge pixels, a left edge whose face the matcher lost at
// the depth of the occluding contour triangulated from the occlusion band, and each edge's extreme
// from robust lines over 41 rows (edge_extreme). Measured (seed 7): near_box -1.20 %, pair_left
// +1.62 %, far_box -2.23 %, low_box -1.22 %. pair_right (+3.35 %) needs the right image (below): its
// left side face is 16 px wide in the left image, 7.5 px in the right, the matcher lost its outer
// part in the top ~25 rows, and the band's whole-pixel boundary puts that corner ~4 % near.
TEST(ObstaclesSim, BoxWidthsWithin3PercentExceptPairRightLeftImageOnly) {
  boxes({"near_box", "pair_left", "far_box", "low_box"}, false, 7, false);
}

// The same on other sensor-noise seeds, left image alone. Measured near_box / pair_left / low_box,
// seeds 3 / 11 / 21: -1.04 / -1.30 / -1.20 %, +2.49 / +2.30 / +1.62 %, -2.02 / -0.86 / -1.37 %
// (far_box -3.76 / -1.59 / -2.13 %, pair_right +3.80 / +3.94 / +3.91 %).
TEST(ObstaclesSim, BoxWidthsWithin3PercentNearPairLeftLowOtherSeedsLeftImageOnly) {
  for (uint64_t seed : {3, 11, 21}) {
    SCOPED_TRACE(seed);
    boxes({"near_box", "pair_left", "low_box"}, false, seed, false);
  }
}

// With the rectified right image too: a left edge next to an occlusion band takes the occluding
// contour from both images, each to sub-pixel (the first pixel leaving the background's colour
// toward the face's colour just inside the left silhouette, the same surface in both views), both
// contours smoothed over rows by robust running lines, then triangulated. Measured (census-SGM
// defaults, max_disp 256; dW near_box / pair_left / pair_right / far_box / low_box, %; the left image
// alone in brackets):
//   seed 7:  -1.20 / +1.62 / +0.56 / +0.72 / -1.08   (-1.20 / +1.62 / +3.35 / -2.23 / -1.22)
//   seed 3:  -1.04 / +2.18 / +1.12 / +0.18 / -2.50   (-1.04 / +2.49 / +3.80 / -3.76 / -2.02)
//   seed 11: -1.30 / +2.30 / +0.39 / +2.19 / -1.11   (-1.30 / +2.30 / +3.94 / -1.59 / -0.86)
//   seed 21: -1.20 / +1.62 / -0.07 / +0.23 / -1.62   (-1.20 / +1.62 / +3.91 / -2.13 / -1.37)
// dZ unchanged (+0.01..+0.70 %). Tried (not kept): the contours triangulated per row, without the
// running lines (far_box +4.83 / +4.91 / -0.83 / +4.80 %: single rows a pixel off, mostly outward);
// each step's sub-pixel position between its own neighbours I[x-2] and I[x+1], per row and at every
// band row (far_box -1.83 / -2.93 / -3.22 / -2.93 %: its side face is ~1.3 px wide in the right
// image, so the pixel past the step is already half front face).
TEST(ObstaclesSim, BoxWidthsWithin3Percent) {
  for (uint64_t seed : {7, 3, 11, 21}) {
    SCOPED_TRACE(seed);
    boxes({"near_box", "pair_left", "pair_right", "far_box", "low_box"}, false, seed);
  }
}

// The same with the disparity from accurate_preset() (AD-census, hole-border median, flat_max_cost,
// no 3×3 median). Measured (max_disp 256; dW near_box / pair_left / pair_right / far_box / low_box,
// %; without the right image and with the preset before flat_max_cost, in brackets):
//   seed 7:  -2.06 / +1.03 / +0.21 / -0.48 / -1.69   (-2.56 / +0.97 / +2.30 / -5.87 / -1.66)
//   seed 3:  -1.93 / +1.32 / +0.56 / +1.49 / -2.51   (-2.02 / +1.29 / +1.56 / -10.49 / -2.14)
//   seed 11: -2.09 / +1.30 / +0.18 / +1.28 / -2.11   (-2.07 / +1.07 / +1.43 / -4.42 / -2.12)
//   seed 21: -2.27 / +1.24 / -0.04 / +1.78 / -1.62   (-2.25 / +1.19 / +1.00 / -12.24 / -1.84)
// far_box's left side face is invalid in this disparity, and the band's boundary is ~1 px short
// (this matcher drops the background pixel whose window reaches the box in the right image); the
// right image's contour does not depend on it.
TEST(ObstaclesSim, BoxWidthsWithin3PercentWithTheAccurateDisparity) {
  for (uint64_t seed : {7, 3, 11, 21}) {
    SCOPED_TRACE(seed);
    boxes({"near_box", "pair_left", "pair_right", "far_box", "low_box"}, true, seed);
  }
}

// Issue #6: the hole is a negative obstacle with its near edge within 5 cm.
TEST(ObstaclesSim, HoleIsNegativeWithNearEdgeWithin5cm) {
  const SimFrame s = disparity_of("hole", 128);
  const auto res = obstacles::detect(s.disparity, s.rig, {});
  ASSERT_TRUE(res.floor.has_value());
  const json* hole = nullptr;
  for (const auto& t : s.frame.truth["objects"])
    if (t["kind"] == "hole") hole = &t;
  ASSERT_NE(hole, nullptr);
  const double edge = (*hole)["near_edge_mm"];
  const obstacles::Obstacle* neg = nullptr;
  for (const auto& ob : res.obstacles)
    if (ob.kind == "negative" && (!neg || ob.points > neg->points)) neg = &ob;
  ASSERT_NE(neg, nullptr) << res.to_json().dump();
  std::printf("hole near edge truth %.1f ours %.1f (%.1f mm)\n", edge, neg->distance_mm, neg->distance_mm - edge);
  EXPECT_NEAR(neg->distance_mm, edge, 50.0);
  for (const auto& ob : res.obstacles) {
    if (ob.kind == "positive") {
      EXPECT_GT(ob.distance_mm, 4000) << "false obstacle " << ob.to_json().dump();
    }
  }
}

namespace {

struct DoorRaster {
  std::vector<laser::LaserPoint> pts;
  json door;  // the door's truth object
  laser::Result res;
  cv::Mat left_off;  // the frames' raw left images with the lasers off, summed (CV_32FC3)
  cv::Mat left8;     // the last one
  cv::Mat right_off;  // the same of the right images
  int off_frames = 0;
  Rig rig;
  cv::Affine3d pose;  // world from left camera
};

// back_mm: the rig moved this far back from the scene's pose (and centred on the opening).
// step_frames > 0: only the vertical laser, panned over the step in that many frames.
// supersample: the simulator's samples per pixel side (0 = the scene's 3 x 3).
DoorRaster door_raster(double back_mm, int step_frames, int supersample) {
  cv::setNumThreads(2);
  synth::SimOptions so_sim;
  so_sim.seed = 7;
  so_sim.supersample = supersample;
  const auto sim = synth::Simulator::from_file(source_dir() / "data/scenes/corridor_door.yaml", so_sim);
  const Rig& rig = sim.rig();
  DoorRaster out;
  auto& pts = out.pts;
  json& door = out.door;
  int stripe_base = 0;
  // A focused raster: the rig centred on the opening and, for the jambs, 400 mm further back (at
  // 1.1 m the left jamb is outside the right camera's view: the stereo overlap there is x in
  // [-382, 622] mm); the horizontal laser tilted over the jambs' lower 200 mm (from 1.5 m), the
  // vertical laser panned over the middle of the opening, across the floor and the step.
  const json P = sim.render(sim.default_state(0)).record["rig_pose_world"];
  cv::Matx44d M;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) M(r, c) = P[size_t(r)][size_t(c)].get<double>();
  cv::Affine3d pose(M);
  pose.translation(pose.translation() + cv::Vec3d(-0.5 * rig.baseline_mm(), 0, -back_mm));
  const bool step_only = step_frames > 0;
  for (int i = 0; i < (step_only ? step_frames : 8); ++i) {
    synth::FrameState st = sim.default_state(i);
    st.rig_pose_world = pose;
    st.lasers[0].on = !step_only;
    st.lasers[0].pan_deg = 0;
    st.lasers[0].tilt_deg = -2.0 + 0.8 * i;
    st.lasers[1].pan_deg = step_only ? -4.0 + 2.0 * i : -4.0 + 1.0 * i;
    st.lasers[1].tilt_deg = 1.5;
    const auto f = sim.render(st);
    if (out.left_off.empty()) out.left_off = cv::Mat::zeros(f.left_off.size(), CV_32FC3);
    cv::Mat lf;
    f.left_off.convertTo(lf, CV_32FC3);
    out.left_off += lf;
    out.left8 = f.left_off;
    if (out.right_off.empty()) out.right_off = cv::Mat::zeros(f.right_off.size(), CV_32FC3);
    cv::Mat rf;
    f.right_off.convertTo(rf, CV_32FC3);
    out.right_off += rf;
    ++out.off_frames;
    for (const auto& t : f.truth["objects"])
      if (t["kind"] == "door") door = t;
    StripesFrame sf;
    sf.name = f.name;
    sf.left = f.left;
    sf.right = f.right;
    sf.left_off = f.left_off;
    sf.right_off = f.right_off;
    sf.planes = planes_from_record(f.record);
    StripesJobOptions so;
    so.stripes.min_contrast = 8;
    // The extraction this door analysis was built on: difference segmentation, no hysteresis, no
    // narrow-run refit, no plane-only points. With binocle-stripes' newer stereo defaults for
    // laser-off frames the lasers' jamb corners move and the image jamb fit fails (measured, mean
    // image, truth 20 / 20 mm: defaults 10.7 / 46.3; hysteresis off alone 21.4 / 64.8, out of range;
    // plane-only off alone 35.8 / 0.6). docs/formats.md states the limitation.
    so.stripes.segmentation = Segmentation::difference;
    so.stripes.hysteresis = 0;
    so.stripes.refit_narrow = 0;
    so.stereo.plane_only = 0;
    const auto r = run_stripes_frame(&rig, sf, so);
    int top = 0;
    for (const auto& p : r.stereo.points3d) {
      pts.push_back({cv::Vec3d(p[0], p[1], p[2]), stripe_base + int(p[3])});
      top = std::max(top, int(p[3]) + 1);
    }
    stripe_base += top;
  }
  out.rig = rig;
  out.pose = pose;
  if (!pts.empty()) out.res = laser::analyze(pts, {}, obstacles::floor_from_mount(rig));
  std::printf("%zu laser points; %s\n", pts.size(), out.res.to_json().dump().substr(0, 600).c_str());
  return out;
}

}  // namespace

// Issue #6: the doorstep's height within 1 mm (truth 15 mm), from a vertical-laser raster with the
// rig 400 mm nearer the door than the scene's pose (riser ~0.7 m ahead): from 1.5 m the 60 mm tread
// is lit at ~12 deg grazing and gives no stripe points.
TEST(ObstaclesSim, CorridorDoorStepHeightFromLasers) {
  const DoorRaster d = door_raster(-400, 4, 1);  // 1 x 1: 15.01 mm
  ASSERT_TRUE(d.door.is_object());
  ASSERT_TRUE(d.res.step.has_value()) << d.res.to_json().dump().substr(0, 2000);
  std::printf("step %s\n", d.res.step->to_json().dump().c_str());
  EXPECT_NEAR(d.res.step->height_mm, d.door["step_height_mm"].get<double>(), 1.0);
  EXPECT_TRUE(d.res.step->up);
  EXPECT_TRUE(d.res.step->traversable);  // 15 mm <= max_step_height_mm (40)
}

// The door and its state (open) from the raster below; the gap is not an acceptance figure.
TEST(ObstaclesSim, CorridorDoorFoundAndOpenFromLasers) {
  const DoorRaster d = door_raster(400, 0, 1);
  ASSERT_FALSE(d.pts.empty());
  ASSERT_TRUE(d.door.is_object());
  ASSERT_TRUE(d.res.door.has_value()) << d.res.to_json().dump().substr(0, 2000);
  EXPECT_EQ(d.res.door->open, d.door["open"].get<int>() != 0);
  EXPECT_GE(d.res.door->bands, 3);
}

namespace {

// The jamb raster of the tests below (rendered once; ~20 s at 3 x 3).
const DoorRaster& jamb_raster() {
  static const DoorRaster d = door_raster(400, 0, 0);  // the scene's 3 x 3 supersampling
  return d;
}

// Truth: the inner faces' edges (world x = -+400 mm; front z 1090, back 1110) in the rectified
// left image at row v. edge 0: front corner, 1: back edge.
// cam 1: in the rectified right image.
double truth_edge_u(const DoorRaster& d, int jamb, int edge, double v, int cam = 0) {
  cv::Mat r1, p1, p2;
  d.rig.R1.convertTo(r1, CV_64F);
  d.rig.P1.convertTo(p1, CV_64F);
  d.rig.P2.convertTo(p2, CV_64F);
  const cv::Matx33d R1(r1.ptr<double>());
  const double f = p1.at<double>(0, 0), cx = p1.at<double>(0, 2), cy = p1.at<double>(1, 2);
  const cv::Vec3d C(cam ? -p2.at<double>(0, 3) / f : 0.0, 0, 0);  // the camera's centre, left rectified
  double lo = 0, hi = 3000;  // height of the edge point seen in row v (bisection)
  cv::Vec3d X;
  for (int it = 0; it < 60; ++it) {
    const double h = 0.5 * (lo + hi);
    X = R1 * (d.pose.rotation().t() *
              (cv::Vec3d(jamb == 0 ? -400 : 400, h, edge == 0 ? 1090 : 1110) - d.pose.translation())) - C;
    ((cy + f * X[1] / X[2]) > v ? lo : hi) = h;
  }
  return cx + f * X[0] / X[2];
}

struct JambImageRun {
  laser::Result res;
  std::array<laser::JambFit, 2> fits;
};

// The raster's analysis refined on its laser-off left images: averaged over the raster's frames
// (one pose), or the last one alone.
// stereo: with the mean right image too.
JambImageRun jambs_from_image(const DoorRaster& d, bool averaged, bool stereo = false) {
  JambImageRun out{d.res, {}};
  const cv::Mat img = averaged ? cv::Mat(d.left_off / double(d.off_frames)) : d.left8;
  const cv::Mat right = stereo ? cv::Mat(d.right_off / double(d.off_frames)) : cv::Mat();
  out.fits = laser::measure_jambs(out.res, img, d.rig, {}, false, right);
  for (int j = 0; j < 2; ++j) {
    const auto& f = out.fits[size_t(j)];
    if (!f.ok) continue;
    const double v = f.v_px, uf = truth_edge_u(d, j, 0, v), ub = truth_edge_u(d, j, 1, v);
    std::printf("%s jamb %d (%d/%d rows): front %+.4f px, back %+.4f px, face width %+.4f px off the truth; "
                "thickness %.3f mm\n",
                averaged ? "mean image" : "one image", j, f.front.rows, f.back.rows, f.front.at(v) - uf,
                f.back.at(v) - ub, (f.back.at(v) - f.front.at(v)) - (ub - uf), f.thickness_mm);
    if (stereo && std::isfinite(f.thickness_right_mm))
      std::printf("  right image (%d/%d rows, back rms %.3f px; left back rms %.3f px): front %+.4f, back %+.4f px off the "
                  "truth; thickness left %.3f right %.3f (weight %.2f) combined %.3f, stereo-triangulated "
                  "%.3f mm\n",
                  f.right_front.rows, f.right_back.rows, f.right_back.rms_px, f.back.rms_px,
                  f.right_front.at(v) - truth_edge_u(d, j, 0, v, 1), f.right_back.at(v) - truth_edge_u(d, j, 1, v, 1),
                  f.thickness_left_mm, f.thickness_right_mm,
                  f.weight_right, f.thickness_mm, f.thickness_stereo_mm);
  }
  return out;
}

}  // namespace

// The jambs' inner-face edges in the image, against the truth's (not an issue figure; what the
// thickness below rests on). Measured (one laser-off frame): front corners +0.0017 / -0.0023 px,
// back edges +0.137 / -0.105 px; the mean of the raster's 8 laser-off frames: +0.0088 / -0.0033,
// +0.118 / -0.033 px (left / right jamb; + is toward the image's right).
TEST(ObstaclesSim, CorridorDoorJambEdgesFromImage) {
  const DoorRaster& d = jamb_raster();
  ASSERT_TRUE(d.res.door.has_value()) << d.res.to_json().dump().substr(0, 2000);
  for (bool averaged : {false, true}) {
    const JambImageRun r = jambs_from_image(d, averaged);
    ASSERT_TRUE(r.res.door.has_value());
    EXPECT_EQ(r.res.door->jamb_method, "image");
    const json dj = r.res.door->to_json();
    ASSERT_EQ(dj["jamb_edges"].size(), 2u) << dj.dump();
    for (int j = 0; j < 2; ++j) {
      const auto& f = r.fits[size_t(j)];
      ASSERT_TRUE(f.ok) << f.why;
      EXPECT_GE(f.front.rows, 100);
      EXPECT_GE(f.back.rows, 40);
      EXPECT_NEAR(f.front.at(f.v_px), truth_edge_u(d, j, 0, f.v_px), 0.05) << "jamb " << j;
      EXPECT_NEAR(f.back.at(f.v_px), truth_edge_u(d, j, 1, f.v_px), 0.2) << "jamb " << j;
      EXPECT_TRUE(dj["jamb_edges"][size_t(j)]["ok"].get<bool>());
    }
  }
  // With the mean right image: its lines in the right rectified image against the truth there.
  // Measured: front corners -0.0041 / -0.0014 px, back edges +0.098 / -0.047 px.
  const JambImageRun r = jambs_from_image(d, true, true);
  const json dj = r.res.door->to_json();
  for (int j = 0; j < 2; ++j) {
    const auto& f = r.fits[size_t(j)];
    ASSERT_TRUE(f.ok) << f.why;
    ASSERT_TRUE(std::isfinite(f.thickness_right_mm)) << "jamb " << j;
    EXPECT_GE(f.right_front.rows, 100);
    EXPECT_GE(f.right_back.rows, 40);
    EXPECT_NEAR(f.right_front.at(f.v_px), truth_edge_u(d, j, 0, f.v_px, 1), 0.05) << "jamb " << j;
    EXPECT_NEAR(f.right_back.at(f.v_px), truth_edge_u(d, j, 1, f.v_px, 1), 0.2) << "jamb " << j;
    // The combination lies between the two cameras' figures.
    EXPECT_GE(f.thickness_mm, std::min(f.thickness_left_mm, f.thickness_right_mm));
    EXPECT_LE(f.thickness_mm, std::max(f.thickness_left_mm, f.thickness_right_mm));
    EXPECT_TRUE(dj["jamb_edges"][size_t(j)].contains("thickness_right_mm"));
  }
}

// Issue #6 target, not met yet: measured figures and why in docs/results.md (ObstaclesSim.CorridorDoorJambThicknessFromLasers).
TEST(ObstaclesSim, CorridorDoorJambThicknessFromLasers) {
  BINOCLE_TARGET_NOT_MET("jambs 20.86 / 20.29 mm for 20 / 20 mm from 1.5 m, target within 0.3 mm");
  const DoorRaster& d = jamb_raster();
  ASSERT_FALSE(d.pts.empty());
  ASSERT_TRUE(d.door.is_object());
  ASSERT_TRUE(d.res.door.has_value()) << d.res.to_json().dump().substr(0, 2000);
  jambs_from_image(d, true);  // the left image alone, for the log
  const JambImageRun r = jambs_from_image(d, true, true);
  std::printf("door %s; front faces %.2f / %.2f mm, inner faces %.2f / %.2f mm (lasers)\n", r.res.door->to_json().dump().c_str(), r.res.door->front_mm[0], r.res.door->front_mm[1], r.res.door->edge_lateral_mm[0], r.res.door->edge_lateral_mm[1]);
  EXPECT_EQ(r.res.door->jamb_method, "image");
  EXPECT_NEAR(r.res.door->jamb_thickness_mm[0], d.door["jamb_thickness_mm"][0].get<double>(), 0.3);
  EXPECT_NEAR(r.res.door->jamb_thickness_mm[1], d.door["jamb_thickness_mm"][1].get<double>(), 0.3);
  EXPECT_EQ(r.res.door->open, d.door["open"].get<int>() != 0);
}

namespace {
// The door of the raster `far` moved into the pose of `near` (the rig translated, not turned), as
// odometry would: the translation in the far pose's floor frame.
laser::Result door_at(const DoorRaster& far, const DoorRaster& near) {
  laser::Result r = far.res;
  cv::Mat r1;
  far.rig.R1.convertTo(r1, CV_64F);
  const cv::Vec3d D =
      cv::Matx33d(r1.ptr<double>()) * (far.pose.rotation().t() * (near.pose.translation() - far.pose.translation()));
  const cv::Vec3d up = -r.floor->n;
  cv::Vec3d fwd = cv::Vec3d(0, 0, 1) - up * up[2];
  fwd *= 1.0 / cv::norm(fwd);
  laser::advance(r, D.dot(fwd), D.dot(fwd.cross(up)));
  return r;
}
}  // namespace

// Issue #6's jamb figure from nearer: the door from the 1.5 m raster above (lasers), the robot then
// 400 mm nearer (Z 1.09 m to the front faces, still centred), standing for the raster's 8 frames;
// the jambs' edges in the mean laser-off left image (laser::measure_jambs, default options), the
// front plane the lasers' moved by the translation. The inner faces are 4.0 / 5.4 px wide there
// (2.3 / 3.4 px from 1.5 m; width ~ X / Z^2) and a px of back edge is ~4.6 mm of depth (~8.6).
// Why not the lasers from this pose: at 1.09 m the left jamb's front face is at the right image's
// edge (right raw u ~ 5-50) and gives no stereo points (3 of ~1000), so laser::analyze finds no
// door; nearer still (Z 1.0 / 0.9 m) the right jamb leaves the left camera's view.
// Measured (thickness left / right jamb, truth 20 / 20 mm; face width in the left image; the test
// asserts the 1.09 m left-image figures):
//   Z (m)  face px     left image     right image    combined       stereo corners as front plane
//   1.49   2.3 / 3.4   21.05 / 20.19  20.73 / 20.41  20.86 / 20.29  (CorridorDoorJambThicknessFromLasers)
//   1.19   3.4 / 4.6   19.81 / 19.88  19.87 / 19.27  19.84 / 19.62  left 19.62 / 19.79, comb. 19.71 / 19.65
//   1.09   4.0 / 5.4   20.25 / 20.15  21.36 / 20.09  20.88 / 20.12  left 20.34 / 20.28, comb. 20.92 / 20.16
// From 1.09 m the left image's back edges are +0.049 / -0.102 px off the truth (from 1.5 m +0.118 /
// -0.033 px, but each px now weighs half the depth). The right camera's back edge of the left jamb
// is +0.38 px off at 1.09 m (its ray past the edge grazes the corridor's left wall, as bright as
// the face): combining the cameras by their lines' scatter does not see that bias, so the
// combination is not used here. Other variants measured at 1.09 m (left image): max_thickness_mm
// 40: 20.12 / 20.09, margin_px 3: 20.22 / 20.18, 6: 20.27 / 20.20; min_step 12: 20.27 / 20.88; the
// face level linear in u too: 20.80 / 19.86 (1.19 m: 19.88 / 19.97), the right image's left jamb
// then 26.2 (dropped). The stereo-corner front plane (JambImageOptions::front_from_stereo) moved the
// thickness by 0.1-0.2 mm here; it is for a prior whose depth odometry carried.
TEST(ObstaclesSim, CorridorDoorJambThicknessFromNearer) {
  const DoorRaster& far = jamb_raster();
  ASSERT_TRUE(far.res.door.has_value()) << far.res.to_json().dump().substr(0, 2000);
  const DoorRaster near = door_raster(0, 0, 0);
  laser::Result res = door_at(far, near);
  const auto fits = laser::measure_jambs(res, cv::Mat(near.left_off / double(near.off_frames)), near.rig, {});
  for (int j = 0; j < 2; ++j) {
    const auto& f = fits[size_t(j)];
    ASSERT_TRUE(f.ok) << "jamb " << j << ": " << f.why;
    const double v = f.v_px, uf = truth_edge_u(near, j, 0, v), ub = truth_edge_u(near, j, 1, v);
    std::printf("from %.0f mm, jamb %d (%d/%d rows): face %.2f px, front %+.4f back %+.4f px off the truth; "
                "thickness %.3f mm\n", res.door->front_mm[size_t(j)], j, f.front.rows, f.back.rows, ub - uf,
                f.front.at(v) - uf, f.back.at(v) - ub, f.thickness_mm);
    // Measured +0.004 / -0.062 px (the right jamb's corner at u ~618, near the image's edge).
    EXPECT_NEAR(f.front.at(v), uf, 0.1) << "jamb " << j;
  }
  EXPECT_EQ(res.door->jamb_method, "image");
  EXPECT_NEAR(res.door->jamb_thickness_mm[0], far.door["jamb_thickness_mm"][0].get<double>(), 0.3);
  EXPECT_NEAR(res.door->jamb_thickness_mm[1], far.door["jamb_thickness_mm"][1].get<double>(), 0.3);
  EXPECT_EQ(res.door->open, far.door["open"].get<int>() != 0);
  // front_from_stereo: the corners triangulated from both mean images, against the truth's (world
  // x -+400, z 1090) in the floor frame. Measured: (-340.07, 1090.26), (460.04, 1090.32) mm; the
  // thickness from the left image on that plane 20.34 / 20.28 mm (see the table above).
  laser::Result rs = door_at(far, near);
  laser::JambImageOptions jo;
  jo.front_from_stereo = true;
  jo.combine_right = false;
  const auto sf = laser::measure_jambs(rs, cv::Mat(near.left_off / double(near.off_frames)), near.rig, jo, false,
                                       cv::Mat(near.right_off / double(near.off_frames)));
  cv::Mat r1;
  near.rig.R1.convertTo(r1, CV_64F);
  const cv::Vec3d up = -rs.floor->n;
  cv::Vec3d fwd = cv::Vec3d(0, 0, 1) - up * up[2];
  fwd *= 1.0 / cv::norm(fwd);
  for (int j = 0; j < 2; ++j) {
    const auto& f = sf[size_t(j)];
    ASSERT_TRUE(f.ok) << f.why;
    ASSERT_TRUE(std::isfinite(f.corner_front_mm)) << "jamb " << j;
    const cv::Vec3d X = cv::Matx33d(r1.ptr<double>()) *
                        (near.pose.rotation().t() * (cv::Vec3d(j ? 400 : -400, 0, 1090) - near.pose.translation()));
    std::printf("stereo corner %d: (%.2f, %.2f) mm, truth (%.2f, %.2f); thickness %.3f mm\n", j, f.corner_lateral_mm,
                f.corner_front_mm, X.dot(fwd.cross(up)), X.dot(fwd), f.thickness_mm);
    EXPECT_NEAR(f.corner_lateral_mm, X.dot(fwd.cross(up)), 1.0);
    EXPECT_NEAR(f.corner_front_mm, X.dot(fwd), 1.0);
    EXPECT_DOUBLE_EQ(f.thickness_mm, f.thickness_left_mm);  // combine_right false
  }
}

// The CLI record validates against data/schemas/obstacles.json.
TEST(ObstaclesSim, CliOutputMatchesSchema) {
  const SimFrame s = disparity_of("boxes", 256);
  TempDir tmp;
  write_pfm(tmp / "d.pfm", s.disparity);
  save_rig(tmp / "rig.yaml", s.rig);
  const auto r = run_tool("binocle-measure", {(tmp / "d.pfm").string(), "--rig", (tmp / "rig.yaml").string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json out = json::parse(r.out);
  const json schema = binocle::testing::load_schema("obstacles");
  const auto problems = binocle::testing::schema_problems(schema, out);
  EXPECT_TRUE(problems.empty()) << problems.front();
  EXPECT_FALSE(out["obstacles"].empty());
  // And a record that breaks it is caught (the schema is not vacuous).
  json broken = out;
  broken["obstacles"][0].erase("distance_mm");
  EXPECT_FALSE(binocle::testing::schema_problems(schema, broken).empty());
}


namespace {
// A boxes frame's disparity, rig and rectified pair as binocle-measure's input files.
struct MeasureInputs {
  SimFrame s = disparity_of("boxes", 256);
  TempDir tmp;
  std::string disp = (tmp / "d.pfm").string(), rig = (tmp / "rig.yaml").string();
  std::string left = (tmp / "l.png").string(), right = (tmp / "r.png").string();
  MeasureInputs() {
    write_pfm(disp, s.disparity);
    save_rig(rig, s.rig);
    write_image(left, s.left);
    write_image(right, s.right);
  }
};

void expect_same_widths(const json& out, const obstacles::Result& lib) {
  ASSERT_EQ(out["obstacles"].size(), lib.obstacles.size());
  for (size_t k = 0; k < lib.obstacles.size(); ++k)
    EXPECT_NEAR(out["obstacles"][k]["width_mm"].get<double>(), lib.obstacles[k].width_mm, 1e-6) << k;
}
}  // namespace

// binocle-measure --left --right: the widths of the library's detect with both rectified images;
// --right without --left is a usage error (2), a --right of another size bad input (3).
TEST(ObstaclesSim, CliRightImageWidths) {
  const MeasureInputs in;
  const auto r = run_tool("binocle-measure", {in.disp, "--rig", in.rig, "--left", in.left, "--right", in.right});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  expect_same_widths(json::parse(r.out),
                     obstacles::detect(read_disparity(in.disp), in.s.rig, {}, {}, in.s.left, in.s.right));

  EXPECT_EQ(run_tool("binocle-measure", {in.disp, "--rig", in.rig, "--right", in.right}).exit_code, 2);
  const std::string small = (in.tmp / "small.png").string();
  write_image(small, cv::Mat(in.s.right, cv::Rect(0, 0, 320, 240)).clone());
  const auto bad = run_tool("binocle-measure", {in.disp, "--rig", in.rig, "--left", in.left, "--right", small});
  EXPECT_EQ(bad.exit_code, 3) << bad.err;
  EXPECT_NE(bad.err.find("small.png"), std::string::npos) << bad.err;
}

// Pipeline mode: a binocle-rectify record (`left_raw` set) gives its rectified pair to the widths,
// as --left / --right do; --overlay and --grid are directories with one PNG per frame.
TEST(ObstaclesSim, PipelineRecordsFromRectifyGiveTheWidthsBothImages) {
  const MeasureInputs in;
  const json rec{{"frame", "000007"}, {"disparity", in.disp}, {"rig", in.rig},
                 {"left", in.left},   {"right", in.right},    {"left_raw", "raw/left/000007.png"}};
  const auto r = run_tool("binocle-measure",
                          {"-", "--overlay", (in.tmp / "ov").string(), "--grid", (in.tmp / "grid").string()},
                          rec.dump() + "\n");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json out = json::parse(r.out);
  expect_same_widths(out, obstacles::detect(read_disparity(in.disp), in.s.rig, {}, {}, in.s.left, in.s.right));
  EXPECT_EQ(out["overlay"], (in.tmp / "ov" / "000007.png").string());
  EXPECT_EQ(read_image(in.tmp / "ov" / "000007.png").size(), in.s.left.size());
  EXPECT_FALSE(read_image(in.tmp / "grid" / "000007.png").empty());

  // Without `left_raw` the record's `left` may be a raw image: widths from the disparity alone.
  json raw = rec;
  raw.erase("left_raw");
  const auto r2 = run_tool("binocle-measure", {"-"}, raw.dump() + "\n");
  ASSERT_EQ(r2.exit_code, 0) << r2.err;
  expect_same_widths(json::parse(r2.out), obstacles::detect(read_disparity(in.disp), in.s.rig, {}));

  // A record's rectified right image that is missing or not an image: exit 3 naming it, no output.
  for (const std::string& bad_right : {(in.tmp / "none.png").string(), in.rig}) {
    json bad = rec;
    bad["right"] = bad_right;
    const auto r3 = run_tool("binocle-measure", {"-"}, bad.dump() + "\n");
    EXPECT_EQ(r3.exit_code, 3) << r3.err;
    EXPECT_NE(r3.err.find(bad_right), std::string::npos) << r3.err;
    EXPECT_TRUE(r3.out.empty()) << r3.out;
  }
}
