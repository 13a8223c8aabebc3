#include "binocle/triangulation.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include "binocle/error.hpp"
#include "binocle/fit.hpp"
#include "binocle/stats.hpp"

namespace binocle {
namespace {

// All positions u on stripe R (horizontal: v = f(u)) where f(u) = v0 with |slope| >= min_slope.
void row_crossings(const Stripe& r, double v0, double min_slope, std::vector<double>& out) {
  out.clear();
  for (size_t i = 0; i + 1 < r.points.size(); ++i) {
    const auto& a = r.points[i];
    const auto& b = r.points[i + 1];
    const double du = b.u - a.u;
    if (du <= 0 || du > 2.5) continue;
    const double da = a.v - v0, db = b.v - v0;
    if (da * db > 0 || (da == 0 && db == 0)) continue;
    if (db == 0 && i + 2 < r.points.size()) continue;  // counted with the next segment
    const double slope = (b.v - a.v) / du;
    if (std::abs(slope) < min_slope) continue;
    out.push_back(a.u + du * da / (da - db));
  }
}

// A near-horizontal stripe meets a rectified row at a shallow angle, so noise across the stripe
// becomes noise along the row amplified by 1/slope. A local line fit over +-half points along the
// stripe (within the same continuous run) averages it down before matching. Where the window
// spans a kink (the stripe turning from one surface onto another) the centred line does not
// fit; the one-sided window (the point and the half on one side) that fits best is used there.
Stripe smooth_along(const Stripe& st, int half) {
  Stripe out = st;
  const auto& p = st.points;
  // Line fit over p[j0..j1] (same run as p[i]); intercept at p[i].u and residual RMS.
  auto fit = [&](size_t i, size_t j0, size_t j1, double* v, double* rms) {
    LineSums ls;
    for (size_t j = j0; j <= j1; ++j)
      if (std::abs(p[j].u - p[i].u) <= half + 1.5) ls.add(p[j].u - p[i].u, p[j].v);
    const double det = ls.det();
    if (ls.n < 3 || det <= 1e-9) return false;
    const double a = (ls.sy * ls.sxx - ls.sx * ls.sxy) / det, b = ls.slope();
    double r2 = 0;
    for (size_t j = j0; j <= j1; ++j) {
      if (std::abs(p[j].u - p[i].u) > half + 1.5) continue;
      const double e = p[j].v - (a + b * (p[j].u - p[i].u));
      r2 += e * e;
    }
    *v = a;
    *rms = std::sqrt(r2 / std::max(1.0, ls.n - 2));
    return true;
  };
  std::vector<char> mixed(p.size(), 0);
  // A run's end column lit over part of its width only (the stripe ends inside it: its peak is
  // under half its neighbours') has its centre pulled across the stripe: left out too.
  for (size_t i = 0; i < p.size(); ++i) {
    const bool first = i == 0 || p[i].u - p[i - 1].u > 1.5, last = i + 1 == p.size() || p[i + 1].u - p[i].u > 1.5;
    if (!first && !last) continue;
    std::vector<double> pk;
    for (size_t k = 1; k <= 5; ++k) {
      const size_t j = first ? i + k : i - k;
      if ((first ? j >= p.size() : i < k) || std::abs(p[j].u - p[i].u) > k + 0.5) break;
      pk.push_back(p[j].peak);
    }
    if (pk.size() < 3) continue;
    if (p[i].peak < 0.5 * upper_median_inplace(pk)) mixed[i] = 1;
  }
  for (size_t i = 0; i < p.size(); ++i) {
    if (mixed[i]) continue;
    const size_t j0 = i >= size_t(half) ? i - size_t(half) : 0, j1 = std::min(p.size() - 1, i + size_t(half));
    // A point that neither side's line (without it) predicts is the corner column of a kink, whose
    // profile mixes the light of both surfaces (or an outlier): left out.
    double pl, ql, pr, qr;
    if (i > j0 && i < j1 && fit(i, j0, i - 1, &pl, &ql) && fit(i, i + 1, j1, &pr, &qr)) {
      const double tol = std::max(0.3, 3.0 * std::max(ql, qr));
      if (std::abs(p[i].v - pl) > tol && std::abs(p[i].v - pr) > tol) {
        mixed[i] = 1;
        continue;
      }
    }
    double v, rms;
    if (!fit(i, j0, j1, &v, &rms)) continue;
    double vl = 0, rl = 0, vr = 0, rr = 0;
    const bool okl = fit(i, j0, i, &vl, &rl), okr = fit(i, i, j1, &vr, &rr);
    const double best_side = std::min(okl ? rl : 1e9, okr ? rr : 1e9);
    if (rms > std::max(0.1, 2.0 * best_side)) v = okl && (!okr || rl <= rr) ? vl : vr;
    out.points[i].v = v;
  }
  size_t k = 0;
  for (size_t i = 0; i < p.size(); ++i)
    if (!mixed[i]) out.points[k++] = out.points[i];
  out.points.resize(k);
  return out;
}

// smooth_along for a stripe of either scan class: one scanned per row is the per-column case with
// u and v swapped (its noise across the stripe, along the row, is the disparity's noise directly).
Stripe smooth_any(const Stripe& st, int half) {
  if (st.horizontal) return smooth_along(st, half);
  Stripe t = st;
  for (auto& p : t.points) std::swap(p.u, p.v);
  t.horizontal = true;
  Stripe out = smooth_along(t, half);
  for (auto& p : out.points) std::swap(p.u, p.v);
  out.horizontal = false;
  return out;
}

// Another stripe of `set` within two FWHM of point q of `st`: two lines' light merging there.
bool other_light_near(const StripeSet& set, const Stripe& st, const StripePoint& q) {
  const double r = 2.0 * std::max(1.0, q.width);
  for (const auto& o : set.stripes) {
    if (&o == &st) continue;
    for (const auto& p : o.points)
      if (std::abs(p.u - q.u) <= r && std::abs(p.v - q.v) <= r) return true;
  }
  return false;
}

// A stripe's pieces between sharp turns of its direction (more than max_turn_deg between the
// lines through the kink_half points either side): where two lasers cross at a small angle their
// light merges and the linking may carry one stripe on along the other laser's line; a turn
// elsewhere (a depth edge: one surface onto another, the same laser) is kept whole: only a
// turn with another stripe's light near it splits. Each piece keeps the stripe's id. max_turn_deg
// <= 0: no split.
std::vector<Stripe> split_at_turns(const Stripe& st, double max_turn_deg, const StripeSet& set) {
  constexpr int kink_half = 8;
  const auto& p = st.points;
  const int n = int(p.size());
  if (max_turn_deg <= 0 || n < 4 * kink_half) return {st};
  // Unit direction of the points [a, b] (a principal axis by the end points, enough for a line).
  auto dir = [&](int a, int b, cv::Point2d* d) {
    const double du = p[size_t(b)].u - p[size_t(a)].u, dv = p[size_t(b)].v - p[size_t(a)].v, len = std::hypot(du, dv);
    if (len < 0.5 * (b - a) || len > 2.5 * (b - a)) return false;  // a gap in between
    *d = {du / len, dv / len};
    return true;
  };
  const double cos_max = std::cos(max_turn_deg * CV_PI / 180.0);
  std::vector<double> turn(size_t(n), 1.0);  // cosine of the turn at i
  for (int i = kink_half; i + kink_half < n; ++i) {
    cv::Point2d a, b;
    if (dir(i - kink_half, i, &a) && dir(i, i + kink_half, &b)) turn[size_t(i)] = a.dot(b);
  }
  std::vector<Stripe> out;
  int start = 0;
  for (int i = kink_half; i + kink_half < n; ++i) {
    if (turn[size_t(i)] >= cos_max) continue;
    // the sharpest point of this turn
    int j = i;
    while (j + 1 + kink_half < n && turn[size_t(j + 1)] < cos_max) ++j;
    const int k = int(std::min_element(turn.begin() + i, turn.begin() + j + 1) - turn.begin());
    i = j;
    if (!other_light_near(set, st, p[size_t(k)])) continue;
    if (k - start >= kink_half) {
      Stripe piece = st;
      piece.points.assign(p.begin() + start, p.begin() + k);
      out.push_back(std::move(piece));
    }
    start = k;
  }
  Stripe last = st;
  last.points.assign(p.begin() + start, p.end());
  if (out.empty() || int(last.points.size()) >= kink_half) out.push_back(std::move(last));
  return out;
}

// The pieces of every stripe, numbered 0, 1, ... (their own identity in the matching); orig[k] is
// piece k's stripe id.
StripeSet split_set_at_turns(const StripeSet& set, double max_turn_deg, std::vector<int>* orig) {
  StripeSet out = set;
  out.stripes.clear();
  orig->clear();
  for (const auto& st : set.stripes)
    for (auto& piece : split_at_turns(st, max_turn_deg, set)) {
      orig->push_back(piece.id);
      piece.id = int(out.stripes.size());
      out.stripes.push_back(std::move(piece));
    }
  return out;
}

std::vector<StripePair> match_pair(const Stripe& l, const Stripe& r, std::optional<double> hint,
                                   const StereoMatchOptions& o) {
  std::vector<StripePair> out;
  std::vector<double> cands;
  std::optional<double> prev = hint;
  // Slope of the left stripe at point i (neighbours up to 2 points away, 3 px along).
  auto left_slope = [&](size_t i) {
    size_t a = i, b = i;
    while (a > 0 && i - a < 2 && l.points[i].u - l.points[a - 1].u <= 3.0) --a;
    while (b + 1 < l.points.size() && b - i < 2 && l.points[b + 1].u - l.points[i].u <= 3.0) ++b;
    const double du = l.points[b].u - l.points[a].u;
    return du > 0 ? (l.points[b].v - l.points[a].v) / du : 0.0;
  };
  for (size_t i = 0; i < l.points.size(); ++i) {
    const auto& p = l.points[i];
    cands.clear();
    // A left stripe flat along the row is flat in the right image too (the same 3D curve on
    // the same rows): a sloped right stripe crossing its row is another surface's.
    if (l.horizontal && std::abs(left_slope(i)) < o.min_row_slope) continue;
    // The right stripe's sub-pixel crossings of the row, whichever way it was scanned (a diagonal
    // stripe may be scanned per column in one image and per row in the other).
    if (r.horizontal) {
      row_crossings(r, p.v, o.min_row_slope, cands);
    } else {
      double ur;
      if (r.across_at(p.v, &ur, 2.5)) cands.push_back(ur);
    }
    double best = 0, bestd = 1e18;
    int n = 0;
    for (double ur : cands) {
      const double d = p.u - ur;
      if (d < o.min_disparity_px || d > o.max_disparity_px) continue;
      ++n;
      const double score = prev ? std::abs(d - *prev) : 0.0;
      if (score < bestd) bestd = score, best = ur;
    }
    if (n == 0 || (n > 1 && !prev)) continue;  // ambiguous without a reference disparity
    out.push_back({l.id, r.id, {p.u, p.v}, {best, p.v}});
    prev = p.u - best;
  }
  // Outliers: disparity far from the running median of its neighbours along the stripe.
  if (out.size() >= 5) {
    std::vector<char> keep(out.size(), 1);
    std::vector<double> win;
    for (size_t i = 0; i < out.size(); ++i) {
      win.clear();
      for (size_t j = i >= 7 ? i - 7 : 0; j < std::min(out.size(), i + 8); ++j)
        win.push_back(out[j].left.x - out[j].right.x);
      const double med = upper_median_inplace(win);
      if (std::abs(out[i].left.x - out[i].right.x - med) > o.max_jump_px) keep[i] = 0;
    }
    std::vector<StripePair> kept;
    for (size_t i = 0; i < out.size(); ++i)
      if (keep[i]) kept.push_back(out[i]);
    out.swap(kept);
  }
  return out;
}

// Pixel at a stripe's end position `s` along it: a line through its end points, extrapolated. The
// fit starts with the five nearest points and takes the next ones (up to 15) while they stay on it,
// so it stops at a corner.
cv::Point2d stripe_end_pixel(const Stripe& st, bool lo, double s) {
  const auto& P = st.points;
  auto at = [&](size_t k) {
    const auto& p = lo ? P[k] : P[P.size() - 1 - k];
    return st.horizontal ? cv::Point2d(p.u, p.v) : cv::Point2d(p.v, p.u);  // (along, across)
  };
  LineSums ls;
  double a = 0, b = 0;
  for (size_t k = 0; k < std::min<size_t>(15, P.size()); ++k) {
    const cv::Point2d q = at(k);
    if (k >= 5 && std::abs(q.y - (a + b * q.x)) > 0.35) break;
    ls.add(q.x, q.y);
    b = std::abs(ls.det()) > 1e-9 ? ls.slope() : 0.0;
    a = ls.intercept(b);
  }
  const double t = a + b * s;
  return st.horizontal ? cv::Point2d(s, t) : cv::Point2d(t, s);
}

// Rectified geometry read from Q: u_r = u - d, Z = f B / d.
struct RectGeom {
  double cx, cy, f, q32, q33;
  explicit RectGeom(const cv::Mat& Q) {
    const cv::Matx44d q(Q);
    cx = -q(0, 3), cy = -q(1, 3), f = q(2, 3), q32 = q(3, 2), q33 = q(3, 3);
  }
  // Disparity of the left pixel (u, v) whose ray meets plane n.X = d; false when it does not (in front).
  bool plane_disparity(double u, double v, const cv::Vec4d& pl, double* disp) const {
    const auto X = intersect_ray_plane({(u - cx) / f, (v - cy) / f}, pl);
    if (!X || std::abs(q32) < 1e-15) return false;
    *disp = (f / X->z - q33) / q32;  // from W = q32 d + q33, Z = f / W
    return std::isfinite(*disp);
  }
};

// The row match and the laser plane are two measurements of one disparity, both from centre
// points with the same noise sigma across the stripe: a shift across the stripe moves the row
// crossing by 1/sin(angle to the rows) in each image, and the plane's disparity by its gradient
// across the stripe. Their inverse-variance mean (sigma cancels) replaces the row match; the plane
// is one that holds for these pairs (plane_filter), sorted along the stripe.
void fuse_plane(std::vector<StripePair>& pairs, const RectGeom& g, const cv::Vec4d& pl) {
  const std::vector<StripePair> in = pairs;
  for (size_t i = 0; i < in.size(); ++i) {
    const size_t a = i >= 3 ? i - 3 : 0, b = std::min(in.size() - 1, i + 3);
    cv::Point2d t = in[b].left - in[a].left;
    const double len = std::hypot(t.x, t.y);
    if (b == a || len < 2.0 || len > 12.0) continue;  // no local direction (a gap in the stripe)
    t /= len;
    const double u = in[i].left.x, v = in[i].left.y;
    double dp, du0, du1, dv0, dv1;
    if (!g.plane_disparity(u, v, pl, &dp) || !g.plane_disparity(u - 1, v, pl, &du0) ||
        !g.plane_disparity(u + 1, v, pl, &du1) || !g.plane_disparity(u, v - 1, pl, &dv0) ||
        !g.plane_disparity(u, v + 1, pl, &dv1))
      continue;
    const double across = 0.5 * ((du1 - du0) * -t.y + (dv1 - dv0) * t.x);  // d(plane disparity)/d(across), px/px
    const double w_row = t.y * t.y / 2.0, w_plane = 1.0 / std::max(1e-12, across * across);
    const double d = ((u - in[i].right.x) * w_row + dp * w_plane) / (w_row + w_plane);
    pairs[i].right.x = u - d;
  }
}

// Points of a left horizontal stripe that the row match left out, resolved with a laser plane.
// Sorted left columns of the pairs stripe `id` already has.
std::vector<double> matched_columns(const StereoResult& res, int id) {
  std::vector<double> u;
  for (const auto& p : res.pairs)
    if (p.left_id == id) u.push_back(p.left.x);
  std::sort(u.begin(), u.end());
  return u;
}

// Points of `st` with no pair within 0.25 px of their column.
int unmatched_points(const Stripe& st, const std::vector<double>& matched_u) {
  int n = 0;
  for (const auto& p : st.points) {
    const auto it = std::lower_bound(matched_u.begin(), matched_u.end(), p.u - 0.25);
    n += it != matched_u.end() && *it <= p.u + 0.25 ? 0 : 1;
  }
  return n;
}

void plane_assist(const Stripe& l, const std::vector<double>& matched_u, const StripeSet& r, const RectGeom& g,
                  const std::vector<cv::Vec4d>& planes, const StereoMatchOptions& o, StereoResult& res) {
  auto on_right = [&](double ur, double v, int* rid) {
    for (const auto& rs : r.stripes) {
      double vr;
      if (!rs.horizontal || !rs.across_at(ur, &vr, 2.5) || std::abs(vr - v) > o.plane_check_px) continue;
      *rid = rs.id;
      return true;
    }
    return false;
  };
  auto is_matched = [&](double u) {
    const auto it = std::lower_bound(matched_u.begin(), matched_u.end(), u - 0.25);
    return it != matched_u.end() && *it <= u + 0.25;
  };
  // The stripe's plane: the one whose predictions land on a right stripe most often. A flat right
  // stripe covers its row wherever a plane puts the point, so with three lasers another plane may
  // land as often: of the planes within 10 % of the most hits, the one whose predicted disparity
  // varies least along the stripe (a plane crossing the stripe's own at an angle slices its rays
  // obliquely, its depth running away from the crossing).
  std::vector<size_t> hits(planes.size(), 0);
  std::vector<double> spread(planes.size(), 0);
  for (size_t k = 0; k < planes.size(); ++k) {
    double dmin = 1e18, dmax = -1e18;
    for (const auto& p : l.points) {
      double d;
      int rid;
      if (g.plane_disparity(p.u, p.v, planes[k], &d) && d >= o.min_disparity_px && d <= o.max_disparity_px &&
          on_right(p.u - d, p.v, &rid))
        ++hits[k], dmin = std::min(dmin, d), dmax = std::max(dmax, d);
    }
    spread[k] = dmax - dmin;
  }
  int best = -1;
  size_t best_hits = 0;
  const size_t most = planes.empty() ? 0 : *std::max_element(hits.begin(), hits.end());
  for (size_t k = 0; k < planes.size(); ++k) {
    if (hits[k] == 0 || 10 * hits[k] < 9 * most) continue;
    if (best < 0 || spread[k] < spread[size_t(best)]) best = int(k), best_hits = hits[k];
  }
  if (best < 0 || best_hits < l.points.size() / 2) {
    for (const auto& p : l.points) res.flat_unmatched += is_matched(p.u) ? 0 : 1;
    return;
  }
  for (const auto& p : l.points) {
    if (is_matched(p.u)) continue;
    double d;
    int rid;
    if (!g.plane_disparity(p.u, p.v, planes[size_t(best)], &d) || d < o.min_disparity_px || d > o.max_disparity_px ||
        !on_right(p.u - d, p.v, &rid)) {
      ++res.flat_unmatched;
      continue;
    }
    res.pairs.push_back({l.id, rid, {p.u, p.v}, {p.u - d, p.v}});
    res.from_plane.push_back(1);
  }
}

// The left points of stripe `l` that no right stripe confirmed, triangulated on the stripe's laser
// plane alone (the left ray meets the plane: the mono path), flagged 2 in from_plane. The plane is
// the one the stripe's image-matched points lie on: the smallest median disparity residual, at most
// plane_agree_px over at least 8 of them. Without such points (a stripe the right camera never
// confirms) nothing is added: a plane is never guessed from one view.
void plane_only(const Stripe& l, const RectGeom& g, const std::vector<cv::Vec4d>& planes,
                const StereoMatchOptions& o, StereoResult& res) {
  auto key = [&](const cv::Point2d& p) { return l.horizontal ? p.x : p.y; };
  std::vector<double> matched;
  std::vector<cv::Point3d> uvd;  // matched left (u, v) and disparity
  for (const auto& p : res.pairs)
    if (p.left_id == l.id) matched.push_back(key(p.left)), uvd.emplace_back(p.left.x, p.left.y, p.left.x - p.right.x);
  if (uvd.size() < 8) return;
  int best = -1;
  double best_med = o.plane_agree_px;
  std::vector<double> res_k;
  for (size_t k = 0; k < planes.size(); ++k) {
    res_k.clear();
    for (const auto& q : uvd) {
      double d;
      res_k.push_back(g.plane_disparity(q.x, q.y, planes[k], &d) ? std::abs(d - q.z) : 1e9);
    }
    if (const double m = upper_median_inplace(res_k); m <= best_med) best_med = m, best = int(k);
  }
  if (best < 0) return;
  std::sort(matched.begin(), matched.end());
  for (const auto& p : l.points) {
    const double s = l.horizontal ? p.u : p.v;
    const auto it = std::lower_bound(matched.begin(), matched.end(), s - 0.25);
    if (it != matched.end() && *it <= s + 0.25) continue;
    double d;
    if (!g.plane_disparity(p.u, p.v, planes[size_t(best)], &d) || d < o.min_disparity_px || d > o.max_disparity_px)
      continue;
    res.pairs.push_back({l.id, -1, {p.u, p.v}, {p.u - d, p.v}});
    res.from_plane.push_back(2);
  }
}

}  // namespace

std::vector<cv::Vec4d> planes_to_rectified(const Rig& rig, const std::vector<cv::Vec4d>& planes_cam) {
  if (!rig.has_rectification()) throw_bad_input("", "the rig has no rectification (R1, R2, P1, P2, Q)");
  const cv::Matx33d R1(rig.R1);
  std::vector<cv::Vec4d> out;
  for (const auto& p : planes_cam) {
    const cv::Vec3d n = R1 * cv::Vec3d(p[0], p[1], p[2]);
    out.emplace_back(n[0], n[1], n[2], p[3]);
  }
  return out;
}

std::vector<cv::Point2d> rectify_points(const Rig& rig, bool right, const std::vector<cv::Point2d>& raw) {
  if (!rig.has_rectification()) throw_bad_input("", "the rig has no rectification (R1, R2, P1, P2, Q)");
  if (right && !rig.is_stereo()) throw_bad_input("", "the rig has no right camera");
  std::vector<cv::Point2d> out;
  if (raw.empty()) return out;
  const Camera& cam = right ? *rig.right : rig.left;
  const cv::Mat& Rr = right ? rig.R2 : rig.R1;
  const cv::Mat& P = right ? rig.P2 : rig.P1;
  if (rig.model == DistortionModel::fisheye) {
    cv::fisheye::undistortPoints(raw, out, cv::Mat(cam.K), cam.D, Rr, P);
  } else {
    cv::undistortPoints(raw, out, cv::Mat(cam.K), cam.D, Rr, P,
                        cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 50, 1e-12));
  }
  return out;
}

