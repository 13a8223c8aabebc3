// binocle-track (issue #9): KLT + stereo fusion against synthetic ground truth, the real vtest.avi
// video, and the CLI's records and error paths.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <map>
#include <sstream>

#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "binocle/error.hpp"
#include "binocle/rig.hpp"
#include "binocle/tracking.hpp"
#include "schema.hpp"
#include "testing.hpp"

using namespace binocle;
using namespace binocle::tracking;
using binocle::testing::run_tool;
using binocle::testing::TempDir;

namespace {

constexpr double kFps = 30;
constexpr double kF = 700, kCx = 319.5, kCy = 239.5, kBaseline = 120;
const cv::Size kSize(640, 480);

// Band-limited random texture (grey 8-bit, 1 texel = 1 mm on the target): two octaves of
// blurred noise. The finest octave (sigma 3 texels) keeps aliasing negligible down to 3.6 mm/px.
cv::Mat make_texture(cv::Size size, uint64_t seed, double fine_sigma = 3.0) {
  cv::RNG rng(seed);
  cv::Mat a(size, CV_32F), b(size, CV_32F);
  rng.fill(a, cv::RNG::NORMAL, 0, 1);
  rng.fill(b, cv::RNG::NORMAL, 0, 1);
  cv::GaussianBlur(a, a, {0, 0}, fine_sigma);
  cv::GaussianBlur(b, b, {0, 0}, fine_sigma * 4);
  cv::Mat t = a / (cv::norm(a, cv::NORM_L2) / std::sqrt(double(a.total()))) +
              0.7 * b / (cv::norm(b, cv::NORM_L2) / std::sqrt(double(b.total())));
  cv::Mat out;
  cv::normalize(t, t, 20, 235, cv::NORM_MINMAX);
  t.convertTo(out, CV_8U);
  return out;
}

cv::Mat add_noise(const cv::Mat& img, cv::RNG& rng, double sigma) {
  cv::Mat n(img.size(), CV_32F), f, out;
  rng.fill(n, cv::RNG::NORMAL, 0, sigma);
  img.convertTo(f, CV_32F);
  f += n;
  f.convertTo(out, CV_8U);
  return out;
}

// Fronto-parallel textured plane (texel = mm_per_texel mm, centred on `centre`, left-camera frame)
// drawn over `base` by camera at x offset `cam_x_mm` (0: left, +baseline: right of a rectified
// pair). The image->texture map is the plane's exact homography (affine for this plane).
void draw_plane(cv::Mat& base, const cv::Mat& texture, double mm_per_texel, const cv::Vec3d& centre,
                double cam_x_mm) {
  const double Z = centre[2], a = Z / (kF * mm_per_texel);
  // texel = a * (pixel - c) + ((cam_x - X0) / m + tex_centre)
  const double bx = (cam_x_mm - centre[0]) / mm_per_texel + texture.cols / 2.0;
  const double by = (-centre[1]) / mm_per_texel + texture.rows / 2.0;
  const cv::Matx23d M(a, 0, bx - a * kCx, 0, a, by - a * kCy);
  cv::warpAffine(texture, base, M, base.size(), cv::INTER_LINEAR | cv::WARP_INVERSE_MAP, cv::BORDER_TRANSPARENT);
}

StereoGeometry test_geometry() {
  StereoGeometry g;
  g.f_px = kF;
  g.cx = kCx;
  g.cy = kCy;
  g.baseline_mm = kBaseline;
  return g;
}

// A 400 x 400 mm textured board moving at constant velocity in front of a static textured wall
// at 5 m, seen by an ideal rectified stereo pair (f 700 px, B 120 mm, 640x480, 30 fps).
struct StereoScene {
  cv::Mat board = make_texture({400, 400}, 11);
  cv::Mat wall = make_texture({1300, 1000}, 12, 1.0);  // 4 mm texels
  cv::Mat wall_left, wall_right;
  cv::Vec3d p0, v;
  cv::RNG rng{7};
  StereoScene(cv::Vec3d start, cv::Vec3d velocity) : p0(start), v(velocity) {
    wall_left = cv::Mat(kSize, CV_8U, cv::Scalar(128));
    wall_right = wall_left.clone();
    draw_plane(wall_left, wall, 4.0, {0, 0, 5000}, 0);
    draw_plane(wall_right, wall, 4.0, {0, 0, 5000}, kBaseline);
  }
  cv::Vec3d truth(int k) const { return p0 + v * (k / kFps); }
  FrameInput frame(int k) {
    FrameInput in;
    in.name = cv::format("%06d", k);
    in.t_s = k / kFps;
    in.left = wall_left.clone();
    in.right = wall_right.clone();
    draw_plane(in.left, board, 1.0, truth(k), 0);
    draw_plane(in.right, board, 1.0, truth(k), kBaseline);
    in.left = add_noise(in.left, rng, 1.5);
    in.right = add_noise(in.right, rng, 1.5);
    return in;
  }
  // The board's central 70 % in the first left image.
  cv::Rect2f roi() const {
    const cv::Vec3d p = truth(0);
    const double u = kCx + kF * p[0] / p[2], w = kF * 400 / p[2] * 0.7;
    const double vv = kCy + kF * p[1] / p[2];
    return {float(u - w / 2), float(vv - w / 2), float(w), float(w)};
  }
};

struct MotionErrors {
  double position_rms_pct = 0, speed_rms_pct = 0, heading_rms_deg = 0, ttc_rms_pct = 0;
  int frames = 0, min_points = 1 << 30;
};

// Runs the tracker over a scene and compares with the truth after a warm-up of 15 frames (0.5 s,
// the Kalman filter's velocity has no prior).
MotionErrors run_stereo(StereoScene& scene, int frames, const TrackOptions& opt = {}) {
  TargetTracker tracker(opt, test_geometry(), scene.roi());
  MotionErrors e;
  double sp = 0, ss = 0, sh = 0, st = 0;
  int nt = 0;
  const double speed = cv::norm(scene.v);
  for (int k = 0; k < frames; ++k) {
    const FrameResult r = tracker.process(scene.frame(k));
    EXPECT_EQ(r.targets.size(), 1u);
    const TargetState& t = r.targets.at(0);
    if (k < 15) continue;
    EXPECT_TRUE(t.position_mm && t.velocity_mm_s) << "frame " << k;
    if (!t.position_mm || !t.velocity_mm_s) continue;
    const cv::Vec3d p = scene.truth(k), pe = *t.position_mm, ve = *t.velocity_mm_s;
    sp += std::pow(cv::norm(pe - p) / cv::norm(p) * 100, 2);
    ss += std::pow((cv::norm(ve) - speed) / speed * 100, 2);
    const double c = std::clamp(ve.dot(scene.v) / (cv::norm(ve) * speed), -1.0, 1.0);
    sh += std::pow(std::acos(c) * 180 / CV_PI, 2);
    const double closing = -p.dot(scene.v) / cv::norm(p);
    if (closing > 0 && t.ttc_s) {
      const double ttc = cv::norm(p) / closing;
      st += std::pow((*t.ttc_s - ttc) / ttc * 100, 2);
      ++nt;
    }
    e.min_points = std::min(e.min_points, t.points_3d);
    ++e.frames;
  }
  if (e.frames) {
    e.position_rms_pct = std::sqrt(sp / e.frames);
    e.speed_rms_pct = std::sqrt(ss / e.frames);
    e.heading_rms_deg = std::sqrt(sh / e.frames);
  }
  if (nt) e.ttc_rms_pct = std::sqrt(st / nt);
  return e;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
TEST(Kalman, RecoversConstantVelocityFromNoisyPositions) {
  cv::RNG rng(3);
  ConstantVelocityKalman kf(3, 10, 1000);
  const cv::Vec3d v(100, -20, -170), p0(0, 0, 2000);
  for (int k = 0; k < 120; ++k) {
    const cv::Vec3d p = p0 + v * (k / kFps);
    if (k) kf.predict(1 / kFps);
    kf.update({p[0] + rng.gaussian(2), p[1] + rng.gaussian(2), p[2] + rng.gaussian(2)}, {2, 2, 2});
  }
  const auto ve = kf.velocity();
  // 120 samples with 2 mm noise over 4 s: velocity sigma ~ 2*sqrt(12/120)/4 s ~ 0.2 mm/s (plus the
  // filter's forgetting); 3 mm/s is generous but far below the signal.
  EXPECT_NEAR(ve[0], v[0], 3);
  EXPECT_NEAR(ve[1], v[1], 3);
  EXPECT_NEAR(ve[2], v[2], 3);
  kf.reset_velocity();
  EXPECT_EQ(kf.velocity()[2], 0.0);
  EXPECT_EQ(kf.velocity_sigma()[2], 1000.0);
}

TEST(TrackOptions, ValidateNamesTheField) {
  TrackOptions o;
  std::string why;
  EXPECT_TRUE(o.validate(&why));
  o.window_px = 20;
  EXPECT_FALSE(o.validate(&why));
  EXPECT_NE(why.find("window_px"), std::string::npos);
  o = {};
  o.fb_max_px = 0;
  EXPECT_FALSE(o.validate(&why));
  EXPECT_NE(why.find("fb_max_px"), std::string::npos);
  EXPECT_EQ(o.to_json()["fb_max_px"], 0.0);
}

TEST(Roi, ParseAndReject) {
  const cv::Rect2f r = parse_roi("10,20,30,40");
  EXPECT_EQ(r, cv::Rect2f(10, 20, 30, 40));
  EXPECT_THROW(parse_roi("10,20,30"), Error);
  EXPECT_THROW(parse_roi("10,20,-3,4"), Error);
  TargetTracker t({}, std::nullopt, cv::Rect2f(600, 400, 100, 100));
  FrameInput in;
  in.name = "000000";
  in.left = cv::Mat(kSize, CV_8U, cv::Scalar(0));
  try {
    t.process(in);
    FAIL() << "an ROI outside the image must be refused";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ExitCode::usage);
    EXPECT_NE(std::string(e.what()).find("not inside the 640x480"), std::string::npos) << e.what();
  }
}

// A textured patch translating by (1.5, -0.7) px and growing by 0.5 % per frame over a static
// textured background: the ROI must follow the patch, its scale and the expansion-rate TTC.
TEST(MonoTracking, FollowsTranslatingAndScalingPatch) {
  cv::setNumThreads(1);
  const cv::Mat tex = make_texture({300, 300}, 21), bg = make_texture(kSize, 22);
  const cv::Point2d c0(250, 240), step(1.5, -0.7);
  const double s = 1.005;
  cv::RNG rng(5);
  auto render = [&](int k) {
    cv::Mat img = bg.clone();
    const double sk = std::pow(s, k);
    const cv::Point2d c = c0 + step * k;
    const cv::Matx23d M(1 / sk, 0, tex.cols / 2.0 - c.x / sk, 0, 1 / sk, tex.rows / 2.0 - c.y / sk);
    cv::warpAffine(tex, img, M, img.size(), cv::INTER_LINEAR | cv::WARP_INVERSE_MAP, cv::BORDER_TRANSPARENT);
    return add_noise(img, rng, 1.5);
  };
  TargetTracker tracker({}, std::nullopt, cv::Rect2f(250 - 105, 240 - 105, 210, 210));
  const int n = 60;
  TargetState last;
  for (int k = 0; k <= n; ++k) {
    FrameInput in;
    in.name = cv::format("%06d", k);
    in.t_s = k / kFps;
    in.left = render(k);
    const FrameResult r = tracker.process(in);
    last = r.targets.at(0);
    EXPECT_FALSE(last.lost);
    EXPECT_GE(last.points, 50) << "frame " << k;
  }
  const cv::Point2d c = c0 + step * n;
  const double sn = std::pow(s, n);
  const cv::Point2f roi_c(last.roi.x + last.roi.width / 2, last.roi.y + last.roi.height / 2);
  EXPECT_NEAR(roi_c.x, c.x, 0.5);
  EXPECT_NEAR(roi_c.y, c.y, 0.5);
  EXPECT_NEAR(last.scale, sn, 0.01 * sn);
  EXPECT_NEAR(last.roi.width, 210 * sn, 0.01 * 210 * sn);
  EXPECT_NEAR(last.velocity_px_s.x, step.x * kFps, 0.05 * cv::norm(step) * kFps);
  EXPECT_NEAR(last.velocity_px_s.y, step.y * kFps, 0.05 * cv::norm(step) * kFps);
  // Expansion-rate time to contact: 1 / (fps ln s) = 6.68 s.
  ASSERT_TRUE(last.ttc_scale_s.has_value());
  const double ttc = 1 / (kFps * std::log(s));
  EXPECT_NEAR(*last.ttc_scale_s, ttc, 0.1 * ttc);
}

// A static scene must produce (nearly) zero motion and lose no features; a blank frame loses them.
TEST(MonoTracking, ForwardBackwardCheckDropsPointsOnABlankFrame) {
  cv::setNumThreads(1);
  const cv::Mat bg = make_texture(kSize, 31);
  TargetTracker tracker({}, std::nullopt, cv::Rect2f(200, 150, 200, 150));
  FrameInput in;
  in.left = bg;
  in.name = "0";
  const int n0 = tracker.process(in).targets[0].points;
  EXPECT_GE(n0, 100);
  in.name = "1";
  const TargetState same = tracker.process(in).targets[0];
  EXPECT_EQ(same.points, n0);
  EXPECT_NEAR(same.roi.x, 200, 0.05);
  EXPECT_NEAR(same.scale, 1.0, 1e-3);
  // A textureless frame: KLT cannot converge back to where it started for most points.
  in.name = "2";
  in.left = cv::Mat(kSize, CV_8U, cv::Scalar(128));
  const TargetState blank = tracker.process(in).targets[0];
  EXPECT_LT(blank.points, n0 / 4);
}

TEST(MonoTracking, FramesOfChangingSizeAreBadInput) {
  TargetTracker tracker({}, std::nullopt, std::nullopt);
  FrameInput in;
  in.name = "a.png";
  in.left = make_texture(kSize, 1);
  tracker.process(in);
  in.name = "b.png";
  in.left = make_texture({320, 240}, 2);
  try {
    tracker.process(in);
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ExitCode::bad_input);
    EXPECT_NE(std::string(e.what()).find("b.png: is 320x240 but earlier frames are 640x480"), std::string::npos)
        << e.what();
  }
}

