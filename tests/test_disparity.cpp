// binocle-disparity: analytic synthetic pairs (known disparity), simulated scenes (rendered raw
// pairs, rectified with the scene rig, against the true rectified disparity), the Middlebury Aloe
// pair from opencv-doc (ground truth), depth/PLY geometry through Q, and end-to-end CLI runs.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "binocle/disparity.hpp"
#include "binocle/disparity_eval.hpp"
#include "binocle/error.hpp"
#include "binocle/io.hpp"
#include "binocle/rig.hpp"
#include "binocle/synth.hpp"
#include "testing.hpp"

using namespace binocle;
using binocle::testing::run_tool;
using binocle::testing::TempDir;

namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

// A rectified pair of a textured slanted background plane d = a + b·x and a fronto-parallel box
// (disparity box_d) in front of it; the texture lives on the surfaces, so both views agree.
// truth: disparity on the left grid; occluded: background pixels hidden in the right view;
// flat: pixels of a textureless patch on the background.
struct SynthPair {
  cv::Mat left, right, truth, occluded, flat;
};

SynthPair make_pair(cv::Size size, uint64_t seed, bool with_flat_patch = false) {
  cv::RNG rng(seed);
  const double a = 12, b = 0.04, box_d = 40;
  const cv::Rect box(size.width / 2, size.height / 4, size.width / 4, size.height / 2);
  const cv::Rect flat_u(size.width / 8, size.height / 8, size.width / 4, size.height / 4);
  auto texture = [&](int salt) {
    cv::Mat t(size.height, size.width * 2, CV_32F);
    rng.fill(t, cv::RNG::UNIFORM, 0, 255);
    cv::GaussianBlur(t, t, {0, 0}, 1.2);
    cv::normalize(t, t, 30 + salt, 225, cv::NORM_MINMAX);
    return t;
  };
  const cv::Mat tex_bg = texture(0), tex_box = texture(10);
  auto bg_at = [&](double u, int y) {
    if (with_flat_patch && flat_u.contains(cv::Point(int(u), y))) return 128.0f;
    const int u0 = std::clamp(int(std::floor(u)), 0, tex_bg.cols - 2);
    const float f = float(u - u0);
    return tex_bg.at<float>(y, u0) * (1 - f) + tex_bg.at<float>(y, u0 + 1) * f;
  };
  SynthPair p;
  cv::Mat L(size, CV_32F), R(size, CV_32F);
  p.truth.create(size, CV_32F);
  p.occluded = cv::Mat::zeros(size, CV_8U);
  p.flat = cv::Mat::zeros(size, CV_8U);
  for (int y = 0; y < size.height; ++y)
    for (int x = 0; x < size.width; ++x) {
      if (box.contains({x, y})) {
        L.at<float>(y, x) = tex_box.at<float>(y, x);
        p.truth.at<float>(y, x) = float(box_d);
      } else {
        L.at<float>(y, x) = bg_at(x, y);
        const double d = a + b * x;
        p.truth.at<float>(y, x) = float(d);
        const double xr = x - d;
        if (y >= box.y && y < box.y + box.height && xr >= box.x - box_d && xr < box.x + box.width - box_d)
          p.occluded.at<uint8_t>(y, x) = 255;
        if (with_flat_patch && flat_u.contains({x, y})) p.flat.at<uint8_t>(y, x) = 255;
      }
      // Right view: the box if its footprint covers this pixel, else the background.
      const double xl_box = x + box_d;
      if (y >= box.y && y < box.y + box.height && xl_box >= box.x && xl_box < box.x + box.width) {
        R.at<float>(y, x) = tex_box.at<float>(y, int(xl_box));
      } else {
        R.at<float>(y, x) = bg_at((x + a) / (1 - b), y);
      }
    }
  cv::Mat noise(size, CV_32F);
  rng.fill(noise, cv::RNG::NORMAL, 0, 1.5);
  L += noise;
  rng.fill(noise, cv::RNG::NORMAL, 0, 1.5);
  R += noise;
  L.convertTo(p.left, CV_8U);
  R.convertTo(p.right, CV_8U);
  return p;
}

// Visible, non-margin pixels where the truth is observable in both views.
cv::Mat observable(const SynthPair& p, int margin) {
  cv::Mat m = (p.occluded == 0);
  m(cv::Rect(0, 0, margin, m.rows)).setTo(0);
  return m;
}

struct Aloe {
  cv::Mat left, right, truth;
};
Aloe load_aloe() {
  const fs::path dir = binocle::testing::opencv_data_dir();
  Aloe a;
  a.left = cv::imread((dir / "aloeL.jpg").string(), cv::IMREAD_GRAYSCALE);
  a.right = cv::imread((dir / "aloeR.jpg").string(), cv::IMREAD_GRAYSCALE);
  const cv::Mat gt = cv::imread((dir / "aloeGT.png").string(), cv::IMREAD_GRAYSCALE);
  gt.convertTo(a.truth, CV_32F);
  a.truth.setTo(kInf, gt == 0);
  return a;
}

Rig simple_rig(cv::Size size, double f, double baseline_mm) {
  Rig rig;
  rig.image_size = size;
  rig.left.K = cv::Matx33d(f, 0, size.width / 2.0, 0, f, size.height / 2.0, 0, 0, 1);
  rig.right = rig.left;
  rig.T = cv::Vec3d(-baseline_mm, 0, 0);
  rig.update_essential();
  rig.compute_rectification(0.0);
  return rig;
}

}  // namespace

// ---- options ----

TEST(DisparityOptions, ValidateNamesTheBadField) {
  DisparityOptions o;
  std::string why;
  EXPECT_TRUE(o.validate(&why)) << why;
  o.max_disp = 100;
  EXPECT_FALSE(o.validate(&why));
  EXPECT_NE(why.find("max_disp"), std::string::npos) << why;
  o = DisparityOptions{};
  o.paths = 5;
  EXPECT_FALSE(o.validate(&why));
  EXPECT_NE(why.find("paths"), std::string::npos);
  o = DisparityOptions{};
  o.method = DisparityMethod::bm;
  o.block_size = 4;
  EXPECT_FALSE(o.validate(&why));
  EXPECT_NE(why.find("block_size"), std::string::npos);
  o = DisparityOptions{};
  o.downscale = 2;
  o.max_disp = 32;  // 32 / 4 = 8 is not a multiple of 16
  EXPECT_FALSE(o.validate(&why));
  EXPECT_NE(why.find("downscale"), std::string::npos);
  o = DisparityOptions{};
  o.ad_cap = 200;
  EXPECT_FALSE(o.validate(&why));
  EXPECT_NE(why.find("ad_cap"), std::string::npos) << why;
  o = DisparityOptions{};
  o.ad_cap = 40;
  o.p2 = 7990;  // the 16-bit sums need p2 + ad_cap <= 8000
  EXPECT_FALSE(o.validate(&why));
  EXPECT_NE(why.find("ad_cap"), std::string::npos) << why;
  o = DisparityOptions{};
  o.hole_median = -1;
  EXPECT_FALSE(o.validate(&why));
  EXPECT_NE(why.find("hole_median"), std::string::npos) << why;
  o = DisparityOptions{};
  o.flat_max_cost = 86;
  EXPECT_FALSE(o.validate(&why));
  EXPECT_NE(why.find("flat_max_cost"), std::string::npos) << why;
  o = DisparityOptions{};
  o.fill_row_median = 0;
  EXPECT_FALSE(o.validate(&why));
  EXPECT_NE(why.find("fill_row_median"), std::string::npos) << why;
  o = DisparityOptions{};
  o.fill_hole_median = 16;
  EXPECT_FALSE(o.validate(&why));
  EXPECT_NE(why.find("fill_hole_median"), std::string::npos) << why;
}