StripeSet rectify_stripes(const Rig& rig, bool right, const StripeSet& raw) {
  StripeSet out = raw;
  std::vector<cv::Point2d> pts;
  for (const auto& st : raw.stripes)
    for (const auto& p : st.points) pts.emplace_back(p.u, p.v);
  for (const auto& x : raw.crossings) pts.push_back(x.uv);
  const auto rect = rectify_points(rig, right, pts);
  size_t k = 0;
  for (auto& st : out.stripes) {
    for (auto& p : st.points) p.u = rect[k].x, p.v = rect[k].y, ++k;
    // Keep the points sorted along the stripe (rectification may swap near neighbours).
    std::stable_sort(st.points.begin(), st.points.end(), [&](const StripePoint& a, const StripePoint& b) {
      return st.horizontal ? a.u < b.u : a.v < b.v;
    });
  }
  for (auto& x : out.crossings) x.uv = rect[k++];
  return out;
}

cv::Point3d triangulate_rectified(const cv::Mat& Q, double u, double v, double d) {
  const cv::Matx44d q(Q);
  const cv::Vec4d X = q * cv::Vec4d(u, v, d, 1.0);
  return {X[0] / X[3], X[1] / X[3], X[2] / X[3]};
}

std::optional<cv::Point3d> intersect_ray_plane(const cv::Point2d& xn, const cv::Vec4d& plane) {
  const cv::Vec3d r(xn.x, xn.y, 1.0), n(plane[0], plane[1], plane[2]);
  const double den = n.dot(r);
  if (std::abs(den) < 1e-12 * cv::norm(n)) return std::nullopt;
  const double t = plane[3] / den;
  if (!(t > 0)) return std::nullopt;
  return cv::Point3d(r[0] * t, r[1] * t, r[2] * t);
}

