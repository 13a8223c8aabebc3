// Depth models (issue #7): fits against analytic truth, seed 002's Table 3, collect mode on
// rendered fronto-parallel planes, and the binocle-fitdepth CLI.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <random>
#include <sstream>

#include <Eigen/Dense>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "binocle/dataset.hpp"
#include "binocle/depth_model.hpp"
#include "binocle/error.hpp"
#include "binocle/rig.hpp"
#include "binocle/synth.hpp"
#include "testing.hpp"

using namespace binocle;
using binocle::testing::run_tool;
using binocle::testing::TempDir;

namespace {

// Seed 002, Table 3 (also data/seed002_table3.csv).
const std::vector<std::pair<double, double>> kTable3 = {
    {142.5, 260},  {128.75, 300}, {107.6875, 350}, {118.4375, 330},
    {93.375, 400}, {65.00, 600},  {33.5625, 1200}, {14.8125, 2800}};

std::vector<DepthSample> table3() {
  std::vector<DepthSample> s;
  for (const auto& [d, z] : kTable3) s.push_back({d, z, ""});
  return s;
}

const FittedDepthModel& by_name(const DepthFitReport& r, const std::string& name) {
  for (const auto& m : r.models)
    if (m.model.name() == name) return m;
  throw std::runtime_error("no model " + name);
}

}  // namespace

// --- Acceptance: seed 002's Table 3 -----------------------------------------------------------

TEST(DepthModel, Seed002Table3InverseModelBeatsTheCubic) {
  DepthFitOptions o;  // cubic + inverse, leave-one-out
  const DepthFitReport r = fit_depth_models(table3(), o);
  ASSERT_EQ(r.models.size(), 2u);
  const auto& inv = by_name(r, "inverse");
  const auto& cubic = by_name(r, "poly3");
  // Issue #7 acceptance: R² >= 0.999 and MAE <= 10 mm for the inverse model.
  EXPECT_GE(inv.scores.r2, 0.999);
  EXPECT_LE(inv.scores.mae_mm, 10.0);
  EXPECT_TRUE(inv.converged);
  // The cubic's figures and both leave-one-out MAEs are reported.
  ASSERT_TRUE(inv.scores.cv_mae_mm.has_value());
  ASSERT_TRUE(cubic.scores.cv_mae_mm.has_value());
  EXPECT_EQ(inv.scores.cv_method, "loo");
  EXPECT_EQ(inv.scores.cv_folds, 8);
  std::printf("Table 3: inverse k=%.1f d0=%.4f R2=%.6f MAE=%.2f LOO-MAE=%.2f mm\n", inv.model.coefficients[0],
              inv.model.coefficients[1], inv.scores.r2, inv.scores.mae_mm, *inv.scores.cv_mae_mm);
  std::printf("Table 3: cubic R2=%.5f RMSE=%.2f MAE=%.2f MAPE=%.2f%% LOO-MAE=%.2f mm\n", cubic.scores.r2,
              cubic.scores.rmse_mm, cubic.scores.mae_mm, cubic.scores.mape_percent, *cubic.scores.cv_mae_mm);
  // Cross-validation is the honest figure: never better than the fit itself here.
  EXPECT_GE(*inv.scores.cv_mae_mm, inv.scores.mae_mm);
  EXPECT_GE(*cubic.scores.cv_mae_mm, cubic.scores.mae_mm);
  // The geometry wins by cross-validation and is marked best.
  EXPECT_LT(*inv.scores.cv_mae_mm, *cubic.scores.cv_mae_mm);
  EXPECT_TRUE(inv.best);
  EXPECT_EQ(r.best_by, "cv_mae_mm");

  // Our cubic is the least-squares cubic of these 8 points, so its RMSE cannot exceed that of
  // the cubic seed 002 published (Table 1, fitted on its full data set): an independent check.
  const double b[4] = {4301.4795, -144.54135, 1.7902485, -0.0071868896};
  double ss = 0;
  for (const auto& [d, z] : kTable3) {
    const double e = b[0] + b[1] * d + b[2] * d * d + b[3] * d * d * d - z;
    ss += e * e;
  }
  EXPECT_LE(cubic.scores.rmse_mm, std::sqrt(ss / 8) + 1e-9);
}

