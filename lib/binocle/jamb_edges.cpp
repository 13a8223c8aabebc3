#include "binocle/jamb_edges.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "binocle/error.hpp"
#include "binocle/fit.hpp"
#include "binocle/stats.hpp"
#include "binocle/image_size.hpp"

namespace binocle::laser {
namespace {


// Integrals of 1 and of (u - c) over [a, b] (empty when b <= a).
inline void seg(double a, double b, double c, double& len, double& mom) {
  if (b <= a) {
    len = mom = 0;
    return;
  }
  len = b - a;
  mom = 0.5 * ((b - c) * (b - c) - (a - c) * (a - c));
}

// The row's prefix sums of 1, k, k^2, p, k p and p^2 (sample k covers [k - 0.5, k + 0.5]), so that a
// segment's whole pixels add to the normal equations in O(1).
struct RowSums {
  std::vector<double> s1, sk, skk, sp, skp;  // size n + 1
  double pp = 0;
  explicit RowSums(const std::vector<double>& p) : s1(p.size() + 1, 0), sk(s1), skk(s1), sp(s1), skp(s1) {
    for (size_t k = 0; k < p.size(); ++k) {
      const double x = double(k);
      s1[k + 1] = s1[k] + 1, sk[k + 1] = sk[k] + x, skk[k + 1] = skk[k] + x * x;
      sp[k + 1] = sp[k] + p[k], skp[k + 1] = skp[k] + x * p[k];
      pp += p[k] * p[k];
    }
  }
};

// Variable projection: for edges (e0, e1) the five levels (left level and slope, middle, right
// level and slope) are linear; returns the residual sum of squares and the levels. The unknowns'
// coefficients of sample k: (len, moment about e0) of its part left of e0, len of its part between
// the edges, (len, moment about e1) of its part right of e1. Whole pixels come from the prefix
// sums, the (at most two) pixels an edge cuts are integrated directly.
double row_cost(const std::vector<double>& p, const RowSums& S, double e0, double e1, double lv[5]) {
  const long n = long(p.size());
  cv::Matx<double, 5, 5> N = cv::Matx<double, 5, 5>::zeros();
  cv::Vec<double, 5> r = cv::Vec<double, 5>::all(0);
  auto clampi = [n](double v) { return std::clamp<long>(long(v), 0, n); };
  // Whole pixels: left [0, l_end), middle [m_begin, m_end), right [r_begin, n).
  const long l_end = clampi(std::floor(e0 - 0.5) + 1), m_begin = clampi(std::ceil(e0 + 0.5));
  const long m_end = std::max(m_begin, clampi(std::floor(e1 - 0.5) + 1)), r_begin = clampi(std::ceil(e1 + 0.5));
  auto sum = [](const std::vector<double>& v, long a, long b) { return b > a ? v[size_t(b)] - v[size_t(a)] : 0.0; };
  auto linear_part = [&](long a, long b, double c, int i) {  // level i, slope i + 1 about c
    const double c1 = sum(S.s1, a, b), ck = sum(S.sk, a, b), ckk = sum(S.skk, a, b);
    const double cp = sum(S.sp, a, b), ckp = sum(S.skp, a, b);
    N(i, i) += c1;
    N(i, i + 1) += ck - c * c1;
    N(i + 1, i + 1) += ckk - 2 * c * ck + c * c * c1;
    r[i] += cp;
    r[i + 1] += ckp - c * cp;
  };
  linear_part(0, l_end, e0, 0);
  linear_part(r_begin, n, e1, 3);
  N(2, 2) += sum(S.s1, m_begin, m_end);
  r[2] += sum(S.sp, m_begin, m_end);
  auto cut_pixel = [&](long k) {
    const double lo = double(k) - 0.5, hi = double(k) + 0.5;
    cv::Vec<double, 5> g;
    double unused = 0;
    seg(lo, std::min(hi, e0), e0, g[0], g[1]);
    seg(std::max(lo, e0), std::min(hi, e1), 0, g[2], unused);
    seg(std::max(lo, e1), hi, e1, g[3], g[4]);
    N += g * g.t();
    r += g * p[size_t(k)];
  };
  for (long k = l_end; k < std::min(m_begin, r_begin); ++k) cut_pixel(k);
  for (long k = std::max(m_end, std::min(m_begin, r_begin)); k < r_begin; ++k) cut_pixel(k);
  for (int i = 0; i < 5; ++i) N(i, i) += 1e-9;  // a level with no support stays at 0
  // N's upper triangle is set (positive definite by the ridge above); a zero pivot leaves x at 0.
  Eigen::Matrix<double, 5, 5> A;
  Eigen::Matrix<double, 5, 1> b;
  for (int i = 0; i < 5; ++i) {
    for (int j = 0; j < 5; ++j) A(i, j) = N(std::min(i, j), std::max(i, j));
    b(i) = r[i];
  }
  double x[5] = {};
  if (const auto sol = solve_spd(A, b, 0.0))
    for (int i = 0; i < 5; ++i) x[i] = (*sol)(i);
  double fit = 0;
  for (int i = 0; i < 5; ++i) lv[i] = x[i], fit += x[i] * r[i];
  return std::max(0.0, S.pp - fit);
}

}  // namespace

bool JambImageOptions::validate(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!(min_height_mm >= 0 && max_height_mm > min_height_mm))
    return fail("jamb image: max_height_mm must exceed min_height_mm >= 0");
  if (!(max_thickness_mm > 0)) return fail("jamb image: max_thickness_mm must be > 0");
  if (!(search_px > 0)) return fail("jamb image: search_px must be > 0");
  if (margin_px < 2) return fail("jamb image: margin_px must be >= 2");
  if (!(min_step >= 0)) return fail("jamb image: min_step must be >= 0");
  if (min_rows < 3) return fail("jamb image: min_rows must be >= 3");
  if (!(outlier_sigmas > 0)) return fail("jamb image: outlier_sigmas must be > 0");
  if (!(ransac_px > 0)) return fail("jamb image: ransac_px must be > 0");
  return true;
}

