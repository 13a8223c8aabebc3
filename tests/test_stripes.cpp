// Centre lines against analytic truth: stripes rendered here with a pixel-integrated Gaussian
// profile (sigma 1.5 px) at known sub-pixel centres along known curves.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <functional>

#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "binocle/error.hpp"
#include "binocle/rig.hpp"
#include "binocle/triangulation.hpp"
#include "binocle/stripes.hpp"
#include "binocle/stripes_ridge.hpp"
#include "testing.hpp"

using namespace binocle;

namespace {

double phi(double x) { return 0.5 * std::erfc(-x / std::sqrt(2.0)); }

struct Scene {
  cv::Size size{640, 480};
  double sigma = 1.5;       // stripe profile, px
  double amplitude = 180;   // peak grey levels above the background
  double ambient = 10;      // constant background
  double texture = 0;       // amplitude of a smooth random texture (grey levels, +-)
  double noise = 0;         // Gaussian noise sigma (grey levels)
  double clip = 255;        // sensor saturation
  uint64_t seed = 1;
};

// One stripe: a curve t = f(s); horizontal: v = f(u) (one truth per column), else u = f(v).
struct Curve {
  std::function<double(double)> f;
  bool horizontal = true;
  double s0 = 0, s1 = 1e9;  // extent along the stripe
};

struct Rendered {
  cv::Mat image;      // CV_8U
  cv::Mat off;        // the same scene without the stripes (own noise)
  std::vector<std::vector<double>> truth;  // per curve, per s (NaN outside)
};

cv::Mat background(const Scene& sc, cv::RNG& rng) {
  cv::Mat bg(sc.size, CV_64F, cv::Scalar(sc.ambient));
  if (sc.texture > 0) {
    cv::Mat t(sc.size, CV_64F);
    rng.fill(t, cv::RNG::NORMAL, 0, 1);
    cv::GaussianBlur(t, t, {0, 0}, 3.0);
    double mn, mx;
    cv::minMaxLoc(t, &mn, &mx);
    t = (t - mn) / (mx - mn) * (2 * sc.texture) - sc.texture;
    bg += t;
  }
  return bg;
}

cv::Mat finish(const Scene& sc, cv::Mat img, cv::RNG& rng) {
  if (sc.noise > 0) {
    cv::Mat n(sc.size, CV_64F);
    rng.fill(n, cv::RNG::NORMAL, 0, sc.noise);
    img += n;
  }
  cv::min(img, sc.clip, img);
  cv::Mat out;
  img.convertTo(out, CV_8U);  // rounds and saturates
  return out;
}

Rendered render(const Scene& sc, const std::vector<Curve>& curves) {
  cv::RNG rng(sc.seed);
  const cv::Mat bg = background(sc, rng);
  cv::Mat img = bg.clone();
  Rendered r;
  const double norm = sc.sigma * std::sqrt(2 * CV_PI);
  for (const auto& c : curves) {
    const int ns = c.horizontal ? sc.size.width : sc.size.height;
    const int nt = c.horizontal ? sc.size.height : sc.size.width;
    std::vector<double> truth(size_t(ns), std::nan(""));
    for (int s = 0; s < ns; ++s) {
      if (s < c.s0 || s > c.s1) continue;
      double mean_c = 0;
      for (int k = 0; k < 4; ++k) {  // integrate over the pixel along the stripe
        const double ck = c.f(s - 0.375 + 0.25 * k);
        mean_c += ck / 4;
        for (int t = std::max(0, int(ck - 8 * sc.sigma)); t <= std::min(nt - 1, int(ck + 8 * sc.sigma)); ++t) {
          const double v = sc.amplitude * norm *
                           (phi((t + 0.5 - ck) / sc.sigma) - phi((t - 0.5 - ck) / sc.sigma)) / 4;
          (c.horizontal ? img.at<double>(t, s) : img.at<double>(s, t)) += v;
        }
      }
      truth[size_t(s)] = mean_c;
    }
    r.truth.push_back(std::move(truth));
  }
  r.image = finish(sc, img, rng);
  r.off = finish(sc, bg.clone(), rng);
  return r;
}

// The default test curve: a gentle slope and a wave, v in about [200, 290].
Curve wavy_horizontal(double v0 = 240.3) {
  return {[v0](double u) { return v0 + 0.08 * (u - 320) + 9.0 * std::sin(u / 47.0); }, true, 0, 1e9};
}

struct Score {
  double rms = 0;
  int matched = 0, expected = 0;
};

// RMS of the stripe's centres against the truth of one curve (only where both exist).
Score score(const Stripe& st, const std::vector<double>& truth) {
  Score s;
  double acc = 0;
  for (double t : truth) s.expected += std::isfinite(t);
  for (const auto& p : st.points) {
    const double key = st.horizontal ? p.u : p.v, val = st.horizontal ? p.v : p.u;
    const int i = int(std::lround(key));
    if (std::abs(key - i) > 1e-9 || i < 0 || i >= int(truth.size()) || !std::isfinite(truth[size_t(i)])) continue;
    acc += (val - truth[size_t(i)]) * (val - truth[size_t(i)]);
    ++s.matched;
  }
  s.rms = s.matched ? std::sqrt(acc / s.matched) : 1e9;
  return s;
}

// RMS against a truth curve for grid results (points at block centres, not integer columns).
Score score_curve(const Stripe& st, const Curve& c) {
  Score s;
  double acc = 0;
  for (const auto& p : st.points) {
    const double key = st.horizontal ? p.u : p.v, val = st.horizontal ? p.v : p.u;
    const double e = val - c.f(key);
    acc += e * e;
    ++s.matched;
  }
  s.rms = s.matched ? std::sqrt(acc / s.matched) : 1e9;
  return s;
}

StripeOptions with(CentreMethod m, int k = 1) {
  StripeOptions o;
  o.method = m;
  o.grid_k = k;
  return o;
}

const CentreMethod kMethods[] = {CentreMethod::centroid, CentreMethod::gaussian, CentreMethod::steger};

class Stripes : public ::testing::Test {
 protected:
  void SetUp() override { cv::setNumThreads(1); }
};

}  // namespace