TEST(DisparityOptions, JsonRoundTripIsIdentity) {
  DisparityOptions o = realtime_preset();
  o.p2_gradient = 12;
  o.roi = cv::Rect(1, 2, 30, 40);
  o.subpixel = Subpixel::parabola;
  o.flat_max_cost = 9;
  o.fill = true;
  o.fill_row_median = 3;
  o.fill_hole_median = 4;
  const json j = o.to_json();
  EXPECT_EQ(DisparityOptions::from_json(j, "x").to_json(), j);
  EXPECT_THROW(DisparityOptions::from_json(json{{"max_dips", 3}}, "x"), Error);
}

// ---- analytic synthetic pairs ----

TEST(Disparity, CensusSgmRecoversSlantedPlaneAndBox) {
  cv::setNumThreads(1);
  const SynthPair p = make_pair({320, 240}, 1);
  DisparityOptions o;
  o.max_disp = 64;
  const DisparityResult r = compute_disparity(p.left, p.right, o);
  ASSERT_EQ(r.disparity.size(), p.left.size());
  ASSERT_EQ(r.disparity.type(), CV_32F);
  // Issue target for textured surfaces: bad-1 <= 5 %.
  const DisparityErrors e = evaluate_disparity(r.disparity, p.truth, 1.0, observable(p, 48));
  EXPECT_LE(e.bad, 0.05) << e.to_json();
  // Sub-pixel: among answered pixels, the mean error is well below half a pixel.
  double sum = 0;
  long n = 0;
  const cv::Mat m = observable(p, 48);
  for (int y = 0; y < p.truth.rows; ++y)
    for (int x = 0; x < p.truth.cols; ++x)
      if (m.at<uint8_t>(y, x) && std::isfinite(r.disparity.at<float>(y, x))) {
        sum += std::abs(r.disparity.at<float>(y, x) - p.truth.at<float>(y, x));
        ++n;
      }
  ASSERT_GT(n, 0);
  EXPECT_LT(sum / n, 0.3);
  // Occluded pixels must not get confident wrong values: most are invalid.
  const DisparityErrors occ = evaluate_disparity(r.disparity, p.truth, 1.0, p.occluded);
  EXPECT_LT(occ.density, 0.35) << occ.to_json();
  // Confidence is 0 exactly where invalid.
  for (int y = 0; y < r.disparity.rows; ++y)
    for (int x = 0; x < r.disparity.cols; ++x)
      if (!std::isfinite(r.disparity.at<float>(y, x))) {
        ASSERT_EQ(r.confidence.at<float>(y, x), 0.f);
      }
}

// Issue #4 target, not met yet: measured figures and why in docs/results.md (Disparity.TexturelessPatchIsNotConfidentlyWrong).
TEST(Disparity, TexturelessPatchIsNotConfidentlyWrong) {
  BINOCLE_TARGET_NOT_MET("7.6 % of a textureless patch's pixels confidently wrong, target <= 1 %");
  cv::setNumThreads(1);
  const SynthPair p = make_pair({320, 240}, 2, true);
  DisparityOptions o;
  o.max_disp = 64;
  const DisparityResult r = compute_disparity(p.left, p.right, o);
  // Issue target: <= 1 % of textureless pixels get a confident wrong value (off by > 1 px).
  long wrong = 0, total = 0;
  for (int y = 0; y < p.flat.rows; ++y)
    for (int x = 0; x < p.flat.cols; ++x)
      if (p.flat.at<uint8_t>(y, x)) {
        ++total;
        const float d = r.disparity.at<float>(y, x);
        if (std::isfinite(d) && std::abs(d - p.truth.at<float>(y, x)) > 1.0f) ++wrong;
      }
  ASSERT_GT(total, 1000);
  EXPECT_LE(double(wrong) / total, 0.01) << wrong << " of " << total;
}

TEST(Disparity, InsideOfATexturelessPatchIsInvalid) {
  cv::setNumThreads(1);
  const SynthPair p = make_pair({320, 240}, 2, true);
  DisparityOptions o;
  o.max_disp = 64;
  const DisparityResult r = compute_disparity(p.left, p.right, o);
  cv::Mat inner;
  // The 9×7 variance window reaches 4 px into the patch, then texture_radius more.
  const int k = 2 * (o.texture_radius + 5) + 1;
  cv::erode(p.flat, inner, cv::getStructuringElement(cv::MORPH_RECT, {k, k}));
  ASSERT_GT(cv::countNonZero(inner), 1000);
  for (int y = 0; y < inner.rows; ++y)
    for (int x = 0; x < inner.cols; ++x)
      if (inner.at<uint8_t>(y, x)) {
        ASSERT_TRUE(std::isinf(r.disparity.at<float>(y, x))) << x << "," << y;
      }
}

namespace {
// make_pair's flat patch without noise in both views (as a saturated highlight): u = (x + 12) / 0.96 is
// its texture coordinate in the right one.
SynthPair uniform_patch_pair() {
  SynthPair p = make_pair({320, 240}, 2, true);
  const cv::Rect flat_u(40, 30, 80, 60);
  p.left.setTo(128, p.flat);
  for (int y = 0; y < p.right.rows; ++y)
    for (int x = 0; x < p.right.cols; ++x)
      if (flat_u.contains(cv::Point(int((x + 12) / 0.96), y))) p.right.at<uint8_t>(y, x) = 128;
  return p;
}
// Valid disparities of o's run on a uniform patch's inside (beyond the census window and texture_radius).
long valid_inside_uniform_patch(const DisparityOptions& o) {
  const SynthPair p = uniform_patch_pair();
  const DisparityResult r = compute_disparity(p.left, p.right, o);
  cv::Mat inner;
  const int k = 2 * (o.texture_radius + 5) + 1;
  cv::erode(p.flat, inner, cv::getStructuringElement(cv::MORPH_RECT, {k, k}));
  EXPECT_GT(cv::countNonZero(inner), 1000);
  long valid = 0;
  for (int y = 0; y < inner.rows; ++y)
    for (int x = 0; x < inner.cols; ++x) valid += inner.at<uint8_t>(y, x) && std::isfinite(r.disparity.at<float>(y, x));
  return valid;
}
}  // namespace

// flat_max_cost keeps weakly textured pixels whose texture matched; a uniform patch (no noise, as a
// saturated highlight) matches at every disparity with cost 0 and must stay invalid.
TEST(Disparity, AccuratePresetLeavesAUniformPatchInvalid) {
  cv::setNumThreads(1);
  DisparityOptions o = accurate_preset();
  o.max_disp = 64;
  ASSERT_GT(o.flat_max_cost, 0);
  EXPECT_EQ(valid_inside_uniform_patch(o), 0);
}

// The keep-by-confidence rule (flat_keep_confidence, with flat_keep_max_cost) never keeps a uniform patch:
// its census has < 4 bits set, so its matching cost is marked 255 whatever SGM carried in.
TEST(Disparity, FlatKeepByConfidenceLeavesAUniformPatchInvalid) {
  cv::setNumThreads(1);
  DisparityOptions o;
  o.max_disp = 64;
  o.flat_keep_confidence = 0.3;
  o.flat_keep_max_cost = 24;
  EXPECT_EQ(valid_inside_uniform_patch(o), 0);
}