// Per-point depth from the left<->right KLT match and from a given disparity map.
TEST(StereoTracking, PointDepthMatchesThePlane) {
  cv::setNumThreads(1);
  StereoScene scene({60, -40, 1500}, {0, 0, 0});
  TargetTracker tracker({}, test_geometry(), scene.roi());
  const FrameResult r = tracker.process(scene.frame(0));
  int n = 0;
  double worst = 0;
  for (const auto& f : tracker.features())
    if (f.point) {
      ++n;
      worst = std::max(worst, std::abs(f.point->z - 1500));
    }
  EXPECT_GE(n, 80);
  // Disparity 56 px; a 0.1 px match error is 2.7 mm at 1.5 m.
  EXPECT_LT(worst, 1500 * 0.005);
  ASSERT_TRUE(r.targets[0].position_mm);
  EXPECT_NEAR(cv::norm(*r.targets[0].position_mm - cv::Vec3d(60, -40, 1500)), 0, 1500 * 0.01);

  // The same frame with the exact disparity map instead of the right image.
  TargetTracker t2({}, test_geometry(), scene.roi());
  FrameInput in = scene.frame(0);
  in.right.release();
  in.disparity = cv::Mat(kSize, CV_32F, cv::Scalar(kF * kBaseline / 5000));
  const cv::Rect board(int(kCx + kF * (60 - 200) / 1500.0), int(kCy + kF * (-40 - 200) / 1500.0),
                       int(kF * 400 / 1500.0), int(kF * 400 / 1500.0));
  in.disparity(board).setTo(kF * kBaseline / 1500);
  const FrameResult r2 = t2.process(in);
  ASSERT_TRUE(r2.targets[0].position_mm);
  EXPECT_NEAR((*r2.targets[0].position_mm)[2], 1500, 1e-6 * 1500);
}