TEST_F(Stripes, CleanCentreLineWithinFiveHundredthsOfAPixel) {
  Scene sc;  // amplitude 180, no noise besides 8-bit quantisation
  const Curve c = wavy_horizontal();
  const Rendered r = render(sc, {c});
  std::printf("clean, sigma 1.5 px, amplitude 180, 8-bit:\n");
  for (CentreMethod m : kMethods) {
    const StripeSet set = extract_stripes(r.image, {}, with(m));
    ASSERT_EQ(set.stripes.size(), 1u) << to_string(m);
    const Score s = score(set.stripes[0], r.truth[0]);
    std::printf("  %-9s full res  RMS %.4f px  (%d/%d columns)\n", to_string(m).c_str(), s.rms, s.matched,
                s.expected);
    EXPECT_LE(s.rms, 0.05) << to_string(m);
    EXPECT_GE(s.matched, s.expected - 2) << to_string(m);
  }
}

TEST_F(Stripes, NoisyTexturedCentreLineWithinFifteenHundredths) {
  Scene sc;
  sc.amplitude = 120;
  sc.noise = 6;      // SNR 20
  sc.ambient = 50;   // ambient light
  sc.texture = 25;   // smooth textured background, +-25
  sc.seed = 7;
  const Curve c = wavy_horizontal();
  const Rendered r = render(sc, {c});
  std::printf("noisy: amplitude 120, noise 6 (SNR 20), ambient 50, texture +-25:\n");
  for (CentreMethod m : kMethods) {
    const StripeSet set = extract_stripes(r.image, {}, with(m));
    ASSERT_EQ(set.stripes.size(), 1u) << to_string(m);
    const Score s = score(set.stripes[0], r.truth[0]);
    std::printf("  %-9s brightness  RMS %.4f px  (%d/%d columns)\n", to_string(m).c_str(), s.rms, s.matched,
                s.expected);
    EXPECT_LE(s.rms, 0.15) << to_string(m);
    EXPECT_GE(s.matched, s.expected * 98 / 100) << to_string(m);
    StripeOptions d = with(m);
    d.segmentation = Segmentation::difference;
    const StripeSet sd = extract_stripes(r.image, r.off, d);
    ASSERT_EQ(sd.stripes.size(), 1u) << to_string(m);
    const Score s2 = score(sd.stripes[0], r.truth[0]);
    std::printf("  %-9s difference  RMS %.4f px  (%d/%d columns)\n", to_string(m).c_str(), s2.rms, s2.matched,
                s2.expected);
    EXPECT_LE(s2.rms, 0.15) << to_string(m);
  }
}

TEST_F(Stripes, SaturatedFlatTopsDoNotBiasTheCentre) {
  Scene sc;
  sc.amplitude = 600;  // clipped at 255 over ~3-4 px
  const Curve c = wavy_horizontal();
  const Rendered r = render(sc, {c});
  for (CentreMethod m : kMethods) {
    const StripeSet set = extract_stripes(r.image, {}, with(m));
    ASSERT_EQ(set.stripes.size(), 1u);
    const Score s = score(set.stripes[0], r.truth[0]);
    double bias = 0;
    for (const auto& p : set.stripes[0].points) bias += p.v - r.truth[0][size_t(p.u)];
    bias /= double(set.stripes[0].points.size());
    std::printf("  saturated %-9s RMS %.4f px, mean bias %+.4f px\n", to_string(m).c_str(), s.rms, bias);
    EXPECT_LE(s.rms, 0.05) << to_string(m);
    EXPECT_LE(std::abs(bias), 0.01) << to_string(m);
  }
}

TEST_F(Stripes, GridSegmentationAccuracyTable) {
  Scene sc;
  const Curve c = wavy_horizontal();
  const Rendered clean = render(sc, {c});
  Scene sn = sc;
  sn.amplitude = 120, sn.noise = 6, sn.ambient = 50, sn.texture = 25, sn.seed = 7;
  const Rendered noisy = render(sn, {c});
  std::printf("k x k grid (seed 004), RMS px against the truth curve:\n  k   method     clean    noisy\n");
  for (int k : {1, 4, 8, 9, 16}) {
    for (CentreMethod m : kMethods) {
      const StripeSet a = extract_stripes(clean.image, {}, with(m, k));
      const StripeSet b = extract_stripes(noisy.image, {}, with(m, k));
      ASSERT_EQ(a.stripes.size(), 1u) << k;
      ASSERT_EQ(b.stripes.size(), 1u) << k;
      const Score sa = score_curve(a.stripes[0], c), sb = score_curve(b.stripes[0], c);
      std::printf("  %-3d %-9s %7.4f  %7.4f\n", k, to_string(m).c_str(), sa.rms, sb.rms);
      // A stripe narrower than a block is quantised to the block: the seed's k x k cells give an
      // RMS of k/sqrt(12) (uniform over a cell); the block-mean centre must be no worse.
      EXPECT_LE(sa.rms, k / std::sqrt(12.0) + 0.05) << k;
      EXPECT_LE(sb.rms, k / std::sqrt(12.0) + 0.15) << k;
      EXPECT_GE(sa.matched, 640 / k - 3) << k;
    }
  }
}