bool StereoMatchOptions::validate(std::string* why) const {
  auto fail = [&](const std::string& w) {
    if (why) *why = w;
    return false;
  };
  if (!(min_disparity_px >= 0)) return fail("min_disparity_px must be >= 0");
  if (!(max_disparity_px > min_disparity_px)) return fail("max_disparity_px must exceed min_disparity_px");
  if (!(min_row_slope >= 0)) return fail("min_row_slope must be >= 0");
  if (!(max_jump_px > 0)) return fail("max_jump_px must be > 0");
  if (smooth_half_px < 0 || smooth_half_px > 50) return fail("smooth_half_px must be in [0, 50]");
  if (!(max_turn_deg >= 0 && max_turn_deg <= 180)) return fail("max_turn_deg must be in [0, 180] (0 = off)");
  if (!(plane_check_px > 0)) return fail("plane_check_px must be > 0");
  if (plane_only < -1 || plane_only > 1) return fail("plane_only must be -1 (auto), 0 or 1");
  if (!(plane_agree_px > 0)) return fail("plane_agree_px must be > 0");
  if (!(diagonal_deg >= 0 && diagonal_deg <= 45)) return fail("diagonal_deg must be in [0, 45]");
  return true;
}

bool MonoOptions::validate(std::string* why) const {
  if (!(min_range_mm >= 0 && max_range_mm > min_range_mm)) {
    if (why) *why = "min_range_mm/max_range_mm must satisfy 0 <= min < max";
    return false;
  }
  return true;
}