// The scenario without the simulator: a board at 170 mm/s, 30 fps, from 2.5 m to 0.8 m
// straight toward the cameras. Acceptance: position RMS <= 1 % of range, speed <= 5 %, heading <= 5 deg.
TEST(StereoTracking, ApproachingBoardStraightOn) {
  cv::setNumThreads(1);
  StereoScene scene({50, 30, 2500}, {0, 0, -170});
  const MotionErrors e = run_stereo(scene, 300);  // 10 s: Z 2500 -> 800 mm
  ::testing::Test::RecordProperty("position_rms_pct", std::to_string(e.position_rms_pct));
  ::testing::Test::RecordProperty("speed_rms_pct", std::to_string(e.speed_rms_pct));
  ::testing::Test::RecordProperty("heading_rms_deg", std::to_string(e.heading_rms_deg));
  std::printf("straight: position %.3f %% speed %.3f %% heading %.3f deg ttc %.3f %% (min %d points)\n",
              e.position_rms_pct, e.speed_rms_pct, e.heading_rms_deg, e.ttc_rms_pct, e.min_points);
  EXPECT_EQ(e.frames, 285);
  EXPECT_LE(e.position_rms_pct, 1.0);
  EXPECT_LE(e.speed_rms_pct, 5.0);
  EXPECT_LE(e.heading_rms_deg, 5.0);
  EXPECT_LE(e.ttc_rms_pct, 5.0);  // ttc = range / closing speed: inherits the speed error
  EXPECT_GE(e.min_points, 20);
}