TEST_F(Stripes, CrossingLasersAreSeparatedLabelledAndIntersected) {
  Scene sc;
  sc.noise = 2;
  // Seed 000: a near-horizontal and a near-vertical laser line crossing near the image centre.
  const Curve h{[](double u) { return 250.4 + 0.12 * (u - 320); }, true, 20, 620};
  const Curve v{[](double y) { return 300.7 - 0.2 * (y - 240); }, false, 30, 450};
  const Rendered r = render(sc, {h, v});
  const StripeSet set = extract_stripes(r.image, {}, StripeOptions{});
  ASSERT_EQ(set.stripes.size(), 2u);
  EXPECT_TRUE(set.stripes[0].horizontal);
  EXPECT_FALSE(set.stripes[1].horizontal);
  EXPECT_EQ(set.stripes[0].id, 0);
  EXPECT_EQ(set.stripes[1].id, 1);
  EXPECT_LE(score(set.stripes[0], r.truth[0]).rms, 0.05);
  EXPECT_LE(score(set.stripes[1], r.truth[1]).rms, 0.05);
  // The crossing splits neither stripe: each covers its extent but the crossing's few pixels.
  EXPECT_GE(set.stripes[0].points.size(), 590u);
  EXPECT_GE(set.stripes[1].points.size(), 405u);
  // True intersection: v = 250.4 + 0.12 (u - 320), u = 300.7 - 0.2 (v - 240).
  const double u = (300.7 - 0.2 * (250.4 - 0.12 * 320 - 240)) / (1 + 0.2 * 0.12);
  const double vv = 250.4 + 0.12 * (u - 320);
  ASSERT_EQ(set.crossings.size(), 1u);
  EXPECT_NEAR(set.crossings[0].uv.x, u, 0.05);
  EXPECT_NEAR(set.crossings[0].uv.y, vv, 0.05);
  EXPECT_EQ(set.crossings[0].horizontal_id, 0);
  EXPECT_EQ(set.crossings[0].vertical_id, 1);
}

TEST_F(Stripes, SeveralStripesAreLabelledTopToBottom) {
  Scene sc;
  sc.noise = 3;
  const Curve a = wavy_horizontal(120.2), b = wavy_horizontal(240.6), c{[](double u) { return 380.1 - 0.05 * u; }, true, 100, 500};
  const Rendered r = render(sc, {c, a, b});  // given out of order
  const StripeSet set = extract_stripes(r.image, {}, StripeOptions{});
  ASSERT_EQ(set.stripes.size(), 3u);
  EXPECT_LE(score(set.stripes[0], r.truth[1]).rms, 0.05);
  EXPECT_LE(score(set.stripes[1], r.truth[2]).rms, 0.05);
  EXPECT_LE(score(set.stripes[2], r.truth[0]).rms, 0.05);
  EXPECT_NEAR(set.stripes[2].points.front().u, 100, 1.0);
  EXPECT_NEAR(set.stripes[2].points.back().u, 500, 1.0);
  EXPECT_TRUE(set.crossings.empty());
}

TEST_F(Stripes, RedLaserIsSegmentedInHsvOnAColourfulScene) {
  Scene sc;
  sc.noise = 2;
  const Curve c = wavy_horizontal();
  const Rendered r = render(sc, {c});
  // Build a BGR scene: a green/blue textured background, the stripe red only.
  cv::RNG rng(3);
  cv::Mat tex(sc.size, CV_8U);
  rng.fill(tex, cv::RNG::UNIFORM, 40, 120);
  cv::GaussianBlur(tex, tex, {0, 0}, 2.0);
  std::vector<cv::Mat> ch{tex, tex * 0.8, cv::Mat::zeros(sc.size, CV_8U)};
  cv::max(ch[2], r.image, ch[2]);
  // A bright white object (no laser) must not be taken for the red stripe.
  cv::rectangle(ch[0], {50, 50, 4, 100}, 255, -1);
  cv::rectangle(ch[1], {50, 50, 4, 100}, 255, -1);
  cv::rectangle(ch[2], {50, 50, 4, 100}, 255, -1);
  cv::Mat bgr;
  cv::merge(ch, bgr);
  StripeOptions o;
  o.segmentation = Segmentation::red;
  const StripeSet set = extract_stripes(bgr, {}, o);
  ASSERT_EQ(set.stripes.size(), 1u);
  EXPECT_TRUE(set.stripes[0].horizontal);
  EXPECT_GE(set.stripes[0].points.size(), 600u);
  // The HSV mask cuts the stripe's dim tails (S or V below 50), so the centre is a little less exact.
  EXPECT_LE(score(set.stripes[0], r.truth[0]).rms, 0.15);
}

