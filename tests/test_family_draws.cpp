// Stages on a few drawn scenes of the families (fixed draws), as CI's guard that a change helps
// more than the hand-made scenes: the figures of docs/robustness.md that meet their targets on
// every draw are asserted here on draws 0-2 (bench_robustness measures all of them on 20 draws).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>

#include <opencv2/calib3d.hpp>

#include "binocle/disparity.hpp"
#include "binocle/obstacles.hpp"
#include "binocle/rig.hpp"
#include "binocle/scene_family.hpp"
#include "binocle/synth.hpp"
#include "testing.hpp"

using namespace binocle;
using binocle::testing::TempDir;

namespace {

struct DrawnFrame {
  Rig rig;
  synth::RenderedFrame frame;
  cv::Mat left, right;  // rectified
  int max_disp = 64;
};

// Draw k of a family rendered at 2 x 2 samples (as bench_robustness does), rectified with its rig.
DrawnFrame render_draw(const std::string& family, uint64_t k) {
  TempDir dir;
  const auto d = synth::draw_scene(binocle::testing::source_dir() / "data" / "families" / (family + ".yaml"), k);
  std::ofstream(dir / "scene.yaml") << d.yaml;
  synth::SimOptions so;
  so.seed = k;
  so.supersample = 2;
  const auto sim = synth::Simulator::from_file(dir / "scene.yaml", so);
  DrawnFrame f{sim.rig(), sim.render(sim.default_state(0)), {}, {}, 64};
  rectify_pair(make_rectify_maps(f.rig), f.frame.left, f.frame.right, f.left, f.right);
  double hi = 0;
  for (int v = 0; v < f.frame.disparity_rect.rows; ++v)
    for (int u = 0; u < f.frame.disparity_rect.cols; ++u)
      if (std::isfinite(f.frame.disparity_rect.at<float>(v, u))) hi = std::max(hi, double(f.frame.disparity_rect.at<float>(v, u)));
  f.max_disp = std::max(64, int(std::ceil((hi + 1) / 16)) * 16);
  return f;
}

}  // namespace

// The truth check of the families: where OpenCV SGBM answers on textured, visible pixels, its
// error's median is within 0.25 px of zero (a truth offset would move the whole distribution;
// the matcher's own failures do not move its median).
TEST(FamilyDraws, TruthDisparityAgreesWithOpenCvSgbm) {
  for (const std::string family : {"boxes", "hole"})
    for (uint64_t k = 0; k < 3; ++k) {
      const DrawnFrame f = render_draw(family, k);
      DisparityOptions o;
      o.method = DisparityMethod::sgbm;
      o.max_disp = f.max_disp;
      const cv::Mat d = compute_disparity(f.left, f.right, o).disparity;
      std::vector<double> err;
      for (int v = 0; v < d.rows; ++v)
        for (int u = 0; u < d.cols; ++u) {
          const float t = f.frame.disparity_rect.at<float>(v, u), e = d.at<float>(v, u);
          if (!std::isfinite(t) || !std::isfinite(e) || e <= 0 || f.frame.visible_rect.at<uint8_t>(v, u) == 0 ||
              f.frame.material_rect.at<uint8_t>(v, u) != 1 || std::abs(e - t) >= 5)
            continue;
          err.push_back(e - t);
        }
      ASSERT_GT(err.size(), 1000u) << family << " draw " << k;
      std::nth_element(err.begin(), err.begin() + long(err.size() / 2), err.end());
      EXPECT_LE(std::abs(err[err.size() / 2]), 0.25) << family << " draw " << k;
    }
}

// Hole family: the hole is found and its near edge is within 50 mm (issue #22's target) on each draw.
TEST(FamilyDraws, HoleNearEdgeWithin50mm) {
  for (uint64_t k = 0; k < 3; ++k) {
    const DrawnFrame f = render_draw("hole", k);
    DisparityOptions o;
    o.max_disp = f.max_disp;
    const cv::Mat d = compute_disparity(f.left, f.right, o).disparity;
    const auto res = obstacles::detect(d, f.rig, {}, {}, f.left, f.right);
    double near_edge = 0;
    for (const auto& t : f.frame.truth["objects"])
      if (t["kind"] == "hole") near_edge = t["near_edge_mm"];
    double best = 1e18;
    for (const auto& ob : res.obstacles)
      if (ob.kind == "negative") best = std::min(best, std::abs(ob.distance_mm - near_edge));
    EXPECT_LE(best, 50.0) << "draw " << k << ": near edge " << near_edge << " mm";
  }
}