TEST(DepthModel, Seed002DataFileMatchesTheTable) {
  const SampleReadResult r = read_depth_samples((binocle::testing::source_dir() / "data/seed002_table3.csv").string());
  ASSERT_EQ(r.samples.size(), kTable3.size());
  for (size_t i = 0; i < kTable3.size(); ++i) {
    EXPECT_DOUBLE_EQ(r.samples[i].disparity_px, kTable3[i].first);
    EXPECT_DOUBLE_EQ(r.samples[i].distance_mm, kTable3[i].second);
  }
}

// --- Analytic truth ---------------------------------------------------------------------------

TEST(DepthModel, InverseModelRecoversExactGeometry) {
  const double k = 42000.0, d0 = 2.5;  // f·B and offset of a rig
  std::vector<DepthSample> s;
  for (double z = 260; z <= 2800; z += 127) s.push_back({k / z + d0, z, ""});
  DepthFitOptions o;
  o.polynomial_degrees.clear();
  const FittedDepthModel m = fit_depth_model(s, DepthModelKind::inverse, 0, false, o);
  EXPECT_TRUE(m.converged);
  EXPECT_NEAR(m.model.coefficients[0], k, 1e-6 * k);
  EXPECT_NEAR(m.model.coefficients[1], d0, 1e-6);
  EXPECT_LT(m.scores.mae_mm, 1e-4);
  EXPECT_NEAR(m.scores.r2, 1.0, 1e-12);
  // And the distance function: the pole and beyond.
  EXPECT_TRUE(std::isinf(m.model.distance_mm(d0)));
  EXPECT_TRUE(std::isinf(m.model.distance_mm(d0 - 1)));
  EXPECT_TRUE(std::isnan(m.model.distance_mm(std::nan(""))));
}

TEST(DepthModel, InverseWithOffsetRecoversAllThreeParameters) {
  const double k = 36000.0, d0 = -1.25, c = 35.0;
  std::vector<DepthSample> s;
  for (double d = 12; d <= 150; d += 9) s.push_back({d, k / (d - d0) + c, ""});
  const FittedDepthModel m = fit_depth_model(s, DepthModelKind::inverse, 0, true, DepthFitOptions{});
  EXPECT_NEAR(m.model.coefficients[0], k, 1e-5 * k);
  EXPECT_NEAR(m.model.coefficients[1], d0, 1e-5);
  EXPECT_NEAR(m.model.coefficients[2], c, 1e-3);
}

TEST(DepthModel, PolynomialRecoversKnownCoefficients) {
  const double c[4] = {4301.4795, -144.54135, 1.7902485, -0.0071868896};  // seed 002's cubic
  std::vector<DepthSample> s;
  for (double d = 10; d <= 150; d += 7) s.push_back({d, c[0] + c[1] * d + c[2] * d * d + c[3] * d * d * d, ""});
  const FittedDepthModel m = fit_depth_model(s, DepthModelKind::polynomial, 3, false, DepthFitOptions{});
  ASSERT_EQ(m.model.coefficients.size(), 4u);
  for (int i = 0; i < 4; ++i) EXPECT_NEAR(m.model.coefficients[i], c[i], 1e-6 * std::abs(c[i])) << i;
  EXPECT_LT(m.scores.rmse_mm, 1e-6);
}

TEST(DepthModel, RobustLossResistsOutliers) {
  const double k = 40000.0, d0 = 1.0;
  std::mt19937_64 rng(7);
  std::normal_distribution<double> noise(0.0, 0.05);  // disparity noise, px
  std::vector<DepthSample> s;
  for (double z = 260; z <= 2800; z += 50) s.push_back({k / z + d0 + noise(rng), z, ""});
  // Three gross mismatches (a wrong target in the region): distance off by ~40 %.
  for (int i : {5, 20, 40}) s[i].distance_mm *= 1.4;
  DepthFitOptions plain, huber;
  huber.loss = RobustLoss::huber;
  huber.loss_scale_mm = 20;
  const auto a = fit_depth_model(s, DepthModelKind::inverse, 0, false, plain);
  const auto b = fit_depth_model(s, DepthModelKind::inverse, 0, false, huber);
  const double err_plain = std::abs(a.model.coefficients[0] - k) / k;
  const double err_huber = std::abs(b.model.coefficients[0] - k) / k;
  EXPECT_LT(err_huber, 0.01);
  EXPECT_LT(err_huber, err_plain);
  DepthFitOptions cauchy = huber;
  cauchy.loss = RobustLoss::cauchy;
  const auto c = fit_depth_model(s, DepthModelKind::inverse, 0, false, cauchy);
  EXPECT_LT(std::abs(c.model.coefficients[0] - k) / k, 0.01);
}

