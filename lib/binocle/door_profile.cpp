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

double robust_sigma(const std::vector<double>& residuals) {
  std::vector<double> a;
  a.reserve(residuals.size());
  for (double r : residuals) a.push_back(std::abs(r));
  return 1.4826 * upper_median(a);
}

std::optional<Door> door_from_profile(const std::vector<ProfilePoint>& pts, const Options& o, std::string* why) {
  auto fail = [&](const std::string& m) -> std::optional<Door> {
    if (why) *why = m;
    return std::nullopt;
  };
  const int n = int(pts.size());
  if (n < 2 * o.profile_min_side_points + 2) return fail("too few points on the line");
  // Initial noise scale from the second differences along the line (independent of any fit).
  std::vector<double> d2;
  for (int i = 1; i + 1 < n; ++i) d2.push_back((pts[size_t(i - 1)].fw - 2 * pts[size_t(i)].fw + pts[size_t(i + 1)].fw) / std::sqrt(6.0));
  const double sigma0 = std::max(0.5, robust_sigma(d2));
  const double max_slope = std::tan(o.profile_max_yaw_deg * CV_PI / 180.0);
  double band = std::max(kMinBandMm, o.profile_inlier_sigmas * sigma0);
  // RANSAC for the wall line, then least squares on its inliers with the band from their residuals.
  cv::RNG rng(o.seed ? o.seed : 0x5eed0d00cULL);
  WallLine best;
  int best_n = -1;
  for (int it = 0; it < o.ransac_iterations; ++it) {
    const auto& p = pts[size_t(rng.uniform(0, n))];
    const auto& q = pts[size_t(rng.uniform(0, n))];
    if (std::abs(q.lat - p.lat) < 20) continue;
    const double b = (q.fw - p.fw) / (q.lat - p.lat);
    if (std::abs(b) > max_slope) continue;
    const WallLine l{p.fw - b * p.lat, b};
    int c = 0;
    for (const auto& x : pts) c += std::abs(l.behind(x)) <= band;
    if (c > best_n) best_n = c, best = l;
  }
  if (best_n < 2 * o.profile_min_side_points) return fail("no wall line within the yaw limit");
  WallLine line = best;
  double sigma = sigma0;
  std::vector<size_t> inl;
  for (int round = 0; round < 3; ++round) {
    inl.clear();
    for (size_t i = 0; i < pts.size(); ++i)
      if (std::abs(line.behind(pts[i])) <= band) inl.push_back(i);
    const auto l = least_squares(pts, inl);
    if (!l || std::abs(l->b) > max_slope) break;
    line = *l;
    std::vector<double> res;
    for (size_t i : inl) res.push_back(line.behind(pts[i]));
    sigma = std::max(0.05, robust_sigma(res));
    band = std::max(kMinBandMm, o.profile_inlier_sigmas * sigma);
  }
  inl.clear();
  std::vector<bool> on(pts.size(), false);
  for (size_t i = 0; i < pts.size(); ++i)
    if (std::abs(line.behind(pts[i])) <= band) on[i] = true, inl.push_back(i);
  if (int(inl.size()) < 2 * o.profile_min_side_points) return fail("too few points on the wall line");

  // Openings: consecutive wall points (in viewing order) whose spacing along the wall is a door's.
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
    int left = 0, right = 0, front = 0;
    for (size_t i : inl) {
      const double t = line.along(pts[i]);
      left += t <= tp && t >= tp - o.jamb_max_width_mm;
      right += t >= tq && t <= tq + o.jamb_max_width_mm;
    }
    for (size_t i = p + 1; i < q; ++i) front += line.behind(pts[i]) < -band;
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
  const double tp = line.along(pts[p]), tq = line.along(pts[q]);
  // Between the two wall ends: each jamb's inner face (near its corner, just behind the front),
  // then the opening (the line through it, far behind; or a recessed leaf).
  std::vector<size_t> face[2];
  int through = 0, leaf = 0;
  for (size_t i = p + 1; i < q; ++i) {
    const double r = line.behind(pts[i]), t = line.along(pts[i]);
    const double tol = kCornerTolMm + band;
    if (r > 0 && r <= o.profile_max_jamb_mm && std::abs(t - tp) <= tol && face[1].empty())
      face[0].push_back(i);
    else if (r > 0 && r <= o.profile_max_jamb_mm && std::abs(t - tq) <= tol)
      face[1].push_back(i);
    else if (r > o.clear_mm)
      ++through;
    else
      ++leaf;
  }
  Door d;
  d.detection = "profile";
  d.noise_mm = sigma;
  d.bands = 1;
  d.wall_points = int(inl.size());
  d.open = leaf <= through;  // no return through the opening counts as open: nothing stands in it
  d.open_evidence = through > 0 ? (leaf <= through ? "through" : "leaf") : (leaf > 0 ? "leaf" : "no return");
  const double nline = double(inl.size());
  std::array<double, 2> corner_t{0, 0}, corner_sigma{0, 0};
  for (int side = 0; side < 2; ++side) {
    const auto& f = face[side];
    const size_t end = side == 0 ? p : q;
    const double t_end = line.along(pts[end]);
    if (!f.empty()) {
      std::vector<double> ts;
      for (size_t i : f) ts.push_back(line.along(pts[i]));
      corner_t[side] = median(ts, t_end);
      corner_sigma[side] = sigma / std::sqrt(double(f.size()));
    } else {
      // The corner lies between the last wall point and the next sample: the middle, ±spacing/√12.
      const size_t a = side == 0 ? (p > 0 ? p - 1 : p) : q;
      const size_t b = side == 0 ? p : (q + 1 < pts.size() ? q + 1 : q);
      const double spacing = std::abs(line.along(pts[b]) - line.along(pts[a]));
      corner_t[side] = t_end + (side == 0 ? 0.5 : -0.5) * spacing;
      corner_sigma[side] = std::hypot(sigma, spacing / std::sqrt(12.0));
    }
    // Thickness: the deepest inner-face point behind the front line, plus half the face's sampling
    // step (the back edge lies on average half a sample beyond the deepest lit point).
    if (f.size() < 2) {
      d.jamb_thickness_mm[size_t(side)] = kNaN;
      d.jamb_thickness_sigma_mm[size_t(side)] = kNaN;
      d.jamb_reason[size_t(side)] = "inner face seen by " + std::to_string(f.size()) + " point(s), 2 needed";
      continue;
    }
    std::vector<double> r;
    for (size_t i : f) r.push_back(line.behind(pts[i]));
    std::sort(r.begin(), r.end());
    std::vector<double> steps;
    for (size_t k = 1; k < r.size(); ++k) steps.push_back(r[k] - r[k - 1]);
    const double step = median(steps, 0);
    const double deepest = r.back();
    if (deepest <= o.profile_inlier_sigmas * sigma) {
      d.jamb_thickness_mm[size_t(side)] = kNaN;
      d.jamb_thickness_sigma_mm[size_t(side)] = kNaN;
      d.jamb_reason[size_t(side)] = "inner face not beyond the line's noise";
      continue;
    }
    d.jamb_thickness_mm[size_t(side)] = deepest + 0.5 * step;
    d.jamb_thickness_sigma_mm[size_t(side)] = std::sqrt(sigma * sigma * (1 + 1 / nline) + step * step / 12.0);
    d.jamb_bands[size_t(side)] = 1;
  }
  d.gap_mm = corner_t[1] - corner_t[0];
  d.gap_sigma_mm = std::hypot(corner_sigma[0], corner_sigma[1]);
  // On the line, along = lateral × √(1 + b²).
  const double k = 1 / std::sqrt(1 + line.b * line.b);
  d.edge_lateral_mm = {corner_t[0] * k, corner_t[1] * k};
  d.front_mm = {line.fw_at(d.edge_lateral_mm[0]), line.fw_at(d.edge_lateral_mm[1])};
  d.lateral_mm = 0.5 * (d.edge_lateral_mm[0] + d.edge_lateral_mm[1]);
  d.distance_mm = line.fw_at(d.lateral_mm);
  return d;
}

}  // namespace binocle::laser