TEST_F(Stripes, NoStripeIsAnEmptyResult) {
  Scene sc;
  sc.noise = 3;
  sc.ambient = 60;
  sc.texture = 30;
  const Rendered r = render(sc, {});
  EXPECT_TRUE(extract_stripes(r.image, {}, StripeOptions{}).stripes.empty());
  StripeOptions d;
  d.segmentation = Segmentation::difference;
  EXPECT_TRUE(extract_stripes(r.image, r.off, d).stripes.empty());
  if (binocle::testing::have_opencv_data()) {
    // A real photograph (a chessboard held in an office) with its "laser-off" twin differing only
    // by sensor noise: the difference has no stripe. (Brightness alone would rightly report the
    // board's thin white margin: any narrow bright line looks like a stripe.)
    const cv::Mat img = cv::imread((binocle::testing::opencv_data_dir() / "left01.jpg").string(), cv::IMREAD_GRAYSCALE);
    ASSERT_FALSE(img.empty());
    cv::Mat noise(img.size(), CV_16S), off;
    cv::RNG rng(5);
    rng.fill(noise, cv::RNG::NORMAL, 0, 3);
    cv::Mat img16;
    img.convertTo(img16, CV_16S);
    cv::Mat(img16 + noise).convertTo(off, CV_8U);
    const StripeSet set = extract_stripes(img, off, d);
    EXPECT_TRUE(set.stripes.empty()) << set.stripes.size() << " false stripes, threshold " << set.threshold_used;
  }
}

TEST_F(Stripes, MissingOrMismatchedOffFrameIsBadInput) {
  Scene sc;
  const Rendered r = render(sc, {wavy_horizontal()});
  StripeOptions d;
  d.segmentation = Segmentation::difference;
  try {
    extract_stripes(r.image, {}, d);
    FAIL() << "no throw";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ExitCode::bad_input);
  }
  try {
    extract_stripes(r.image, cv::Mat(10, 10, CV_8U), d);
    FAIL() << "no throw";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ExitCode::bad_input);
    EXPECT_NE(std::string(e.what()).find("10x10"), std::string::npos) << e.what();
  }
}

TEST(StripeOptionsTest, ValidateNamesTheFieldAndJsonRoundTrips) {
  StripeOptions o;
  std::string why;
  EXPECT_TRUE(o.validate(&why));
  o.median_ksize = 4;
  EXPECT_FALSE(o.validate(&why));
  EXPECT_NE(why.find("median_ksize"), std::string::npos);
  o = StripeOptions{};
  o.grid_k = 0;
  EXPECT_FALSE(o.validate(&why));
  EXPECT_NE(why.find("grid_k"), std::string::npos);
  o = StripeOptions{};
  o.ratio_floor = 0;
  EXPECT_FALSE(o.validate(&why));
  EXPECT_NE(why.find("ratio_floor"), std::string::npos);
  o = StripeOptions{};
  o.noise_contrast = -2;
  EXPECT_FALSE(o.validate(&why));
  EXPECT_NE(why.find("noise_contrast"), std::string::npos);
  StereoMatchOptions so;
  EXPECT_TRUE(so.validate(&why));
  so.max_turn_deg = -1;
  EXPECT_FALSE(so.validate(&why));
  EXPECT_NE(why.find("max_turn_deg"), std::string::npos);

  StripeOptions a;
  a.noise_contrast = 6.5;
  a.method = CentreMethod::steger;
  a.segmentation = Segmentation::ratio;
  a.ratio_floor = 9;
  a.hysteresis = true;
  a.orientation = StripeOrientation::vertical;
  a.threshold = 77;
  a.grid_k = 9;
  StripeOptions b;
  from_json(to_json(a), b);
  EXPECT_EQ(to_json(a), to_json(b));
  EXPECT_THROW(from_json(json{{"method", "magic"}}, b), Error);
  EXPECT_THROW(from_json(json{{"threshold", "high"}}, b), Error);
}

namespace {

Rig rectified_test_rig() {
  Rig rig;
  rig.image_size = {640, 480};
  rig.left.K = cv::Matx33d(600, 0, 320, 0, 600, 240, 0, 0, 1);
  Camera r = rig.left;
  rig.right = r;
  rig.T = cv::Vec3d(-60, 0, 0);
  rig.update_essential();
  rig.compute_rectification(0);
  return rig;
}

}  // namespace

// End to end: a rectified dual-line stereo pair on a wall 0.5 m away, through the real binary.
TEST_F(Stripes, CliStereoDualLineOnAWallAtHalfAMetre) {
  using binocle::testing::run_tool;
  binocle::testing::TempDir tmp;
  const Rig rig = rectified_test_rig();
  save_rig(tmp / "rig.yaml", rig);
  const double Z = 500, d = rig.disparity_from_depth(Z);
  Scene sc;
  sc.noise = 2;
  sc.amplitude = 150;
  const Curve hl{[](double u) { return 250.3 + 0.3 * (u - 320); }, true, 120, 600};
  const Curve vl{[](double v) { return 300.6 + 0.1 * (v - 240); }, false, 20, 460};
  const Curve hr{[d](double u) { return 250.3 + 0.3 * (u + d - 320); }, true, 120 - d, 600 - d};
  const Curve vr{[d](double v) { return 300.6 - d + 0.1 * (v - 240); }, false, 20, 460};
  const Rendered L = render(sc, {hl, vl});
  sc.seed = 2;
  const Rendered R = render(sc, {hr, vr});
  cv::imwrite((tmp / "l.png").string(), L.image);
  cv::imwrite((tmp / "r.png").string(), R.image);
  const auto res = run_tool("binocle-stripes", {"--rig", (tmp / "rig.yaml").string(), "--rectified",
                                                (tmp / "l.png").string(), (tmp / "r.png").string(), "--ply",
                                                (tmp / "p.ply").string(), "--overlay", (tmp / "o.png").string()});
  ASSERT_EQ(res.exit_code, 0) << res.err;
  const json j = json::parse(res.out);
  EXPECT_EQ(j["format"], "binocle.stripes/1");
  EXPECT_EQ(j["mode"], "stereo");
  EXPECT_TRUE(j.contains("meta"));
  EXPECT_EQ(j["stripes"].size(), 4u);
  ASSERT_GT(j["points3d"].size(), 700u);
  double acc = 0, acc_id[2] = {0, 0};
  int outliers = 0, n_id[2] = {0, 0};
  for (const auto& p : j["points3d"]) {
    const int id = p[3].get<int>();
    if (id < 2) acc_id[id] += std::pow(p[2].get<double>() - Z, 2), ++n_id[id];
    // Truth: the left rectified ray through the pair's pixel meets the wall Z = 500 mm.
    const double e = p[2].get<double>() - Z;
    acc += e * e;
    outliers += std::abs(e) > 5.0;
  }
  const double rms = std::sqrt(acc / double(j["points3d"].size()));
  std::printf("  stereo dual-line at 0.5 m: %zu points, depth RMS %.3f mm (horizontal %d pts %.3f, vertical %d pts %.3f), %d beyond 5 mm\n",
              j["points3d"].size(), rms, n_id[0], std::sqrt(acc_id[0] / std::max(1, n_id[0])), n_id[1],
              std::sqrt(acc_id[1] / std::max(1, n_id[1])), outliers);
  EXPECT_LE(rms, 0.3);
  EXPECT_EQ(outliers, 0);
  // Pairs lie on one rectified row.
  for (const auto& p : j["pairs"]) EXPECT_DOUBLE_EQ(p[1].get<double>(), p[3].get<double>());
  EXPECT_EQ(read_ply(tmp / "p.ply").points.size(), j["points3d"].size());
  EXPECT_EQ(cv::imread((tmp / "o.png").string()).cols, 1280);
}