// Leave-one-out of a straight line has a closed form: e_i / (1 − h_ii) (hat matrix).
TEST(DepthModel, LeaveOneOutMatchesTheClosedFormForALine) {
  std::vector<DepthSample> s;
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-30, 30);
  for (int i = 0; i < 12; ++i) s.push_back({10.0 + 11 * i, 3000 - 18.0 * (10 + 11 * i) + u(rng), ""});
  DepthFitOptions o;
  o.polynomial_degrees = {1};
  o.inverse = false;
  const DepthFitReport r = fit_depth_models(s, o);
  ASSERT_EQ(r.models.size(), 1u);
  Eigen::MatrixXd X(12, 2);
  Eigen::VectorXd y(12);
  for (int i = 0; i < 12; ++i) {
    X(i, 0) = 1;
    X(i, 1) = s[i].disparity_px;
    y(i) = s[i].distance_mm;
  }
  const Eigen::MatrixXd H = X * (X.transpose() * X).inverse() * X.transpose();
  const Eigen::VectorXd e = y - H * y;
  double mae = 0;
  for (int i = 0; i < 12; ++i) mae += std::abs(e(i) / (1 - H(i, i)));
  mae /= 12;
  EXPECT_NEAR(*r.models[0].scores.cv_mae_mm, mae, 1e-6);
}

TEST(DepthModel, KFoldIsSeededAndDeterministic) {
  std::vector<DepthSample> s;
  std::mt19937_64 rng(11);
  std::normal_distribution<double> noise(0.0, 0.2);
  for (double z = 300; z <= 3000; z += 100) s.push_back({38000 / z + noise(rng), z, ""});
  DepthFitOptions o;
  o.folds = 5;
  o.seed = 1;
  const auto a = fit_depth_models(s, o), b = fit_depth_models(s, o);
  EXPECT_EQ(by_name(a, "inverse").scores.cv_method, "5-fold");
  EXPECT_DOUBLE_EQ(*by_name(a, "inverse").scores.cv_mae_mm, *by_name(b, "inverse").scores.cv_mae_mm);
  o.seed = 2;
  const auto c = fit_depth_models(s, o);
  EXPECT_NE(*by_name(a, "inverse").scores.cv_mae_mm, *by_name(c, "inverse").scores.cv_mae_mm);
}

TEST(DepthModel, FewerPairsThanParametersIsJobFailed) {
  std::vector<DepthSample> s = {{100, 300, ""}, {50, 600, ""}, {25, 1200, ""}};
  try {
    fit_depth_models(s, DepthFitOptions{});
    FAIL() << "no exception";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ExitCode::job_failed);
    EXPECT_NE(std::string(e.what()).find("poly3 has 4 parameters"), std::string::npos) << e.what();
  }
  // Exactly as many as parameters: fits, but cannot be cross-validated.
  DepthFitOptions o;
  o.polynomial_degrees = {2};
  o.inverse = false;
  const auto r = fit_depth_models(s, o);
  EXPECT_FALSE(r.models[0].scores.cv_mae_mm.has_value());
  EXPECT_EQ(r.best_by, "mae_mm");
  EXPECT_THROW(fit_depth_models({}, DepthFitOptions{}), Error);
}

TEST(DepthModel, OptionsValidateNameTheField) {
  std::string why;
  DepthFitOptions o;
  o.folds = 1;
  EXPECT_FALSE(o.validate(&why));
  EXPECT_NE(why.find("folds"), std::string::npos);
  o = {};
  o.polynomial_degrees = {9};
  EXPECT_FALSE(o.validate(&why));
  EXPECT_NE(why.find("polynomial_degrees"), std::string::npos);
  DepthCollectOptions c;
  c.num_disparities = 100;
  EXPECT_FALSE(c.validate(&why));
  EXPECT_NE(why.find("num_disparities"), std::string::npos);
}

// --- Reading pairs ----------------------------------------------------------------------------

