#include "binocle/door_profile.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <opencv2/core.hpp>

#include "binocle/stats.hpp"

namespace binocle::laser {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kMinBandMm = 1.0;     // the wall line's inlier band never narrower than this
constexpr double kCornerTolMm = 10.0;  // an inner face's points within this (+ the band) of its corner, along the wall

// The wall line f = a + b s (floor frame: lateral s, forward f).
struct WallLine {
  double a = 0, b = 0;
  double along(const ProfilePoint& p) const { return (p.lat + b * (p.fw - a)) / std::sqrt(1 + b * b); }
  double behind(const ProfilePoint& p) const { return (p.fw - a - b * p.lat) / std::sqrt(1 + b * b); }
  double fw_at(double lat) const { return a + b * lat; }
};

std::optional<WallLine> least_squares(const std::vector<ProfilePoint>& pts, const std::vector<size_t>& idx) {
  if (idx.size() < 2) return std::nullopt;
  double n = 0, ss = 0, sf = 0, sss = 0, ssf = 0;
  for (size_t i : idx) n += 1, ss += pts[i].lat, sf += pts[i].fw, sss += pts[i].lat * pts[i].lat, ssf += pts[i].lat * pts[i].fw;
  const double var = sss / n - (ss / n) * (ss / n);
  if (!(var > 1e-6)) return std::nullopt;
  const double b = (ssf / n - (ss / n) * (sf / n)) / var;
  return WallLine{sf / n - b * ss / n, b};
}

}  // namespace