TEST_F(Stripes, CliBadInputExitsThreeWithOneLineAndNoOutput) {
  using binocle::testing::run_tool;
  binocle::testing::TempDir tmp;
  Rig rig = rectified_test_rig();
  save_rig(tmp / "rect.yaml", rig);
  Rig raw = rig;
  raw.R1.release(), raw.R2.release(), raw.P1.release(), raw.P2.release(), raw.Q.release();
  save_rig(tmp / "raw.yaml", raw);
  const Rendered r = render(Scene{}, {wavy_horizontal()});
  cv::imwrite((tmp / "l.png").string(), r.image);
  cv::imwrite((tmp / "small.png").string(), r.image(cv::Rect(0, 0, 320, 240)));
  cv::imwrite((tmp / "blank.png").string(), cv::Mat(480, 640, CV_8U, cv::Scalar(30)));
  const std::string ply = (tmp / "p.ply").string();
  auto check3 = [&](const std::vector<std::string>& args, const std::string& needle) {
    const auto res = run_tool("binocle-stripes", args);
    EXPECT_EQ(res.exit_code, 3) << res.err;
    EXPECT_NE(res.err.find("binocle-stripes: error: "), std::string::npos) << res.err;
    EXPECT_NE(res.err.find(needle), std::string::npos) << res.err;
    EXPECT_EQ(std::count(res.err.begin(), res.err.end(), '\n'), 1) << res.err;
    EXPECT_TRUE(res.out.empty());
    EXPECT_FALSE(fs::exists(ply));
  };
  check3({"--rig", (tmp / "rect.yaml").string(), (tmp / "l.png").string(), (tmp / "small.png").string(), "--ply", ply},
         "320x240");
  check3({"--rig", (tmp / "raw.yaml").string(), (tmp / "l.png").string(), (tmp / "l.png").string(), "--ply", ply},
         "rectification");
  check3({"--rig", (tmp / "rect.yaml").string(), (tmp / "l.png").string(), "--ply", ply}, "laser plane");
  check3({"--rig", (tmp / "rect.yaml").string(), (tmp / "missing.png").string(), "--ply", ply}, "missing.png");
  // No stripe: a valid, empty result.
  const auto ok = run_tool("binocle-stripes", {"--rig", (tmp / "rect.yaml").string(), (tmp / "blank.png").string(),
                                               (tmp / "blank.png").string()});
  ASSERT_EQ(ok.exit_code, 0) << ok.err;
  const json j = json::parse(ok.out);
  EXPECT_TRUE(j["stripes"].empty());
  EXPECT_TRUE(j["points3d"].empty());
  EXPECT_EQ(run_tool("binocle-stripes", {"--method", "magic", (tmp / "l.png").string()}).exit_code, 3);
  EXPECT_EQ(run_tool("binocle-stripes", {"--grid", "0", (tmp / "l.png").string()}).exit_code, 2);
}

TEST_F(Stripes, CliMonoLaserPlaneFromRecordsOnStdin) {
  using binocle::testing::run_tool;
  binocle::testing::TempDir tmp;
  // Mono camera looking at a wall Z = 120 mm; a floor laser plane y = 30 mm draws v = cy + f 30/120.
  Rig rig;
  rig.image_size = {640, 480};
  rig.left.K = cv::Matx33d(600, 0, 320, 0, 600, 240, 0, 0, 1);
  rig.laser_planes = (cv::Mat_<double>(1, 4) << 0, 1, 0, 30);
  save_rig(tmp / "mono.yaml", rig);
  const Curve c{[](double) { return 240 + 600 * 30.0 / 118.7; }, true, 50, 590};
  const Rendered r = render(Scene{}, {c});
  cv::imwrite((tmp / "m.png").string(), r.image);
  const json rec{{"frame", "f0"}, {"left", (tmp / "m.png").string()}, {"rig", (tmp / "mono.yaml").string()}, {"t", 1.5}};
  const auto res = run_tool("binocle-stripes", {"-"}, rec.dump() + "\n");
  ASSERT_EQ(res.exit_code, 0) << res.err;
  const json j = json::parse(res.out);
  EXPECT_EQ(j["frame"], "f0");
  EXPECT_EQ(j["t"], 1.5);  // passed through
  EXPECT_EQ(j["mode"], "mono");
  ASSERT_EQ(j["stripes"].size(), 1u);
  EXPECT_EQ(j["stripes"][0]["laser"], 0);
  ASSERT_GT(j["points3d"].size(), 500u);
  double acc = 0;
  for (const auto& p : j["points3d"]) acc += std::pow(p[2].get<double>() - 118.7, 2);
  const double rms = std::sqrt(acc / double(j["points3d"].size()));
  std::printf("  mono floor laser at 120 mm: depth RMS %.4f mm\n", rms);
  EXPECT_LE(rms, 0.3);
}