TEST(DepthSamples, CsvWithHeaderCommentsAndRejects) {
  std::istringstream in("# comment\ndisparity,distance\n100, 400\n\n0,500\n-3,600\n50,0\n25.5,1600\n");
  const auto r = read_depth_samples(in, "p.csv", false);
  ASSERT_EQ(r.samples.size(), 2u);
  EXPECT_DOUBLE_EQ(r.samples[1].disparity_px, 25.5);
  EXPECT_EQ(r.rejected_disparity, 2);
  EXPECT_EQ(r.rejected_distance, 1);
  EXPECT_EQ(r.samples[0].source, "p.csv:3");
  ASSERT_EQ(r.rejected_sources.size(), 3u);
  EXPECT_EQ(r.rejected_sources[0], "p.csv:5");
}

TEST(DepthSamples, MalformedCsvLineNamesItsNumber) {
  std::istringstream in("disparity_px,distance_mm\n100,400\n50,six hundred\n");
  try {
    read_depth_samples(in, "p.csv", false);
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ExitCode::bad_input);
    EXPECT_NE(std::string(e.what()).find("p.csv: line 3"), std::string::npos) << e.what();
  }
  std::istringstream three("100,400,7\n");
  EXPECT_THROW(read_depth_samples(three, "q.csv", false), Error);
  std::istringstream late_header("100,400\na,b\n");  // a header only on the first line
  EXPECT_THROW(read_depth_samples(late_header, "r.csv", false), Error);
}

TEST(DepthSamples, JsonLines) {
  std::istringstream in("{\"disparity_px\": 100, \"distance_mm\": 400}\n{\"disparity\": 50, \"distance\": 800}\n");
  const auto r = read_depth_samples(in, "p.jsonl", true);
  ASSERT_EQ(r.samples.size(), 2u);
  EXPECT_DOUBLE_EQ(r.samples[1].distance_mm, 800);
  std::istringstream bad("{\"disparity_px\": 100, \"distance_mm\": 400}\n{\"disparity_px\": 1\n");
  try {
    read_depth_samples(bad, "p.jsonl", true);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("line 2"), std::string::npos) << e.what();
  }
}

// --- Model YAML -------------------------------------------------------------------------------

TEST(DepthModelYaml, RoundTripIsIdentity) {
  TempDir tmp;
  for (const auto& fm : fit_depth_models(table3(), DepthFitOptions{}).models) {
    const fs::path p = tmp / (fm.model.name() + ".yaml");
    save_depth_model(p, fm.model, json{{"r2", fm.scores.r2}, {"cv", {{"mae_mm", 1.5}}}}, "test");
    const DepthModel back = load_depth_model(p);
    EXPECT_EQ(back.name(), fm.model.name());
    ASSERT_EQ(back.coefficients.size(), fm.model.coefficients.size());
    for (size_t i = 0; i < back.coefficients.size(); ++i)
      EXPECT_DOUBLE_EQ(back.coefficients[i], fm.model.coefficients[i]);
    EXPECT_DOUBLE_EQ(back.min_disparity_px, 14.8125);
    EXPECT_DOUBLE_EQ(back.distance_mm(77.0), fm.model.distance_mm(77.0));
  }
}

TEST(DepthModelYaml, BadFilesAreBadInputNamingTheKey) {
  TempDir tmp;
  auto expect_bad = [&](const std::string& text, const std::string& key) {
    const fs::path p = tmp / "m.yaml";
    { std::ofstream(p) << text; }
    try {
      load_depth_model(p);
      FAIL() << text;
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ExitCode::bad_input);
      EXPECT_NE(std::string(e.what()).find(key), std::string::npos) << e.what();
    }
  };
  expect_bad("%YAML:1.0\n---\nmodel: inverse\n", "format");
  expect_bad("%YAML:1.0\n---\nformat: \"binocle.depth_model/1\"\nmodel: spline\n", "model");
  expect_bad("%YAML:1.0\n---\nformat: \"binocle.depth_model/1\"\nmodel: inverse\n", "coefficients");
  expect_bad("%YAML:1.0\n---\nformat: \"binocle.depth_model/1\"\nmodel: inverse\ncoefficients: [-5, 0]\n", "k must");
  expect_bad(
      "%YAML:1.0\n---\nformat: \"binocle.depth_model/1\"\nmodel: polynomial\ndegree: 3\ncoefficients: [1, 2]\n",
      "coefficients");
  EXPECT_THROW(load_depth_model(tmp / "missing.yaml"), Error);
}

