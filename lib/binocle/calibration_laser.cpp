// Laser-plane calibration: the laser line on the board, robust plane fits.
#include "binocle/calibration.hpp"

#include <algorithm>
#include <cmath>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include "binocle/run_context.hpp"
#include "binocle/error.hpp"
#include "binocle/stats.hpp"
#include "binocle/fit.hpp"
#include "binocle/io.hpp"
#include "binocle/image_size.hpp"

namespace binocle::calib {

bool LaserOptions::validate(std::string* why) const {
  auto fail = [&](const std::string& w) {
    if (why) *why = w;
    return false;
  };
  if (!board.validate(why)) return false;
  if (board.pattern != Pattern::chessboard) return fail("laser calibration needs a chessboard pattern");
  if (!(min_redness > 0 && min_redness < 255)) return fail("min_redness must be in (0, 255)");
  if (!(inlier_tol > 0)) return fail("inlier_tol must be positive");
  if (ransac_iterations < 1) return fail("ransac_iterations must be >= 1");
  if (min_poses < 2) return fail("min_poses must be >= 2 (one pose gives a line, not a plane)");
  return true;
}

json LaserOptions::to_json() const {
  return {{"board", board.to_json()},         {"min_redness", min_redness}, {"inlier_tol", inlier_tol},
          {"ransac_iterations", ransac_iterations}, {"seed", seed},          {"min_poses", min_poses}};
}

LaserView laser_view(const cv::Mat& image, const Rig& rig, const LaserOptions& o) {
  LaserView lv;
  if (image.channels() != 3) return lv;
  const Detection d = detect_board(image, o.board, DetectOptions{});
  if (!d.found) return lv;
  lv.board_found = true;
  const auto obj_all = o.board.object_points();
  std::vector<cv::Point3f> obj;
  for (int id : d.ids) obj.push_back(obj_all[size_t(id)]);
  cv::Mat rv, tv;
  cv::solvePnP(obj, d.points, cv::Mat(rig.left.K), rig.left.D, rv, tv);
  cv::Matx33d Rb;
  cv::Rodrigues(rv, Rb);
  const cv::Vec3d n(Rb(0, 2), Rb(1, 2), Rb(2, 2));
  const double dist = n.dot(cv::Vec3d(tv));
  // Only pixels inside the hull of the inner corners are surely on the board.
  std::vector<cv::Point> hull;
  std::vector<cv::Point> ip;
  for (const auto& p : d.points) ip.emplace_back(int(std::lround(p.x)), int(std::lround(p.y)));
  cv::convexHull(ip, hull);
  cv::Mat mask = cv::Mat::zeros(image.size(), CV_8U);
  cv::fillConvexPoly(mask, hull, cv::Scalar(255));
  std::vector<cv::Mat> ch;
  cv::split(image, ch);
  cv::Mat gb, red;
  cv::max(ch[0], ch[1], gb);
  cv::subtract(ch[2], gb, red, cv::noArray(), CV_32F);
  red.setTo(0, mask == 0);
  cv::Mat on = red >= o.min_redness;
  std::vector<cv::Point> lit;
  cv::findNonZero(on, lit);
  if (lit.size() < 10) return lv;
  // Line direction by PCA; sample across it (per column for a flat line, per row for a steep one).
  cv::Mat data(int(lit.size()), 2, CV_64F);
  for (int i = 0; i < data.rows; ++i) {
    data.at<double>(i, 0) = lit[size_t(i)].x;
    data.at<double>(i, 1) = lit[size_t(i)].y;
  }
  cv::PCA pca(data, cv::noArray(), cv::PCA::DATA_AS_ROW);
  const bool flat = std::abs(pca.eigenvectors.at<double>(0, 0)) > std::abs(pca.eigenvectors.at<double>(0, 1));
  const int lines = flat ? red.cols : red.rows, len = flat ? red.rows : red.cols;
  for (int a = 0; a < lines; ++a) {
    auto at = [&](int b) { return flat ? red.at<float>(b, a) : red.at<float>(a, b); };
    int best = -1;
    float bv = float(o.min_redness);
    for (int b = 0; b < len; ++b)
      if (at(b) >= bv) {
        bv = at(b);
        best = b;
      }
    if (best < 0) continue;
    // The whole lit run around the peak, not a fixed window: where the red channel clips (bright
    // line on white squares) the redness R - max(G, B) dips at the line's core, and a window
    // centred on one of the two flank peaks would pull the centre toward it.
    const float thr = 0.5f * float(o.min_redness);
    int lo = best, hi = best;
    while (lo > 0 && best - lo < 20 && at(lo - 1) >= thr) --lo;
    while (hi + 1 < len && hi - best < 20 && at(hi + 1) >= thr) ++hi;
    double sw = 0, sb = 0;
    bool inside = true;
    for (int b = lo - 1; b <= hi + 1; ++b) {
      if (b < 0 || b >= len) continue;
      const uchar m = flat ? mask.at<uchar>(b, a) : mask.at<uchar>(a, b);
      if (!m) inside = false;
      const double w = std::max(0.0f, at(b));
      sw += w;
      sb += w * b;
    }
    if (!inside || sw <= 0) continue;  // the profile must lie wholly on the board
    const double c = sb / sw;
    lv.pixels.push_back(flat ? cv::Point2d(a, c) : cv::Point2d(c, a));
  }
  const auto rays = undistort_to_normalized(rig.left, rig.model, lv.pixels);
  for (const auto& r : rays) {
    const cv::Vec3d ray(r.x, r.y, 1.0);
    const double den = n.dot(ray);
    if (std::abs(den) < 1e-9) continue;
    lv.points.emplace_back(ray * (dist / den));
  }
  return lv;
}

namespace {

cv::Vec4d plane_lsq(const std::vector<cv::Point3d>& pts) {
  const PlanePca f = *fit_plane_pca(pts);  // callers pass 3 points or more
  cv::Vec3d n = f.normal;
  double d = n.dot(f.centroid);
  if (d < 0) {
    n = -n;
    d = -d;
  }
  return {n[0], n[1], n[2], d};
}

double plane_dist(const cv::Vec4d& pl, const cv::Point3d& p) { return pl[0] * p.x + pl[1] * p.y + pl[2] * p.z - pl[3]; }

}  // namespace

PlaneFit fit_plane_robust(const std::vector<cv::Point3d>& pts, double tol, int iterations, uint64_t seed) {
  PlaneFit f;
  f.points = int(pts.size());
  if (pts.size() < 3) return f;
  cv::RNG rng(seed ? seed : 0x5eed);
  const double scale = [&] {
    double s = 0;
    for (const auto& p : pts) s = std::max(s, cv::norm(p - pts[0]));
    return s;
  }();
  cv::Vec4d best{0, 0, 0, 0};
  int best_count = -1;
  for (int it = 0; it < iterations; ++it) {
    const auto &a = pts[size_t(rng.uniform(0, int(pts.size())))], &b = pts[size_t(rng.uniform(0, int(pts.size())))],
               &c = pts[size_t(rng.uniform(0, int(pts.size())))];
    cv::Vec3d n = cv::Vec3d(b - a).cross(cv::Vec3d(c - a));
    const double nn = cv::norm(n);
    if (nn < 1e-6 * scale * scale) continue;  // degenerate (collinear) sample
    n *= 1.0 / nn;
    const cv::Vec4d pl(n[0], n[1], n[2], n.dot(cv::Vec3d(a)));
    int count = 0;
    for (const auto& p : pts) count += std::abs(plane_dist(pl, p)) < tol;
    if (count > best_count) {
      best_count = count;
      best = pl;
    }
  }
  if (best_count < 3) return f;
  cv::Vec4d pl = best;
  std::vector<cv::Point3d> in;
  for (int round = 0; round < 3; ++round) {
    in.clear();
    for (const auto& p : pts)
      if (std::abs(plane_dist(pl, p)) < tol) in.push_back(p);
    if (in.size() < 3) return f;
    pl = plane_lsq(in);
  }
  double ss = 0;
  for (const auto& p : in) ss += std::pow(plane_dist(pl, p), 2);
  f.plane = pl;
  f.inliers = int(in.size());
  f.rms = std::sqrt(ss / double(in.size()));
  return f;
}

LaserResult calibrate_laser(const std::vector<fs::path>& images, const Rig& rig, const LaserOptions& o,
                            Progress* progress) {
  std::string why;
  if (!o.validate(&why)) throw Error(ExitCode::usage, "invalid options: " + why);
  LaserResult res;
  std::vector<cv::Point3d> all;
  json views = json::array();
  int boards = 0, poses = 0;
  for (const auto& file : images) {
    LaserView lv;
    cv::Mat img;
    try {
      img = read_image(file, 1);
    } catch (const Error& e) {
      spdlog::warn("{}: skipped: unreadable", file.string());
    }
    if (!img.empty()) check_size(img.size(), rig.image_size, file.string(), "the rig says");
    if (!img.empty()) lv = laser_view(img, rig, o);
    if (progress) progress->tick();
    boards += lv.board_found;
    const bool used = lv.points.size() >= 10;
    poses += used;
    if (used) all.insert(all.end(), lv.points.begin(), lv.points.end());
    else if (lv.board_found) spdlog::warn("{}: no laser line found on the board", file.string());
    views.push_back({{"file", file.string()}, {"board_found", lv.board_found}, {"points", lv.points.size()}});
  }
  if (boards == 0)
    throw_bad_input(images.empty() ? "" : images.front().parent_path().string(),
                    "no chessboard of " + std::to_string(o.board.cols) + "x" + std::to_string(o.board.rows) +
                        " found in any image");
  if (poses < o.min_poses)
    throw_job_failed("the laser line was found on " + std::to_string(poses) + " board poses, at least " +
                     std::to_string(o.min_poses) + " needed (tilt or move the board between images)");
  res.fit = fit_plane_robust(all, o.inlier_tol, o.ransac_iterations, o.seed);
  if (res.fit.inliers < 3) throw_job_failed("no plane fits the laser points (all poses on one line?)");
  const auto& pl = res.fit.plane;
  res.report = {{"format", "binocle.laser_calibration/1"},
                {"plane", {pl[0], pl[1], pl[2], pl[3]}},
                {"points", res.fit.points},
                {"inliers", res.fit.inliers},
                {"rms", res.fit.rms},
                {"poses", poses},
                {"views", views},
                {"options", o.to_json()}};
  return res;
}

}  // namespace binocle::calib