StereoResult match_stereo(const StripeSet& l_in, const StripeSet& r_in, const cv::Mat& Q, const StereoMatchOptions& o,
                          const std::vector<cv::Vec4d>& planes) {
  std::string why;
  if (!o.validate(&why)) throw_bad_input("", "stereo match options: " + why);
  std::vector<int> lorig, rorig;
  const StripeSet l = split_set_at_turns(l_in, o.max_turn_deg, &lorig), r = split_set_at_turns(r_in, o.max_turn_deg, &rorig);
  const RectGeom geom(Q);
  // Anchors: a crossing seen on the same rectified row in both images ties its two stripes.
  std::map<std::pair<int, int>, double> anchor;  // (left id, right id) -> disparity
  // Only a crossing with one candidate on its row: with three lasers, two crossings share a row
  // (both on the horizontal stripe) and would tie the wrong stripes.
  for (const auto& cl : l.crossings) {
    const StripeCrossing* match = nullptr;
    int n = 0;
    for (const auto& cr : r.crossings) {
      const double d = cl.uv.x - cr.uv.x;
      if (std::abs(cl.uv.y - cr.uv.y) > 2.0 || d < o.min_disparity_px || d > o.max_disparity_px) continue;
      match = &cr, ++n;
    }
    if (n != 1) continue;
    const double d = cl.uv.x - match->uv.x;
    anchor[{cl.horizontal_id, match->horizontal_id}] = d;
    anchor[{cl.vertical_id, match->vertical_id}] = d;
  }
  struct Cand {
    double score;
    size_t li, ri;
    std::vector<StripePair> pairs;
    int plane = -1;  // the laser plane that holds for this pair of stripes (plane_filter), else -1
  };
  std::vector<Cand> cands;
  auto on_plane = [&](const StripePair& pr, const cv::Vec4d& pl) {
    double dp;
    return geom.plane_disparity(pr.left.x, pr.left.y, pl, &dp) && std::abs(pr.left.x - pr.right.x - dp) <= o.plane_check_px;
  };
  auto smoothed = [&](const Stripe& st) { return o.smooth_half_px > 0 && (st.horizontal || o.smooth_rows); };
  for (size_t i = 0; i < l.stripes.size(); ++i)
    for (size_t j = 0; j < r.stripes.size(); ++j) {
      // Stripes are matched within their scan class, and across it when both run within
      // diagonal_deg of the diagonal (the same line scanned per column in one image, per row in
      // the other).
      if (l.stripes[i].horizontal != r.stripes[j].horizontal &&
          (std::abs(stripe_angle_deg(l.stripes[i]) - 45.0) > o.diagonal_deg ||
           std::abs(stripe_angle_deg(r.stripes[j]) - 45.0) > o.diagonal_deg))
        continue;
      // A weak stripe (a dim far piece) has no row match: its rows hold brighter candidates of other
      // surfaces; it is taken through the laser planes below.
      if (l.stripes[i].weak || r.stripes[j].weak) continue;
      std::optional<double> hint;
      const auto it = anchor.find({lorig[i], rorig[j]});
      if (it != anchor.end()) hint = it->second;
      auto pairs = smoothed(l.stripes[i]) ? match_pair(smooth_any(l.stripes[i], o.smooth_half_px),
                                                        smooth_any(r.stripes[j], o.smooth_half_px), hint, o)
                                          : match_pair(l.stripes[i], r.stripes[j], hint, o);
      if (pairs.empty()) continue;
      // Identity by the laser planes when they are known: a pair of stripes is the same laser line
      // when its matches lie on one plane (disparity within plane_check_px of the plane's); two
      // different lines crossing the same rows also give a smooth disparity, on no plane. Ranked by
      // that plane's support first, then by the matches (planes known only roughly -- servo-steered
      // lasers -- may support no pair: then the matches alone decide, as without planes).
      double support = 0;
      int plane = -1;
      if (!planes.empty()) {
        for (size_t k = 0; k < planes.size(); ++k) {
          int n = 0;
          for (const auto& pr : pairs) n += on_plane(pr, planes[k]);
          if (n > support) support = n, plane = int(k);
        }
      }
      // A pair the plane holds for (most of its matches on it: the plane is right for this line)
      // keeps only the matches on it; the others are another laser's light on the same rows (a
      // stripe linked across a crossing onto another line).
      const bool holds = plane >= 0 && support >= 0.5 * double(pairs.size());
      if (holds && o.plane_filter)
        pairs.erase(std::remove_if(pairs.begin(), pairs.end(),
                                   [&](const StripePair& pr) { return !on_plane(pr, planes[size_t(plane)]); }),
                    pairs.end());
      cands.push_back({(hint ? 1e12 : 0.0) + 1e6 * support + double(pairs.size()), i, j, std::move(pairs), holds ? plane : -1});
    }
  std::sort(cands.begin(), cands.end(), [](const Cand& a, const Cand& b) { return a.score > b.score; });
  std::vector<char> lused(l.stripes.size(), 0), rused(r.stripes.size(), 0);
  StereoResult res;
  for (auto& c : cands) {
    if (lused[c.li] || rused[c.ri]) continue;
    lused[c.li] = rused[c.ri] = 1;
    if (o.plane_fuse && c.plane >= 0) fuse_plane(c.pairs, geom, planes[size_t(c.plane)]);
    for (const auto& p : c.pairs) res.pairs.push_back(p), res.from_plane.push_back(0);
  }
  // Horizontal stripes: the points the row match could not resolve.
  for (const auto& st : l.stripes) {
    if (!st.horizontal) continue;
    const std::vector<double> matched_u = matched_columns(res, st.id);
    if (planes.empty()) {
      res.flat_unmatched += unmatched_points(st, matched_u);
      continue;
    }
    plane_assist(o.smooth_half_px > 0 ? smooth_along(st, o.smooth_half_px) : st, matched_u, r, geom, planes, o, res);
  }
  if (o.plane_only == 1 && !planes.empty()) {
    for (const auto& st : l.stripes)
      plane_only(smoothed(st) ? smooth_any(st, o.smooth_half_px) : st, geom, planes, o, res);
    // Left points of horizontal stripes that still have no pair.
    res.flat_unmatched = 0;
    for (const auto& st : l.stripes)
      if (st.horizontal) res.flat_unmatched += unmatched_points(st, matched_columns(res, st.id));
  }
  for (auto& p : res.pairs) {
    p.left_id = lorig[size_t(p.left_id)];
    if (p.right_id >= 0) p.right_id = rorig[size_t(p.right_id)];
    const cv::Point3d X = triangulate_rectified(Q, p.left.x, p.left.y, p.left.x - p.right.x);
    res.points3d.emplace_back(X.x, X.y, X.z, double(p.left_id));
  }
  return res;
}