// --- Collect mode -----------------------------------------------------------------------------

TEST(DepthCollect, RobustRegionDisparityIgnoresInvalidAndOutliers) {
  cv::Mat d(40, 40, CV_32F, cv::Scalar(20.25f));
  d(cv::Rect(0, 0, 40, 8)).setTo(std::numeric_limits<float>::infinity());
  d(cv::Rect(0, 8, 40, 4)).setTo(60.0f);  // background in the region: 10 % outliers
  const auto v = robust_region_disparity(d, {0, 0, 40, 40}, 0.2);
  ASSERT_TRUE(v.has_value());
  EXPECT_NEAR(*v, 20.25, 1e-6);
  EXPECT_FALSE(robust_region_disparity(d, {0, 0, 40, 8}, 0.2).has_value());
}

namespace {

// An ideal rectified rig: identical pinholes, no distortion, right camera B mm to the right.
Rig ideal_rig(cv::Size size, double f, double baseline) {
  Rig rig;
  rig.image_size = size;
  Camera c;
  c.K = cv::Matx33d(f, 0, (size.width - 1) / 2.0, 0, f, (size.height - 1) / 2.0, 0, 0, 1);
  rig.left = c;
  rig.right = c;
  rig.T = cv::Vec3d(-baseline, 0, 0);
  rig.update_essential();
  rig.compute_rectification(0.0);
  return rig;
}

// A textured fronto-parallel plane at distance Z fills the view: the right image is the left one
// shifted by d = f·B/Z (bilinear, subpixel), plus sensor noise.
void render_plane(const cv::Mat& texture, double disparity, uint64_t seed, cv::Mat& left, cv::Mat& right) {
  left = texture.clone();
  cv::Mat mx(texture.size(), CV_32F), my(texture.size(), CV_32F);
  for (int y = 0; y < texture.rows; ++y)
    for (int x = 0; x < texture.cols; ++x) {
      mx.at<float>(y, x) = float(x + disparity);
      my.at<float>(y, x) = float(y);
    }
  cv::remap(texture, right, mx, my, cv::INTER_CUBIC, cv::BORDER_REFLECT);
  cv::RNG rng(seed);
  for (cv::Mat* im : {&left, &right}) {
    cv::Mat n(im->size(), CV_16S);
    rng.fill(n, cv::RNG::NORMAL, 0, 2.0);
    cv::Mat f;
    im->convertTo(f, CV_16S);
    f += n;
    f.convertTo(*im, CV_8U);
  }
}

}  // namespace

