#include "binocle/laser_measure.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <numeric>

#include "binocle/door_profile.hpp"
#include "binocle/error.hpp"
#include "binocle/stats.hpp"
#include "binocle/union_find.hpp"

namespace binocle::laser {
namespace {

constexpr double kDeg = 180.0 / M_PI;
constexpr double kMinPlateauDepthMm = 30;  // a step's tread (or top) this deep at least
constexpr double kCornerClearMm = 10;      // front-face points this far from a jamb's corner at least
// A band measures a jamb when its deepest point lies kRevealSigmas robust sigmas of the front faces'
// points behind its deepest front point (else it saw the front face only); the sigma needs
// kMinFrontPoints of them.
constexpr double kRevealSigmas = 4;
constexpr size_t kMinFrontPoints = 5;


// Floor-aligned coordinates of a point: lateral (right), forward, height above the floor.
struct Frame {
  std::optional<obstacles::Plane> floor;
  cv::Vec3d up{0, -1, 0}, fwd{0, 0, 1}, right{1, 0, 0};
  explicit Frame(const std::optional<obstacles::Plane>& f) : floor(f) {
    if (!f) return;
    up = -f->n;
    const cv::Vec3d ez(0, 0, 1);
    fwd = ez - up * ez.dot(up);
    fwd *= 1.0 / std::max(1e-9, cv::norm(fwd));
    right = fwd.cross(up);
  }
  double lat(const cv::Vec3d& x) const { return x.dot(right); }
  double fw(const cv::Vec3d& x) const { return floor ? x.dot(fwd) : x[2]; }
  double height(const cv::Vec3d& x) const { return floor ? floor->height_above(x) : -x[1]; }
};

std::optional<obstacles::Plane> fit_floor(const std::vector<LaserPoint>& pts, const Options& o,
                                          const std::optional<obstacles::Plane>& prior, int* inliers) {
  *inliers = 0;
  if (pts.size() < 3) return std::nullopt;
  const cv::Vec3d pn = prior ? prior->n : cv::Vec3d(0, 1, 0);
  const double cos_tilt = std::cos((prior ? std::min(o.floor_max_tilt_deg, o.floor_max_mount_tilt_deg) : o.floor_max_tilt_deg) / kDeg);
  cv::RNG rng(o.seed ? o.seed : 0x51ed270b27a3ULL);
  auto count = [&](const obstacles::Plane& p) {
    int c = 0;
    for (const auto& q : pts) c += std::abs(p.height_above(q.X)) <= o.floor_tolerance_mm;
    return c;
  };
  std::optional<obstacles::Plane> best;
  int best_n = -1;
  if (prior) {
    best = prior;
    best_n = count(*prior);
  }
  const int n = int(pts.size());
  for (int it = 0; it < o.ransac_iterations; ++it) {
    const auto& a = pts[size_t(rng.uniform(0, n))].X;
    const auto& b = pts[size_t(rng.uniform(0, n))].X;
    const auto& c = pts[size_t(rng.uniform(0, n))].X;
    cv::Vec3d nn = (b - a).cross(c - a);
    const double len = cv::norm(nn);
    if (len < 1e-9) continue;
    nn *= 1.0 / len;
    if (nn.dot(pn) < 0) nn = -nn;
    if (nn.dot(pn) < cos_tilt) continue;
    const obstacles::Plane p{nn, nn.dot(a)};
    if (p.d <= 0 || (prior && std::abs(p.d - prior->d) > o.floor_max_offset_mm)) continue;
    const int s = count(p);
    if (s > best_n) {
      best_n = s;
      best = p;
    }
  }
  if (!best) return std::nullopt;
  // Least squares on the inliers.
  for (int round = 0; round < 2; ++round) {
    std::vector<cv::Vec3d> in;
    for (const auto& q : pts)
      if (std::abs(best->height_above(q.X)) <= o.floor_tolerance_mm) in.push_back(q.X);
    if (in.size() < 3) break;
    cv::Vec3d c(0, 0, 0);
    for (const auto& x : in) c += x;
    c *= 1.0 / double(in.size());
    cv::Matx33d cov = cv::Matx33d::zeros();
    for (const auto& x : in) cov += (x - c) * (x - c).t();
    cv::Mat evals, evecs;
    cv::eigen(cv::Mat(cov), evals, evecs);
    cv::Vec3d nn(evecs.at<double>(2, 0), evecs.at<double>(2, 1), evecs.at<double>(2, 2));
    if (nn.dot(pn) < 0) nn = -nn;
    // A line of points (one stripe, or a few stripes side by side) leaves the plane poorly
    // determined about its axis: keep the prior's normal and refit d only.
    const double spread = std::sqrt(std::max(0.0, evals.at<double>(1)) / double(in.size()));  // sd, mm
    if (prior && spread < o.floor_min_spread_mm) {
      best->n = prior->n;
      best->d = best->n.dot(c);
      break;
    }
    // A degenerate line without a prior, or a fit tilted past the limit: keep the RANSAC plane.
    if (evals.at<double>(1) < 1e-6 * std::max(1.0, evals.at<double>(0)) || nn.dot(pn) < cos_tilt) {
      best->d = best->n.dot(c);
      break;
    }
    best = obstacles::Plane{nn, nn.dot(c)};
    best_n = int(in.size());
  }
  // The refit may not leave the mount's height either (a line's points on a wall can pull it).
  if (prior && std::abs(best->d - prior->d) > o.floor_max_offset_mm) return std::nullopt;
  *inliers = best_n;
  return best;
}

// The standard error of the median of v from its scatter: √(π/2) × robust sigma / √n; NaN below 2 values.
double median_sigma(const std::vector<double>& v) {
  if (v.size() < 2) return std::numeric_limits<double>::quiet_NaN();
  const double m = upper_median(v);
  std::vector<double> r;
  for (double x : v) r.push_back(x - m);
  return std::sqrt(0.5 * M_PI / double(v.size())) * robust_sigma(r);
}

struct Run {
  std::vector<size_t> idx;  // into the band's sorted list
  double s0 = 0, s1 = 0, fmin = 0, f_first = 0, f_last = 0;
};

}  // namespace

std::vector<LaserPoint> points_from_json(const json& record, const std::string& name) {
  if (!record.is_object() || !record.contains("points3d"))
    throw_bad_input(name, "no `points3d` list (expected [[X, Y, Z, stripe_id], ...] in mm)");
  const json& arr = record["points3d"];
  if (!arr.is_array()) throw_bad_input(name, "`points3d` must be a list");
  std::vector<LaserPoint> pts;
  pts.reserve(arr.size());
  for (size_t k = 0; k < arr.size(); ++k) {
    const json& p = arr[k];
    if (!p.is_array() || p.size() < 3 || p.size() > 4)
      throw_bad_input(name, "points3d[" + std::to_string(k) + "] must be [X, Y, Z] or [X, Y, Z, stripe_id]");
    LaserPoint lp;
    for (int c = 0; c < int(p.size()); ++c)
      if (!p[size_t(c)].is_number())
        throw_bad_input(name, "points3d[" + std::to_string(k) + "] has a non-number");
    lp.X = {p[0].get<double>(), p[1].get<double>(), p[2].get<double>()};
    if (!std::isfinite(lp.X[0]) || !std::isfinite(lp.X[1]) || !std::isfinite(lp.X[2]))
      throw_bad_input(name, "points3d[" + std::to_string(k) + "] is not finite");
    if (p.size() == 4) lp.stripe = int(p[3].get<double>());
    pts.push_back(lp);
  }
  if (pts.empty()) throw_bad_input(name, "empty point set (`points3d` has no points)");
  return pts;
}

double jamb_thickness_mm(const cv::Vec3d& front, const cv::Vec3d& back) { return std::abs(front[2] - back[2]); }

bool Options::validate(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!(jump_mm > 0)) return fail("jump_mm must be > 0");
  if (!(gap_mm > 0)) return fail("gap_mm must be > 0");
  if (!(floor_tolerance_mm > 0)) return fail("floor_tolerance_mm must be > 0");
  if (!(floor_max_tilt_deg > 0 && floor_max_tilt_deg < 90)) return fail("floor_max_tilt_deg must be in (0, 90)");
  if (!(min_floor_fraction >= 0 && min_floor_fraction <= 1)) return fail("min_floor_fraction must be in [0, 1]");
  if (ransac_iterations < 1) return fail("ransac_iterations must be >= 1");
  if (!(floor_min_spread_mm >= 0)) return fail("floor_min_spread_mm must be >= 0");
  if (!(cluster_radius_mm > 0)) return fail("cluster_radius_mm must be > 0");
  if (min_cluster_points < 1) return fail("min_cluster_points must be >= 1");
  if (!(band_mm > 0)) return fail("band_mm must be > 0");
  if (!(jamb_max_width_mm > 0)) return fail("jamb_max_width_mm must be > 0");
  if (!(door_min_width_mm > 0 && door_max_width_mm > door_min_width_mm))
    return fail("door_max_width_mm must exceed door_min_width_mm > 0");
  if (!(clear_mm > 0)) return fail("clear_mm must be > 0");
  if (min_door_bands < 1) return fail("min_door_bands must be >= 1");
  if (!(profile_max_yaw_deg > 0 && profile_max_yaw_deg < 80)) return fail("profile_max_yaw_deg must be in (0, 80)");
  if (profile_min_side_points < 1) return fail("profile_min_side_points must be >= 1");
  if (!(profile_inlier_sigmas > 0)) return fail("profile_inlier_sigmas must be > 0");
  if (!(profile_max_jamb_mm > 0)) return fail("profile_max_jamb_mm must be > 0");
  if (!(floor_max_offset_mm > 0)) return fail("floor_max_offset_mm must be > 0");
  if (!(floor_max_mount_tilt_deg > 0 && floor_max_mount_tilt_deg < 90)) return fail("floor_max_mount_tilt_deg must be in (0, 90)");
  if (!(min_step_mm > 0 && max_step_height_mm >= 0)) return fail("min_step_mm > 0 and max_step_height_mm >= 0");
  if (min_plateau_points < 1) return fail("min_plateau_points must be >= 1");
  return true;
}