namespace {
struct Wall {
  WallLine line;
  double sigma = 0, band = 0;
  std::vector<size_t> inliers;  // of all the points, in viewing order
};

// The wall line through most of the candidate points (RANSAC within the yaw limit), refitted by least
// squares to its inliers, the band from their residuals (profile_inlier_sigmas × robust sigma).
std::optional<Wall> fit_wall(const std::vector<ProfilePoint>& pts, const std::vector<size_t>& cand, double sigma0,
                             const Options& o, cv::RNG& rng) {
  const int n = int(cand.size());
  if (n < 2) return std::nullopt;
  const double max_slope = std::tan(o.profile_max_yaw_deg * CV_PI / 180.0);
  double band = std::max(kMinBandMm, o.profile_inlier_sigmas * sigma0);
  WallLine best;
  int best_n = -1;
  for (int it = 0; it < o.ransac_iterations; ++it) {
    const auto& p = pts[cand[size_t(rng.uniform(0, n))]];
    const auto& q = pts[cand[size_t(rng.uniform(0, n))]];
    if (std::abs(q.lat - p.lat) < 20) continue;
    const double b = (q.fw - p.fw) / (q.lat - p.lat);
    if (std::abs(b) > max_slope) continue;
    const WallLine l{p.fw - b * p.lat, b};
    int c = 0;
    for (size_t i : cand) c += std::abs(l.behind(pts[i])) <= band;
    if (c > best_n) best_n = c, best = l;
  }
  if (best_n < 2 * o.profile_min_side_points) return std::nullopt;
  Wall w{best, sigma0, band, {}};
  for (int round = 0; round < 3; ++round) {
    std::vector<size_t> in;
    for (size_t i : cand)
      if (std::abs(w.line.behind(pts[i])) <= w.band) in.push_back(i);
    const auto l = least_squares(pts, in);
    if (!l || std::abs(l->b) > max_slope) break;
    w.line = *l;
    std::vector<double> res;
    for (size_t i : in) res.push_back(w.line.behind(pts[i]));
    w.sigma = std::max(0.05, robust_sigma(res));
    w.band = std::max(kMinBandMm, o.profile_inlier_sigmas * w.sigma);
  }
  for (size_t i = 0; i < pts.size(); ++i)
    if (std::abs(w.line.behind(pts[i])) <= w.band) w.inliers.push_back(i);
  if (int(w.inliers.size()) < 2 * o.profile_min_side_points) return std::nullopt;
  return w;
}

std::optional<Door> opening(const std::vector<ProfilePoint>& pts, const Wall& wall, const Options& o, std::string* why) {
  auto fail = [&](const std::string& m) -> std::optional<Door> {
    if (why) *why = m;
    return std::nullopt;
  };
  const WallLine& line = wall.line;
  const double sigma = wall.sigma, band = wall.band;
  const std::vector<size_t>& inl = wall.inliers;
  // A point that may belong to a jamb: just behind the wall line (a recessed front, an inner face).
  auto in_zone = [&](size_t i) {
    const double r = line.behind(pts[i]);
    return r >= -band && r <= o.profile_max_jamb_mm;
  };
  // Zones beside wall ends p < q: (p, lz] and [rz, q).
  auto zones = [&](size_t p, size_t q, size_t* lz, size_t* rz) {
    *lz = p, *rz = q;
    // contiguous along the wall too: a step over gap_mm between neighbours ends a zone
    auto near = [&](size_t i, size_t j) { return std::abs(line.along(pts[i]) - line.along(pts[j])) <= o.gap_mm; };
    while (*lz + 1 < q && in_zone(*lz + 1) && near(*lz, *lz + 1)) ++*lz;
    while (*rz - 1 > *lz && in_zone(*rz - 1) && near(*rz, *rz - 1)) --*rz;
  };
  // Openings: consecutive wall points (in viewing order) whose spacing along the wall is a door's,
  // with wall or jamb on both sides (wall points within jamb_max_width_mm, and the jambs' zones).
  struct Candidate {
    size_t p, q;
    int support;
  };
  std::optional<Candidate> pick;
  std::string reject = "no gap of a door's width in the wall line";
  for (size_t k = 0; k + 1 < inl.size(); ++k) {
    const size_t p = inl[k], q = inl[k + 1];
    const double tp = line.along(pts[p]), tq = line.along(pts[q]);
    const double w = tq - tp;
    if (w < o.door_min_width_mm || w > o.door_max_width_mm) continue;
    size_t lz, rz;
    zones(p, q, &lz, &rz);
    int left = int(lz - p), right = int(q - rz), front = 0;
    for (size_t i : inl) {
      const double t = line.along(pts[i]);
      left += t <= tp && t >= tp - o.jamb_max_width_mm;
      right += t >= tq && t <= tq + o.jamb_max_width_mm;
    }
    for (size_t i = lz + 1; i < rz; ++i) front += line.behind(pts[i]) < -band;
    if (left < o.profile_min_side_points || right < o.profile_min_side_points) {
      reject = "a gap without wall on both sides";
      continue;
    }
    if (front > 0) {
      reject = "something in front of the gap";
      continue;
    }
    if (!pick || left + right > pick->support) pick = Candidate{p, q, left + right};
  }
  if (!pick) return fail(reject);

  const size_t p = pick->p, q = pick->q;
  // Beside each wall end, the jamb's zone: the contiguous points from the end into the gap that lie
  // just behind the wall line (a jamb front recessed from the wall panels, then the inner face).
  // In (along, behind) the zone is an L: the front at a level e along the wall up to the corner,
  // the inner face at the corner's along from e back to e + thickness.
  size_t lz, rz;
  zones(p, q, &lz, &rz);
  int through = 0, leaf = 0;
  for (size_t i = lz + 1; i < rz; ++i) (line.behind(pts[i]) > o.clear_mm ? through : leaf)++;
  Door d;
  d.detection = "profile";
  d.noise_mm = sigma;
  d.bands = 1;
  d.wall_points = int(inl.size());
  d.open = leaf <= through;  // no return through the opening counts as open: nothing stands in it
  d.open_evidence = through > 0 ? (leaf <= through ? "through" : "leaf") : (leaf > 0 ? "leaf" : "no return");
  const double nline = double(inl.size());
  const double tol = kCornerTolMm + band;
  std::array<double, 2> corner_t{0, 0}, corner_sigma{0, 0};
  for (int side = 0; side < 2; ++side) {
    std::vector<size_t> zone;
    if (side == 0)
      for (size_t i = p + 1; i <= lz; ++i) zone.push_back(i);
    else
      for (size_t i = rz; i < q; ++i) zone.push_back(i);
    const size_t end = side == 0 ? p : q;
    const double sign = side == 0 ? 1 : -1;  // toward the opening along the wall
    double tc = line.along(pts[end]);
    for (size_t i : zone) tc = sign > 0 ? std::max(tc, line.along(pts[i])) : std::min(tc, line.along(pts[i]));
    std::vector<double> front_r, inner_t, inner_r;
    for (size_t i : zone) {
      const double t = line.along(pts[i]);
      if (sign * (tc - t) > tol) front_r.push_back(line.behind(pts[i]));
    }
    const double e = front_r.size() >= 3 ? median(front_r) : 0;  // the jamb front's level
    for (size_t i : zone) {
      const double t = line.along(pts[i]), r = line.behind(pts[i]);
      if (sign * (tc - t) <= tol && r > e + band) inner_t.push_back(t), inner_r.push_back(r);
    }
    if (!inner_t.empty()) {
      corner_t[size_t(side)] = median_or(inner_t, tc);
      corner_sigma[size_t(side)] = sigma / std::sqrt(double(inner_t.size()));
    } else {
      // The corner lies between the last front point and the next sample: the middle, ±spacing/√12.
      const size_t last = side == 0 ? lz : rz;
      const size_t prev = side == 0 ? (last > 0 ? last - 1 : last) : (last + 1 < pts.size() ? last + 1 : last);
      const double spacing = std::abs(line.along(pts[last]) - line.along(pts[prev]));
      corner_t[size_t(side)] = line.along(pts[last]) + sign * 0.5 * spacing;
      corner_sigma[size_t(side)] = std::hypot(sigma, spacing / std::sqrt(12.0));
    }
    // Thickness: the deepest inner-face point behind the jamb's front, plus half the face's sampling
    // step (the back edge lies on average half a sample beyond the deepest lit point).
    if (inner_r.size() < 2) {
      d.jamb_thickness_mm[size_t(side)] = kNaN;
      d.jamb_thickness_sigma_mm[size_t(side)] = kNaN;
      d.jamb_reason[size_t(side)] = "inner face seen by " + std::to_string(inner_r.size()) + " point(s), 2 needed";
      continue;
    }
    std::sort(inner_r.begin(), inner_r.end());
    std::vector<double> steps;
    for (size_t k = 1; k < inner_r.size(); ++k) steps.push_back(inner_r[k] - inner_r[k - 1]);
    const double step = median_or(steps, 0);
    const double nfront = front_r.size() >= 3 ? double(front_r.size()) : nline;
    d.jamb_thickness_mm[size_t(side)] = inner_r.back() - e + 0.5 * step;
    d.jamb_thickness_sigma_mm[size_t(side)] = std::sqrt(sigma * sigma * (1 + 1 / nfront) + step * step / 12.0);
    d.jamb_bands[size_t(side)] = 1;
  }
  d.gap_mm = corner_t[1] - corner_t[0];
  if (d.gap_mm < o.door_min_width_mm || d.gap_mm > o.door_max_width_mm)
    return fail("the jambs' zones leave no opening of a door's width (a recessed surface)");
  d.gap_sigma_mm = std::hypot(corner_sigma[0], corner_sigma[1]);
  // On the line, along = lateral × √(1 + b²).
  const double k = 1 / std::sqrt(1 + line.b * line.b);
  d.edge_lateral_mm = {corner_t[0] * k, corner_t[1] * k};
  d.front_mm = {line.fw_at(d.edge_lateral_mm[0]), line.fw_at(d.edge_lateral_mm[1])};
  d.lateral_mm = 0.5 * (d.edge_lateral_mm[0] + d.edge_lateral_mm[1]);
  d.distance_mm = line.fw_at(d.lateral_mm);
  return d;
}

}  // namespace