// Issue #7's second acceptance figure, on a plane rendered here (the simulator's depth_sweep scene
// is on branch synth): collect mode + inverse model, MAE <= 1 % of the mean distance and
// k = f·B of the true rig within 1 %.
TEST(DepthCollect, SweepOfARenderedPlaneRecoversFB) {
  cv::setNumThreads(1);
  TempDir tmp;
  const cv::Size size(400, 240);
  const double f = 400, B = 100;  // f·B = 40000 px·mm
  const Rig rig = ideal_rig(size, f, B);
  save_rig(tmp / "rig.yaml", rig);
  fs::create_directories(tmp / "left");
  fs::create_directories(tmp / "right");
  // Texture: smoothed noise with a few px grain (what SGBM needs).
  cv::Mat noise(size, CV_8U), texture;
  cv::RNG(5).fill(noise, cv::RNG::UNIFORM, 0, 256);
  cv::GaussianBlur(noise, texture, {0, 0}, 1.2);
  cv::normalize(texture, texture, 0, 255, cv::NORM_MINMAX);
  std::string frames;
  const double fb = rig.rectified_focal_px() * rig.baseline_mm();
  std::vector<double> distances;
  for (double z = 260; z <= 2800; z += 2540.0 / 11) distances.push_back(z);
  for (size_t i = 0; i < distances.size(); ++i) {
    cv::Mat l, r;
    render_plane(texture, rig.disparity_from_depth(distances[i]), 100 + i, l, r);
    const std::string name = cv::format("%06d", int(i));
    cv::imwrite((tmp / "left" / (name + ".png")).string(), l);
    cv::imwrite((tmp / "right" / (name + ".png")).string(), r);
    frames += json{{"frame", name}, {"distance_mm", distances[i]}}.dump() + "\n";
  }
  { std::ofstream(tmp / "frames.jsonl") << frames; }

  DepthCollectOptions co;
  co.num_disparities = 176;  // 40000 / 260 = 154 px
  const DepthCollectResult c = collect_depth_samples(open_dataset(tmp.path()), co);
  ASSERT_EQ(c.samples.size(), distances.size()) << (c.skipped.empty() ? "" : c.skipped[0]);
  for (const auto& s : c.samples)
    std::printf("  %s: Z %.0f mm, disparity %.3f px (true %.3f)\n", s.source.c_str(), s.distance_mm, s.disparity_px,
                fb / s.distance_mm);
  DepthFitOptions fo;
  fo.polynomial_degrees.clear();
  const DepthFitReport rep = fit_depth_models(c.samples, fo);
  const auto& inv = rep.models.at(0);
  double mean = 0;
  for (double z : distances) mean += z;
  mean /= double(distances.size());
  std::printf("plane sweep: k=%.1f (true f*B %.1f, %.3f%%), d0=%.4f, MAE %.2f mm = %.3f%% of mean %.0f mm\n",
              inv.model.coefficients[0], fb, 100 * (inv.model.coefficients[0] / fb - 1), inv.model.coefficients[1],
              inv.scores.mae_mm, 100 * inv.scores.mae_mm / mean, mean);
  EXPECT_LE(inv.scores.mae_mm, 0.01 * mean);
  EXPECT_NEAR(inv.model.coefficients[0], fb, 0.01 * fb);
}

// Issue #7 acceptance on the simulator's depth_sweep scene (a textured plane from 260 to 2800 mm,
// rendered through the true distorted cameras): every fourth of its 25 frames, collect mode with
// SGBM on the rectified pair + the inverse model -> MAE <= 1 % of the mean distance and k = f·B of
// the true rig within 1 %.
TEST(DepthCollect, SimulatedDepthSweepRecoversFB) {
  cv::setNumThreads(1);
  TempDir tmp;
  synth::SimOptions so;
  so.seed = 3;
  const auto sim = synth::Simulator::from_file(binocle::testing::source_dir() / "data/scenes/depth_sweep.yaml", so);
  const Rig& rig = sim.rig();
  save_rig(tmp / "rig.yaml", rig);
  for (const char* d : {"left", "right", "truth"}) fs::create_directories(tmp / d);
  std::vector<double> distances;
  for (int i = 0; i < sim.frame_count(); i += 4) {
    const synth::RenderedFrame f = sim.render(sim.default_state(i));
    cv::imwrite((tmp / "left" / (f.name + ".png")).string(), f.left);
    cv::imwrite((tmp / "right" / (f.name + ".png")).string(), f.right);
    write_json(tmp / "truth" / (f.name + ".json"), f.truth);
    distances.push_back(f.truth["objects"][0]["distance_mm"].get<double>());
  }
  ASSERT_GE(distances.size(), 7u);
  EXPECT_NEAR(distances.front(), 260, 1e-6);
  EXPECT_NEAR(distances.back(), 2800, 1e-6);
  const double fb = rig.rectified_focal_px() * rig.baseline_mm();

  DepthCollectOptions co;
  co.num_disparities = 336;  // f·B / 260 mm = 323 px
  const DepthCollectResult c = collect_depth_samples(open_dataset(tmp.path()), co);
  ASSERT_EQ(c.samples.size(), distances.size()) << (c.skipped.empty() ? "" : c.skipped[0]);
  DepthFitOptions fo;
  const DepthFitReport rep = fit_depth_models(c.samples, fo);
  const auto& inv = by_name(rep, "inverse");
  const auto& cubic = by_name(rep, "poly3");
  double mean = 0;
  for (double z : distances) mean += z;
  mean /= double(distances.size());
  std::printf("depth_sweep: k=%.1f (true f*B %.1f, %+.3f%%), d0=%.4f px, MAE %.2f mm = %.3f%% of mean %.0f mm, "
              "LOO MAE %.2f mm; cubic MAE %.2f mm, LOO MAE %.2f mm\n",
              inv.model.coefficients[0], fb, 100 * (inv.model.coefficients[0] / fb - 1), inv.model.coefficients[1],
              inv.scores.mae_mm, 100 * inv.scores.mae_mm / mean, mean, *inv.scores.cv_mae_mm, cubic.scores.mae_mm,
              *cubic.scores.cv_mae_mm);
  EXPECT_LE(inv.scores.mae_mm, 0.01 * mean);
  EXPECT_NEAR(inv.model.coefficients[0], fb, 0.01 * fb);
  EXPECT_TRUE(inv.best);
}