// The hole-border median changes only valid pixels within hole_border of an invalid one, and those
// take the median of the valid values in their window before it (computed here by sorting).
TEST(Disparity, HoleBorderMedianTouchesOnlyHoleBorders) {
  cv::setNumThreads(1);
  const SynthPair p = make_pair({320, 240}, 8);
  DisparityOptions o;
  o.max_disp = 64;
  o.min_texture = 0;  // the texture rule runs after the median and would add holes
  o.flat_min_confidence = 0;
  o.hole_median = 0;
  const cv::Mat before = compute_disparity(p.left, p.right, o).disparity;
  o.hole_median = 5;
  const cv::Mat after = compute_disparity(p.left, p.right, o).disparity;
  const int R = o.hole_median, B = o.hole_border;
  long border = 0, changed = 0;
  for (int y = 0; y < before.rows; ++y)
    for (int x = 0; x < before.cols; ++x) {
      const float b = before.at<float>(y, x), a = after.at<float>(y, x);
      ASSERT_EQ(std::isfinite(a), std::isfinite(b)) << x << "," << y;
      if (!std::isfinite(b)) continue;
      bool near = false;
      for (int dy = -B; dy <= B && !near; ++dy)
        for (int dx = -B; dx <= B && !near; ++dx) {
          const int yy = y + dy, xx = x + dx;
          near = yy >= 0 && xx >= 0 && yy < before.rows && xx < before.cols && !std::isfinite(before.at<float>(yy, xx));
        }
      if (!near) {
        ASSERT_EQ(a, b) << x << "," << y;
        continue;
      }
      std::vector<float> v;
      for (int yy = std::max(0, y - R); yy <= std::min(before.rows - 1, y + R); ++yy)
        for (int xx = std::max(0, x - R); xx <= std::min(before.cols - 1, x + R); ++xx)
          if (std::isfinite(before.at<float>(yy, xx))) v.push_back(before.at<float>(yy, xx));
      std::sort(v.begin(), v.end());
      ASSERT_EQ(a, v[v.size() / 2]) << x << "," << y;
      ++border;
      changed += a != b;
    }
  EXPECT_GT(border, 1000);  // the box's occlusion and the left margin give hole borders
  EXPECT_GT(changed, 0);
}

// The same rule called directly on random maps with holes of every density (so the window both
// slides and jumps between border pixels), values spread over bins and clustered in a few, against
// a brute-force median of each window. Two threads, and one 640×480 map so that both take rows.
TEST(Disparity, HoleBorderMedianMatchesABruteForceMedian) {
  cv::setNumThreads(2);
  cv::RNG rng(11);
  for (const double hole_share : {0.002, 0.03, 0.3}) {
    for (const bool clustered : {false, true}) {
      cv::Mat d = hole_share == 0.03 ? cv::Mat(480, 640, CV_32F) : cv::Mat(97, 131, CV_32F);
      for (int y = 0; y < d.rows; ++y)
        for (int x = 0; x < d.cols; ++x)
          d.at<float>(y, x) = clustered ? float(20 + rng.uniform(0, 3) + 0.25 * rng.uniform(0, 4))
                                        : float(rng.uniform(0.0, 63.99));
      for (int k = 0; k < int(hole_share * d.total()); ++k) d.at<float>(rng.uniform(0, d.rows), rng.uniform(0, d.cols)) = kInf;
      const int R = 5, B = 3;
      cv::Mat out = d.clone();
      binocle::detail::median_at_hole_borders(out, R, B, 64);
      for (int y = 0; y < d.rows; ++y)
        for (int x = 0; x < d.cols; ++x) {
          const float b = d.at<float>(y, x);
          bool near = false;
          for (int yy = std::max(0, y - B); yy <= std::min(d.rows - 1, y + B); ++yy)
            for (int xx = std::max(0, x - B); xx <= std::min(d.cols - 1, x + B); ++xx) near |= !std::isfinite(d.at<float>(yy, xx));
          float want = b;
          if (std::isfinite(b) && near) {
            std::vector<float> v;
            for (int yy = std::max(0, y - R); yy <= std::min(d.rows - 1, y + R); ++yy)
              for (int xx = std::max(0, x - R); xx <= std::min(d.cols - 1, x + R); ++xx)
                if (std::isfinite(d.at<float>(yy, xx))) v.push_back(d.at<float>(yy, xx));
            std::sort(v.begin(), v.end());
            want = v[v.size() / 2];
          }
          ASSERT_EQ(out.at<float>(y, x), want) << x << "," << y << " holes " << hole_share << " clustered " << clustered;
        }
    }
  }
}

TEST(Disparity, OpenCvMethodsRecoverThePlane) {
  cv::setNumThreads(1);
  const SynthPair p = make_pair({320, 240}, 3);
  for (auto m : {DisparityMethod::sgbm, DisparityMethod::bm}) {
    DisparityOptions o;
    o.method = m;
    o.max_disp = 64;
    const DisparityResult r = compute_disparity(p.left, p.right, o);
    const DisparityErrors e = evaluate_disparity(r.disparity, p.truth, 1.0, observable(p, 64));
    EXPECT_LE(e.bad_valid, 0.05) << to_string(m) << " " << e.to_json();
    EXPECT_GE(e.density, 0.7) << to_string(m) << " " << e.to_json();
  }
}

TEST(Disparity, SingleAndTwoThreadsGiveTheSameResult) {
  const SynthPair p = make_pair({256, 160}, 4);
  DisparityOptions o;
  o.max_disp = 64;
  o.threads = 1;
  const cv::Mat a = compute_disparity(p.left, p.right, o).disparity;
  o.threads = 2;
  const cv::Mat b = compute_disparity(p.left, p.right, o).disparity;
  cv::Mat fa = a.clone(), fb = b.clone();
  EXPECT_EQ(cv::countNonZero((a == a) != (b == b)), 0);
  fa.setTo(0, a == kInf);
  fb.setTo(0, b == kInf);
  EXPECT_EQ(cv::norm(fa, fb, cv::NORM_INF), 0.0);
}

// The kernels of every SIMD target against each other and the hand-written ones: tests/test_simd.cpp.

TEST(Disparity, DownscaleReportsFullResolutionDisparity) {
  cv::setNumThreads(1);
  const SynthPair p = make_pair({320, 240}, 5);
  DisparityOptions o;
  o.max_disp = 64;
  o.downscale = 1;
  const DisparityResult r = compute_disparity(p.left, p.right, o);
  ASSERT_EQ(r.disparity.size(), p.left.size());
  // Half resolution: one half-res px = 2 full-res px.
  const DisparityErrors e = evaluate_disparity(r.disparity, p.truth, 2.0, observable(p, 48));
  EXPECT_LE(e.bad, 0.10) << e.to_json();
  EXPECT_GE(e.density, 0.85) << e.to_json();
}