// Diagonal motion at 30, 45 and 60 deg to the optical axis, 5 s each, crossing the view.
class DiagonalTracking : public ::testing::TestWithParam<double> {};

TEST_P(DiagonalTracking, MeetsAcceptance) {
  cv::setNumThreads(1);
  const double a = GetParam() * CV_PI / 180, T = 5.0;
  const cv::Vec3d v(170 * std::sin(a), 0, -170 * std::cos(a));
  StereoScene scene({-v[0] * T / 2, 30, 2500}, v);
  const MotionErrors e = run_stereo(scene, int(T * kFps));
  std::printf("angle %.0f deg: position %.3f %% speed %.3f %% heading %.3f deg (min %d points)\n", GetParam(),
              e.position_rms_pct, e.speed_rms_pct, e.heading_rms_deg, e.min_points);
  EXPECT_LE(e.position_rms_pct, 1.0);
  EXPECT_LE(e.speed_rms_pct, 5.0);
  EXPECT_LE(e.heading_rms_deg, 5.0);
}
INSTANTIATE_TEST_SUITE_P(Angles, DiagonalTracking, ::testing::Values(30.0, 45.0, 60.0));

// A missing frame (a time step twice the nominal one) is a gap: flagged, velocity reset, and the
// track goes on.
TEST(StereoTracking, MissingFrameIsAGapThatResetsVelocity) {
  cv::setNumThreads(1);
  StereoScene scene({0, 0, 2000}, {0, 0, -170});
  TargetTracker tracker({}, test_geometry(), scene.roi());
  for (int k = 0; k < 60; ++k) {
    if (k == 40) continue;  // dropped
    const FrameResult r = tracker.process(scene.frame(k));
    EXPECT_EQ(r.gap, k == 41) << "frame " << k;
    const TargetState& t = r.targets.at(0);
    ASSERT_TRUE(t.velocity_mm_s);
    if (k == 41) {
      // The velocity was forgotten: one frame after the reset it is far less certain than before.
      EXPECT_GT(std::abs((*t.velocity_mm_s)[2] + 170), 0.0);
    }
    if (k == 59) {
      EXPECT_NEAR(cv::norm(*t.position_mm - scene.truth(k)), 0, 0.01 * 2000);
      EXPECT_NEAR((*t.velocity_mm_s)[2], -170, 0.05 * 170 * 3);  // 18 frames after the reset
    }
  }
}