TEST(DepthCollect, PrecomputedMapsAndRecordDisparities) {
  TempDir tmp;
  fs::create_directories(tmp / "left");
  fs::create_directories(tmp / "maps");
  const double k = 30000;
  std::string frames;
  for (int i = 0; i < 6; ++i) {
    const std::string name = cv::format("f%d", i);
    const double z = 300 + 400 * i;
    cv::imwrite((tmp / "left" / (name + ".png")).string(), cv::Mat(8, 8, CV_8U, cv::Scalar(0)));
    cv::Mat map(60, 80, CV_32F, cv::Scalar(float(k / z)));
    if (i % 2 == 0) {
      write_pfm(tmp / "maps" / (name + ".pfm"), map);
      frames += json{{"frame", name}, {"distance_mm", z}}.dump() + "\n";
    } else {
      frames += json{{"frame", name}, {"distance", z}, {"disparity", k / z}}.dump() + "\n";
    }
  }
  frames += json{{"frame", "f9"}}.dump() + "\n";  // no image: not in the dataset, ignored
  { std::ofstream(tmp / "frames.jsonl") << frames; }
  DepthCollectOptions co;
  co.disparity_dir = (tmp / "maps").string();
  const auto c = collect_depth_samples(open_dataset(tmp.path()), co);
  ASSERT_EQ(c.samples.size(), 6u);
  for (const auto& s : c.samples) EXPECT_NEAR(s.disparity_px * s.distance_mm, k, 1e-2);
}

// --- The CLI ----------------------------------------------------------------------------------

TEST(FitDepthCli, Table3WritesModelMetricsAndPlot) {
  TempDir tmp;
  const std::string csv = (binocle::testing::source_dir() / "data/seed002_table3.csv").string();
  const auto r = run_tool("binocle-fitdepth", {csv, "-o", (tmp / "model.yaml").string(), "--plot",
                                               (tmp / "fit.png").string(), "--inverse-offset", "-q"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.err, "");
  const json m = json::parse(r.out);
  EXPECT_EQ(m["format"], "binocle.depth_fit/1");
  EXPECT_EQ(m["samples"], 8);
  EXPECT_EQ(m["meta"]["tool"], "binocle-fitdepth");
  ASSERT_EQ(m["models"].size(), 3u);
  int best = 0;
  for (const auto& x : m["models"]) {
    for (const char* k : {"name", "coefficients", "r2", "rmse_mm", "mae_mm", "mape_percent", "cv", "best"})
      EXPECT_TRUE(x.contains(k)) << k;
    EXPECT_TRUE(x["cv"]["mae_mm"].is_number());
    best += x["best"].get<bool>();
  }
  EXPECT_EQ(best, 1);
  const DepthModel model = load_depth_model(tmp / "model.yaml");
  EXPECT_EQ(model.name(), m["written"].get<std::string>());
  EXPECT_EQ(model.name(), m["best"].get<std::string>());
  EXPECT_NEAR(model.distance_mm(65.0), 600, 15);
  EXPECT_NE(binocle::testing::read_text(tmp / "model.yaml").find("binocle-fitdepth"), std::string::npos);  // provenance
  const cv::Mat plot = cv::imread((tmp / "fit.png").string());
  EXPECT_EQ(plot.cols, 960);
  EXPECT_EQ(plot.rows, 720);
}

TEST(FitDepthCli, StdinAndModelChoice) {
  TempDir tmp;
  const auto r = run_tool("binocle-fitdepth", {"-", "--degree", "1", "--model", "poly1", "-o",
                                               (tmp / "m.yaml").string(), "-q"},
                          "142.5,260\n65,600\n33.5625,1200\n14.8125,2800\n");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(load_depth_model(tmp / "m.yaml").name(), "poly1");
  EXPECT_EQ(json::parse(r.out)["written"], "poly1");
}

TEST(FitDepthCli, MalformedLineIsExit3WithLineNumberAndNoOutput) {
  TempDir tmp;
  { std::ofstream(tmp / "p.csv") << "disparity_px,distance_mm\n142.5,260\n128.75;300\n"; }
  const auto r = run_tool("binocle-fitdepth", {(tmp / "p.csv").string(), "-o", (tmp / "m.yaml").string()});
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("binocle-fitdepth: error: "), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("p.csv: line 3"), std::string::npos) << r.err;
  EXPECT_EQ(r.out, "");
  EXPECT_FALSE(fs::exists(tmp / "m.yaml"));
}