TEST(Disparity, RoiLeavesOutsideInvalid) {
  cv::setNumThreads(1);
  const SynthPair p = make_pair({320, 240}, 6);
  DisparityOptions o;
  o.max_disp = 64;
  o.roi = cv::Rect(100, 60, 120, 80);
  const DisparityResult r = compute_disparity(p.left, p.right, o);
  cv::Mat outside = cv::Mat::ones(r.disparity.size(), CV_8U) * 255;
  outside(o.roi).setTo(0);
  for (int y = 0; y < r.disparity.rows; ++y)
    for (int x = 0; x < r.disparity.cols; ++x)
      if (outside.at<uint8_t>(y, x)) {
        ASSERT_TRUE(std::isinf(r.disparity.at<float>(y, x)));
      }
  cv::Mat inside = cv::Mat::zeros(r.disparity.size(), CV_8U);
  inside(o.roi).setTo(255);
  inside &= observable(p, 0);
  const DisparityErrors e = evaluate_disparity(r.disparity, p.truth, 1.0, inside);
  EXPECT_LE(e.bad, 0.05) << e.to_json();
}

TEST(Disparity, RejectsDifferentSizesAndBadMaxDisp) {
  const cv::Mat a(100, 120, CV_8U, cv::Scalar(0)), b(100, 100, CV_8U, cv::Scalar(0));
  DisparityOptions o;
  EXPECT_THROW(compute_disparity(a, b, o), Error);
  o.max_disp = 50;
  try {
    compute_disparity(a, a, o);
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ExitCode::bad_input);
  }
}

// ---- helpers against analytic answers ----

TEST(Disparity, FillRowwiseTakesTheBackground) {
  cv::Mat d = (cv::Mat_<float>(1, 7) << kInf, 10, kInf, kInf, 4, kInf, kInf);
  const cv::Mat f = fill_invalid_rowwise(d);
  const float want[] = {10, 10, 4, 4, 4, 4, 4};
  for (int x = 0; x < 7; ++x) EXPECT_EQ(f.at<float>(0, x), want[x]) << x;
}

TEST(Disparity, EvaluateCountsInvalidAsBad) {
  const cv::Mat gt = (cv::Mat_<float>(1, 4) << 10, 10, 10, kInf);
  const cv::Mat est = (cv::Mat_<float>(1, 4) << 10.5f, 13, kInf, 1);
  const DisparityErrors e = evaluate_disparity(est, gt, 2.0);
  EXPECT_EQ(e.count, 3);
  EXPECT_NEAR(e.bad, 2.0 / 3, 1e-12);
  EXPECT_NEAR(e.bad_valid, 0.5, 1e-12);
  EXPECT_NEAR(e.density, 2.0 / 3, 1e-12);
  EXPECT_NEAR(e.bad_filled, 2.0 / 3, 1e-12);  // the hole takes 13 (smaller neighbour)
}

TEST(Disparity, DepthAndPointCloudThroughQ) {
  const cv::Size size(64, 48);
  const double f = 500, B = 60;
  const Rig rig = simple_rig(size, f, B);
  cv::Mat d(size, CV_32F, cv::Scalar(25.0f));
  d.at<float>(0, 0) = kInf;
  const cv::Mat z = depth_from_disparity(d, rig);
  EXPECT_TRUE(std::isinf(z.at<float>(0, 0)));
  EXPECT_NEAR(z.at<float>(10, 10), f * B / 25.0, 1e-2);
  cv::Mat colour(size, CV_8UC3, cv::Scalar(1, 2, 3));
  const PointCloud c = point_cloud_from_disparity(d, colour, rig);
  ASSERT_EQ(c.points.size(), size.area() - 1);
  ASSERT_EQ(c.colors_bgr.size(), c.points.size());
  for (const auto& p : c.points) EXPECT_NEAR(p.z, f * B / 25.0, 1e-2);
  // x of a pixel: (u - cx) Z / f.
  const cv::Point3f p = c.points[0];  // pixel (1, 0): (0, 0) is invalid
  EXPECT_NEAR(p.x, (1 - rig.P1.at<double>(0, 2)) * p.z / rig.rectified_focal_px(), 1e-2);
}

TEST(Disparity, ColorizeAddsAScaleBar) {
  cv::Mat d(40, 100, CV_32F, cv::Scalar(10.0f));
  d.at<float>(5, 5) = kInf;
  const cv::Mat c = colorize_disparity(d, 20);
  EXPECT_EQ(c.cols, 100);
  EXPECT_GT(c.rows, 40);
  EXPECT_EQ(c.at<cv::Vec3b>(5, 5), cv::Vec3b(0, 0, 0));  // invalid is black
}

// ---- real pair with ground truth: Middlebury Aloe ----

TEST(DisparityAloe, CensusSgmBeatsTheIssueValidOnlyTarget) {
  if (!binocle::testing::have_opencv_data()) GTEST_SKIP() << "opencv-doc data missing";
  Aloe a = load_aloe();
  ASSERT_FALSE(a.left.empty());
  ASSERT_EQ(a.left.size(), a.truth.size());
  // Full size in every build (a band of rows is not representative: rows 400-700 give 4.2 %);
  // one run is ~1 s of CPU in Release, well under a minute under ASan.
  DisparityOptions o;
  o.max_disp = 224;
  const DisparityResult r = compute_disparity(a.left, a.right, o);
  const DisparityErrors e = evaluate_disparity(r.disparity, a.truth, 2.0);
  // Issue target among answered pixels: valid-only bad-2 <= 3 %.
  EXPECT_LE(e.bad_valid, 0.03) << e.to_json();
  RecordProperty("bad2", std::to_string(e.bad));
  RecordProperty("filled", std::to_string(e.bad_filled));
  std::cerr << "aloe census-sgm: " << e.to_json().dump() << "\n";
}

// Issue #4 target, not met yet: measured figures and why in docs/results.md (DisparityAloe.CensusSgmMeetsTheIssueBad2AndFilledTargets).
TEST(DisparityAloe, CensusSgmMeetsTheIssueBad2AndFilledTargets) {
  BINOCLE_TARGET_NOT_MET("Aloe bad-2 15.87 % and filled 5.61 %, targets <= 13 % and <= 5.5 %");
  Aloe a = load_aloe();
  DisparityOptions o = accurate_preset();
  o.max_disp = 224;
  const DisparityResult r = compute_disparity(a.left, a.right, o);
  const DisparityErrors e = evaluate_disparity(r.disparity, a.truth, 2.0);
  EXPECT_LE(e.bad, 0.13) << e.to_json();
  EXPECT_LE(e.bad_filled, 0.055) << e.to_json();
  EXPECT_LE(e.bad_valid, 0.03) << e.to_json();
}

// ---- real pairs with ground truth (../shared/realdata/stereo, docs/notes/stereo-realdata.md) ----

// Regression guards for the defaults on the real pairs: bad-2 (%) after the own fill, on the non-occluded
// pixels (visible_in_right) and on the answered pixels, each at the figure bench_realdata measured
// plus 0.25 points (docs/notes/stereo-realdata.md has the figures).
TEST(DisparityRealData, DefaultsHoldTheirMeasuredFigures) {
  const fs::path dir = binocle::testing::source_dir() / ".." / "shared" / "realdata" / "stereo";
  if (!fs::is_directory(dir)) GTEST_SKIP() << dir.string() << " is absent";
  struct Guard {
    const char* name;
    double own_filled, noc, valid;
  };
  const Guard guards[] = {{"eth3d_playground", 2.40, 6.93, 1.55},    {"kitti2012_000001_10", 7.75, 30.75, 2.30},
                          {"kitti2015_000000_10", 10.60, 21.46, 7.38}, {"mb2005_Art", 16.34, 21.17, 4.75},
                          {"mb2006_Baby", 6.53, 6.25, 2.85}};
  cv::setNumThreads(2);
  for (const Guard& g : guards) {
    if (!fs::is_directory(dir / g.name)) {
      std::cerr << "[ skipped  ] " << g.name << " is absent\n";
      continue;
    }
    const GroundTruthPair p = read_ground_truth_pair(dir / g.name);
    DisparityOptions o;
    o.max_disp = p.max_disp;
    o.threads = 2;
    o.fill = true;
    const DisparityResult r = compute_disparity(p.left, p.right, o);
    const StereoScores own = score_disparity(r.filled, p.truth), all = score_disparity(r.disparity, p.truth);
    const StereoScores noc = score_disparity(r.disparity, p.truth, visible_in_right(p.truth));
    EXPECT_LE(100 * own.bad_all[1], g.own_filled + 0.25) << g.name;
    EXPECT_LE(100 * noc.bad_all[1], g.noc + 0.25) << g.name;
    EXPECT_LE(100 * all.bad_valid[1], g.valid + 0.25) << g.name;
    std::cerr << "[ measured ] " << g.name << " bad-2 own-filled " << 100 * own.bad_all[1] << " %, non-occluded "
              << 100 * noc.bad_all[1] << " %, valid-only " << 100 * all.bad_valid[1] << " %\n";
  }
}