json Options::to_json() const { return json(*this); }

json Door::to_json() const {
  auto mm = [](double v) { return std::isfinite(v) ? json(v) : json(); };
  auto reason = [](const std::string& r) { return r.empty() ? json() : json(r); };
  json j{{"jamb_thickness_mm", {mm(jamb_thickness_mm[0]), mm(jamb_thickness_mm[1])}},
         {"jamb_thickness_sigma_mm", {mm(jamb_thickness_sigma_mm[0]), mm(jamb_thickness_sigma_mm[1])}},
         {"jamb_thickness_reason", {reason(jamb_reason[0]), reason(jamb_reason[1])}},
         {"jamb_bands", {jamb_bands[0], jamb_bands[1]}},
         {"gap_mm", gap_mm}, {"gap_sigma_mm", mm(gap_sigma_mm)}, {"open", open}, {"distance_mm", distance_mm},
         {"lateral_mm", lateral_mm}, {"bands", bands}, {"detection", detection}, {"noise_mm", mm(noise_mm)},
         {"jamb_method", jamb_method}, {"jamb_edges", jamb_edges.is_null() ? json::array() : jamb_edges}};
  if (detection == "profile") {
    j["wall_points"] = wall_points;
    j["open_evidence"] = open_evidence;
  }
  return j;
}

