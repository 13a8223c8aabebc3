// The portable SIMD kernels (Google Highway): every compiled target this CPU supports gives the
// same disparity and confidence, bit for bit, as the SCALAR target (plain loops) and as the
// hand-written AVX2 / AVX-512 kernels, on simulator scenes, a synthetic pair and an opencv-doc
// pair, at sizes whose widths are not multiples of any vector length.
#include <gtest/gtest.h>

#include <cstdlib>
#include <cstring>
#include <string>

#include <hwy/targets.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "binocle/disparity.hpp"
#include "binocle/disparity_census_kernels.hpp"
#include "binocle/rectify.hpp"
#include "binocle/simd.hpp"
#include "binocle/stripes.hpp"
#include "binocle/synth.hpp"
#include "testing.hpp"

using namespace binocle;

namespace {

struct Pair {
  std::string name;
  cv::Mat left, right;  // grey
};

// Frame 0 of a bundled simulator scene, rectified, cropped to w × h (w, h <= the scene's size).
Pair scene_pair(const std::string& scene, int w, int h) {
  const auto sim = synth::Simulator::from_file(binocle::testing::source_dir() / "data/scenes" / (scene + ".yaml"), 3);
  const synth::RenderedFrame f = sim.render(sim.default_state(0));
  cv::Mat l, r, lg, rg;
  rectify_pair(make_rectify_maps(sim.rig()), f.left, f.right, l, r);
  cv::cvtColor(l, lg, cv::COLOR_BGR2GRAY);
  cv::cvtColor(r, rg, cv::COLOR_BGR2GRAY);
  const cv::Rect roi((lg.cols - w) / 2, (lg.rows - h) / 2, w, h);
  return {scene + " " + std::to_string(w) + "x" + std::to_string(h), lg(roi).clone(), rg(roi).clone()};
}

// Random texture shifted by a known disparity field (a plane and a box), w × h.
Pair synthetic_pair(int w, int h, uint64_t seed) {
  cv::RNG rng(seed);
  cv::Mat tex(h, w + 96, CV_8U), l(h, w, CV_8U), r(h, w, CV_8U);
  rng.fill(tex, cv::RNG::UNIFORM, 0, 256);
  cv::GaussianBlur(tex, tex, {0, 0}, 1.0);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const bool box = x > w / 3 && x < 2 * w / 3 && y > h / 4 && y < 3 * h / 4;
      const int d = box ? 30 : 8 + 10 * y / h;
      l.at<uint8_t>(y, x) = tex.at<uint8_t>(y, x + 64);
      r.at<uint8_t>(y, x) = tex.at<uint8_t>(y, x + 64 + d);
    }
  return {"synthetic " + std::to_string(w) + "x" + std::to_string(h), l, r};
}

// The option paths the kernels specialise: 8 / 4 paths, cost box 3 / 1, the AD term, ranges that
// are and are not multiples of 32, one / two threads, each sub-pixel mode; the accurate preset for
// the hole-border median.
std::vector<DisparityOptions> variants() {
  struct V {
    int max_disp, paths, cost_window, threads, ad_cap;
    Subpixel subpixel;
  };
  std::vector<DisparityOptions> out;
  for (const V v : {V{64, 8, 3, 2, 0, Subpixel::equiangular}, V{48, 8, 3, 1, 40, Subpixel::parabola},
                    V{80, 4, 1, 2, 40, Subpixel::none}, V{16, 8, 1, 1, 0, Subpixel::equiangular},
                    V{128, 8, 3, 2, 40, Subpixel::equiangular}, V{224, 8, 3, 2, 40, Subpixel::equiangular}}) {
    DisparityOptions o;
    o.max_disp = v.max_disp;
    o.paths = v.paths;
    o.cost_window = v.cost_window;
    o.threads = v.threads;
    o.ad_cap = v.ad_cap;
    o.subpixel = v.subpixel;
    out.push_back(o);
  }
  DisparityOptions a = accurate_preset();  // adds the hole-border median (its own kernel)
  a.max_disp = 64;
  out.push_back(a);
  return out;
}