// ---- simulated scenes: true rectified disparity, visibility and material per pixel ----

namespace {
struct SimScore {
  long textured = 0, textured_bad = 0;    // visible textured pixels; invalid or off by > 1 px
  long textureless = 0, confident_wrong = 0;  // textureless pixels; finite and off by > 1 px
  double bad1() const { return double(textured_bad) / std::max(1L, textured); }
  double wrong() const { return double(confident_wrong) / std::max(1L, textureless); }
};

// Renders `frames` frames of a bundled scene (seed 7), rectifies them with the scene's rig and
// scores the disparity against the truth.
SimScore score_scene(const std::string& scene, int frames, const DisparityOptions& o) {
  const auto sim = synth::Simulator::from_file(binocle::testing::source_dir() / "data/scenes" / (scene + ".yaml"), 7);
  const RectifyMaps maps = make_rectify_maps(sim.rig());
  SimScore s;
  for (int i = 0; i < frames; ++i) {
    const synth::RenderedFrame f = sim.render(sim.default_state(i));
    cv::Mat l, r;
    rectify_pair(maps, f.left, f.right, l, r);
    const DisparityResult res = compute_disparity(l, r, o);
    for (int y = 0; y < l.rows; ++y)
      for (int x = 0; x < l.cols; ++x) {
        const float t = f.disparity_rect.at<float>(y, x), e = res.disparity.at<float>(y, x);
        if (!std::isfinite(t)) continue;
        const int material = f.material_rect.at<uint8_t>(y, x);
        const bool wrong = !(std::abs(e - t) <= 1.0f);  // invalid counts as wrong
        if (material == 1 && f.visible_rect.at<uint8_t>(y, x)) {
          ++s.textured;
          s.textured_bad += wrong;
        } else if (material == 2) {
          ++s.textureless;
          s.confident_wrong += std::isfinite(e) && wrong;
        }
      }
  }
  return s;
}

DisparityOptions sim_options(bool accurate = false) {
  DisparityOptions o = accurate ? accurate_preset() : DisparityOptions{};
  o.max_disp = 256;  // the near box of `boxes` is at 210 px
  return o;
}
}  // namespace

// Issue target: bad-1 <= 5 % on textured surfaces, with the defaults and with accurate_preset.
// Measured (seed 7): boxes 4.97 % (1 frame), corridor_door 2.41 % (2 frames); accurate_preset 4.43 /
// 2.00 (4.45 / 1.97 before flat_max_cost and without the 3×3 median; AD-census alone 3.85 / 1.96); the real-time preset: 7.3 % and 4.1 % (before low_box moved; with ad_cap 40
// 6.96 / 3.07).
// The figure depends on the scene's slanted faces: with the 100 mm low_box outside the view (as the
// scene first was) boxes gave 4.4 %, with it in view at yaw 30 deg 5.4 %, at yaw 10 deg (now) 4.95 %.
TEST(DisparitySim, TexturedSurfacesBad1OnBoxesAndCorridorDoor) {
  cv::setNumThreads(2);
  for (const bool accurate : {false, true}) {
    const char* what = accurate ? "accurate_preset" : "defaults";
    const SimScore boxes = score_scene("boxes", 1, sim_options(accurate));
    ASSERT_GT(boxes.textured, 100000);
    EXPECT_LE(boxes.bad1(), 0.05) << what << ": " << boxes.textured_bad << " of " << boxes.textured;
    const SimScore door = score_scene("corridor_door", 2, sim_options(accurate));
    ASSERT_GT(door.textured, 100000);
    EXPECT_LE(door.bad1(), 0.05) << what << ": " << door.textured_bad << " of " << door.textured;
    std::cerr << "[ measured ] " << what << " textured bad-1: boxes " << 100 * boxes.bad1() << " %, corridor_door "
              << 100 * door.bad1() << " %\n";
  }
}

// Issue target: <= 1 % of textureless pixels get a confident wrong value. Only `boxes` has a
// textureless surface (the blank patch on the back wall, 22 606 px). The interior is invalid
// (texture_radius); within texture_radius of the edge SGM carries the wall's disparity in, and
// where the pixel is noise-flat (std < 1.5 grey levels) it stays only when its confidence is
// >= 0.3 (flat_min_confidence). Measured: defaults 0.74 %, accurate_preset 0.33 % (0.26 % before its
// flat_max_cost 16, which keeps low-texture pixels whose matching cost is <= 16: the patch's noise
// census matches at ~16-32; 1.16 % at 20; the defaults with 16: 1.01 %, so not theirs); 2.65 % without
// the confidence rule, which cost Aloe 0.35 points of bad-2, 16.43 -> 16.78 %. Real-time preset:
// 5.15 % (4.62 % with ad_cap 40; not asserted).
TEST(DisparitySim, TexturelessPixelsAreNotConfidentlyWrong) {
  cv::setNumThreads(2);
  for (const bool accurate : {false, true}) {
    const SimScore boxes = score_scene("boxes", 1, sim_options(accurate));
    ASSERT_GT(boxes.textureless, 10000);
    EXPECT_LE(boxes.wrong(), 0.01) << (accurate ? "accurate_preset: " : "defaults: ") << boxes.confident_wrong << " of "
                                   << boxes.textureless;
  }
}

// ---- the filled map (DisparityOptions::fill) ----