// A stripe reflected by a textured surface is laser x albedo (as is the ambient light): on =
// a (A + L), off = a A. The difference a L is pulled towards the brighter side of an albedo
// gradient; the ratio (on - off) / off = L / A is albedo-free. Noise-free 8-bit renders, albedo
// 0.4-1.0 varying over a few pixels.
TEST_F(Stripes, RatioSegmentationRemovesTheAlbedoBias) {
  const cv::Size size(640, 480);
  cv::RNG rng(11);
  cv::Mat alb(size, CV_64F);
  rng.fill(alb, cv::RNG::NORMAL, 0, 1);
  cv::GaussianBlur(alb, alb, {0, 0}, 4.0);
  cv::normalize(alb, alb, 0.4, 1.0, cv::NORM_MINMAX);
  const Curve c = wavy_horizontal();
  const double sigma = 1.5, amp = 160, ambient = 90, norm = sigma * std::sqrt(2 * CV_PI);
  cv::Mat L(size, CV_64F, cv::Scalar(0));
  std::vector<double> truth(size_t(size.width));
  for (int u = 0; u < size.width; ++u) {
    double mean_c = 0;
    for (int k = 0; k < 4; ++k) {
      const double ck = c.f(u - 0.375 + 0.25 * k);
      mean_c += ck / 4;
      for (int v = int(ck - 8 * sigma); v <= int(ck + 8 * sigma); ++v)
        L.at<double>(v, u) += amp * norm * (phi((v + 0.5 - ck) / sigma) - phi((v - 0.5 - ck) / sigma)) / 4;
    }
    truth[size_t(u)] = mean_c;
  }
  cv::Mat on, off;
  cv::Mat(alb.mul(L + ambient)).convertTo(on, CV_8U);
  cv::Mat(alb * ambient).convertTo(off, CV_8U);
  double rms[2];
  for (int i = 0; i < 2; ++i) {
    StripeOptions o;
    o.segmentation = i == 0 ? Segmentation::difference : Segmentation::ratio;
    const StripeSet set = extract_stripes(on, off, o);
    ASSERT_EQ(set.stripes.size(), 1u) << to_string(o.segmentation);
    const Score s = score(set.stripes[0], truth);
    EXPECT_GE(s.matched, s.expected - 2) << to_string(o.segmentation);
    rms[i] = s.rms;
    std::printf("  albedo-textured stripe, %-10s RMS %.4f px (%d/%d columns)\n", to_string(o.segmentation).c_str(),
                s.rms, s.matched, s.expected);
  }
  EXPECT_LE(rms[1], 0.05);
  EXPECT_LT(rms[1], 0.5 * rms[0]);
}

// A stripe that dims along its length (grazing incidence): the automatic threshold (background +
// half the brightest tail) loses its dim part; hysteresis keeps it, linked to the bright part.
TEST_F(Stripes, HysteresisKeepsTheDimPartOfAStripe) {
  Scene sc;
  sc.ambient = 0;
  sc.noise = 1.5;
  const Curve c = wavy_horizontal();
  Rendered r = render(sc, {c});
  cv::Mat dim = r.image.colRange(420, sc.size.width);
  dim.convertTo(dim, CV_8U, 0.3);  // peak about 54 over a threshold of about 90
  Score s[2];
  for (int h = 0; h < 2; ++h) {
    StripeOptions o;
    o.hysteresis = h == 1;
    const StripeSet set = extract_stripes(r.image, {}, o);
    ASSERT_EQ(set.stripes.size(), 1u) << "hysteresis " << h;
    s[h] = score(set.stripes[0], r.truth[0]);
    std::printf("  dimming stripe, hysteresis %s: %d/%d columns, RMS %.4f px\n", h ? "on " : "off", s[h].matched,
                s[h].expected, s[h].rms);
  }
  EXPECT_LE(s[0].matched, 430);
  EXPECT_GE(s[1].matched, s[1].expected - 2);
  EXPECT_LE(s[1].rms, 0.15);
}