std::string describe(const DisparityOptions& o) {
  return "hole_median " + std::to_string(o.hole_median) + " max_disp " + std::to_string(o.max_disp) + " paths " + std::to_string(o.paths) + " cost_window " +
         std::to_string(o.cost_window) + " ad_cap " + std::to_string(o.ad_cap) + " threads " +
         std::to_string(o.threads) + " subpixel " + to_string(o.subpixel);
}

bool same_bits(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() && a.isContinuous() && b.isContinuous() &&
         std::memcmp(a.data, b.data, a.total() * a.elemSize()) == 0;
}

// Restores the real CPU's targets and the default kernels however a test ends.
struct TargetScope {
  ~TargetScope() {
    hwy::SetSupportedTargetsForTest(0);
    unsetenv("BINOCLE_SIMD");
  }
};

DisparityResult run(const Pair& p, const DisparityOptions& o) { return compute_disparity(p.left, p.right, o); }

// Each supported target against the SCALAR target, and the hand-written kernels against it too.
void expect_all_targets_identical(const Pair& p) {
  const TargetScope scope;
  const std::vector<int64_t> targets = simd_targets();
  ASSERT_FALSE(targets.empty());
  for (const DisparityOptions& o : variants()) {
    if (o.max_disp >= p.left.cols) continue;
    const std::string what = p.name + ", " + describe(o);
    hwy::SetSupportedTargetsForTest(HWY_SCALAR);
    ASSERT_STREQ(detail::census::kernels_hwy().name, hwy::TargetName(HWY_SCALAR));
    const DisparityResult ref = run(p, o);
    EXPECT_GT(cv::countNonZero(ref.disparity != std::numeric_limits<float>::infinity()), int(ref.disparity.total() / 10))
        << what << ": the reference is mostly invalid";
    for (const int64_t t : targets) {
      hwy::SetSupportedTargetsForTest(t);
      ASSERT_STREQ(simd_target_name().c_str(), hwy::TargetName(t));
      const DisparityResult r = run(p, o);
      EXPECT_TRUE(same_bits(r.disparity, ref.disparity)) << what << ": disparity of " << hwy::TargetName(t);
      EXPECT_TRUE(same_bits(r.confidence, ref.confidence)) << what << ": confidence of " << hwy::TargetName(t);
    }
    hwy::SetSupportedTargetsForTest(0);
    for (const char* old : {"avx2", "avx512"}) {
      setenv("BINOCLE_SIMD", old, 1);
      if (std::string(detail::census::active_kernels().name) != old) continue;  // not built or not this CPU
      const DisparityResult r = run(p, o);
      EXPECT_TRUE(same_bits(r.disparity, ref.disparity)) << what << ": disparity of the hand-written " << old;
      EXPECT_TRUE(same_bits(r.confidence, ref.confidence)) << what << ": confidence of the hand-written " << old;
    }
    unsetenv("BINOCLE_SIMD");
  }
}

// A bright horizontal and a slanted vertical line on a noisy background, w × h (8-bit BGR).
cv::Mat stripe_image(int w, int h, uint64_t seed) {
  cv::Mat img(h, w, CV_32F, cv::Scalar(20));
  for (int u = 0; u < w; ++u) {
    const double c = 0.5 * h + 0.08 * (u - w / 2) + 9 * std::sin(u / 47.0);
    for (int v = std::max(0, int(c) - 8); v <= std::min(h - 1, int(c) + 8); ++v)
      img.at<float>(v, u) += float(160 * std::exp(-0.5 * std::pow((v - c) / 1.5, 2)));
  }
  for (int v = 0; v < h; ++v) {
    const double c = 0.45 * w + 0.1 * (v - h / 2);
    for (int u = std::max(0, int(c) - 8); u <= std::min(w - 1, int(c) + 8); ++u)
      img.at<float>(v, u) += float(160 * std::exp(-0.5 * std::pow((u - c) / 1.5, 2)));
  }
  cv::Mat n(img.size(), CV_32F), grey, bgr;
  cv::RNG rng(seed);
  rng.fill(n, cv::RNG::NORMAL, 0, 3);
  img += n;
  img.convertTo(grey, CV_8U);
  cv::cvtColor(grey, bgr, cv::COLOR_GRAY2BGR);
  return bgr;
}