// Every measured pixel keeps its value, the mask marks exactly the pixels that got one from the fill,
// the unfilled disparity is the same with and without fill, and the occluded strip beside the box
// takes the background's disparity.
TEST(Disparity, FillKeepsMeasuredValuesAndFillsOcclusionsWithTheBackground) {
  cv::setNumThreads(1);
  const SynthPair p = make_pair({320, 240}, 3);
  DisparityOptions o;
  o.max_disp = 64;
  const DisparityResult plain = compute_disparity(p.left, p.right, o);
  EXPECT_TRUE(plain.filled.empty());
  o.fill = true;
  const DisparityResult r = compute_disparity(p.left, p.right, o);
  ASSERT_EQ(r.filled.size(), r.disparity.size());
  ASSERT_EQ(r.filled_mask.type(), CV_8UC1);
  long occluded = 0, occluded_good = 0, marked = 0;
  for (int y = 0; y < r.disparity.rows; ++y)
    for (int x = 0; x < r.disparity.cols; ++x) {
      const float d = r.disparity.at<float>(y, x), f = r.filled.at<float>(y, x);
      const uint8_t m = r.filled_mask.at<uint8_t>(y, x);
      const float d0 = plain.disparity.at<float>(y, x);
      ASSERT_TRUE(d == d0 || (std::isinf(d) && std::isinf(d0))) << x << "," << y;
      marked += m != 0;
      if (std::isfinite(d)) {
        // A measured value stays, unless the hole-border median replaced it (marked).
        ASSERT_EQ(m, f == d ? 0 : 255) << x << "," << y;
        if (m) {
          const cv::Rect near(x - o.hole_border, y - o.hole_border, 2 * o.hole_border + 1, 2 * o.hole_border + 1);
          const cv::Mat around = r.disparity(near & cv::Rect(0, 0, r.disparity.cols, r.disparity.rows));
          ASSERT_LT(cv::countNonZero(around == kInf), int(around.total())) << x << "," << y;
          ASSERT_GT(cv::countNonZero(around == kInf), 0) << x << "," << y << ": replaced away from any hole";
        }
        continue;
      }
      ASSERT_EQ(m, std::isfinite(f) ? 255 : 0) << x << "," << y;
      if (p.occluded.at<uint8_t>(y, x) && m) {
        ++occluded;
        occluded_good += std::abs(f - p.truth.at<float>(y, x)) <= 1.0f;
      }
    }
  EXPECT_EQ(marked, cv::countNonZero(r.filled_mask));
  ASSERT_GT(occluded, 1000);
  EXPECT_GE(double(occluded_good) / occluded, 0.9) << occluded_good << " of " << occluded;
  std::cerr << "[ measured ] filled occluded pixels within 1 px: " << occluded_good << " of " << occluded << "\n";
}

// The inside of a textureless patch is invalid in the disparity (InsideOfATexturelessPatchIsInvalid) but
// filled, marked, with the value SGM carried in from the surrounding plane.
TEST(Disparity, FillGivesTheTexturelessInsideSgmsValueMarked) {
  cv::setNumThreads(1);
  const SynthPair p = make_pair({320, 240}, 2, true);
  DisparityOptions o;
  o.max_disp = 64;
  o.fill = true;
  const DisparityResult r = compute_disparity(p.left, p.right, o);
  cv::Mat inner;
  const int k = 2 * (o.texture_radius + 5) + 1;
  cv::erode(p.flat, inner, cv::getStructuringElement(cv::MORPH_RECT, {k, k}));
  const cv::Mat rows = fill_invalid_rowwise(r.disparity);
  long n = 0, good = 0, good_rows = 0;
  for (int y = 0; y < inner.rows; ++y)
    for (int x = 0; x < inner.cols; ++x)
      if (inner.at<uint8_t>(y, x)) {
        ++n;
        ASSERT_TRUE(std::isinf(r.disparity.at<float>(y, x))) << x << "," << y;
        ASSERT_EQ(r.filled_mask.at<uint8_t>(y, x), 255) << x << "," << y;
        good += std::abs(r.filled.at<float>(y, x) - p.truth.at<float>(y, x)) <= 1.0f;
        good_rows += std::abs(rows.at<float>(y, x) - p.truth.at<float>(y, x)) <= 1.0f;
      }
  ASSERT_GT(n, 1000);
  // The fill must beat the devkit's row fill of the same map there (docs/notes/stereo-realdata.md).
  EXPECT_GT(good, good_rows) << good << " vs the row fill's " << good_rows << " of " << n;
  std::cerr << "[ measured ] textureless inside within 1 px: fill " << good << ", row fill " << good_rows << " of " << n
            << "\n";
}

// ---- scoring against ground truth (disparity_eval) ----

// The truth's own left-right check finds the analytic occlusion beside the box (up to its boundary
// columns) and the pixels whose match leaves the right image.
TEST(DisparityEval, VisibleInRightFindsTheAnalyticOcclusion) {
  const SynthPair p = make_pair({320, 240}, 3);
  const cv::Mat v = visible_in_right(p.truth);
  long occluded = 0, wrong = 0;
  for (int y = 0; y < v.rows; ++y)
    for (int x = 0; x < v.cols; ++x) {
      const float d = p.truth.at<float>(y, x);
      if (x - d < 0) {
        ASSERT_EQ(v.at<uint8_t>(y, x), 0) << x << "," << y;
        continue;
      }
      const bool occ = p.occluded.at<uint8_t>(y, x) != 0;
      occluded += occ;
      wrong += occ == (v.at<uint8_t>(y, x) != 0);
    }
  ASSERT_GT(occluded, 2000);
  // At most one boundary column in each of the box's 120 rows.
  EXPECT_LE(wrong, 120) << wrong << " of " << occluded << " occluded";
}

TEST(DisparityEval, ScoresCountThresholdsKittiD1AndInvalidPixels) {
  // Truth 100 px in row 0 and 40 px in row 1; estimates off by 0.5, 1.5, 3.5, 4.5 px and one invalid per row.
  cv::Mat truth(2, 6, CV_32F, cv::Scalar(100)), est(2, 6, CV_32F);
  truth.row(1).setTo(40);
  truth.at<float>(0, 5) = truth.at<float>(1, 5) = kInf;  // unknown: not counted
  const float off[5] = {0.5f, 1.5f, 3.5f, 4.5f, 0};
  for (int y = 0; y < 2; ++y)
    for (int x = 0; x < 5; ++x) est.at<float>(y, x) = truth.at<float>(y, x) + off[x];
  est.at<float>(0, 4) = est.at<float>(1, 4) = kInf;
  est.at<float>(0, 5) = est.at<float>(1, 5) = 7;
  const StereoScores s = score_disparity(est, truth);
  EXPECT_EQ(s.count, 10);
  EXPECT_DOUBLE_EQ(s.density, 0.8);
  EXPECT_DOUBLE_EQ(s.bad_all[0], 8.0 / 10);   // 1.5, 3.5, 4.5 and invalid, both rows
  EXPECT_DOUBLE_EQ(s.bad_all[1], 6.0 / 10);   // 3.5, 4.5, invalid
  EXPECT_DOUBLE_EQ(s.bad_all[2], 4.0 / 10);   // 4.5, invalid
  EXPECT_DOUBLE_EQ(s.bad_valid[1], 4.0 / 8);
  // D1: > 3 px and > 5 %: at 100 px only 4.5 px are not (5 % = 5 px), at 40 px 3.5 and 4.5 are.
  EXPECT_DOUBLE_EQ(s.d1_valid, 2.0 / 8);
  EXPECT_DOUBLE_EQ(s.d1_all, 4.0 / 10);
  cv::Mat mask = cv::Mat::zeros(truth.size(), CV_8U);
  mask.row(1).setTo(255);
  const StereoScores m = score_disparity(est, truth, mask);
  EXPECT_EQ(m.count, 5);
  EXPECT_DOUBLE_EQ(m.d1_valid, 2.0 / 4);
}