json Step::to_json() const {
  return json{{"height_mm", height_mm},
              {"height_sigma_mm", std::isfinite(height_sigma_mm) ? json(height_sigma_mm) : json()},
              {"distance_mm", distance_mm}, {"up", up},
              {"traversable", traversable}, {"stripe", stripe}};
}

json Result::to_json() const {
  json j;
  json fl = nullptr;
  if (floor) {
    fl = floor->to_json();
    fl["source"] = floor_source;
  }
  j["floor"] = fl;
  json d = json::array();
  for (const auto& x : discontinuities)
    d.push_back({{"stripe", x.stripe},
                 {"before_mm", {x.before[0], x.before[1], x.before[2]}},
                 {"after_mm", {x.after[0], x.after[1], x.after[2]}},
                 {"jump_mm", x.jump_mm}});
  j["discontinuities"] = d;
  json obs = json::array();
  for (const auto& o : obstacles) {
    json oj = o.to_json();
    oj.erase("bbox");
    obs.push_back(oj);
  }
  j["obstacles"] = obs;
  j["door"] = door ? door->to_json() : json(nullptr);
  if (!door) j["door_reason"] = floor ? (door_reason.empty() ? "no door" : door_reason) : "no floor";
  j["step"] = step ? step->to_json() : json(nullptr);
  return j;
}