// extract_stripes' whole output (its JSON record) with every target, the SCALAR one and the
// hand-written AVX2 kernel: identical.
void expect_same_stripes(const cv::Mat& img, const StripeOptions& o, const std::string& what) {
  const TargetScope scope;
  const std::vector<int64_t> targets = simd_targets();
  hwy::SetSupportedTargetsForTest(HWY_SCALAR);
  const StripeSet ref_set = extract_stripes(img, {}, o);
  const std::string ref = to_json(ref_set, "left").dump();
  size_t points = 0;
  for (const Stripe& st : ref_set.stripes) points += st.points.size();
  EXPECT_GT(points, 0u) << what << ": no stripe found";
  for (const int64_t t : targets) {
    hwy::SetSupportedTargetsForTest(t);
    EXPECT_EQ(to_json(extract_stripes(img, {}, o), "left").dump(), ref) << what << ": " << hwy::TargetName(t);
  }
  hwy::SetSupportedTargetsForTest(0);
  setenv("BINOCLE_SIMD", "avx2", 1);
  EXPECT_EQ(to_json(extract_stripes(img, {}, o), "left").dump(), ref) << what << ": the hand-written avx2";
}

}  // namespace

TEST(Simd, EveryTargetGivesTheSameStripes) {
  StripeOptions o;
  o.threshold = 80;
  for (const auto& [w, h] : {std::pair{640, 480}, std::pair{333, 201}, std::pair{75, 60}})
    expect_same_stripes(stripe_image(w, h, uint64_t(w)), o, "drawn lines " + std::to_string(w) + "x" + std::to_string(h));
  const auto sim = synth::Simulator::from_file(binocle::testing::source_dir() / "data/scenes/laser_board.yaml", 5);
  const synth::RenderedFrame f = sim.render(sim.default_state(0));
  expect_same_stripes(f.left, StripeOptions{}, "laser_board frame 0");
  const fs::path real = binocle::testing::realdata_dir() / "laser/redline_floor/images";
  if (!fs::exists(real)) GTEST_SKIP() << "real laser frames missing: " << real;
  for (const char* name : {"img0002.jpg", "img0003.jpg"}) {
    const cv::Mat img = cv::imread((real / name).string(), cv::IMREAD_COLOR);
    ASSERT_FALSE(img.empty()) << name;
    expect_same_stripes(img, StripeOptions{}, std::string("redline_floor ") + name);
  }
}

TEST(Simd, DispatchesTheBestSupportedTarget) {
  const std::vector<int64_t> targets = simd_targets();
  ASSERT_FALSE(targets.empty());
  EXPECT_EQ(simd_target_name(), hwy::TargetName(targets.front()));
  bool has_scalar = false;
  for (const int64_t t : targets) has_scalar = has_scalar || t == HWY_SCALAR;
  EXPECT_TRUE(has_scalar) << "the SCALAR reference target is not compiled";
}

TEST(Simd, EveryTargetGivesTheSameDisparityOnSimulatorScenes) {
  for (const auto& [scene, w, h] : {std::tuple{"corridor_door", 333, 157}, std::tuple{"boxes", 250, 121}})
    expect_all_targets_identical(scene_pair(scene, w, h));
}

TEST(Simd, EveryTargetGivesTheSameDisparityOnSyntheticPairs) {
  // Widths: a multiple of 64, odd, and narrower than one AVX-512 vector of uint16 census words.
  for (const auto& [w, h] : {std::pair{256, 96}, std::pair{203, 77}, std::pair{61, 40}})
    expect_all_targets_identical(synthetic_pair(w, h, uint64_t(w)));
}

TEST(Simd, EveryTargetGivesTheSameDisparityOnAloe) {
  if (!binocle::testing::have_opencv_data()) GTEST_SKIP() << "opencv-doc data missing";
  const auto dir = binocle::testing::opencv_data_dir();
  const cv::Mat l = cv::imread((dir / "aloeL.jpg").string(), cv::IMREAD_GRAYSCALE);
  const cv::Mat r = cv::imread((dir / "aloeR.jpg").string(), cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(l.empty() || r.empty());
  const cv::Rect band(3, 400, l.cols - 7, 64);  // width 634
  expect_all_targets_identical({"aloe band", l(band).clone(), r(band).clone()});
}