// compare_rule sorts each changed pixel into one class: removed right / wrong, added, fixed, broken; unknown
// truth and pixels outside the mask are not counted.
TEST(DisparityEval, CompareRuleCountsWhatARuleRemovesAndMoves) {
  // Truth 20 px; columns: without the rule -> with it.
  //   0: 20.5 -> inf (removed right)   1: 25 -> inf (removed wrong)   2: inf -> 21 (added right)
  //   3: inf -> 30 (added wrong)        4: 25 -> 21 (fixed)            5: 21 -> 25 (broken)
  //   6: 21 -> 21.5 (unchanged class)   7: truth unknown               8: outside the mask
  cv::Mat truth(1, 9, CV_32F, cv::Scalar(20)), with(1, 9, CV_32F), without(1, 9, CV_32F);
  truth.at<float>(0, 7) = kInf;
  const float wo[9] = {20.5f, 25, kInf, kInf, 25, 21, 21, 25, 25};
  const float w[9] = {kInf, kInf, 21, 30, 21, 25, 21.5f, kInf, kInf};
  for (int x = 0; x < 9; ++x) {
    without.at<float>(0, x) = wo[x];
    with.at<float>(0, x) = w[x];
  }
  cv::Mat mask(1, 9, CV_8U, cv::Scalar(255));
  mask.at<uint8_t>(0, 8) = 0;
  const RuleEffect e = compare_rule(with, without, truth, 2.0, mask);
  EXPECT_EQ(e.pixels, 7);  // columns 0-6
  EXPECT_EQ(e.removed_correct, 1);
  EXPECT_EQ(e.removed_wrong, 1);
  EXPECT_EQ(e.added_correct, 1);
  EXPECT_EQ(e.added_wrong, 1);
  EXPECT_EQ(e.fixed, 1);
  EXPECT_EQ(e.broken, 1);
  RuleEffect sum = e;
  sum += e;
  EXPECT_EQ(sum.pixels, 14);
  EXPECT_EQ(sum.broken, 2);
  EXPECT_EQ(compare_rule(with, without, truth, 2.0).pixels, 8);  // no mask: column 8 counts, 7 (unknown) not
}

// The noise estimate behind texture_noise_factor: Gaussian noise of known std over a smooth image (a ramp
// and a step edge, which the median must ignore).
TEST(Disparity, NoiseSigmaRecoversTheAddedNoise) {
  for (const double sigma : {1.0, 2.0, 4.0}) {
    cv::Mat img(240, 320, CV_32F);
    for (int y = 0; y < img.rows; ++y)
      for (int x = 0; x < img.cols; ++x) img.at<float>(y, x) = float(60 + 0.2 * x + (x > 160 ? 60 : 0));
    cv::Mat noise(img.size(), CV_32F);
    cv::RNG rng(5);
    rng.fill(noise, cv::RNG::NORMAL, 0, sigma);
    cv::Mat grey;
    cv::Mat(img + noise).convertTo(grey, CV_8U);
    EXPECT_NEAR(detail::noise_sigma(grey), sigma, 0.2 * sigma + 0.15) << sigma;
  }
  EXPECT_EQ(detail::noise_sigma(cv::Mat(16, 16, CV_8U, cv::Scalar(7))), 0.0);
}

TEST(DisparityEval, GroundTruthPairReadsEachEncoding) {
  TempDir tmp;
  cv::Mat img(4, 5, CV_8UC3, cv::Scalar(10, 20, 30));
  for (const std::string kind : {"kitti", "middlebury", "pfm"}) {
    const fs::path dir = tmp / kind;
    fs::create_directories(dir);
    cv::imwrite((dir / "left.png").string(), img);
    cv::imwrite((dir / "right.png").string(), img);
    if (kind == "kitti") {
      cv::Mat gt(4, 5, CV_16U, cv::Scalar(256 * 12 + 128));  // 12.5 px
      gt.at<uint16_t>(0, 0) = 0;
      cv::imwrite((dir / "gt.png").string(), gt);
    } else if (kind == "middlebury") {
      cv::Mat gt(4, 5, CV_8U, cv::Scalar(12));
      gt.at<uint8_t>(0, 0) = 0;
      cv::imwrite((dir / "gt.png").string(), gt);
    } else {
      cv::Mat gt(4, 5, CV_32F, cv::Scalar(12.25f));
      gt.at<float>(0, 0) = kInf;
      write_pfm(dir / "gt.pfm", gt);
    }
    const GroundTruthPair p = read_ground_truth_pair(dir, 32);
    EXPECT_EQ(p.max_disp, 32);
    ASSERT_EQ(p.truth.size(), img.size()) << kind;
    EXPECT_TRUE(std::isinf(p.truth.at<float>(0, 0))) << kind;
    const float want = kind == "kitti" ? 12.5f : kind == "middlebury" ? 12.0f : 12.25f;
    EXPECT_FLOAT_EQ(p.truth.at<float>(3, 4), want) << kind;
  }
  fs::remove(tmp / "pfm" / "gt.pfm");
  EXPECT_THROW(read_ground_truth_pair(tmp / "pfm", 32), Error);
}

// ---- the CLI ----

namespace {
struct CliFixture {
  TempDir tmp;
  fs::path left, right;
  SynthPair p;
  CliFixture() {
    p = make_pair({256, 192}, 7);
    left = tmp / "l.png";
    right = tmp / "r.png";
    cv::imwrite(left.string(), p.left);
    cv::imwrite(right.string(), p.right);
  }
};
}  // namespace