Result analyze(const std::vector<LaserPoint>& pts, const Options& o,
               const std::optional<obstacles::Plane>& prior) {
  std::string why;
  if (!o.validate(&why)) throw Error(ExitCode::usage, "bad options: " + why);
  Result res;
  if (pts.empty()) {  // a frame whose lasers lit nothing: no obstacle, the floor from the mount
    res.floor = prior;
    res.floor_source = prior ? "mount" : "none";
    return res;
  }
  int inliers = 0;
  auto fl = fit_floor(pts, o, prior, &inliers);
  if (fl && inliers >= std::max(3.0, o.min_floor_fraction * double(pts.size()))) {
    res.floor = fl;
    res.floor_source = "ransac";
  } else if (prior) {
    res.floor = prior;
    res.floor_source = "mount";
  }
  const Frame fr(res.floor);
  auto on_floor = [&](const cv::Vec3d& x) { return res.floor && std::abs(fr.height(x)) <= o.floor_tolerance_mm; };

  // --- per stripe: order along the stripe, discontinuities, steps ---
  std::map<int, std::vector<size_t>> stripes;
  for (size_t i = 0; i < pts.size(); ++i) stripes[pts[i].stripe].push_back(i);
  for (auto& [id, idx] : stripes) {
    if (idx.size() < 2) continue;
    // Principal direction of the stripe.
    cv::Vec3d c(0, 0, 0);
    for (size_t i : idx) c += pts[i].X;
    c *= 1.0 / double(idx.size());
    cv::Matx33d cov = cv::Matx33d::zeros();
    for (size_t i : idx) cov += (pts[i].X - c) * (pts[i].X - c).t();
    cv::Mat evals, evecs;
    cv::eigen(cv::Mat(cov), evals, evecs);
    const cv::Vec3d axis(evecs.at<double>(0, 0), evecs.at<double>(0, 1), evecs.at<double>(0, 2));
    std::sort(idx.begin(), idx.end(), [&](size_t a, size_t b) { return pts[a].X.dot(axis) < pts[b].X.dot(axis); });
    for (size_t k = 1; k < idx.size(); ++k) {
      const auto &a = pts[idx[k - 1]].X, &b = pts[idx[k]].X;
      if (std::abs(a[2] - b[2]) > o.jump_mm && res.discontinuities.size() < 10000)
        res.discontinuities.push_back({id, a, b, std::abs(a[2] - b[2])});
    }
    // Step: a stripe that starts on the floor (nearest end) and rises (or drops) to a plateau.
    if (!res.floor) continue;
    std::vector<size_t> ord = idx;
    std::sort(ord.begin(), ord.end(), [&](size_t a, size_t b) { return fr.fw(pts[a].X) < fr.fw(pts[b].X); });
    size_t k = 0;
    while (k < ord.size() && on_floor(pts[ord[k]].X)) ++k;
    if (k < 3 || k >= ord.size()) continue;
    std::vector<double> floor_h;
    for (size_t j = 0; j < k; ++j) floor_h.push_back(fr.height(pts[ord[j]].X));
    // The plateau: the first run after the riser of at least min_plateau_points neighbours over
    // at least kMinPlateauDepthMm whose heights stay within half the floor band of the run's
    // median (a horizontal surface, as noisy as the floor), at least min_step_mm off the floor.
    // Against the run's level, not the previous point: neighbour differences of noisy stereo
    // points split a tread into pieces too short to count. A run too short to be a plateau (riser
    // points, a piece of tread) does not end the search.
    const double tol = std::max(1.0, 0.5 * o.floor_tolerance_mm);
    std::vector<double> plateau, run, plateau_f, run_f;
    double run_f0 = 0, run_f1 = 0;
    const double base = upper_median(floor_h);
    for (size_t j = k; j <= ord.size(); ++j) {
      const bool end = j == ord.size();
      const double h = end ? 0 : fr.height(pts[ord[j]].X);
      const bool cont = !end && !run.empty() && std::abs(h - upper_median(run)) <= tol;
      if (!cont) {
        if (int(run.size()) >= o.min_plateau_points && run_f1 - run_f0 >= kMinPlateauDepthMm &&
            std::abs(upper_median(run) - base) >= o.min_step_mm) {
          plateau = run;
          plateau_f = run_f;
          break;
        }
        run.clear();
        run_f.clear();
        if (!end) run_f0 = fr.fw(pts[ord[j]].X);
      }
      if (!end) {
        run.push_back(h);
        run_f1 = fr.fw(pts[ord[j]].X);
        run_f.push_back(run_f1);
      }
    }
    if (plateau.empty()) continue;
    // The floor's level under the plateau: a line h(forward) through this stripe's floor points,
    // there. A fitted floor plane tilted by a few tenths of a degree (far stereo points) would
    // otherwise bias the height by tilt x (distance from the floor points' middle).
    double level = base;
    // ±1σ of the height: the tread's median (its scatter, √(π/2) σ/√n) and the floor's level
    // there (the residuals about the floor points' line, propagated to the plateau).
    double level_var = 0;
    {
      double n = 0, sf = 0, sh = 0, sff = 0, sfh = 0;
      for (size_t j = 0; j < k; ++j) {
        const double f = fr.fw(pts[ord[j]].X), hh = floor_h[j];
        n += 1, sf += f, sh += hh, sff += f * f, sfh += f * hh;
      }
      const double var = sff / n - (sf / n) * (sf / n);
      const double fp = upper_median(plateau_f);
      double slope = 0, mean = base;
      if (k >= 5 && var > 50.0 * 50.0) {
        slope = (sfh / n - (sf / n) * (sh / n)) / var;
        mean = sh / n;
        level = mean + slope * (fp - sf / n);
      }
      std::vector<double> res;
      for (size_t j = 0; j < k; ++j) res.push_back(floor_h[j] - (mean + slope * (fr.fw(pts[ord[j]].X) - sf / n)));
      const double sg = robust_sigma(res);
      level_var = sg * sg * (1 / n + (slope != 0 ? (fp - sf / n) * (fp - sf / n) / (n * var) : 0));
    }
    const double h = upper_median(plateau) - level;
    double plateau_var = 0;
    {
      const double m = upper_median(plateau);
      std::vector<double> res;
      for (double v : plateau) res.push_back(v - m);
      const double sg = robust_sigma(res);
      plateau_var = 0.5 * M_PI * sg * sg / double(plateau.size());
    }
    if (std::abs(h) < o.min_step_mm || std::abs(h) > 600) continue;
    Step st;
    st.height_mm = std::abs(h);
    st.height_sigma_mm = std::sqrt(level_var + plateau_var);
    st.up = h > 0;
    st.distance_mm = pts[ord[k]].X[2];
    st.traversable = st.height_mm <= o.max_step_height_mm;
    st.stripe = id;
    if (!res.step || st.distance_mm < res.step->distance_mm) res.step = st;
  }

  // --- obstacle clusters above the floor (seed 000's hypothesis, seed 004's measurements) ---
  std::vector<size_t> obst;
  for (size_t i = 0; i < pts.size(); ++i)
    if (!res.floor || fr.height(pts[i].X) > o.min_obstacle_height_mm) obst.push_back(i);
  {
    std::sort(obst.begin(), obst.end(), [&](size_t a, size_t b) { return pts[a].X[0] < pts[b].X[0]; });
    std::vector<int> parent;
    UnionFind uf(parent, obst.size());
    const double r2 = o.cluster_radius_mm * o.cluster_radius_mm;
    for (size_t a = 0; a < obst.size(); ++a)
      for (size_t b = a + 1; b < obst.size() && pts[obst[b]].X[0] - pts[obst[a]].X[0] <= o.cluster_radius_mm; ++b) {
        const cv::Vec3d dlt = pts[obst[a]].X - pts[obst[b]].X;
        if (dlt.dot(dlt) <= r2) uf.unite(int(a), int(b));
      }
    std::map<int, std::vector<size_t>> groups;
    for (size_t a = 0; a < obst.size(); ++a) groups[uf.find(int(a))].push_back(obst[a]);
    for (const auto& [root, g] : groups) {
      if (int(g.size()) < o.min_cluster_points) continue;
      obstacles::Obstacle ob;
      cv::Vec3d sum(0, 0, 0);
      double zmin = 1e18, smin = 1e18, smax = -1e18, hmax = -1e18, hmin = 1e18;
      cv::Vec3d nearest;
      for (size_t i : g) {
        const cv::Vec3d& x = pts[i].X;
        sum += x;
        if (x[2] < zmin) {
          zmin = x[2];
          nearest = x;
        }
        smin = std::min(smin, fr.lat(x));
        smax = std::max(smax, fr.lat(x));
        hmax = std::max(hmax, fr.height(x));
        hmin = std::min(hmin, fr.height(x));
      }
      ob.centroid_mm = sum * (1.0 / double(g.size()));
      ob.distance_mm = zmin;
      ob.range_mm = std::hypot(fr.lat(nearest), fr.fw(nearest));
      ob.bearing_deg = std::atan2(fr.lat(ob.centroid_mm), fr.fw(ob.centroid_mm)) * kDeg;
      ob.width_mm = smax - smin;
      ob.height_mm = res.floor ? hmax : hmax - hmin;
      ob.points = int(g.size());
      ob.confidence = std::min(1.0, double(g.size()) / (4.0 * o.min_cluster_points));
      res.obstacles.push_back(ob);
    }
    std::sort(res.obstacles.begin(), res.obstacles.end(),
              [](const auto& a, const auto& b) { return a.distance_mm < b.distance_mm; });
    for (size_t k = 0; k < res.obstacles.size(); ++k) res.obstacles[k].id = int(k) + 1;
  }

  // --- door frame: per height band, two jamb runs around a clear (or recessed) opening ---
  std::map<long, std::vector<size_t>> bands;
  for (size_t i = 0; i < pts.size(); ++i) {
    if (on_floor(pts[i].X)) continue;
    bands[long(std::floor(fr.height(pts[i].X) / o.band_mm))].push_back(i);
  }
  // One jamb as a band saw it. thickness: front face (nearest) to back edge (beside the opening),
  // the depth span of the points within jamb_max_width_mm of the corner (NaN below two). front: the
  // median depth of the jamb's (and its wall's) points away from the corner (NaN: none), offsets:
  // theirs from it. reveal: how far the deepest point lies behind the deepest front point, the inner
  // face's depth where the band saw it, noise otherwise (NaN without front points).
  struct BandJamb {
    double thickness, front;
    std::vector<double> offsets;
    double reveal;
  };
  struct BandDoor {
    double center, gap, front;
    bool open;
    std::array<double, 2> edge;      // inner faces' lateral, left and right
    std::array<BandJamb, 2> jambs;  // left, right
  };
  std::vector<BandDoor> found;
  for (auto& band : bands) {  // not a structured binding: lambdas below capture idx (clang < 16)
    auto& idx = band.second;
    if (idx.size() < 6) continue;
    // In viewing-angle order (image column order): surfaces along the line of sight, like a
    // jamb's inner face, stay in sequence, unlike in lateral order.
    auto angle = [&](size_t i) { return fr.lat(pts[i].X) / std::max(1e-6, fr.fw(pts[i].X)); };
    std::sort(idx.begin(), idx.end(), [&](size_t a, size_t c) { return angle(a) < angle(c); });
    std::vector<Run> runs;
    double s_last = 0;
    for (size_t k = 0; k < idx.size(); ++k) {
      const cv::Vec3d& x = pts[idx[k]].X;
      const double s = fr.lat(x), f = fr.fw(x);
      const bool brk = k == 0 || std::abs(f - runs.back().f_last) > o.jump_mm || std::abs(s - s_last) > o.gap_mm;
      s_last = s;
      if (brk) {
        runs.push_back({});
        runs.back().s0 = runs.back().s1 = s;
        runs.back().fmin = f;
        runs.back().f_first = f;
      }
      Run& r = runs.back();
      r.idx.push_back(k);
      r.s0 = std::min(r.s0, s);
      r.s1 = std::max(r.s1, s);
      r.fmin = std::min(r.fmin, f);
      r.f_last = f;
    }
    double best_w = -1;
    BandDoor bd{};
    for (size_t l = 0; l < runs.size(); ++l)
      for (size_t r = l + 1; r < runs.size(); ++r) {
        const double w = runs[r].s0 - runs[l].s1;
        if (w < o.door_min_width_mm || w > o.door_max_width_mm || w <= best_w) continue;
        if (std::abs(runs[l].fmin - runs[r].fmin) > o.clear_mm) continue;
        const double edge = std::max(runs[l].f_last, runs[r].f_first);
        bool recessed = true, open = true;
        for (size_t m = l + 1; m < r && recessed; ++m) {
          recessed = runs[m].fmin > edge + o.jump_mm;
          open = open && runs[m].fmin > std::min(runs[l].fmin, runs[r].fmin) + o.clear_mm;
        }
        if (!recessed) continue;
        auto jamb = [&](const Run& run, bool left) {
          constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
          double fmin = 1e18, fmax = -1e18;
          int n = 0;
          std::vector<double> f;
          const double edge_s = left ? run.s1 : run.s0;
          for (size_t k : run.idx) {
            const cv::Vec3d& x = pts[idx[k]].X;
            const double lat = fr.lat(x), fw = fr.fw(x);
            if (std::abs(lat - edge_s) <= o.jamb_max_width_mm) {
              fmin = std::min(fmin, fw);
              fmax = std::max(fmax, fw);
              ++n;
            }
            const double off = left ? edge_s - lat : lat - edge_s;
            if (off > kCornerClearMm && off <= o.jamb_max_width_mm) f.push_back(fw);
          }
          BandJamb j{n >= 2 ? fmax - fmin : kNaN, upper_median(f), f, kNaN};
          if (!f.empty()) j.reveal = fmax - *std::max_element(f.begin(), f.end());
          for (double& v : j.offsets) v -= j.front;
          return j;
        };
        best_w = w;
        bd = {0.5 * (runs[l].s1 + runs[r].s0), w, 0.5 * (runs[l].fmin + runs[r].fmin), open,
              {runs[l].s1, runs[r].s0}, {jamb(runs[l], true), jamb(runs[r], false)}};
      }
    if (best_w > 0) found.push_back(bd);
  }
  if (!found.empty()) {
    // The largest group of bands agreeing on the opening's centre.
    size_t best_i = 0, best_n = 0;
    for (size_t i = 0; i < found.size(); ++i) {
      size_t c = 0;
      for (const auto& f : found) c += std::abs(f.center - found[i].center) < 50;
      if (c > best_n) {
        best_n = c;
        best_i = i;
      }
    }
    if (int(best_n) >= o.min_door_bands) {
      std::vector<const BandDoor*> agree;
      for (const auto& f : found)
        if (std::abs(f.center - found[best_i].center) < 50) agree.push_back(&f);
      std::vector<double> gap, front, center;
      int open_n = 0;
      for (const BandDoor* f : agree) {
        gap.push_back(f->gap);
        front.push_back(f->front);
        center.push_back(f->center);
        open_n += f->open;
      }
      Door d;
      d.gap_mm = upper_median(gap);
      d.distance_mm = upper_median(front);
      d.lateral_mm = upper_median(center);
      d.open = 2 * open_n > int(gap.size());
      d.bands = int(gap.size());
      d.gap_sigma_mm = median_sigma(gap);
      for (size_t side = 0; side < 2; ++side) {
        // A band that saw a jamb's front face alone spans that face's noise: its thickness counts
        // only when its deepest point lies behind its deepest front point by more than the front
        // faces' scatter allows (kRevealSigmas, pooled over the bands: 1.4826 MAD of the front
        // points' offsets from their band's median; none without kMinFrontPoints in all).
        std::vector<double> scatter, thickness, edge, front_face;
        for (const BandDoor* f : agree)
          for (double v : f->jambs[side].offsets) scatter.push_back(std::abs(v));
        const double sigma =
            scatter.size() >= kMinFrontPoints ? kMadToSigma * upper_median(scatter) : std::numeric_limits<double>::quiet_NaN();
        for (const BandDoor* f : agree) {
          const BandJamb& j = f->jambs[side];
          edge.push_back(f->edge[side]);
          if (std::isfinite(j.front)) front_face.push_back(j.front);
          if (std::isfinite(j.thickness) && j.reveal > kRevealSigmas * sigma) thickness.push_back(j.thickness);
        }
        d.jamb_thickness_mm[side] = upper_median(thickness);  // NaN for a jamb no band measured
        d.jamb_bands[side] = int(thickness.size());
        d.jamb_thickness_sigma_mm[side] = median_sigma(thickness);
        if (thickness.empty()) d.jamb_reason[side] = "no band saw the inner face beyond the front faces' noise";
        else if (thickness.size() < 2) d.jamb_reason[side] = "one band: no scatter to take its sigma from";
        d.edge_lateral_mm[side] = upper_median(edge);
        d.front_mm[side] = upper_median(front_face);
      }
      res.door = d;
    }
  }
  // One line's profile (door_profile.hpp), when no bands agree: the pieces of the frame's lines that
  // run across the heading (a line broken at the jambs arrives as several stripes), together.
  if (!res.door && res.floor) {
    std::vector<ProfilePoint> prof;
    for (const auto& [id, idx] : stripes) {
      std::vector<ProfilePoint> piece;
      double lo = 1e18, hi = -1e18, hlo = 1e18, hhi = -1e18;
      for (size_t i : idx) {
        const cv::Vec3d& x = pts[i].X;
        if (fr.height(x) <= o.min_obstacle_height_mm) continue;  // the floor, and the floor line's noise
        piece.push_back({fr.lat(x), fr.fw(x), fr.height(x)});
        lo = std::min(lo, piece.back().lat), hi = std::max(hi, piece.back().lat);
        hlo = std::min(hlo, piece.back().height), hhi = std::max(hhi, piece.back().height);
      }
      if (!piece.empty() && hi - lo > 2 * (hhi - hlo)) prof.insert(prof.end(), piece.begin(), piece.end());
    }
    std::sort(prof.begin(), prof.end(), [](const ProfilePoint& a, const ProfilePoint& b) {
      return a.lat / std::max(1e-6, a.fw) < b.lat / std::max(1e-6, b.fw);
    });
    std::string why;
    if (auto d = door_from_profile(prof, o, &why)) res.door = d;
    else res.door_reason = prof.empty() ? "no line across the heading off the floor" : why;
  }
  return res;
}

}  // namespace binocle::laser