json JambImageOptions::to_json() const { return json(*this); }

json JambFit::to_json() const {
  if (!ok) return json{{"ok", false}, {"why", why}};
  auto line = [](const EdgeLine& l) {
    return json{{"u_px", l.a}, {"du_dv", l.b}, {"v0_px", l.v0}, {"rows", l.rows},
                {"rms_px", l.rms_px}};
  };
  json j{{"ok", true}, {"thickness_mm", thickness_mm}, {"v_px", v_px},
          {"front", line(front)}, {"back", line(back)}};
  if (std::isfinite(thickness_right_mm)) {
    j["thickness_left_mm"] = thickness_left_mm;
    j["thickness_right_mm"] = thickness_right_mm;
    j["weight_right"] = weight_right;
    j["right_front"] = line(right_front);
    j["right_back"] = line(right_back);
    j["thickness_stereo_mm"] = std::isfinite(thickness_stereo_mm) ? json(thickness_stereo_mm) : json();
  }
  if (std::isfinite(corner_front_mm)) j["corner_mm"] = {corner_lateral_mm, corner_front_mm};
  return j;
}

RowEdges fit_row_edges(const std::vector<double>& p, double e0_lo, double e0_hi, double e1_lo, double e1_hi,
                       double min_width) {
  RowEdges out;
  if (p.size() < 5 || !(e0_hi >= e0_lo) || !(e1_hi >= e1_lo)) return out;
  double lv[5];
  const RowSums sums(p);
  double best = std::numeric_limits<double>::infinity(), b0 = 0, b1 = 0;
  auto ok = [&](double a, double b) {
    return b - a >= min_width && a >= e0_lo && a <= e0_hi && b >= e1_lo && b <= e1_hi;
  };
  // Coarse grid, then a pattern search down to 1e-3 px.
  constexpr double kGrid = 0.25;
  for (double a = e0_lo; a <= e0_hi + 1e-9; a += kGrid)
    for (double b = std::max(e1_lo, a + min_width); b <= e1_hi + 1e-9; b += kGrid) {
      const double c = row_cost(p, sums, a, b, lv);
      if (c < best) best = c, b0 = a, b1 = b;
    }
  if (!std::isfinite(best)) return out;
  for (double s = kGrid / 2; s > 1e-3; s *= 0.5) {
    bool moved = true;
    for (int it = 0; moved && it < 20; ++it) {
      moved = false;
      const double cand[4][2] = {{b0 - s, b1}, {b0 + s, b1}, {b0, b1 - s}, {b0, b1 + s}};
      for (const auto& c : cand) {
        if (!ok(c[0], c[1])) continue;
        const double v = row_cost(p, sums, c[0], c[1], lv);
        if (v < best) best = v, b0 = c[0], b1 = c[1], moved = true;
      }
    }
  }
  row_cost(p, sums, b0, b1, lv);
  out.ok = true;
  out.e0 = b0;
  out.e1 = b1;
  out.level[0] = lv[0];
  out.level[1] = lv[2];
  out.level[2] = lv[3];
  out.rms = std::sqrt(best / double(p.size()));
  constexpr double kLim = 2e-3;
  out.at_limit = b0 - e0_lo < kLim || e0_hi - b0 < kLim || b1 - e1_lo < kLim || e1_hi - b1 < kLim ||
                 (b1 - b0) - min_width < kLim;
  return out;
}