// A far surface's piece of stripe with no pixel near the automatic threshold (a bright stripe
// elsewhere sets it): peak about 21 grey levels over noise sigma 1.5 on both frames (2.1 in their difference;
// the corridor wall beyond corridor_door's door: peaks 12-22 over 1.9). Hysteresis
// keeps it as a chain of continuations alone (weak_min_points), its skipped columns measured at the
// interpolated row; weak_min_points 0 drops it. A vertical one is not kept (light along an occluding
// edge, see StripeOptions::weak_min_points).
TEST_F(Stripes, HysteresisKeepsALongDimStripeWithoutABrightPart) {
  Scene sc;
  sc.ambient = 20;
  const Curve bright = wavy_horizontal(120.3), dim = wavy_horizontal(340.3);
  const Curve dim_v{[](double v) { return 580.4 + 0.05 * (v - 100); }, false, 0, 190};
  Rendered r = render(sc, {bright, dim, dim_v});
  cv::Mat on, off(sc.size, CV_64F, cv::Scalar(sc.ambient)), noise(sc.size, CV_64F);
  r.image.convertTo(on, CV_64F);
  on.rowRange(200, sc.size.height) = (on.rowRange(200, sc.size.height) - sc.ambient) * 0.12 + sc.ambient;
  cv::Mat corner = on(cv::Rect(540, 0, sc.size.width - 540, 200));
  corner = (corner - sc.ambient) * 0.12 + sc.ambient;
  cv::RNG rng(5);
  for (cv::Mat* m : {&on, &off}) {
    rng.fill(noise, cv::RNG::NORMAL, 0, 1.5);
    *m += noise;
    m->convertTo(*m, CV_8U);
  }
  for (const int wmin : {StripeOptions{}.weak_min_points, 0}) {
    StripeOptions o;
    o.segmentation = Segmentation::difference;
    o.hysteresis = 1;
    o.weak_min_points = wmin;
    const StripeSet set = extract_stripes(on, off, o);
    const Stripe* found = nullptr;
    for (const auto& st : set.stripes) {
      EXPECT_TRUE(st.horizontal) << "weak_min_points " << wmin << ": stripe at u " << st.points.front().u;
      if (st.horizontal && st.points.front().v > 250) found = &st;
    }
    if (wmin == 0) {
      EXPECT_EQ(found, nullptr);
      continue;
    }
    ASSERT_NE(found, nullptr);
    const Score s = score(*found, r.truth[1]);
    int off_by_1px = 0;
    for (const auto& p : found->points) off_by_1px += std::abs(p.v - r.truth[1][size_t(std::lround(p.u))]) > 1.0;
    std::printf("  dim stripe alone (threshold %d): %d/%d columns, RMS %.4f px, %d more than 1 px off\n",
                set.threshold_used, s.matched, s.expected, s.rms, off_by_1px);
    EXPECT_GE(s.matched, 0.99 * s.expected);
    EXPECT_EQ(off_by_1px, 0);
  }
}

// A dim laser beside a brighter one, both frames noisy (drawn walls_lasers draws 102, 106, 117: a
// line under the fixed min_contrast of 20 over the laser-off difference): noise_contrast (8 sigma
// of the difference's noise, 14 levels here) keeps most of it; off, it is lost. Noise alone gives
// no stripe. (Draw 101's dim line, 5-6 sigma, stays lost: see docs/robustness.md.)
TEST_F(Stripes, NoiseContrastKeepsADimLaserAndNoNoise) {
  Scene sc;
  sc.ambient = 40;
  const double noise = 1.2;  // each frame's; the renders are noiseless
  const Curve bright{[](double v) { return 420.3 + 0.09 * v; }, false, 0, 1e9};
  const Curve dim{[](double v) { return 440.7 - 0.58 * v; }, false, 10, 470};
  const Rendered rb = render(sc, {bright}), rd = render(sc, {dim});
  cv::Mat on, a, b;
  rb.image.convertTo(a, CV_64F);
  rd.image.convertTo(b, CV_64F);
  // peaks about 27 and 20 levels (the render's 180 x 0.15 and x 0.11), 8 sigma of the difference 14
  on = (a - sc.ambient) * 0.15 + (b - sc.ambient) * 0.11 + sc.ambient;
  cv::RNG rng(11);
  cv::Mat n(sc.size, CV_64F), off(sc.size, CV_64F, cv::Scalar(sc.ambient));
  for (cv::Mat* m : {&on, &off}) {
    rng.fill(n, cv::RNG::NORMAL, 0, noise);
    *m += n;
    m->convertTo(*m, CV_8U);
  }
  Score s[2];
  for (const int k : {0, 1}) {
    StripeOptions o;
    o.segmentation = Segmentation::difference;
    o.hysteresis = 1;
    o.noise_contrast = k ? 8.0 : 0.0;
    const StripeSet set = extract_stripes(on, off, o);
    // the dim line's rows found by any stripe (the bright one crosses it near the top)
    double acc = 0;
    for (const auto& st : set.stripes) {
      if (st.horizontal) continue;
      const Score si = score(st, rd.truth[0]);
      if (si.rms > 1.0) continue;  // the bright line
      s[k].matched += si.matched;
      acc += si.rms * si.rms * si.matched;
    }
    s[k].expected = score(set.stripes.empty() ? Stripe{} : set.stripes[0], rd.truth[0]).expected;
    s[k].rms = s[k].matched ? std::sqrt(acc / s[k].matched) : 1e9;
    std::printf("  dim laser, noise_contrast %d (threshold %d): %d/%d rows, RMS %.4f px\n", k ? 8 : 0,
                set.threshold_used, s[k].matched, s[k].expected, s[k].rms);
  }
  EXPECT_LE(s[0].matched, 0.1 * s[0].expected);
  EXPECT_GE(s[1].matched, 0.5 * s[1].expected);  // 59 % here: the rest dips under the threshold
  EXPECT_LE(s[1].rms, 0.3);
  StripeOptions o;
  o.segmentation = Segmentation::difference;
  o.hysteresis = 1;
  o.noise_contrast = 8;
  cv::Mat on2(sc.size, CV_64F, cv::Scalar(sc.ambient)), off2 = on2.clone();
  for (cv::Mat* m : {&on2, &off2}) {
    rng.fill(n, cv::RNG::NORMAL, 0, noise);
    *m += n;
    m->convertTo(*m, CV_8U);
  }
  EXPECT_TRUE(extract_stripes(on2, off2, o).stripes.empty());
}