TEST(FitDepthCli, FewerPairsThanParametersIsExit4) {
  TempDir tmp;
  const auto r = run_tool("binocle-fitdepth", {"-", "-o", (tmp / "m.yaml").string()}, "100,300\n50,600\n25,1200\n");
  EXPECT_EQ(r.exit_code, 4);
  EXPECT_NE(r.err.find("3 pairs but model poly3 has 4 parameters"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(tmp / "m.yaml"));
}

TEST(FitDepthCli, NonPositiveDisparitiesAreRejectedWithACount) {
  std::string csv;
  for (const auto& [d, z] : kTable3) csv += std::to_string(d) + "," + std::to_string(z) + "\n";
  csv += "0,5000\n-2,9000\n";
  const auto r = run_tool("binocle-fitdepth", {"-"}, csv);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("rejected 2 pairs with non-positive"), std::string::npos) << r.err;
  const json m = json::parse(r.out);
  EXPECT_EQ(m["samples"], 8);
  EXPECT_EQ(m["rejected"]["disparity"], 2);
  EXPECT_EQ(m["rejected"]["sources"][0], "<stdin>:9");
}

TEST(FitDepthCli, UsageErrorsAndDumpConfig) {
  EXPECT_EQ(run_tool("binocle-fitdepth", {}).exit_code, 2);  // neither pairs nor --dataset
  EXPECT_EQ(run_tool("binocle-fitdepth", {"-", "--folds", "1"}, "1,2\n").exit_code, 2);
  EXPECT_EQ(run_tool("binocle-fitdepth", {"-", "--loss", "tukey"}, "1,2\n").exit_code, 2);
  const auto d = run_tool("binocle-fitdepth", {"--dump-config", "--loss", "huber", "--degree", "2,3"});
  ASSERT_EQ(d.exit_code, 0) << d.err;
  const json c = json::parse(d.out);
  EXPECT_EQ(c["fit"]["loss"], "huber");
  EXPECT_EQ(c["fit"]["polynomial_degrees"], json({2, 3}));
  const auto h = run_tool("binocle-fitdepth", {"--help"});
  EXPECT_EQ(h.exit_code, 0);
  EXPECT_NE(h.out.find("binocle-fitdepth data/seed002_table3.csv"), std::string::npos);
}

TEST(FitDepthCli, CollectModeOnPrecomputedDisparities) {
  TempDir tmp;
  fs::create_directories(tmp / "ds/left");
  std::string frames;
  for (int i = 0; i < 5; ++i) {
    const std::string name = cv::format("f%d", i);
    cv::imwrite((tmp / "ds/left" / (name + ".png")).string(), cv::Mat(8, 8, CV_8U, cv::Scalar(0)));
    const double z = 260 + 600 * i;
    frames += json{{"frame", name}, {"distance_mm", z}, {"disparity", 35000 / z + 1.5}}.dump() + "\n";
  }
  { std::ofstream(tmp / "ds/frames.jsonl") << frames; }
  const auto r = run_tool("binocle-fitdepth", {"--dataset", (tmp / "ds").string(), "--no-poly", "-o",
                                               (tmp / "m.yaml").string(), "--pairs-out", (tmp / "pairs.csv").string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const DepthModel m = load_depth_model(tmp / "m.yaml");
  EXPECT_NEAR(m.coefficients[0], 35000, 1e-3);
  EXPECT_NEAR(m.coefficients[1], 1.5, 1e-6);
  // The pairs file reads back as input.
  const auto back = read_depth_samples((tmp / "pairs.csv").string());
  EXPECT_EQ(back.samples.size(), 5u);
}
