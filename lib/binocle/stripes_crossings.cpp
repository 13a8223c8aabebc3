// Stripe crossings: two stripes of one scan class crossing, and their centres inside the crossing.
#include <algorithm>
#include <cmath>
#include <vector>

#include "binocle/fit.hpp"
#include "binocle/stats.hpp"
#include "binocle/stripes_internal.hpp"

namespace binocle::stripes_detail {
namespace {

constexpr double kMinCrossingDeg = 25.0;  // two stripes of one scan class cross when this far apart in angle

// Least-squares line t = a + b s over candidates with |s - s0| <= half.
bool fit_line(const std::vector<StripePoint>& pts, bool horizontal, double s0, double half, double* a,
              double* b) {
  LineSums ls;
  for (const auto& p : pts) {
    const double s = horizontal ? p.u : p.v, t = horizontal ? p.v : p.u;
    if (std::abs(s - s0) <= half) ls.add(s - s0, t);
  }
  if (ls.n < 4 || std::abs(ls.det()) < 1e-9) return false;
  *b = ls.slope();
  *a = ls.intercept(*b) - *b * s0;  // t = a + b s in absolute s
  return true;
}

}  // namespace

std::vector<StripeCrossing> find_crossings(const std::vector<Stripe>& stripes) {
  std::vector<StripeCrossing> out;
  constexpr double half = 25;
  for (const auto& h : stripes) {
    if (!h.horizontal) continue;
    for (const auto& v : stripes) {
      if (v.horizontal) continue;
      const double umin = h.points.front().u, umax = h.points.back().u;
      const double vmin = v.points.front().v, vmax = v.points.back().v;
      // Start in the middle of the vertical stripe's columns, then alternate.
      std::vector<double> us;
      for (const auto& p : v.points) us.push_back(p.u);
      double u0 = upper_median_inplace(us), v0 = 0;
      bool ok = false;
      for (int it = 0; it < 4; ++it) {
        double a1, b1, a2, b2;
        if (!fit_line(h.points, true, u0, half, &a1, &b1)) break;  // v = a1 + b1 u
        v0 = a1 + b1 * u0;
        if (!fit_line(v.points, false, v0, half, &a2, &b2)) break;  // u = a2 + b2 v
        const double den = 1 - b1 * b2;
        if (std::abs(den) < 1e-6) break;
        u0 = (a2 + b2 * a1) / den;
        v0 = a1 + b1 * u0;
        ok = true;
      }
      if (!ok || u0 < umin - 2 || u0 > umax + 2 || v0 < vmin - 2 || v0 > vmax + 2) continue;
      out.push_back({h.id, v.id, {u0, v0}});
    }
  }
  // Two stripes of one scan class that cross at an angle (a diagonal laser over a horizontal or a
  // vertical one): lines t = a + b s fitted near the crossing, intersected; the flatter one takes
  // the horizontal_id place. (Angles are from the rows, unsigned: two diagonals at +-45 deg are not
  // seen crossing.)
  for (size_t i = 0; i < stripes.size(); ++i)
    for (size_t j = i + 1; j < stripes.size(); ++j) {
      const Stripe &a = stripes[i], &b = stripes[j];
      if (a.horizontal != b.horizontal || a.points.size() < 8 || b.points.size() < 8) continue;
      const double aa = stripe_angle_deg(a), ab = stripe_angle_deg(b);
      if (std::abs(aa - ab) < kMinCrossingDeg) continue;
      const bool h = a.horizontal;
      auto key = [h](const StripePoint& p) { return h ? p.u : p.v; };
      const double lo = std::max(key(a.points.front()), key(b.points.front()));
      const double hi = std::min(key(a.points.back()), key(b.points.back()));
      if (hi - lo < 4) continue;
      double s0 = 0.5 * (lo + hi), t0 = 0;
      bool ok = false;
      for (int it = 0; it < 6; ++it) {
        double a1, b1, a2, b2;
        if (!fit_line(a.points, h, s0, half, &a1, &b1) || !fit_line(b.points, h, s0, half, &a2, &b2)) break;
        if (std::abs(b1 - b2) < 1e-3) break;
        s0 = (a2 - a1) / (b1 - b2);
        t0 = a1 + b1 * s0;
        ok = s0 >= lo - 2 && s0 <= hi + 2;
        if (!ok) break;
      }
      if (!ok) continue;
      const bool a_first = aa < ab;  // the flatter one first (nearer the rows)
      const Stripe &f = a_first ? a : b, &g = a_first ? b : a;
      out.push_back({f.id, g.id, h ? cv::Point2d(s0, t0) : cv::Point2d(t0, s0)});
    }
  return out;
}

// Inside a crossing each stripe's profiles hold the other stripe's light too, so its centres there
// are missing or pulled towards the other stripe. They are replaced by the line through the
// stripe's own points on both sides of the crossing (the crossing itself is located the same way).
void fill_crossings(std::vector<Stripe>& stripes, const std::vector<StripeCrossing>& crossings) {
  auto mean_width = [](const Stripe& st) {
    double w = 0;
    for (const auto& p : st.points) w += p.width;
    return st.points.empty() ? 0.0 : w / double(st.points.size());
  };
  for (const auto& x : crossings) {
    for (const int which : {0, 1}) {
      Stripe* st = nullptr;
      const Stripe* other = nullptr;
      for (auto& c : stripes) {
        if (c.id == (which == 0 ? x.horizontal_id : x.vertical_id)) st = &c;
        if (c.id == (which == 0 ? x.vertical_id : x.horizontal_id)) other = &c;
      }
      if (!st || !other) continue;
      const bool h = st->horizontal;
      const double s0 = h ? x.uv.x : x.uv.y;
      // The other stripe's light covers its width over sin(crossing angle) along this stripe's scan.
      const double cross = std::abs(stripe_angle_deg(*st) - stripe_angle_deg(*other)) * CV_PI / 180.0;
      const int R = int(std::ceil(1.5 * mean_width(*other) / std::max(0.5, std::sin(cross)))) + 2;
      // Line fit on the stripe's points just outside the zone, both sides.
      std::vector<StripePoint> ring, rest;
      for (const auto& p : st->points) {
        const double d = std::abs((h ? p.u : p.v) - s0);
        if (d > R) rest.push_back(p);
        if (d > R && d <= R + 25) ring.push_back(p);
      }
      int lo = 0, hi = 0;
      for (const auto& p : ring) ((h ? p.u : p.v) < s0 ? lo : hi)++;
      if (lo < 4 || hi < 4) continue;
      double a, b;
      if (!fit_line(ring, h, s0, R + 25, &a, &b)) continue;
      double w = 0, pk = 0;
      for (const auto& p : ring) w += p.width, pk += p.peak;
      w /= double(ring.size()), pk /= double(ring.size());
      for (int s = int(std::ceil(s0 - R)); s <= int(std::floor(s0 + R)); ++s) {
        const double t = a + b * s;
        rest.push_back(h ? StripePoint{double(s), t, w, pk} : StripePoint{t, double(s), w, pk});
      }
      std::sort(rest.begin(), rest.end(),
                [&](const StripePoint& p, const StripePoint& q) { return h ? p.u < q.u : p.v < q.v; });
      st->points = std::move(rest);
    }
  }
}

}  // namespace binocle::stripes_detail