// The ridge pass (stripes_ridge.hpp) against a per-pixel gate: a laser about 4 sigma of the
// laser-off difference's noise per pixel, at four angles to the rows, beside a bright one. Its
// centres within 1 px of the truth, with and without the pass; noise alone (white and blurred, at
// three levels) gives no stripe and next to no ridge pixels.
TEST_F(Stripes, RidgePassKeepsAFourSigmaLaserAtAnyAngleAndNoNoise) {
  Scene sc;
  sc.ambient = 40;
  const double noise = 2.0;  // each frame's: 2.8 in their difference
  for (const double deg : {10.0, 35.0, 60.0, 80.0}) {
    const double a = deg * CV_PI / 180;
    // steeper than 45 deg: u = f(v) (one truth per row), else v = f(u)
    const Curve dim = deg > 45 ? Curve{[a](double v) { return 300.2 + (v - 240) / std::tan(a); }, false, 20, 460}
                               : Curve{[a](double u) { return 250.4 + (u - 320) * std::tan(a); }, true, 20, 620};
    const Curve bright{[](double v) { return 100.3 + 0.05 * v; }, false, 0, 1e9};
    const Rendered rb = render(sc, {bright}), rd = render(sc, {dim});
    cv::Mat fa, fb;
    rb.image.convertTo(fa, CV_64F);
    rd.image.convertTo(fb, CV_64F);
    // peak 11.2 grey levels (the render's 180 x 0.062): 4 sigma of the difference's noise
    cv::Mat on = (fa - sc.ambient) * 0.2 + (fb - sc.ambient) * 0.062 + sc.ambient, off(sc.size, CV_64F, cv::Scalar(sc.ambient));
    cv::RNG rng(uint64_t(100 + deg));
    cv::Mat n(sc.size, CV_64F);
    for (cv::Mat* m : {&on, &off}) {
      rng.fill(n, cv::RNG::NORMAL, 0, noise);
      *m += n;
      m->convertTo(*m, CV_8U);
    }
    Score s[2];
    for (const int ridge : {0, 1}) {
      StripeOptions o;
      o.segmentation = Segmentation::difference;
      o.hysteresis = 1;
      o.noise_contrast = 8;
      o.ridge = ridge;
      const StripeSet set = extract_stripes(on, off, o);
      double acc = 0;
      int wrong = 0;
      for (const auto& st : set.stripes) {
        if (st.horizontal != dim.horizontal) continue;
        for (const auto& p : st.points) {
          const double key = st.horizontal ? p.u : p.v, val = st.horizontal ? p.v : p.u;
          const double e = val - dim.f(key);
          if (std::abs(e) > 1.0) {
            wrong += std::abs(e) < 20;  // near the dim line but off it (the bright line is far)
            continue;
          }
          acc += e * e;
          ++s[ridge].matched;
        }
      }
      s[ridge].expected = int(dim.s1 - dim.s0) + 1;
      s[ridge].rms = s[ridge].matched ? std::sqrt(acc / s[ridge].matched) : 1e9;
      std::printf("  4-sigma laser at %2.0f deg, ridge %d: %d/%d centres within 1 px, RMS %.3f px, %d off by 1-20 px\n",
                  deg, ridge, s[ridge].matched, s[ridge].expected, s[ridge].rms, wrong);
      if (ridge) {
        EXPECT_GE(s[1].matched, 0.9 * s[1].expected) << deg << " deg";
        EXPECT_LE(s[1].rms, 0.35) << deg << " deg";
        EXPECT_LE(wrong, 0.02 * s[1].expected) << deg << " deg";
      }
    }
    EXPECT_LE(s[0].matched, 0.5 * s[0].expected) << deg << " deg: the per-pixel gate alone";
  }
  for (const double sigma : {0.7, 2.0, 4.0})
    for (const double blur : {0.0, 1.0}) {
      cv::RNG rng(uint64_t(7 + 10 * sigma + blur));
      cv::Mat on(sc.size, CV_64F, cv::Scalar(sc.ambient)), off = on.clone(), n(sc.size, CV_64F);
      for (cv::Mat* m : {&on, &off}) {
        rng.fill(n, cv::RNG::NORMAL, 0, sigma);
        if (blur > 0) cv::GaussianBlur(n, n, {0, 0}, blur), n *= 2.5;  // blurred noise of about sigma's spread
        *m += n;
        m->convertTo(*m, CV_8U);
      }
      StripeOptions o;
      o.segmentation = Segmentation::difference;
      o.hysteresis = 1;
      o.noise_contrast = 8;
      o.ridge = 1;
      const cv::Mat r = stripe_response(on, off, o);
      const RidgeSupport rs = ridge_support(r, RidgeSupportOptions{});
      const double fa = cv::countNonZero(rs.mask) / double(r.total());
      std::printf("  noise %.1f blur %.0f: %d ridge centres, ridge pixels %.2e of the image\n", sigma, blur, rs.centres, fa);
      EXPECT_LE(fa, 1e-3) << "noise " << sigma << " blur " << blur;
      EXPECT_TRUE(extract_stripes(on, off, o).stripes.empty()) << "noise " << sigma << " blur " << blur;
    }
}
