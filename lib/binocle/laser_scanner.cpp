#include "binocle/laser_scanner.hpp"

#include <algorithm>
#include <cmath>
#include <map>

#include "binocle/error.hpp"
#include "binocle/stats.hpp"

namespace binocle::laser {

namespace {

constexpr size_t kFewEnd = 1;  // stripe points past a front's outermost one that may still end it

struct LinePoint {
  cv::Vec3d X;
  size_t stripe = 0, index = 0;  // position in stripes[stripe].points
  double s = 0, d = 0;           // along the face line, and displacement from it toward the camera
};

struct Line {
  cv::Vec3d p{0, 0, 0}, u{1, 0, 0};
  double distance(const cv::Vec3d& X) const { return cv::norm((X - p) - u * (X - p).dot(u)); }
};

Line fit_pca(const std::vector<cv::Vec3d>& pts) {
  cv::Mat data(int(pts.size()), 3, CV_64F);
  for (int i = 0; i < data.rows; ++i)
    for (int c = 0; c < 3; ++c) data.at<double>(i, c) = pts[size_t(i)][c];
  const cv::PCA pca(data, cv::Mat(), cv::PCA::DATA_AS_ROW, 1);
  Line l;
  l.p = cv::Vec3d(pca.mean);
  l.u = cv::normalize(cv::Vec3d(pca.eigenvectors.row(0)));
  return l;
}

// Signed displacement of X from the line, toward the camera centre (> 0: in front of it).
double toward_camera(const Line& l, const cv::Vec3d& X) {
  const double s = (X - l.p).dot(l.u);
  const cv::Vec3d v = (X - l.p) - l.u * s;
  return v.dot(-(l.p + l.u * s)) >= 0 ? cv::norm(v) : -cv::norm(v);
}

// A face: of the lines with (almost) none of the laser's points behind them -- a tunnel face is the
// far boundary of what its laser lights, obstacles stand in front of it -- the one through most of
// the candidate points (RANSAC), refitted to its inliers. A line along the floor face and in front
// of it is an obstacle's front, not a face.
std::optional<Line> fit_face(const std::vector<cv::Vec3d>& all, const std::vector<cv::Vec3d>& cand,
                             const std::optional<Line>& floor, const ScannerOptions& o, uint64_t seed, int min_inliers) {
  if (cand.size() < 2) return std::nullopt;
  cv::RNG rng(seed);
  const double parallel = std::cos(o.max_front_angle_deg * CV_PI / 180.0);
  const int max_outside = 1 + int(0.01 * double(all.size()));
  auto acceptable = [&](const Line& l) {
    int behind = 0;
    for (const auto& X : all) behind += toward_camera(l, X) < -3 * o.face_tolerance_mm;
    if (behind > max_outside) return false;
    if (!floor) return true;
    // With the floor known, the other faces of a box-shaped tunnel: walls across it, and the
    // ceiling along it with nothing of the laser's beyond it (else it is an obstacle's front).
    const double c = std::abs(l.u.dot(floor->u));
    if (c < 0.5) return true;
    if (c < parallel) return false;
    const double h = toward_camera(*floor, l.p);
    int beyond = 0;
    for (const auto& X : all) beyond += toward_camera(*floor, X) > h + 3 * o.face_tolerance_mm;
    return beyond <= max_outside;
  };
  Line best;
  int best_n = 0;
  for (int it = 0; it < o.ransac_iterations; ++it) {
    const size_t a = size_t(rng.uniform(0, int(cand.size()))), b = size_t(rng.uniform(0, int(cand.size())));
    const cv::Vec3d dir = cand[b] - cand[a];
    if (cv::norm(dir) < 5.0) continue;
    const Line l{cand[a], cv::normalize(dir)};
    int n = 0;
    for (const auto& X : cand) n += l.distance(X) <= o.face_tolerance_mm;
    if (n > best_n && n >= min_inliers && acceptable(l)) best_n = n, best = l;
  }
  if (best_n < min_inliers) return std::nullopt;
  std::vector<cv::Vec3d> in;
  for (const auto& X : cand)
    if (best.distance(X) <= o.face_tolerance_mm) in.push_back(X);
  const Line l = fit_pca(in);
  return acceptable(l) ? l : best;
}

// Whether a front's tilt from its face is significant: the slope of its displacement d(s) along
// the face (least squares) beyond kTiltSigmas of its standard error. A front parallel to its face
// within its points' noise takes the face's direction: a fitted direction's noise moves its ends'
// depths by opposite amounts (50 mm box: 0.1 mm RMS in width; parallel, 0.04 mm).
constexpr double kTiltSigmas = 3.0;
bool significant_tilt(const std::vector<const LinePoint*>& front) {
  const double n = double(front.size());
  if (n < 4) return false;
  double ms = 0, md = 0;
  for (const auto* p : front) ms += p->s, md += p->d;
  ms /= n, md /= n;
  double sss = 0, ssd = 0;
  for (const auto* p : front) sss += (p->s - ms) * (p->s - ms), ssd += (p->s - ms) * (p->d - md);
  if (!(sss > 0)) return false;
  const double b = ssd / sss;
  double rr = 0;
  for (const auto* p : front) rr += std::pow(p->d - md - b * (p->s - ms), 2);
  const double se = std::sqrt(rr / (n - 2) / sss);
  return std::abs(b) > kTiltSigmas * se;
}

// The line where a laser plane (n·X = d) meets the floor plane, oriented, from its point nearest the camera.
std::optional<Line> floor_line(const cv::Vec4d& laser, const obstacles::Plane& floor) {
  const cv::Vec3d nl(laser[0], laser[1], laser[2]), nf = floor.n;
  const cv::Vec3d u = nl.cross(nf);
  const double det = u.dot(u);
  if (det < 1e-6 * nl.dot(nl) * nf.dot(nf)) return std::nullopt;  // parallel planes
  const cv::Vec3d p = (nf.cross(u) * laser[3] + u.cross(nl) * floor.d) / det;
  return Line{p, cv::normalize(u)};
}


}  // namespace

std::vector<ScanStripe> scan_stripes_from_json(const json& record, const std::string& name) {
  if (!record.is_object() || !record.contains("stripes") || !record["stripes"].is_array())
    throw_bad_input(name, "no `stripes` list (a mono binocle-stripes record is expected)");
  if (!record.contains("points3d") || !record["points3d"].is_array())
    throw_bad_input(name, "no `points3d` list (expected [[X, Y, Z, stripe_id], ...] in mm)");
  std::vector<ScanStripe> out;
  std::map<int, size_t> by_id;
  for (const auto& s : record["stripes"]) {
    if (!s.is_object() || !s.contains("id") || !s["id"].is_number_integer())
      throw_bad_input(name, "a stripe without an integer `id`");
    if (!s.contains("laser") || !s["laser"].is_number_integer()) continue;
    ScanStripe st;
    st.id = s["id"].get<int>();
    st.laser = s["laser"].get<int>();
    if (s.contains("ends3d") && s["ends3d"].is_array() && s["ends3d"].size() == 2)
      for (size_t e = 0; e < 2; ++e) {
        const json& p = s["ends3d"][e];
        if (p.is_array() && p.size() == 3 && p[0].is_number() && p[1].is_number() && p[2].is_number())
          st.ends[e] = cv::Vec3d(p[0].get<double>(), p[1].get<double>(), p[2].get<double>());
      }
    by_id[st.id] = out.size();
    out.push_back(std::move(st));
  }
  const json& arr = record["points3d"];
  for (size_t k = 0; k < arr.size(); ++k) {
    const json& p = arr[k];
    if (!p.is_array() || p.size() != 4 || !p[0].is_number() || !p[1].is_number() || !p[2].is_number() || !p[3].is_number())
      throw_bad_input(name, "points3d[" + std::to_string(k) + "] must be [X, Y, Z, stripe_id]");
    const auto it = by_id.find(int(p[3].get<double>()));
    if (it == by_id.end()) continue;
    const cv::Vec3d X(p[0].get<double>(), p[1].get<double>(), p[2].get<double>());
    if (!std::isfinite(X[0]) || !std::isfinite(X[1]) || !std::isfinite(X[2]))
      throw_bad_input(name, "points3d[" + std::to_string(k) + "] is not finite");
    out[it->second].points.push_back(X);
  }
  return out;
}

std::vector<cv::Vec4d> planes_from_json(const json& record, const std::string& name) {
  std::vector<cv::Vec4d> out;
  if (!record.is_object() || !record.contains("laser_planes")) return out;
  const json& arr = record["laser_planes"];
  if (!arr.is_array()) throw_bad_input(name, "`laser_planes` must be a list of [nx, ny, nz, d]");
  for (size_t k = 0; k < arr.size(); ++k) {
    const json& p = arr[k];
    if (!p.is_array() || p.size() != 4 || !p[0].is_number() || !p[1].is_number() || !p[2].is_number() || !p[3].is_number())
      throw_bad_input(name, "laser_planes[" + std::to_string(k) + "] must be [nx, ny, nz, d]");
    out.emplace_back(p[0].get<double>(), p[1].get<double>(), p[2].get<double>(), p[3].get<double>());
  }
  return out;
}

bool ScannerOptions::validate(std::string* why) const {
  auto fail = [&](const char* m) {
    if (why) *why = m;
    return false;
  };
  if (!(face_tolerance_mm > 0)) return fail("face_tolerance_mm must be > 0");
  if (ransac_iterations < 1) return fail("ransac_iterations must be >= 1");
  if (!(min_protrusion_mm > 0)) return fail("min_protrusion_mm must be > 0");
  if (!(link_mm > 0)) return fail("link_mm must be > 0");
  if (min_points < 1) return fail("min_points must be >= 1");
  if (!(front_band_mm > 0)) return fail("front_band_mm must be > 0");
  if (min_width_mm < 0) return fail("min_width_mm must be >= 0");
  if (!(max_front_angle_deg > 0 && max_front_angle_deg < 90)) return fail("max_front_angle_deg must be in (0, 90)");
  return true;
}

json ScannerOptions::to_json() const { return json(*this); }

json ScanFace::to_json() const {
  return {{"laser", laser}, {"kind", kind}, {"point_mm", {point[0], point[1], point[2]}}, {"direction", {direction[0], direction[1], direction[2]}},
          {"points", points}, {"inliers", inliers}, {"distance_mm", distance_mm}};
}

json ScanObstacle::to_json() const {
  json j = obstacle.to_json();
  j["laser"] = laser;
  j["face"] = face;
  j["protrusion_mm"] = protrusion_mm;
  j["front_points"] = front_points;
  j["width_edges"] = {edges[0], edges[1]};
  return j;
}

json ScanResult::to_json() const {
  json f = json::array(), o = json::array();
  for (const auto& x : faces) f.push_back(x.to_json());
  for (const auto& x : obstacles) o.push_back(x.to_json());
  return {{"faces", f}, {"obstacles", o}};
}

ScanResult analyze_scanner(const std::vector<ScanStripe>& stripes, const std::vector<cv::Vec4d>& planes,
                           const std::optional<obstacles::Plane>& floor, const ScannerOptions& o) {
  std::string why;
  if (!o.validate(&why)) throw_bad_input("", "scanner options: " + why);
  ScanResult res;
  std::map<int, std::vector<LinePoint>> lasers;
  for (size_t si = 0; si < stripes.size(); ++si)
    for (size_t k = 0; k < stripes[si].points.size(); ++k)
      if (stripes[si].laser >= 0) lasers[stripes[si].laser].push_back({stripes[si].points[k], si, k});
  int next_id = 1;
  for (auto& [laser, pts] : lasers) {
    std::vector<cv::Vec3d> xs;
    for (const auto& p : pts) xs.push_back(p.X);
    // Faces: the floor (from the mount) where this laser's plane meets it ahead, then fitted lines.
    std::vector<Line> faces;
    std::vector<std::string> kinds;
    std::optional<Line> fl;
    if (floor && size_t(laser) < planes.size()) {
      fl = floor_line(planes[size_t(laser)], *floor);
      if (fl && fl->p[2] <= 0) fl.reset();
      if (fl) faces.push_back(*fl), kinds.push_back("floor");
    }
    const int min_inliers = std::max(o.min_points * 2, int(0.1 * double(pts.size())));
    for (int f = 0; f < 3; ++f) {
      std::vector<cv::Vec3d> rest;
      for (const auto& X : xs) {
        bool on = false;
        for (const auto& l : faces) on = on || l.distance(X) <= o.face_tolerance_mm;
        if (!on) rest.push_back(X);
      }
      const auto l = fit_face(xs, rest, fl, o, o.seed + uint64_t(laser) * 7 + uint64_t(f), min_inliers);
      if (!l) break;
      faces.push_back(*l), kinds.push_back("fitted");
    }
    for (size_t f = 0; f < faces.size(); ++f) {
      Line& l = faces[f];
      l.p = l.p - l.u * l.p.dot(l.u);
      if (l.u[0] + l.u[1] + l.u[2] < 0) l.u = -l.u;
      ScanFace face;
      face.laser = laser;
      face.kind = kinds[f];
      face.point = l.p;
      face.direction = l.u;
      face.distance_mm = l.p[2];
      face.points = int(pts.size());
      for (const auto& X : xs) face.inliers += l.distance(X) <= o.face_tolerance_mm;
      res.faces.push_back(face);
    }
    if (faces.empty()) continue;
    // Each point's displacement toward the camera from the face it stands in front of (the floor,
    // else the nearest in that sense); face points and points behind a face are not obstacle points.
    // A fitted line along the floor cannot claim a point standing in front of the floor: such a
    // line (through the fronts of obstacles at different depths) would cut an obstacle's front in two.
    std::vector<bool> along_floor(faces.size(), false);
    if (fl)
      for (size_t f = 1; f < faces.size(); ++f) along_floor[f] = std::abs(faces[f].u.dot(fl->u)) >= 0.5;
    std::vector<int> face_of(pts.size(), -1);
    for (size_t i = 0; i < pts.size(); ++i) {
      double dmin = 1e18;
      bool on = false, behind = false;
      const bool on_floor_front = fl && toward_camera(faces[0], pts[i].X) > o.min_protrusion_mm;
      for (size_t f = 0; f < faces.size(); ++f) {
        const double d = toward_camera(faces[f], pts[i].X);
        if (!(on_floor_front && along_floor[f])) on = on || faces[f].distance(pts[i].X) <= o.face_tolerance_mm;
        behind = behind || d < -3 * o.face_tolerance_mm;
        if (d < dmin) dmin = d, face_of[i] = int(f);
      }
      // Obstacles stand on the floor: in front of it, a point's face is the floor (else a wall
      // passing near a box would claim it, and its front would run across that wall).
      if (fl) {
        const double d = toward_camera(faces[0], pts[i].X);
        if (d > 0) dmin = d, face_of[i] = 0;
      }
      pts[i].d = on || behind ? 0.0 : dmin;
      pts[i].s = (pts[i].X - faces[size_t(face_of[i])].p).dot(faces[size_t(face_of[i])].u);
    }
    // Obstacle points, linked into clusters.
    std::vector<size_t> idx;
    for (size_t i = 0; i < pts.size(); ++i)
      if (pts[i].d > o.min_protrusion_mm) idx.push_back(i);
    std::vector<int> label(idx.size(), -1);
    int clusters = 0;
    for (size_t a = 0; a < idx.size(); ++a) {
      if (label[a] >= 0) continue;
      std::vector<size_t> queue{a};
      label[a] = clusters;
      for (size_t q = 0; q < queue.size(); ++q)
        for (size_t b = 0; b < idx.size(); ++b)
          if (label[b] < 0 && cv::norm(pts[idx[queue[q]]].X - pts[idx[b]].X) <= o.link_mm) {
            label[b] = clusters;
            queue.push_back(b);
          }
      ++clusters;
    }
    for (int c = 0; c < clusters; ++c) {
      std::vector<LinePoint*> cl;
      std::map<int, int> votes;
      for (size_t a = 0; a < idx.size(); ++a)
        if (label[a] == c) cl.push_back(&pts[idx[a]]), ++votes[face_of[idx[a]]];
      if (int(cl.size()) < o.min_points) continue;
      // The cluster's face: the one most of its points stand in front of; positions along it.
      int fi = votes.begin()->first;
      for (const auto& [f, n] : votes)
        if (n > votes[fi]) fi = f;
      const Line& l = faces[size_t(fi)];
      for (auto* p : cl) {
        p->s = (p->X - l.p).dot(l.u);
        p->d = toward_camera(l, p->X);
      }
      // The front's displacement: a high quantile, not the maximum (one noisy point would narrow the band).
      std::vector<double> ds;
      for (const auto* p : cl) ds.push_back(p->d);
      std::sort(ds.begin(), ds.end());
      const double dmax = ds.back(), dtop = ds[size_t(0.8 * double(ds.size() - 1))];
      std::vector<const LinePoint*> front, side;
      for (const auto* p : cl) (p->d >= dtop - o.front_band_mm ? front : side).push_back(p);
      std::sort(front.begin(), front.end(), [](const LinePoint* a, const LinePoint* b) { return a->s < b->s; });
      if (front.size() < 2 || front.back()->s - front.front()->s < o.min_width_mm) continue;
      // The front runs along the face (an obstacle's face toward the scanner); where the line climbs
      // an adjoining face (a tunnel corner) the band of largest displacement runs across it.
      {
        std::vector<cv::Vec3d> fx;
        for (const auto* p : front) fx.push_back(p->X);
        if (fx.size() >= 3 && std::abs(fit_pca(fx).u.dot(l.u)) < std::cos(o.max_front_angle_deg * CV_PI / 180.0)) continue;
      }
      ScanObstacle ob;
      ob.laser = laser;
      ob.face = kinds[size_t(fi)];
      ob.protrusion_mm = dmax;
      ob.front_points = int(front.size());
      // Width edges: the stripe's sub-pixel end where the front ends its stripe; else the side
      // face beyond it (the line turns the corner: median position of its points); else the
      // outermost front point.
      // The front's outermost point stands for the stripe's last points when only a few of this
      // obstacle's points follow it on its stripe (the dim, bent last scan lines of a free end).
      // The front's line: fitted to its points, or, for a front shorter than 15 mm (whose fitted
      // direction is noisy) or one not significantly tilted from its face, along the face through
      // the points' mean.
      std::optional<Line> front_line;
      if (front.size() >= 3) {
        std::vector<cv::Vec3d> fx;
        for (const auto* p : front) fx.push_back(p->X);
        front_line = fit_pca(fx);
        if (front.back()->s - front.front()->s < 15.0 || !significant_tilt(front)) front_line->u = l.u;
      }
      std::map<std::pair<size_t, size_t>, const LinePoint*> in_cluster;
      for (const auto* p : cl) in_cluster[{p->stripe, p->index}] = p;
      double edge[2];
      for (int e = 0; e < 2; ++e) {
        const LinePoint* f = e == 0 ? front.front() : front.back();
        {
          const size_t n = stripes[f->stripe].points.size();
          const LinePoint* g = f;
          for (size_t k = 1; k <= 3; ++k) {
            if (e == 0 ? f->index < k : f->index + k >= n) break;
            const auto it = in_cluster.find({f->stripe, e == 0 ? f->index - k : f->index + k});
            if (it == in_cluster.end() || std::abs(it->second->s - f->s) > 3.0) break;
            g = it->second;
            if (e == 0 ? g->index == 0 : g->index + 1 == n) f = g;  // reached the stripe's end
          }
        }
        edge[e] = f->s;
        const ScanStripe& st = stripes[f->stripe];
        // Within kFewEnd points of the stripe's end: those last points (the partial light of the
        // corner pixel, their depth off the front's) stand for the end (checked below by its position).
        const bool at_first = f->index <= kFewEnd, at_last = f->index + 1 + kFewEnd >= st.points.size();
        std::optional<cv::Vec3d> end = at_first ? st.ends[0] : at_last ? st.ends[1] : std::nullopt;
        if (end && front_line) {
          // The end's ray (through the camera centre) where it passes the front's line: the depth
          // of all the front's points, not of the few the end was triangulated with (at x/z ~ 1 a
          // depth error moves the end along the face by as much).
          const cv::Vec3d r = cv::normalize(*end), m = front_line->p, d = front_line->u;
          const double b = r.dot(d), den = 1 - b * b;
          if (den > 1e-9) {
            const double t = (r.dot(m) - b * d.dot(m)) / den;
            if (t > 0) end = r * t;
          }
        }
        if (end) {
          const double s = (*end - l.p).dot(l.u);
          // Beyond the front's outermost point (not the stripe's last points': their depth may be off).
          const double f0 = (e == 0 ? front.front() : front.back())->s;
          if (std::abs(s - f0) <= 3.0 && (e == 0 ? s <= f0 + 0.5 : s >= f0 - 0.5)) {
            edge[e] = s;
            ob.edges[size_t(e)] = "end";
            continue;
          }
        }
        std::vector<double> beyond;
        for (const auto* p : side)
          if (e == 0 ? (p->s < f->s + 0.5 && p->s > f->s - 3.0) : (p->s > f->s - 0.5 && p->s < f->s + 3.0))
            beyond.push_back(p->s);
        if (beyond.size() >= 3) {
          edge[e] = upper_median(beyond);
          ob.edges[size_t(e)] = "side";
        }
      }
      std::vector<double> z;
      cv::Vec3d sum(0, 0, 0), nearest = cl.front()->X;
      for (const auto* p : front) z.push_back(p->X[2]);
      for (const auto* p : cl) {
        sum += p->X;
        if (p->X[2] < nearest[2]) nearest = p->X;
      }
      obstacles::Obstacle& a = ob.obstacle;
      a.id = next_id++;
      a.kind = "positive";
      a.centroid_mm = sum / double(cl.size());
      a.distance_mm = upper_median(z);
      a.range_mm = std::hypot(nearest[0], nearest[2]);
      a.bearing_deg = std::atan2(a.centroid_mm[0], a.centroid_mm[2]) * 180.0 / CV_PI;
      a.width_mm = edge[1] - edge[0];
      a.height_mm = dmax;
      a.points = int(cl.size());
      a.confidence = std::min(1.0, double(front.size()) / 10.0);
      res.obstacles.push_back(std::move(ob));
    }
  }
  return res;
}

}  // namespace binocle::laser