// The door wall is the nearest surface across the heading, not always the line with most points
// (a far wall seen through a wide opening can outnumber it): up to kMaxWalls lines in turn, each
// fitted to the points the previous ones did not explain, the first with an opening wins.
std::optional<Door> door_from_profile(const std::vector<ProfilePoint>& pts, const Options& o, std::string* why) {
  constexpr int kMaxWalls = 3;
  const int n = int(pts.size());
  if (n < 2 * o.profile_min_side_points + 2) {
    if (why) *why = "too few points on the line";
    return std::nullopt;
  }
  // Initial noise scale from the second differences along the line (independent of any fit).
  std::vector<double> d2;
  for (int i = 1; i + 1 < n; ++i) d2.push_back((pts[size_t(i - 1)].fw - 2 * pts[size_t(i)].fw + pts[size_t(i + 1)].fw) / std::sqrt(6.0));
  const double sigma0 = std::max(0.5, robust_sigma(d2));
  cv::RNG rng(o.seed ? o.seed : 0x5eed0d00cULL);
  std::vector<size_t> cand(pts.size());
  for (size_t i = 0; i < cand.size(); ++i) cand[i] = i;
  std::string last = "no wall line within the yaw limit";
  for (int k = 0; k < kMaxWalls; ++k) {
    const auto wall = fit_wall(pts, cand, sigma0, o, rng);
    if (!wall) break;
    if (auto d = opening(pts, *wall, o, &last)) return d;
    std::vector<size_t> rest;
    std::vector<bool> on(pts.size(), false);
    for (size_t i : wall->inliers) on[i] = true;
    for (size_t i : cand)
      if (!on[i]) rest.push_back(i);
    cand.swap(rest);
  }
  if (why) *why = last;
  return std::nullopt;
}

}  // namespace binocle::laser