EdgeLine fit_edge_line(const std::vector<cv::Point2d>& pts, double k, double ransac_px) {
  EdgeLine L;
  if (pts.size() < 2) return L;
  double v0 = 0;
  for (const auto& p : pts) v0 += p.y;
  L.v0 = v0 / double(pts.size());
  // RANSAC over row pairs (deterministic): the line most rows agree on within ransac_px, so rows
  // whose edge was lost to a background as bright as the face do not pull it.
  std::vector<char> in(pts.size(), 0);
  {
    uint64_t state = 0x9e3779b97f4a7c15ULL;
    auto next = [&]() {
      state = state * 6364136223846793005ULL + 1442695040888963407ULL;
      return size_t(state >> 33) % pts.size();
    };
    size_t best = 0;
    double ba = pts[0].x, bb = 0;
    for (int it = 0; it < 300; ++it) {
      const auto &p = pts[next()], &q = pts[next()];
      if (std::abs(p.y - q.y) < 10) continue;
      const double b = (q.x - p.x) / (q.y - p.y), a = p.x + b * (L.v0 - p.y);
      size_t c = 0;
      for (const auto& r : pts) c += std::abs(r.x - (a + b * (r.y - L.v0))) <= ransac_px;
      if (c > best) best = c, ba = a, bb = b;
    }
    for (size_t i = 0; i < pts.size(); ++i) in[i] = std::abs(pts[i].x - (ba + bb * (pts[i].y - L.v0))) <= ransac_px;
  }
  for (int round = 0; round < 10; ++round) {
    double n = 0, sv = 0, su = 0, svv = 0, svu = 0;
    for (size_t i = 0; i < pts.size(); ++i) {
      if (!in[i]) continue;
      const double v = pts[i].y - L.v0, u = pts[i].x;
      n += 1, sv += v, su += u, svv += v * v, svu += v * u;
    }
    if (n < 2) {
      L.rows = 0;
      return L;
    }
    const double var = svv - sv * sv / n;
    L.b = var > 1e-12 ? (svu - sv * su / n) / var : 0;
    L.a = (su - L.b * sv) / n;
    std::vector<double> res, in_res;
    for (size_t i = 0; i < pts.size(); ++i) {
      res.push_back(std::abs(pts[i].x - L.at(pts[i].y)));
      if (in[i]) in_res.push_back(res.back());
    }
    const double thr = std::min(ransac_px, std::max(1e-6, k * kMadToSigma * upper_median(in_res)));
    bool changed = false;
    double ss = 0;
    int m = 0;
    for (size_t i = 0; i < pts.size(); ++i) {
      const char now = res[i] <= thr;
      changed |= now != in[i];
      in[i] = now;
      if (now) ss += res[i] * res[i], ++m;
    }
    L.rows = m;
    L.rms_px = m ? std::sqrt(ss / m) : 0;
    if (!changed) break;
  }
  return L;
}

void advance(Result& res, double forward_mm, double lateral_mm, double turn_deg) {
  if (!res.door) return;
  Door& d = *res.door;
  const double c = std::cos(turn_deg * M_PI / 180), s = std::sin(turn_deg * M_PI / 180);
  // (lateral, forward) in the old frame -> the new one: shifted, then turned by -turn_deg.
  // A jamb without front-face points (front NaN) turns about the door's distance.
  const double z0 = d.distance_mm;
  auto move = [&](double& lat, double& fwd) {
    const double l = lat - lateral_mm, f = (std::isfinite(fwd) ? fwd : z0) - forward_mm;
    lat = l * c - f * s;
    if (std::isfinite(fwd)) fwd = f * c + l * s;
  };
  for (size_t j = 0; j < 2; ++j) move(d.edge_lateral_mm[j], d.front_mm[j]);
  move(d.lateral_mm, d.distance_mm);
}