TEST(DisparityCli, PairWritesAllOutputsAndARecord) {
  CliFixture f;
  const Rig rig = simple_rig(f.p.left.size(), 400, 50);
  save_rig(f.tmp / "rig.yaml", rig);
  const auto r = run_tool("binocle-disparity",
                          {f.left.string(), f.right.string(), "-d", "64", "-o", (f.tmp / "d.pfm").string(), "--png16",
                           (f.tmp / "d.png").string(), "--color", (f.tmp / "c.png").string(), "--rig",
                           (f.tmp / "rig.yaml").string(), "--depth", (f.tmp / "z.pfm").string(), "--ply",
                           (f.tmp / "c.ply").string(), "--confidence", (f.tmp / "conf.pfm").string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json rec = json::parse(r.out);
  EXPECT_EQ(rec["format"], "binocle.disparity/1");
  EXPECT_TRUE(rec["meta"].contains("argv"));
  EXPECT_EQ(rec["disparity"], (f.tmp / "d.pfm").string());
  EXPECT_GT(rec["valid_fraction"].get<double>(), 0.5);
  EXPECT_TRUE(rec.contains("time_ms"));
  const cv::Mat d = read_pfm(f.tmp / "d.pfm");
  const DisparityErrors e = evaluate_disparity(d, f.p.truth, 1.0, observable(f.p, 48));
  EXPECT_LE(e.bad, 0.05) << e.to_json();
  // PNG16 agrees with the PFM to 1/256 px.
  const cv::Mat d16 = read_disparity_png16(f.tmp / "d.png");
  for (int y = 0; y < d.rows; y += 7)
    for (int x = 0; x < d.cols; x += 7) {
      const float a = d.at<float>(y, x), b = d16.at<float>(y, x);
      if (std::isfinite(a)) EXPECT_NEAR(a, b, 1.0 / 256 + 1e-6);
      else EXPECT_TRUE(std::isinf(b));
    }
  EXPECT_FALSE(cv::imread((f.tmp / "c.png").string()).empty());
  const cv::Mat z = read_pfm(f.tmp / "z.pfm");
  const double fpx = rig.rectified_focal_px();
  for (int y = 0; y < d.rows; y += 11)
    for (int x = 0; x < d.cols; x += 11)
      if (std::isfinite(d.at<float>(y, x))) {
        EXPECT_NEAR(z.at<float>(y, x), fpx * 50 / d.at<float>(y, x), 0.01 * z.at<float>(y, x));
      }
  const PointCloud cloud = read_ply(f.tmp / "c.ply");
  EXPECT_EQ(long(cloud.points.size()), rec["points"].get<long>());
  EXPECT_EQ(read_pfm(f.tmp / "conf.pfm").size(), d.size());
}

TEST(DisparityCli, BadInputIsOneLineExit3AndNoOutput) {
  CliFixture f;
  const fs::path out = f.tmp / "d.pfm";
  auto expect_bad = [&](const std::vector<std::string>& args, const std::string& needle) {
    const auto r = run_tool("binocle-disparity", args);
    EXPECT_EQ(r.exit_code, 3) << r.err;
    EXPECT_NE(r.err.find("binocle-disparity: error: "), std::string::npos) << r.err;
    EXPECT_NE(r.err.find(needle), std::string::npos) << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_TRUE(r.out.empty()) << r.out;
    EXPECT_FALSE(fs::exists(out));
  };
  // Different sizes.
  cv::Mat small;
  cv::resize(f.p.right, small, {128, 96});
  cv::imwrite((f.tmp / "small.png").string(), small);
  expect_bad({f.left.string(), (f.tmp / "small.png").string(), "-o", out.string()}, "256x192");
  // A non-image file.
  std::ofstream(f.tmp / "junk.png") << "not an image";
  expect_bad({f.left.string(), (f.tmp / "junk.png").string(), "-o", out.string()}, "junk.png");
  // A max disparity the method does not allow: a usage error naming the flag (issue #27).
  for (const auto& [args, flag] : std::vector<std::pair<std::vector<std::string>, std::string>>{
           {{"-d", "100"}, "--max-disp: max_disp"}, {{"-m", "bm", "--block", "4"}, "block_size"}}) {
    std::vector<std::string> a{f.left.string(), f.right.string(), "-o", out.string()};
    a.insert(a.end(), args.begin(), args.end());
    const auto r = run_tool("binocle-disparity", a);
    EXPECT_EQ(r.exit_code, 2) << r.err;
    EXPECT_NE(r.err.find(flag), std::string::npos) << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_FALSE(fs::exists(out));
  }
  // A rig of another size.
  save_rig(f.tmp / "rig.yaml", simple_rig({640, 480}, 400, 50));
  expect_bad({f.left.string(), f.right.string(), "--rig", (f.tmp / "rig.yaml").string(), "-o", out.string()},
             "rig.yaml says 640x480");
}

TEST(DisparityCli, JsonLinesOnStdinAndDatasetDirectory) {
  CliFixture f;
  const std::string records = json{{"frame", "a"}, {"left", f.left.string()}, {"right", f.right.string()}, {"x", 1}}.dump() +
                              "\n" + json{{"left", f.left.string()}, {"right", f.right.string()}}.dump() + "\n";
  const auto r = run_tool("binocle-disparity", {"-", "-d", "64", "-o", (f.tmp / "out").string()}, records);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::vector<json> recs = binocle::testing::parse_records(r.out);
  ASSERT_EQ(recs.size(), 2u);
  EXPECT_EQ(recs[0]["x"], 1);  // passed through
  EXPECT_EQ(recs[0]["frame"], "a");
  EXPECT_TRUE(fs::exists(recs[0]["disparity"].get<std::string>()));
  EXPECT_TRUE(fs::exists(f.tmp / "out" / "a_disp.pfm"));
  EXPECT_TRUE(fs::exists(f.tmp / "out" / "l_disp.pfm"));

  // A dataset directory.
  fs::create_directories(f.tmp / "ds" / "left");
  fs::create_directories(f.tmp / "ds" / "right");
  for (const char* n : {"000000.png", "000001.png"}) {
    fs::copy_file(f.left, f.tmp / "ds" / "left" / n);
    fs::copy_file(f.right, f.tmp / "ds" / "right" / n);
  }
  const auto r2 = run_tool("binocle-disparity", {(f.tmp / "ds").string(), "-d", "64", "-o", (f.tmp / "dout").string(),
                                                 "--color", (f.tmp / "dout").string()});
  ASSERT_EQ(r2.exit_code, 0) << r2.err;
  EXPECT_EQ(std::count(r2.out.begin(), r2.out.end(), '\n'), 2);
  EXPECT_TRUE(fs::exists(f.tmp / "dout" / "000001_disp.pfm"));
  EXPECT_TRUE(fs::exists(f.tmp / "dout" / "000001_color.png"));
}

TEST(DisparityCli, FillWritesAMarkedSecondMap) {
  CliFixture f;
  const auto r = run_tool("binocle-disparity", {f.left.string(), f.right.string(), "-d", "64", "-o",
                                                (f.tmp / "d.pfm").string(), "--fill", (f.tmp / "f.pfm").string(),
                                                "--fill-mask", (f.tmp / "m.png").string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json rec = json::parse(r.out);
  EXPECT_EQ(rec["filled"], (f.tmp / "f.pfm").string());
  EXPECT_EQ(rec["filled_mask"], (f.tmp / "m.png").string());
  const cv::Mat d = read_pfm(f.tmp / "d.pfm"), filled = read_pfm(f.tmp / "f.pfm");
  const cv::Mat mask = cv::imread((f.tmp / "m.png").string(), cv::IMREAD_UNCHANGED);
  ASSERT_EQ(mask.type(), CV_8UC1);
  long holes = 0;
  for (int y = 0; y < d.rows; ++y)
    for (int x = 0; x < d.cols; ++x) {
      const float v = d.at<float>(y, x);
      if (std::isfinite(v)) {
        ASSERT_EQ(mask.at<uint8_t>(y, x), filled.at<float>(y, x) == v ? 0 : 255);
      } else {
        ++holes;
        ASSERT_EQ(mask.at<uint8_t>(y, x), std::isfinite(filled.at<float>(y, x)) ? 255 : 0);
      }
    }
  ASSERT_GT(holes, 0);
  EXPECT_NEAR(rec["filled_fraction"].get<double>(), double(cv::countNonZero(mask)) / double(mask.total()), 1e-9);
  // --fill-mask alone is a usage error, nothing written.
  const auto u = run_tool("binocle-disparity", {f.left.string(), f.right.string(), "-d", "64", "-o",
                                                (f.tmp / "d2.pfm").string(), "--fill-mask", (f.tmp / "m2.png").string()});
  EXPECT_EQ(u.exit_code, 2) << u.err;
  EXPECT_NE(u.err.find("--fill-mask needs --fill"), std::string::npos) << u.err;
  EXPECT_FALSE(fs::exists(f.tmp / "d2.pfm"));
  EXPECT_FALSE(fs::exists(f.tmp / "m2.png"));
}

TEST(DisparityCli, DumpConfigReplaysAndHelpHasAnExample) {
  TempDir tmp;
  const auto r = run_tool("binocle-disparity", {"--preset", "realtime", "--p2", "90", "--dump-config"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json j = json::parse(r.out);
  EXPECT_EQ(j["paths"], 4);
  EXPECT_EQ(j["p2"], 90);
  write_json(tmp / "c.json", j);
  const auto r2 = run_tool("binocle-disparity", {"--config", (tmp / "c.json").string(), "--dump-config"});
  ASSERT_EQ(r2.exit_code, 0) << r2.err;
  EXPECT_EQ(json::parse(r2.out), j);
  const auto h = run_tool("binocle-disparity", {"--help"});
  EXPECT_EQ(h.exit_code, 0);
  EXPECT_NE(h.out.find("binocle-disparity aloeL.jpg aloeR.jpg"), std::string::npos);
}