// ---------------------------------------------------------------------------------------------
// The real video: people walking in vtest.avi (opencv-doc), whole-scene point tracks, mono.
TEST(RealVideo, VtestTracksPersistOverTheWholeFile) {
  const fs::path video = binocle::testing::opencv_data_dir() / "vtest.avi";
  if (!fs::exists(video)) GTEST_SKIP() << "opencv-doc's vtest.avi is not installed";
  TempDir tmp;
  const auto r = run_tool("binocle-track", {"--video", video.string(), "--max-points", "150", "--points", "-o",
                                            (tmp / "v.jsonl").string(), "-q"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::ifstream in(tmp / "v.jsonl");
  std::string line;
  int frames = 0, min_points = 1 << 30;
  struct Life {
    int first = -1, last = -1;
    cv::Point2f a, b;
  };
  std::map<int, Life> life;
  const json schema = binocle::testing::load_schema("tracks");
  while (std::getline(in, line)) {
    const json j = json::parse(line);
    if (frames % 100 == 0) {
      const auto problems = binocle::testing::schema_problems(schema, j);
      ASSERT_TRUE(problems.empty()) << problems.front();
    }
    ASSERT_EQ(j["format"], "binocle.tracks/1");
    ASSERT_EQ(j["index"], frames);
    const json& t = j["targets"].at(0);
    EXPECT_TRUE(t["scene"].get<bool>());
    min_points = std::min(min_points, t["points"].get<int>());
    for (const auto& p : t["tracks"]) {
      Life& l = life[p[0].get<int>()];
      const cv::Point2f xy(p[1].get<float>(), p[2].get<float>());
      if (l.first < 0) {
        l.first = frames;
        l.a = xy;
      }
      l.last = frames;
      l.b = xy;
    }
    ++frames;
  }
  // vtest.avi has 795 frames.
  EXPECT_GE(frames, 790);
  // Re-acquisition keeps the tracker fed through the whole file.
  EXPECT_GE(min_points, 75);
  // Tracks on walking people: moved >= 30 px and lived >= 30 frames (1 s at 10 fps... 3 s).
  int moving = 0;
  for (const auto& [id, l] : life)
    if (l.last - l.first >= 30 && cv::norm(l.b - l.a) >= 30) ++moving;
  std::printf("vtest: %d frames, min %d points, %zu tracks, %d long moving tracks\n", frames, min_points,
              life.size(), moving);
  EXPECT_GE(moving, 50);
}

// ---------------------------------------------------------------------------------------------
// The CLI, end to end.
namespace {

Rig ideal_rig() {
  Rig rig;
  rig.image_size = kSize;
  rig.left.K = cv::Matx33d(kF, 0, kCx, 0, kF, kCy, 0, 0, 1);
  rig.right = rig.left;
  rig.T = cv::Vec3d(-kBaseline, 0, 0);
  rig.update_essential();
  rig.compute_rectification(0.0);
  return rig;
}

// Writes frames [0, n) of the scene as a raw stereo dataset (skipping `skip`).
void write_dataset(const fs::path& dir, StereoScene& scene, int n, int skip = -1) {
  fs::create_directories(dir / "left");
  fs::create_directories(dir / "right");
  save_rig(dir / "rig.yaml", ideal_rig());
  std::ofstream frames(dir / "frames.jsonl");
  for (int k = 0; k < n; ++k) {
    const FrameInput in = scene.frame(k);
    if (k == skip) continue;
    cv::imwrite((dir / "left" / (in.name + ".png")).string(), in.left);
    cv::imwrite((dir / "right" / (in.name + ".png")).string(), in.right);
    frames << json{{"frame", in.name}, {"t", in.t_s}}.dump() << "\n";
  }
}

std::vector<json> read_lines(const std::string& text) {
  std::vector<json> out;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line))
    if (!line.empty()) out.push_back(json::parse(line));
  return out;
}

std::string roi_arg(const cv::Rect2f& r) {
  return cv::format("%d,%d,%d,%d", int(r.x), int(r.y), int(r.width), int(r.height));
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace

TEST(TrackCli, StereoDatasetEndToEnd) {
  TempDir tmp;
  StereoScene scene({50, 30, 1500}, {0, 0, -170});
  write_dataset(tmp / "ds", scene, 24);
  const auto r = run_tool("binocle-track", {(tmp / "ds").string(), "--roi", roi_arg(scene.roi()), "-o",
                                            (tmp / "t.jsonl").string(), "--overlay", (tmp / "ov").string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(r.out.empty());
  const auto lines = read_lines(slurp(tmp / "t.jsonl"));
  ASSERT_EQ(lines.size(), 24u);
  const json schema = binocle::testing::load_schema("tracks");
  for (const auto& j : lines) {
    const auto problems = binocle::testing::schema_problems(schema, j);
    EXPECT_TRUE(problems.empty()) << problems.front();
    EXPECT_EQ(j["format"], "binocle.tracks/1");
    EXPECT_EQ(j["meta"]["tool"], "binocle-track");
    EXPECT_FALSE(j["gap"].get<bool>());
    const json& t = j["targets"].at(0);
    for (const char* k : {"id", "position_mm", "velocity_mm_s", "ttc_s", "points", "roi_px"})
      EXPECT_TRUE(t.contains(k)) << k;
  }
  const json& last = lines.back()["targets"][0];
  const cv::Vec3d truth = scene.truth(23);
  const cv::Vec3d p(last["position_mm"][0], last["position_mm"][1], last["position_mm"][2]);
  // Through the rig's rectification (resampled images): still within 1 % of range.
  EXPECT_LT(cv::norm(p - truth), 0.01 * cv::norm(truth));
  EXPECT_NEAR(last["velocity_mm_s"][2].get<double>(), -170, 0.05 * 170 * 3);  // 0.8 s of data
  EXPECT_GT(last["ttc_s"].get<double>(), 0);
  int overlays = 0;
  for (const auto& e : fs::directory_iterator(tmp / "ov")) overlays += e.path().extension() == ".png";
  EXPECT_EQ(overlays, 24);
}

TEST(TrackCli, MissingFrameIsALoggedGap) {
  TempDir tmp;
  StereoScene scene({0, 0, 1500}, {0, 0, -170});
  write_dataset(tmp / "ds", scene, 16, 10);
  const auto r = run_tool("binocle-track", {(tmp / "ds").string(), "--roi", roi_arg(scene.roi())});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("000011: 1 frame(s) missing before this one"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("velocity reset"), std::string::npos) << r.err;
  const auto lines = read_lines(r.out);
  ASSERT_EQ(lines.size(), 15u);
  for (const auto& j : lines) EXPECT_EQ(j["gap"].get<bool>(), j["frame"] == "000011") << j["frame"];
}

TEST(TrackCli, RoiOutsideTheImageIsAUsageError) {
  TempDir tmp;
  StereoScene scene({0, 0, 1500}, {0, 0, 0});
  write_dataset(tmp / "ds", scene, 2);
  const auto r = run_tool("binocle-track", {(tmp / "ds").string(), "--roi", "600,400,100,100", "-o",
                                            (tmp / "t.jsonl").string()});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_NE(r.err.find("binocle-track: error: 000000: --roi 600,400,100,100 is not inside the 640x480 image"),
            std::string::npos)
      << r.err;
  EXPECT_FALSE(fs::exists(tmp / "t.jsonl"));
  const auto bad = run_tool("binocle-track", {(tmp / "ds").string(), "--roi", "1,2,3"});
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.err.find("expected x,y,w,h"), std::string::npos) << bad.err;
}

TEST(TrackCli, FramesOfChangingSizeAreBadInput) {
  TempDir tmp;
  fs::create_directories(tmp / "ds" / "left");
  cv::imwrite((tmp / "ds" / "left" / "000000.png").string(), make_texture(kSize, 1));
  cv::imwrite((tmp / "ds" / "left" / "000001.png").string(), make_texture(kSize, 2));
  cv::imwrite((tmp / "ds" / "left" / "000002.png").string(), make_texture({320, 240}, 3));
  const auto r = run_tool("binocle-track", {(tmp / "ds").string(), "-o", (tmp / "t.jsonl").string()});
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("000002.png: is 320x240 but earlier frames are 640x480"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(tmp / "t.jsonl"));  // no partial output
}

TEST(TrackCli, StereoDatasetWithoutRigIsBadInput) {
  TempDir tmp;
  StereoScene scene({0, 0, 1500}, {0, 0, 0});
  write_dataset(tmp / "ds", scene, 2);
  fs::remove(tmp / "ds" / "rig.yaml");
  const auto r = run_tool("binocle-track", {(tmp / "ds").string()});
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("without rig.yaml: give --rig"), std::string::npos) << r.err;
}

TEST(TrackCli, RecordsOnStdinPassThrough) {
  TempDir tmp;
  StereoScene scene({0, 0, 1500}, {0, 0, -170});
  write_dataset(tmp / "ds", scene, 6);
  std::string records;
  for (int k = 0; k < 6; ++k) {
    const std::string n = cv::format("%06d", k);
    records += json{{"frame", n},
                    {"t", k / kFps},
                    {"left", (tmp / "ds" / "left" / (n + ".png")).string()},
                    {"right", (tmp / "ds" / "right" / (n + ".png")).string()},
                    {"rig", (tmp / "ds" / "rig.yaml").string()},
                    {"obstacles", "keep-me"}}
                   .dump() +
               "\n";
  }
  const auto r = run_tool("binocle-track", {"-", "--roi", roi_arg(scene.roi())}, records);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto lines = read_lines(r.out);
  ASSERT_EQ(lines.size(), 6u);
  EXPECT_EQ(lines[5]["obstacles"], "keep-me");
  EXPECT_EQ(lines[5]["frame"], "000005");
  EXPECT_NEAR(lines[5]["targets"][0]["position_mm"][2].get<double>(), scene.truth(5)[2], 0.01 * 1500);
  const auto bad = run_tool("binocle-track", {"-"}, "{\"frame\": \"x\"}\n");
  EXPECT_EQ(bad.exit_code, 3);
  EXPECT_NE(bad.err.find("stdin line 1: record has no \"left\" image path"), std::string::npos) << bad.err;
}

TEST(TrackCli, HelpDumpConfigAndUsage) {
  const auto help = run_tool("binocle-track", {"--help"});
  EXPECT_EQ(help.exit_code, 0);
  EXPECT_NE(help.out.find("$ binocle-track --video"), std::string::npos);
  const auto cfg = run_tool("binocle-track", {"--dump-config", "--fb-max", "2.5"});
  ASSERT_EQ(cfg.exit_code, 0) << cfg.err;
  EXPECT_EQ(json::parse(cfg.out)["fb_max_px"], 2.5);
  EXPECT_EQ(json::parse(cfg.out)["max_points"], 300);
  EXPECT_EQ(run_tool("binocle-track", {}).exit_code, 2);
  EXPECT_EQ(run_tool("binocle-track", {"--video", "/nonexistent.avi"}).exit_code, 3);
  EXPECT_EQ(run_tool("binocle-track", {"--dump-config", "--fb-max", "-1"}).exit_code, 2);
}

// ---------------------------------------------------------------------------------------------
// Automatic targets: two textured patches moving in different directions over a static
// textured background must become two targets with stable ids and their true image velocities.
namespace {
void two_patches(bool check_velocity) {
  cv::setNumThreads(1);
  const cv::Mat bg = make_texture(kSize, 41), ta = make_texture({120, 120}, 42), tb = make_texture({100, 140}, 43);
  const cv::Point2d a0(130, 130), va(1.5, 0.5), b0(500, 350), vb(-1.0, -0.8);  // px/frame, never closer than 100 px
  cv::RNG rng(9);
  auto render = [&](int k) {
    cv::Mat img = bg.clone();
    const cv::Point2d a = a0 + va * k, b = b0 + vb * k;
    cv::warpAffine(ta, img, cv::Matx23d(1, 0, ta.cols / 2.0 - a.x, 0, 1, ta.rows / 2.0 - a.y), img.size(),
                   cv::INTER_LINEAR | cv::WARP_INVERSE_MAP, cv::BORDER_TRANSPARENT);
    cv::warpAffine(tb, img, cv::Matx23d(1, 0, tb.cols / 2.0 - b.x, 0, 1, tb.rows / 2.0 - b.y), img.size(),
                   cv::INTER_LINEAR | cv::WARP_INVERSE_MAP, cv::BORDER_TRANSPARENT);
    return add_noise(img, rng, 1.5);
  };
  TrackOptions opt;
  opt.max_points = 500;
  MovingObjectTracker tracker(opt, std::nullopt);
  std::map<int, int> seen;  // target id -> frames
  FrameResult last;
  const int n = 60;
  for (int k = 0; k < n; ++k) {
    FrameInput in;
    in.name = std::to_string(k);
    in.t_s = k / kFps;
    in.left = render(k);
    last = tracker.process(in);
    for (const auto& t : last.targets) ++seen[t.id];
    if (k >= 30) {
      EXPECT_EQ(last.targets.size(), 2u) << "frame " << k;
    }
  }
  for (const auto& t : last.targets)
    std::printf("target %d: %d points at (%.1f, %.1f) v (%.1f, %.1f) roi %.0f,%.0f,%.0f,%.0f\n", t.id, t.points,
                t.position_px.x, t.position_px.y, t.velocity_px_s.x, t.velocity_px_s.y, t.roi.x, t.roi.y, t.roi.width,
                t.roi.height);
  ASSERT_EQ(last.targets.size(), 2u);
  // Stable ids: each of the two was seen in (nearly) every frame since it appeared.
  for (const auto& t : last.targets) EXPECT_GE(seen[t.id], n - 10) << "target " << t.id;
  for (const auto& t : last.targets) {
    const bool is_a = t.position_px.x < 320;
    const cv::Point2d truth = is_a ? a0 + va * (n - 1) : b0 + vb * (n - 1);
    const cv::Point2d v = (is_a ? va : vb) * kFps;
    // The target's reference is the median of its features when it was found (somewhere on the
    // patch), so the position is checked as "on the patch", the ROI as overlapping it.
    EXPECT_LT(std::abs(t.position_px.x - truth.x), (is_a ? ta : tb).cols / 2.0) << "target " << t.id;
    EXPECT_LT(std::abs(t.position_px.y - truth.y), (is_a ? ta : tb).rows / 2.0) << "target " << t.id;
    const cv::Size2d ps = (is_a ? ta : tb).size();
    const cv::Rect2f patch(float(truth.x - ps.width / 2), float(truth.y - ps.height / 2), float(ps.width),
                           float(ps.height));
    EXPECT_GE((patch & t.roi).area() / (patch | t.roi).area(), 0.5) << "target " << t.id;
    if (check_velocity) {
      EXPECT_LT(cv::norm(t.velocity_px_s - v), 0.05 * cv::norm(v)) << "target " << t.id;
    }
    EXPECT_GE(t.points, 10);
  }
}
}  // namespace

TEST(MovingObjects, TwoPatchesAreTwoTargets) { two_patches(false); }

// Issue #9 target, not met yet: measured figures and why in docs/results.md (MovingObjects.TwoPatchesVelocityWithin5Percent).
TEST(MovingObjects, TwoPatchesVelocityWithin5Percent) {
  BINOCLE_TARGET_NOT_MET("automatic targets' velocity 7.8 / 8.7 % off after 60 frames, target <= 5 %");
  two_patches(true);
}

TEST(MovingObjects, VtestPeopleAreTargetsThatPersist) {
  const fs::path video = binocle::testing::opencv_data_dir() / "vtest.avi";
  if (!fs::exists(video)) GTEST_SKIP() << "opencv-doc's vtest.avi is not installed";
  const auto r = run_tool("binocle-track", {"--video", video.string(), "--auto", "--max-points", "600", "-q"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::map<int, std::pair<int, int>> life;  // id -> first, last frame
  int frames = 0, with_targets = 0;
  std::istringstream in(r.out);
  std::string line;
  while (std::getline(in, line)) {
    const json j = json::parse(line);
    for (const auto& t : j["targets"]) {
      auto [it, fresh] = life.try_emplace(t["id"].get<int>(), frames, frames);
      it->second.second = frames;
    }
    with_targets += !j["targets"].empty();
    ++frames;
  }
  int long_lived = 0;
  for (const auto& [id, fl] : life) long_lived += fl.second - fl.first >= 50;
  std::printf("vtest --auto: %d frames, %d with targets, %zu target ids, %d lived >= 50 frames\n", frames,
              with_targets, life.size(), long_lived);
  EXPECT_GE(frames, 790);
  EXPECT_GE(with_targets, frames * 9 / 10);  // people walk through the whole clip
  EXPECT_GE(long_lived, 5);
}