namespace {
// measure_jambs without the door's jamb_edges record (set once by measure_jambs from the fits).
std::array<JambFit, 2> fit_jambs(Result& res, const cv::Mat& image, const Rig& rig, const JambImageOptions& o,
                                 bool camera_frame, const cv::Mat& right_image) {
  std::string why;
  if (!o.validate(&why)) throw Error(ExitCode::usage, "bad options: " + why);
  if (!rig.has_rectification()) throw_bad_input("", "rig has no rectification (P1, P2, Q)");
  check_size(image.size(), rig.image_size, "", "the rig says", "", "image");
  if (!right_image.empty() && !rig.right) throw_bad_input("", "a right image needs the rig's right camera");
  if (!right_image.empty() && (right_image.size() != image.size() || right_image.type() != image.type()))
    throw_bad_input("", "the right image must have the left one's size and type");
  if ((image.depth() != CV_8U && image.depth() != CV_32F) || (image.channels() != 1 && image.channels() != 3))
    throw_bad_input("", "image must be 8-bit or float, grey or BGR");
  std::array<JambFit, 2> fits;
  if (!res.door || !res.floor) {
    for (auto& f : fits) f.why = res.door ? "no floor" : "no door";
    return fits;
  }
  // The profile images: (blue + green) / 2 of BGR.
  auto profile_image = [](const cv::Mat& image) {
    cv::Mat d, img;
    image.convertTo(d, CV_64F);
    if (d.channels() == 3) {
      std::vector<cv::Mat> ch;
      cv::split(d, ch);
      img = 0.5 * (ch[0] + ch[1]);
    } else {
      img = d;
    }
    return img;
  };
  const bool stereo = !right_image.empty();
  std::array<cv::Mat, 2> imgs = {profile_image(image), stereo ? profile_image(right_image) : cv::Mat()};
  Door& door = *res.door;
  const obstacles::Plane& fl = *res.floor;
  const cv::Vec3d up = -fl.n;
  cv::Vec3d fwd = cv::Vec3d(0, 0, 1) - up * up[2];
  fwd *= 1.0 / cv::norm(fwd);
  const cv::Vec3d right = fwd.cross(up);
  // Per camera (0 left, 1 right): rotation to its rectified frame, rectified intrinsics and its
  // centre in the left rectified frame (the right one: (B, 0, 0) with P2(0,3) = -f B).
  struct Cam {
    cv::Matx33d R;
    double f = 0, cx = 0, cy = 0;
    cv::Vec3d C;
  };
  std::array<Cam, 2> cams;
  for (int c = 0; c < 2; ++c) {
    cv::Mat r, p;
    (c ? rig.R2 : rig.R1).convertTo(r, CV_64F);
    (c ? rig.P2 : rig.P1).convertTo(p, CV_64F);
    cams[size_t(c)].R = cv::Matx33d(r.ptr<double>());
    cams[size_t(c)].f = p.at<double>(0, 0);
    cams[size_t(c)].cx = p.at<double>(0, 2);
    cams[size_t(c)].cy = p.at<double>(1, 2);
    cams[size_t(c)].C = cv::Vec3d(-p.at<double>(0, 3) / p.at<double>(0, 0), 0, 0);
  }
  const cv::Matx33d R1 = cams[0].R;
  // The front plane: through both jambs' front faces (yaw from their difference when both exist).
  std::array<double, 2> el = door.edge_lateral_mm, ff = door.front_mm;
  const bool from_stereo = stereo && o.front_from_stereo;
  if (from_stereo && !std::isfinite(ff[0]) && !std::isfinite(ff[1])) ff = {door.distance_mm, door.distance_mm};
  // Everything below in the left rectified frame (Rin: the points' frame to it).
  const cv::Matx33d Rin = camera_frame ? R1 : cv::Matx33d::eye();
  cv::Vec3d n, m;
  double dn = 0;
  auto set_plane = [&]() {
    double slope = 0, base_f = 0, base_s = 0;
    if (std::isfinite(ff[0]) && std::isfinite(ff[1]) && std::abs(el[1] - el[0]) > 1) {
      slope = (ff[1] - ff[0]) / (el[1] - el[0]);
      base_f = ff[0], base_s = el[0];
    } else if (std::isfinite(ff[0]) || std::isfinite(ff[1])) {
      base_f = std::isfinite(ff[0]) ? ff[0] : ff[1];
      base_s = std::isfinite(ff[0]) ? el[0] : el[1];
    } else {
      return false;
    }
    n = Rin * (fwd - slope * right);
    n *= 1.0 / cv::norm(n);
    dn = n.dot(Rin * (base_s * right + base_f * fwd));
    m = n.cross(Rin * up);
    m *= 1.0 / cv::norm(m);
    return true;
  };
  if (!set_plane()) {
    for (auto& x : fits) x.why = "no front-face points";
    return fits;
  }
  auto point = [&](double lat, double fw, double h) { return Rin * (lat * right + fw * fwd + (h - fl.d) * up); };
  // A camera's rectified ray direction (its origin: the camera's centre).
  auto ray = [&](const Cam& K, double u, double v) {
    return cv::Vec3d((u - K.cx) / K.f, (v - K.cy) / K.f, 1.0);
  };
  // Image (raw or rectified) <-> rectified pixel, per camera.
  auto to_image = [&](int c, const std::vector<cv::Vec3d>& X) {
    const Cam& K = cams[size_t(c)];
    std::vector<cv::Point2d> uv;
    if (o.rectified) {
      for (const auto& x : X) {
        const cv::Vec3d y = x - K.C;
        uv.emplace_back(K.cx + K.f * y[0] / y[2], K.cy + K.f * y[1] / y[2]);
      }
      return uv;
    }
    std::vector<cv::Point3d> pc;
    for (const auto& x : X) {
      const cv::Vec3d y = K.R.t() * (x - K.C);
      pc.emplace_back(y[0], y[1], y[2]);
    }
    return project_points(c ? *rig.right : rig.left, rig.model, pc);
  };
  auto to_rect = [&](int c, const std::vector<cv::Point2d>& uv) {
    if (o.rectified) return uv;
    const Cam& K = cams[size_t(c)];
    std::vector<cv::Point2d> out;
    for (const auto& q : undistort_to_normalized(c ? *rig.right : rig.left, rig.model, uv)) {
      const cv::Vec3d r = K.R * cv::Vec3d(q.x, q.y, 1.0);
      out.emplace_back(K.cx + K.f * r[0] / r[2], K.cy + K.f * r[1] / r[2]);
    }
    return out;
  };
  // A jamb's two edges in camera c's image: per-row two-edge fits, then robust lines (rectified).
  struct Edges {
    EdgeLine front, back;
    size_t rows = 0;  // rows with both edges
  };
  auto fit_edges = [&](int c, bool left, double lat, double fw_c) {
    Edges E;
    const cv::Mat& img = imgs[size_t(c)];
    // Predicted corner and deepest back edge along the jamb, 1 mm apart in height.
    std::vector<cv::Vec3d> corner, back;
    for (double h = o.min_height_mm; h <= o.max_height_mm; h += 1.0) {
      const cv::Vec3d C = point(lat, fw_c, h);
      corner.push_back(C);
      back.push_back(C + o.max_thickness_mm * n);
    }
    const auto uc = to_image(c, corner), ub = to_image(c, back);
    // Per image row, the nearest sample.
    std::vector<cv::Point2d> pf, pb;  // image (row-fit) edges
    int last_row = std::numeric_limits<int>::min();
    for (size_t i = 0; i < uc.size(); ++i) {
      const int v = int(std::lround(uc[i].y));
      if (v == last_row || v < 0 || v >= img.rows) continue;
      if (std::abs(uc[i].y - v) > 0.5) continue;
      last_row = v;
      const double w = std::abs(ub[i].x - uc[i].x);  // largest face width, px
      // Edge ranges in image columns: the corner +- search; the back edge on the opening's side.
      double e0_lo, e0_hi, e1_lo, e1_hi;
      if (left) {
        e0_lo = uc[i].x - o.search_px, e0_hi = uc[i].x + o.search_px;
        e1_lo = e0_lo, e1_hi = e0_hi + w;
      } else {
        e1_lo = uc[i].x - o.search_px, e1_hi = uc[i].x + o.search_px;
        e0_lo = e1_lo - w, e0_hi = e1_hi;
      }
      const int x0 = int(std::floor(e0_lo)) - o.margin_px, x1 = int(std::ceil(e1_hi)) + o.margin_px;
      if (x0 < 0 || x1 >= img.cols) continue;
      std::vector<double> prof(size_t(x1 - x0 + 1));
      for (int x = x0; x <= x1; ++x) prof[size_t(x - x0)] = img.at<double>(v, x);
      const RowEdges re = fit_row_edges(prof, e0_lo - x0, e0_hi - x0, e1_lo - x0, e1_hi - x0);
      if (!re.ok || re.at_limit) continue;  // at a search limit: the edge is not in the window
      if (std::abs(re.level[0] - re.level[1]) < o.min_step || std::abs(re.level[1] - re.level[2]) < o.min_step)
        continue;
      const double uf = left ? re.e0 : re.e1, ubk = left ? re.e1 : re.e0;
      pf.emplace_back(x0 + uf, v);
      pb.emplace_back(x0 + ubk, v);
    }
    E.rows = pf.size();
    if (int(pf.size()) >= o.min_rows) {
      E.front = fit_edge_line(to_rect(c, pf), o.outlier_sigmas, o.ransac_px);
      E.back = fit_edge_line(to_rect(c, pb), o.outlier_sigmas, o.ransac_px);
    }
    return E;
  };
  // Thickness from a back-edge ray of camera c at row v against the inner face through corner C.
  auto thickness_at = [&](int c, const cv::Vec3d& C, double u, double v) {
    const Cam& K = cams[size_t(c)];
    const cv::Vec3d rb = ray(K, u, v);
    const cv::Vec3d B = K.C + rb * (m.dot(C - K.C) / m.dot(rb));
    return n.dot(B) - dn;
  };

  auto corner_fw = [&](double lat) { return (dn - n.dot(Rin * (lat * right))) / n.dot(Rin * fwd); };
  // front_from_stereo: each jamb's front corner triangulated from its two image lines (at the
  // left line's middle row), then the front plane through them (depth, and yaw from both).
  constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
  std::array<cv::Vec2d, 2> corner_stereo{cv::Vec2d(kNaN, kNaN), cv::Vec2d(kNaN, kNaN)};
  if (from_stereo) {
    std::array<double, 2> el2 = el, ff2 = ff;
    int got = 0;
    for (int j = 0; j < 2; ++j) {
      if (!std::isfinite(el[size_t(j)])) continue;
      const double lat = el[size_t(j)];
      const Edges L = fit_edges(0, j == 0, lat, corner_fw(lat)), Rt = fit_edges(1, j == 0, lat, corner_fw(lat));
      if (L.front.rows < o.min_rows || Rt.front.rows < o.min_rows) continue;
      const double v = L.front.v0, d = L.front.at(v) - Rt.front.at(v);
      if (!(d > 0)) continue;
      const cv::Vec3d X = Rin.t() * (ray(cams[0], L.front.at(v), v) * (cams[0].f * cams[1].C[0] / d));
      el2[size_t(j)] = X.dot(right);
      ff2[size_t(j)] = X.dot(fwd);
      corner_stereo[size_t(j)] = cv::Vec2d(el2[size_t(j)], ff2[size_t(j)]);
      ++got;
    }
    if (got) {
      // A jamb without a triangulated corner keeps the prior's front depth, shifted as the other's.
      for (int j = 0; j < 2 && got == 1; ++j)
        if (!std::isfinite(corner_stereo[size_t(j)][0]) && std::isfinite(ff[size_t(j)])) {
          const size_t k = size_t(1 - j);
          ff2[size_t(j)] = ff[size_t(j)] + (ff2[k] - ff[k]);
        }
      el = el2, ff = ff2;
      set_plane();
    }
  }

  for (int j = 0; j < 2; ++j) {
    JambFit& fit = fits[size_t(j)];
    fit.corner_lateral_mm = corner_stereo[size_t(j)][0];
    fit.corner_front_mm = corner_stereo[size_t(j)][1];
    const bool left = j == 0;
    if (!std::isfinite(el[size_t(j)])) {
      fit.why = "no inner face";
      continue;
    }
    const double lat = el[size_t(j)];
    const double fw_c = corner_fw(lat);  // front plane at the corner
    const Edges L = fit_edges(0, left, lat, fw_c);
    if (int(L.rows) < o.min_rows) {
      fit.why = cv::format("%zu rows with both edges (need %d)", L.rows, o.min_rows);
      continue;
    }
    fit.front = L.front;
    fit.back = L.back;
    if (fit.front.rows < o.min_rows || fit.back.rows < o.min_rows) {
      fit.why = cv::format("%d / %d inlier rows (need %d)", fit.front.rows, fit.back.rows, o.min_rows);
      continue;
    }
    // Rays at the fitted rows' middle: the corner on the front plane, the back edge on the inner
    // face through the corner (perpendicular to the front plane, vertical).
    fit.v_px = 0.5 * (fit.front.v0 + fit.back.v0);
    const cv::Vec3d rf = ray(cams[0], fit.front.at(fit.v_px), fit.v_px);
    const cv::Vec3d C = rf * (dn / n.dot(rf));
    fit.thickness_left_mm = thickness_at(0, C, fit.back.at(fit.v_px), fit.v_px);
    fit.thickness_mm = fit.thickness_left_mm;
    if (stereo) {
      // The same fit in the right image; its back-edge ray against the same inner face. Combined
      // by the inverse variance of each back line at v (rms^2 / rows, times (d thickness / d u)^2).
      const Edges Rt = fit_edges(1, left, lat, fw_c);
      if (Rt.front.rows >= o.min_rows && Rt.back.rows >= o.min_rows) {
        fit.right_front = Rt.front;
        fit.right_back = Rt.back;
        // Row v of the left rectified image is row v of the right one. The right camera's own
        // corner (its front-corner ray on the front plane): a front-plane depth error then scales
        // its corner and back edge alike, as for the left camera (with the left's corner, 2 mm of
        // front depth gave 0.5 mm of thickness).
        const cv::Vec3d rfr = ray(cams[1], Rt.front.at(fit.v_px), fit.v_px);
        const cv::Vec3d Cr = cams[1].C + rfr * ((dn - n.dot(cams[1].C)) / n.dot(rfr));
        fit.thickness_right_mm = thickness_at(1, Cr, Rt.back.at(fit.v_px), fit.v_px);
        auto var = [&](int c, const cv::Vec3d& Cc, const EdgeLine& b) {
          const double du = 0.1;
          const double s = (thickness_at(c, Cc, b.at(fit.v_px) + du, fit.v_px) -
                            thickness_at(c, Cc, b.at(fit.v_px), fit.v_px)) / du;
          const double rms = std::max(b.rms_px, 1e-3);
          return s * s * rms * rms / double(b.rows);
        };
        const double wl = 1.0 / var(0, C, fit.back), wr = 1.0 / var(1, Cr, Rt.back);
        if (o.combine_right) {
          fit.thickness_mm = (wl * fit.thickness_left_mm + wr * fit.thickness_right_mm) / (wl + wr);
          fit.weight_right = wr / (wl + wr);
        }
        // Stereo check: the corner and the back edge triangulated from their two image lines
        // (independent of the front and inner-face planes); the thickness along n between them.
        auto triangulate = [&](double ul, double ur) {
          const double d = ul - ur;
          return d > 0 ? ray(cams[0], ul, fit.v_px) * (cams[0].f * cams[1].C[0] / d)
                       : cv::Vec3d(0, 0, std::numeric_limits<double>::quiet_NaN());
        };
        const cv::Vec3d Cs = triangulate(fit.front.at(fit.v_px), Rt.front.at(fit.v_px));
        const cv::Vec3d Bs = triangulate(fit.back.at(fit.v_px), Rt.back.at(fit.v_px));
        fit.thickness_stereo_mm = n.dot(Bs - Cs);
      }
    }
    fit.ok = fit.thickness_mm > 0 && fit.thickness_mm <= o.max_thickness_mm;
    if (!fit.ok) fit.why = cv::format("thickness %.2f mm out of (0, max_thickness_mm]", fit.thickness_mm);
  }
  int measured = 0;
  for (int j = 0; j < 2; ++j)
    if (fits[size_t(j)].ok) {
      door.jamb_thickness_mm[size_t(j)] = fits[size_t(j)].thickness_mm;
      ++measured;
    }
  if (measured) door.jamb_method = measured == 2 ? "image" : "image+laser";
  return fits;
}
}  // namespace

std::array<JambFit, 2> measure_jambs(Result& res, const cv::Mat& image, const Rig& rig, const JambImageOptions& o,
                                     bool camera_frame, const cv::Mat& right_image) {
  const std::array<JambFit, 2> fits = fit_jambs(res, image, rig, o, camera_frame, right_image);
  if (res.door) res.door->jamb_edges = json::array({fits[0].to_json(), fits[1].to_json()});
  return fits;
}

}  // namespace binocle::laser
