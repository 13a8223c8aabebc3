// detect's floor phases: the floor plane and the classes of the cells against it.
#include <algorithm>
#include <cmath>

#include "binocle/fit.hpp"
#include "binocle/obstacles_internal.hpp"
#include "binocle/stats.hpp"

namespace binocle::obstacles::detail {
namespace {

// Least-squares plane through points (PCA), oriented like `toward`.
std::optional<Plane> fit_plane(const std::vector<cv::Vec3d>& pts, const cv::Vec3d& toward) {
  const auto f = fit_plane_pca(pts);
  if (!f) return std::nullopt;
  const cv::Vec3d n = f->normal.dot(toward) < 0 ? -f->normal : f->normal;
  return Plane{n, n.dot(f->centroid)};
}

// Hole evidence (classify marks kNegative): a point deeper below the floor than its band and
// min(negative_depth_mm, negative_sigmas x its own height noise). With hole_median_rows, a mark stays
// only where the median of that margin over the +-rows valid cells of its column is positive too,
// i.e. where more than half of them are marked: an isolated noisy floor point or a one-row mismatch
// streak is not evidence, the step at a hole's lip stays where it is. Decided on the marks as
// classified, then cleared together.
void confirm_holes_by_column(Grid& g, int rows_half, std::vector<int>& cleared) {
  cleared.clear();
  const size_t n = g.cls.size();
  for (size_t i = 0; i < n; ++i) {
    if (g.cls[i] != kNegative) continue;
    const int row = g.row(int(i)), col = int(i) - row * g.cols;
    int valid = 0, marked = 0;
    for (int rr = std::max(0, row - rows_half); rr <= std::min(g.rows - 1, row + rows_half); ++rr) {
      const uint8_t c = g.cls[size_t(rr * g.cols + col)];
      valid += c != kInvalid;
      marked += c == kNegative;
    }
    if (valid < rows_half + 1 || 2 * marked <= valid) cleared.push_back(int(i));
  }
  for (int i : cleared) g.cls[size_t(i)] = kOther;
}

}  // namespace

// The floor: RANSAC over a sample of the valid cells (scored in disparity or by a band in mm, the
// mount's plane as the first hypothesis), refined by PCA on the inliers; else the mount's plane.
// Sets ctx.floor and ctx.sd, and the result's floor and disparity noise.
void find_floor(Context& ctx, const Rig& rig, const std::vector<int>& valid, Result& res) {
  const Options& o = ctx.o;
  const Grid& g = ctx.g;
  const std::optional<Plane> prior = floor_from_mount(rig);
  const cv::Vec3d prior_n = prior ? prior->n : cv::Vec3d(0, 1, 0);
  const double cos_tilt = std::cos(o.floor_max_tilt_deg / kDeg);
  // Inlier band: tol + 3 sigma_Z * tan(grazing) = tol + kb * Z * |n . X| (sigma_Z / Z = Z q32 sd / f).
  const double kb = 3.0 * g.q32 * o.disparity_noise_px / g.f;
  auto band = [&](const Plane& p, const cv::Vec3d& x) {
    return o.floor_tolerance_mm + kb * std::max(1.0, x[2]) * std::abs(p.n.dot(x));
  };
  if (o.remove_floor && valid.size() >= 3) {
    cv::RNG rng(o.seed ? o.seed : 0x9e3779b97f4a7c15ULL);
    std::vector<cv::Vec3d> sample;
    const size_t ns = std::min(valid.size(), size_t(o.ransac_samples));
    sample.reserve(ns);
    for (size_t k = 0; k < ns; ++k) {
      const size_t idx = ns == valid.size() ? k : size_t(rng.uniform(0, int(valid.size())));
      sample.emplace_back(g.X[size_t(valid[idx])]);
    }
    // Scoring runs ransac_iterations x ransac_samples times: flat float arrays, no branches.
    std::vector<float> sx(ns), sy(ns), sz(ns);
    for (size_t k = 0; k < ns; ++k) {
      sx[k] = float(sample[k][0]);
      sy[k] = float(sample[k][1]);
      sz[k] = float(std::max(1.0, sample[k][2]));
    }
    // Hypotheses are scored in disparity, where the matcher's noise is the same at every depth (a
    // band in mm lets far points, whose depth noise grows as Z^2, outvote the near floor): a point
    // at height h over the plane p is off the plane's disparity by f h / (B Z p.d), an inlier within
    // 3 disparity_noise_px.
    const double kd = 3.0 * o.disparity_noise_px * g.q32 / g.f;  // |h| <= kd Z p.d
    auto in_disparity = [&](const Plane& p, const cv::Vec3d& x) {
      return std::abs(p.height_above(x)) <= kd * std::max(1.0, x[2]) * p.d;
    };
    const float kdf = float(kd);
    // Far points (small disparities) fit any plane far below the camera: with the mount prior, the
    // camera height stays within a factor floor_max_height_ratio of the mount's.
    const bool by_disparity = o.floor_score == "disparity";
    auto height_ok = [&](const Plane& p) {
      return !by_disparity || !prior ||
             (p.d <= prior->d * o.floor_max_height_ratio && p.d * o.floor_max_height_ratio >= prior->d);
    };
    const float tol = float(o.floor_tolerance_mm), kbf = float(kb);
    auto score = [&](const Plane& p) {
      const float nx = float(p.n[0]), ny = float(p.n[1]), nz = float(p.n[2]), d = float(p.d);
      const float lim = kdf * d;
      int c = 0;
      if (by_disparity) {
        for (size_t k = 0; k < ns; ++k) {
          const float nd = nx * sx[k] + ny * sy[k] + nz * sz[k];
          c += std::fabs(d - nd) <= lim * sz[k] ? 1 : 0;
        }
      } else {
        for (size_t k = 0; k < ns; ++k) {
          const float nd = nx * sx[k] + ny * sy[k] + nz * sz[k];
          c += std::fabs(d - nd) <= tol + kbf * sz[k] * std::fabs(nd) ? 1 : 0;
        }
      }
      return c;
    };
    auto inlier = [&](const Plane& p, const cv::Vec3d& x) {
      return by_disparity ? in_disparity(p, x) : std::abs(p.height_above(x)) <= band(p, x);
    };
    std::optional<Plane> best;
    int best_score = -1;
    if (prior) {
      best = prior;
      best_score = score(*prior);
    }
    for (int it = 0; it < o.ransac_iterations; ++it) {
      const auto& a = sample[size_t(rng.uniform(0, int(ns)))];
      const auto& b = sample[size_t(rng.uniform(0, int(ns)))];
      const auto& cc = sample[size_t(rng.uniform(0, int(ns)))];
      cv::Vec3d nn = (b - a).cross(cc - a);
      const double len = cv::norm(nn);
      if (len < 1e-9) continue;
      nn *= 1.0 / len;
      if (nn.dot(prior_n) < 0) nn = -nn;
      if (nn.dot(prior_n) < cos_tilt) continue;
      const Plane p{nn, nn.dot(a)};
      if (p.d <= 0) continue;  // the camera must be above the floor
      if (!height_ok(p)) continue;
      const int s = score(p);
      if (s > best_score) {
        best_score = s;
        best = p;
      }
    }
    if (best) {
      for (int round = 0; round < 3; ++round) {
        std::vector<cv::Vec3d> in;
        for (const auto& x : sample)
          if (inlier(*best, x)) in.push_back(x);
        auto refined = fit_plane(in, prior_n);
        if (!refined || refined->d <= 0 || refined->n.dot(prior_n) < cos_tilt || !height_ok(*refined)) break;
        best = refined;
        best_score = int(in.size());
      }
    }
    if (best && best_score >= std::max(3.0, o.min_floor_fraction * double(ns))) {
      ctx.floor = best;
      res.floor_source = "ransac";
      // The disparity noise, measured: the floor inliers' disparity residuals from the plane
      // (linearized, dd/dZ = -f / (B Z^2) by the rig's Q), their robust scale (1.4826 MAD).
      std::vector<double> r;
      for (const auto& x : sample) {
        if (std::abs(best->height_above(x)) > band(*best, x) || x[2] <= 0) continue;
        const double nr = best->n.dot(x) / x[2];  // n . ray
        if (nr <= 1e-9) continue;
        r.push_back((x[2] - best->d / nr) * g.f / (g.q32 * x[2] * x[2]));
      }
      if (r.size() >= 30) {
        res.disparity_sigma_px = mad_sigma(std::move(r));
        res.disparity_sigma_source = "floor";
      }
    } else if (prior) {
      ctx.floor = prior;
      res.floor_source = "mount";
    }
  } else if (o.remove_floor && prior) {
    ctx.floor = prior;
    res.floor_source = "mount";
  }
  res.floor = ctx.floor;
  if (res.disparity_sigma_source != "floor") res.disparity_sigma_px = o.disparity_noise_px;
  ctx.sd = res.disparity_sigma_px;
}

int classify_cells(const Context& ctx, Workspace& ws) {
  const Options& o = ctx.o;
  Grid& g = ws.g;
  const std::vector<int>& valid = ws.valid;
  const size_t n = size_t(g.cols) * size_t(g.rows);
  const double kb = floor_band_k(o, g);
  int floor_count = 0;
  if (ctx.floor) {
    // Locals: the class stores (bytes) could alias the plane and options, reloaded at every cell.
    const Plane floor = *ctx.floor;
    const double tol = o.floor_tolerance_mm, min_h = o.min_obstacle_height_mm, max_h = o.max_obstacle_height_mm,
                 neg_h = o.negative_depth_mm;
    const bool negative = o.detect_negative;
    // negative_sigmas x a point's height sigma = ks * Z * |n . X| (sigma_h = Z |n . X| q32 sd / f).
    const double ks = o.negative_sigmas * std::abs(g.q32) * ctx.sd / g.f;
    const cv::Vec3f* X = g.X.data();
    uint8_t* cls = g.cls.data();
    for (int i : valid) {
      const cv::Vec3d x(X[size_t(i)]);
      const double h = floor.height_above(x);
      const double b = tol + kb * std::max(1.0, x[2]) * std::abs(floor.n.dot(x));  // band(floor, x)
      if (std::abs(h) <= b) {
        cls[size_t(i)] = kFloor;
        ++floor_count;
      } else if (h > std::max(b, min_h) && h < max_h) {
        cls[size_t(i)] = kObstacle;
      } else if (negative && h < -std::max(b, ks > 0 ? std::min(neg_h, ks * std::max(1.0, x[2]) * std::abs(floor.n.dot(x)))
                                                     : neg_h)) {
        cls[size_t(i)] = kNegative;
      }
    }
    if (negative && o.hole_median_rows > 0) confirm_holes_by_column(g, o.hole_median_rows, ws.cleared);
  } else {
    for (int i : valid) g.cls[size_t(i)] = kObstacle;
  }
  if (ctx.floor && o.detect_negative && o.missing_floor_is_negative) {
    for (size_t i = 0; i < n; ++i) {
      if (g.cls[i] != kInvalid) continue;
      const auto hit = floor_hit(g, *ctx.floor, int(i));
      if (hit && (*hit)[2] >= o.min_range_mm && (*hit)[2] <= o.max_range_mm) g.cls[i] = kMissing;
    }
  }
  return floor_count;
}

}  // namespace binocle::obstacles::detail