MonoResult triangulate_mono(const Camera& cam, DistortionModel model, const StripeSet& raw,
                            const std::vector<cv::Vec4d>& planes, const MonoOptions& o) {
  std::string why;
  if (!o.validate(&why)) throw_bad_input("", "mono options: " + why);
  if (planes.empty()) throw_bad_input("", "mono triangulation needs a laser plane (laser_planes in the rig)");
  MonoResult res;
  for (const auto& st : raw.stripes) {
    std::vector<cv::Point2d> px;
    for (const auto& p : st.points) px.emplace_back(p.u, p.v);
    const auto xn = undistort_to_normalized(cam, model, px);
    // Every ray meets every plane not parallel to it, so several planes can put a stripe in the
    // depth range. Candidates are the planes that place at least 80 % as many of its points there as
    // the best one; of these the one with the farthest median depth wins: lasers mounted beside the
    // camera cross its view close in front of it (seed 004's crossed lasers: 11-31 mm for a scene at
    // 70-130 mm), so a wrong plane's intersections lie nearer than the surface the right one lights.
    std::vector<std::vector<cv::Point3d>> cand(planes.size());
    size_t most = 0;
    for (size_t k = 0; k < planes.size(); ++k) {
      for (const auto& x : xn) {
        const auto X = intersect_ray_plane(x, planes[k]);
        if (X && X->z >= o.min_range_mm && X->z <= o.max_range_mm) cand[k].push_back(*X);
      }
      most = std::max(most, cand[k].size());
    }
    int best = -1;
    double best_z = -1;
    for (size_t k = 0; k < planes.size() && most > 0; ++k) {
      if (cand[k].size() < 0.8 * double(most)) continue;
      std::vector<double> z;
      for (const auto& X : cand[k]) z.push_back(X.z);
      if (const double m = upper_median_inplace(z); m > best_z) best_z = m, best = int(k);
    }
    std::vector<cv::Point3d> best_pts = best >= 0 ? std::move(cand[size_t(best)]) : std::vector<cv::Point3d>{};
    res.plane_of_stripe.push_back(best);
    for (const auto& X : best_pts) res.points3d.emplace_back(X.x, X.y, X.z, double(st.id));
    // Ends: the ray through the sub-pixel end pixel meets the line fitted (in 3D) to the stripe's
    // last points, i.e. the surface the stripe ends on. Where the laser plane meets that surface at
    // a grazing angle the plane alone would turn the end pixel's noise across the stripe into
    // millimetres along it; the line averages that over the points.
    const double nan = std::numeric_limits<double>::quiet_NaN();
    std::array<cv::Point3d, 2> ends{cv::Point3d(nan, nan, nan), cv::Point3d(nan, nan, nan)};
    for (int e = 0; e < 2 && best >= 0 && !st.points.empty(); ++e) {
      const double s = e == 0 ? st.end_lo : st.end_hi;
      if (!std::isfinite(s)) continue;
      const auto xe = undistort_to_normalized(cam, model, {stripe_end_pixel(st, e == 0, s)});
      const cv::Vec3d ray(xe[0].x, xe[0].y, 1.0);
      std::vector<cv::Vec3d> near;
      for (size_t k = 0; k < xn.size() && near.size() < 8; ++k) {
        const auto X = intersect_ray_plane(xn[e == 0 ? k : xn.size() - 1 - k], planes[size_t(best)]);
        if (X && X->z >= o.min_range_mm && X->z <= o.max_range_mm) near.emplace_back(X->x, X->y, X->z);
      }
      std::optional<cv::Point3d> at;
      if (near.size() >= 4) {
        cv::Mat data(int(near.size()), 3, CV_64F);
        for (int k = 0; k < data.rows; ++k)
          for (int c = 0; c < 3; ++c) data.at<double>(k, c) = near[size_t(k)][c];
        const cv::PCA pca(data, cv::Mat(), cv::PCA::DATA_AS_ROW, 1);
        const cv::Vec3d m(pca.mean), d(pca.eigenvectors.row(0));
        // Closest point on the ray t*ray to the line m + u*d.
        const double a = ray.dot(ray), b = ray.dot(d), c = d.dot(d), dd = -ray.dot(m), ee = -d.dot(m);
        const double den = a * c - b * b;
        if (std::abs(den) > 1e-12 * a * c) {
          const double t = (b * ee - c * dd) / den;
          if (t > 0) at = cv::Point3d(ray[0] * t, ray[1] * t, ray[2] * t);
        }
      }
      if (!at) at = intersect_ray_plane(xe[0], planes[size_t(best)]);
      if (at) ends[size_t(e)] = *at;
    }
    res.stripe_ends.push_back(ends);
  }
  return res;
}

std::vector<cv::Vec4d> planes_from_mat(const cv::Mat& m) {
  std::vector<cv::Vec4d> out;
  if (m.empty()) return out;
  cv::Mat d;
  m.convertTo(d, CV_64F);
  if (d.cols != 4) throw_bad_input("", "laser_planes must be N x 4 ([nx ny nz d] rows)");
  for (int i = 0; i < d.rows; ++i)
    out.emplace_back(d.at<double>(i, 0), d.at<double>(i, 1), d.at<double>(i, 2), d.at<double>(i, 3));
  return out;
}

}  // namespace binocle
