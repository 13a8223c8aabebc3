// The simulator: per-pixel ray casting through the true distorted camera model, procedural
// surface textures, Lambertian shading, line lasers with shadows, sensor noise, and the truth.
#include "binocle/synth.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <numeric>
#include <array>
#include <random>

#include <opencv2/calib3d.hpp>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include "binocle/interrupt.hpp"
#include "binocle/run_context.hpp"
#include "binocle/error.hpp"
#include "binocle/synth_scene.hpp"

namespace binocle::synth {
namespace {

constexpr double kDeg = CV_PI / 180.0;
constexpr double kInf = std::numeric_limits<double>::infinity();

// ---------------------------------------------------------------- camera model
// OpenCV's plumb_bob / rational model, evaluated here so that rendering, projection and
// undistortion use one implementation.
struct CamModel {
  double fx = 1, fy = 1, cx = 0, cy = 0;
  double k[8] = {0, 0, 0, 0, 0, 0, 0, 0};  // k1 k2 p1 p2 k3 k4 k5 k6

  double r2_fold = kInf;  // squared normalized radius where the radial map r -> r * rad(r) folds back

  explicit CamModel(const Camera& c) {
    fx = c.fx();
    fy = c.fy();
    cx = c.cx();
    cy = c.cy();
    for (int i = 0; i < std::min<int>(8, int(c.D.total())); ++i) k[i] = c.D.at<double>(0, i);
    // Beyond the first radius where d(r * rad)/dr <= 0 the model maps rays back inwards: those
    // rays are not imaged (a pixel there would be seen twice), so projection and undistortion stop at it.
    for (int i = 1; i <= 40000; ++i) {
      const double r = i * 5e-4, r2 = r * r;
      const double a = 1 + r2 * (k[0] + r2 * (k[1] + r2 * k[4]));
      const double b = 1 + r2 * (k[5] + r2 * (k[6] + r2 * k[7]));
      const double da = 2 * r * (k[0] + r2 * (2 * k[1] + 3 * r2 * k[4]));
      const double db = 2 * r * (k[5] + r2 * (2 * k[6] + 3 * r2 * k[7]));
      if (!(b > 0) || a / b + r * (da * b - a * db) / (b * b) <= 0) {
        r2_fold = r2;
        break;
      }
    }
  }
  // normalized undistorted (x, y) -> normalized distorted, with the Jacobian.
  void distort(double x, double y, double& xd, double& yd, double J[4]) const {
    const double r2 = x * x + y * y;
    const double a = 1 + r2 * (k[0] + r2 * (k[1] + r2 * k[4]));
    const double b = 1 + r2 * (k[5] + r2 * (k[6] + r2 * k[7]));
    const double da = k[0] + r2 * (2 * k[1] + 3 * r2 * k[4]);
    const double db = k[5] + r2 * (2 * k[6] + 3 * r2 * k[7]);
    const double rad = a / b, drad = (da * b - a * db) / (b * b);
    const double p1 = k[2], p2 = k[3];
    xd = x * rad + 2 * p1 * x * y + p2 * (r2 + 2 * x * x);
    yd = y * rad + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y;
    if (J) {
      J[0] = rad + 2 * x * x * drad + 2 * p1 * y + 6 * p2 * x;
      J[1] = 2 * x * y * drad + 2 * p1 * x + 2 * p2 * y;
      J[2] = 2 * x * y * drad + 2 * p1 * x + 2 * p2 * y;
      J[3] = rad + 2 * y * y * drad + 6 * p1 * y + 2 * p2 * x;
    }
  }
  bool project(const cv::Vec3d& X, double& u, double& v) const {
    if (X[2] <= 1e-9) return false;
    const double x = X[0] / X[2], y = X[1] / X[2];
    if (x * x + y * y >= r2_fold) return false;
    double xd, yd;
    distort(x, y, xd, yd, nullptr);
    u = fx * xd + cx;
    v = fy * yd + cy;
    return true;
  }
  // pixel -> normalized undistorted coordinates by Newton's method; false when it does not
  // converge or lands beyond the fold of the distortion (no real ray reaches that pixel).
  bool undistort(double u, double v, double& x, double& y) const {
    const double xd0 = (u - cx) / fx, yd0 = (v - cy) / fy;
    x = xd0;
    y = yd0;
    double J[4];
    for (int it = 0; it < 50; ++it) {
      double xd, yd;
      distort(x, y, xd, yd, J);
      const double ex = xd - xd0, ey = yd - yd0;
      const double det = J[0] * J[3] - J[1] * J[2];
      if (!(det > 1e-6)) return false;
      const double dx = (J[3] * ex - J[1] * ey) / det, dy = (-J[2] * ex + J[0] * ey) / det;
      x -= dx;
      y -= dy;
      if (std::abs(dx) + std::abs(dy) < 1e-15) break;
    }
    double xd, yd;
    distort(x, y, xd, yd, J);
    if (!(J[0] * J[3] - J[1] * J[2] > 1e-6) || !(x * x + y * y < r2_fold)) return false;
    return std::abs(xd - xd0) * fx + std::abs(yd - yd0) * fy < 1e-7;
  }
};

// ---------------------------------------------------------------- procedural texture
inline uint32_t hash3(int32_t x, int32_t y, uint32_t seed) {
  uint32_t h = uint32_t(x) * 0x8da6b343u ^ uint32_t(y) * 0xd8163841u ^ seed * 0xcb1ab31fu;
  h ^= h >> 16;
  h *= 0x7feb352du;
  h ^= h >> 15;
  h *= 0x846ca68bu;
  h ^= h >> 16;
  return h;
}
inline double lattice(int32_t x, int32_t y, uint32_t seed) { return double(hash3(x, y, seed) >> 8) * (1.0 / 16777216.0); }

// Value noise in [0, 1], smooth (C1) in (x, y).
inline double value_noise(double x, double y, uint32_t seed) {
  const double fx = std::floor(x), fy = std::floor(y);
  const int32_t ix = int32_t(fx), iy = int32_t(fy);
  double tx = x - fx, ty = y - fy;
  tx = tx * tx * (3 - 2 * tx);
  ty = ty * ty * (3 - 2 * ty);
  const double a = lattice(ix, iy, seed), b = lattice(ix + 1, iy, seed);
  const double c = lattice(ix, iy + 1, seed), d = lattice(ix + 1, iy + 1, seed);
  return (a + (b - a) * tx) + ((c + (d - c) * tx) - (a + (b - a) * tx)) * ty;
}

// Value noise in [0, 1] with `cells` lattice cells per unit of x and y, periodic with period 1.
inline double periodic_value_noise(double x, double y, int cells, uint32_t seed) {
  x *= cells;
  y *= cells;
  const double fx = std::floor(x), fy = std::floor(y);
  auto wrap = [cells](double v) { return int32_t(v - cells * std::floor(v / cells)); };
  const int32_t ix = wrap(fx), iy = wrap(fy), jx = (ix + 1) % cells, jy = (iy + 1) % cells;
  double tx = x - fx, ty = y - fy;
  tx = tx * tx * (3 - 2 * tx);
  ty = ty * ty * (3 - 2 * ty);
  const double a = lattice(ix, iy, seed), b = lattice(jx, iy, seed);
  const double c = lattice(ix, jy, seed), d = lattice(jx, jy, seed);
  return (a + (b - a) * tx) + ((c + (d - c) * tx) - (a + (b - a) * tx)) * ty;
}

double albedo_at(const Material& m, double s0, double s1) {
  switch (m.type) {
    case MaterialType::plain: return m.albedo;
    case MaterialType::texture: {
      double sum = 0, norm = 0, amp = 1, scale = m.scale_mm;
      for (int o = 0; o < m.octaves; ++o) {
        sum += amp * (2 * value_noise(s0 / scale, s1 / scale, uint32_t(m.seed * 131 + o)) - 1);
        norm += amp;
        amp *= 0.6;
        scale *= 0.5;
      }
      return std::clamp(m.albedo * (1 + m.contrast * 1.7 * sum / norm), 0.0, 1.0);
    }
    case MaterialType::stripes: {
      const double th = m.orientation_deg * kDeg;
      const double w = s0 * std::cos(th) + s1 * std::sin(th);
      const double sn = std::sin(2 * CV_PI * w / m.period_mm);
      const double v = m.square ? (sn >= 0 ? 1.0 : -1.0) : sn;
      return std::clamp(m.albedo * (1 + m.contrast * v), 0.0, 1.0);
    }
    case MaterialType::dots: {  // one dark disc per jittered cell: coverage pi r^2 density
      const double c = 10.0 / std::sqrt(m.density);
      const double fx = std::floor(s0 / c), fy = std::floor(s1 / c);
      const uint32_t h = hash3(int32_t(fx), int32_t(fy), uint32_t(m.seed * 977 + 11));
      const double span = c - 2 * m.radius_mm;
      const double px = fx * c + m.radius_mm + span * double(h & 0xffff) / 65536.0;
      const double py = fy * c + m.radius_mm + span * double(h >> 16) / 65536.0;
      const bool in = (s0 - px) * (s0 - px) + (s1 - py) * (s1 - py) < m.radius_mm * m.radius_mm;
      return std::clamp(in ? m.albedo * (1 - m.contrast) : m.albedo, 0.0, 1.0);
    }
    case MaterialType::wallpaper: {  // a value-noise motif repeating with period_mm along both axes
      const double th = m.orientation_deg * kDeg;
      const double w0 = s0 * std::cos(th) + s1 * std::sin(th), w1 = -s0 * std::sin(th) + s1 * std::cos(th);
      const double sum = periodic_value_noise(w0 / m.period_mm, w1 / m.period_mm, m.motif_cells, uint32_t(m.seed * 131)) +
                         0.5 * periodic_value_noise(w0 / m.period_mm, w1 / m.period_mm, 2 * m.motif_cells,
                                                    uint32_t(m.seed * 131 + 1));
      return std::clamp(m.albedo * (1 + m.contrast * (2 * sum / 1.5 - 1)), 0.0, 1.0);
    }
    case MaterialType::carpet: {  // independent uniform grain cells of grain_mm
      const double u = lattice(int32_t(std::floor(s0 / m.grain_mm)), int32_t(std::floor(s1 / m.grain_mm)),
                               uint32_t(m.seed * 613 + 7));
      return std::clamp(m.albedo * (1 + m.contrast * (2 * u - 1)), 0.0, 1.0);
    }
    case MaterialType::dot: {
      const double r2 = s0 * s0 + s1 * s1;
      return std::clamp(m.albedo + m.contrast * std::exp(-r2 / (2 * m.sigma_mm * m.sigma_mm)), 0.0, 1.0);
    }
    case MaterialType::chessboard: {
      const double bx = s0 + (m.cols + 1) * m.square_mm / 2, by = s1 + (m.rows + 1) * m.square_mm / 2;
      if (bx < 0 || by < 0 || bx >= (m.cols + 1) * m.square_mm || by >= (m.rows + 1) * m.square_mm) return m.white;
      const int i = int(std::floor(bx / m.square_mm)), j = int(std::floor(by / m.square_mm));
      return ((i + j) % 2 == 0) ? m.black : m.white;
    }
    case MaterialType::charuco: {
      const double x = s0 + m.origin[0], y = s1 + m.origin[1];
      if (x < 0 || y < 0 || x >= m.cols * m.square_mm || y >= m.rows * m.square_mm) return m.white;
      const int i = int(x / m.square_mm), j = int(y / m.square_mm);
      const int k = m.square_marker[size_t(j * m.cols + i)];
      if (k < 0) return m.black;
      // inside a white square: the marker's cells, read along the marker's own axes
      const cv::Vec2d q = cv::Vec2d(x, y) - m.marker_origin[size_t(k)];
      const double a = q.dot(m.marker_u[size_t(k)]), b = q.dot(m.marker_v[size_t(k)]);
      if (a < 0 || b < 0 || a >= m.marker_mm || b >= m.marker_mm) return m.white;
      const double cell = m.marker_mm / m.cells;
      const int c = std::min(m.cells - 1, int(a / cell)), r = std::min(m.cells - 1, int(b / cell));
      return m.marker_cells[size_t(k) * size_t(m.cells * m.cells) + size_t(r * m.cells + c)] ? m.white : m.black;
    }
    case MaterialType::circles: {
      const double x = s0 + m.origin[0], y = s1 + m.origin[1];
      const double r2 = m.disc_radius_mm * m.disc_radius_mm;
      const int i0 = int(std::floor(y / m.square_mm));
      for (int i = std::max(0, i0); i <= std::min(m.rows - 1, i0 + 1); ++i) {
        const double cy = i * m.square_mm;
        const int j0 = int(std::floor((x / m.square_mm - i % 2) / 2));
        for (int j = std::max(0, j0); j <= std::min(m.cols - 1, j0 + 1); ++j) {
          const double cx = (2 * j + i % 2) * m.square_mm;
          if ((x - cx) * (x - cx) + (y - cy) * (y - cy) < r2) return m.black;
        }
      }
      return m.white;
    }
  }
  return m.albedo;
}

// Board-frame geometry of a calibration target (z = 0): its features in truth order (chessboard
// and charuco inner corners, charuco id = index; circle centres) and its outer rectangle.
struct BoardLayout {
  std::vector<cv::Vec3d> features;
  double x0 = 0, y0 = 0, x1 = 0, y1 = 0;
  cv::Vec3d center() const { return {(x0 + x1) / 2, (y0 + y1) / 2, 0}; }
};

BoardLayout board_layout(const Object& o) {
  BoardLayout b;
  const double sq = o.square_mm, e = o.border_mm;
  switch (o.kind) {
    case ObjectKind::charuco:  // OpenCV's frame: origin at a board corner, corner k at ((k % (X-1)) + 1, (k / (X-1)) + 1)
      for (int r = 0; r + 1 < o.rows; ++r)
        for (int c = 0; c + 1 < o.cols; ++c) b.features.emplace_back((c + 1) * sq, (r + 1) * sq, 0);
      b.x0 = b.y0 = -e;
      b.x1 = o.cols * sq + e;
      b.y1 = o.rows * sq + e;
      break;
    case ObjectKind::circles: {  // OpenCV's asymmetric grid: (row i, col j) at ((2j + i % 2) sq, i sq)
      for (int i = 0; i < o.rows; ++i)
        for (int j = 0; j < o.cols; ++j) b.features.emplace_back((2 * j + i % 2) * sq, i * sq, 0);
      const double m = o.diameter_mm / 2 + e;
      b.x0 = b.y0 = -m;
      b.x1 = (2 * (o.cols - 1) + 1) * sq + m;
      b.y1 = (o.rows - 1) * sq + m;
      break;
    }
    default:  // chessboard: origin at the first inner corner
      for (int r = 0; r < o.rows; ++r)
        for (int c = 0; c < o.cols; ++c) b.features.emplace_back(c * sq, r * sq, 0);
      b.x0 = b.y0 = -sq - e;
      b.x1 = o.cols * sq + e;
      b.y1 = o.rows * sq + e;
  }
  return b;
}

// ---------------------------------------------------------------- primitives
enum class PrimType { plane, quad, box };

struct Prim {
  PrimType type = PrimType::quad;
  int object = -1;     // index into Scene::objects
  int material = -1;
  cv::Vec3d c;         // centre (plane: a point)
  cv::Vec3d a[3];      // unit axes; quad/plane: a[2] = normal
  double h[3] = {0, 0, 0};
  std::vector<cv::Vec4d> holes;  // plane: (u, v, half_u, half_v) rectangles cut out
};

struct Hit {
  double t = kInf;
  int prim = -1;
  int face = 0;
  double s0 = 0, s1 = 0;  // surface (texture) coordinates, mm
  cv::Vec3d n;            // unit normal (unsigned orientation)
};

// Ray o + t d, t in (tmin, hit.t); updates hit when nearer.
inline bool intersect(const Prim& p, int index, const cv::Vec3d& o, const cv::Vec3d& d, double tmin, Hit& hit) {
  if (p.type != PrimType::box) {
    const cv::Vec3d& n = p.a[2];
    const double den = n.dot(d);
    if (std::abs(den) < 1e-14) return false;
    const double t = n.dot(p.c - o) / den;
    if (!(t > tmin && t < hit.t)) return false;
    const cv::Vec3d q = o + t * d - p.c;
    const double lu = q.dot(p.a[0]), lv = q.dot(p.a[1]);
    if (p.type == PrimType::quad) {
      if (std::abs(lu) > p.h[0] || std::abs(lv) > p.h[1]) return false;
    } else {
      for (const auto& hole : p.holes)
        if (std::abs(lu - hole[0]) < hole[2] && std::abs(lv - hole[1]) < hole[3]) return false;
    }
    hit.t = t;
    hit.prim = index;
    hit.face = 0;
    hit.s0 = lu;
    hit.s1 = lv;
    hit.n = n;
    return true;
  }
  const cv::Vec3d oc = o - p.c;
  double tn = -kInf, tf = kInf;
  int fn = 0, ff = 0;
  for (int k = 0; k < 3; ++k) {
    const double ol = oc.dot(p.a[k]), dl = d.dot(p.a[k]);
    if (std::abs(dl) < 1e-14) {
      if (std::abs(ol) > p.h[k]) return false;
      continue;
    }
    double t1 = (-p.h[k] - ol) / dl, t2 = (p.h[k] - ol) / dl;
    int f1 = -(k + 1), f2 = k + 1;
    if (t1 > t2) {
      std::swap(t1, t2);
      std::swap(f1, f2);
    }
    if (t1 > tn) {
      tn = t1;
      fn = f1;
    }
    if (t2 < tf) {
      tf = t2;
      ff = f2;
    }
    if (tn > tf) return false;
  }
  double t = tn;
  int face = fn;
  if (!(t > tmin)) {
    t = tf;
    face = ff;
  }
  if (!(t > tmin && t < hit.t)) return false;
  const int k = std::abs(face) - 1;
  const cv::Vec3d q = oc + t * d;
  const int i0 = (k + 1) % 3, i1 = (k + 2) % 3;
  hit.t = t;
  hit.prim = index;
  hit.face = face;
  hit.s0 = q.dot(p.a[i0]) + 1000.0 * (face + 3);  // faces get distinct texture regions
  hit.s1 = q.dot(p.a[i1]);
  hit.n = p.a[k];
  return true;
}

struct Laser {
  LaserGeometry g;
  const LaserSpec* spec = nullptr;
  bool on = false;
  double tan_half = 1;
};

struct Geometry {
  std::vector<Prim> prims;
  std::vector<Laser> lasers;
  cv::Matx33d R_cw;   // camera (left) from world rotation
  cv::Vec3d P_w;      // left camera position in world
  cv::Vec3d cam_velocity_w{0, 0, 0};
  std::vector<std::pair<cv::Vec3d, cv::Vec3d>> board_pose;  // per object: rvec, tvec (chessboards)
  std::vector<cv::Vec3d> object_center;   // per object, current centre (world or camera frame as given)

  Hit nearest(const cv::Vec3d& o, const cv::Vec3d& d, double tmin = 1e-9) const {
    Hit h;
    for (size_t i = 0; i < prims.size(); ++i) intersect(prims[i], int(i), o, d, tmin, h);
    return h;
  }
  bool occluded(const cv::Vec3d& o, const cv::Vec3d& d, double tmax) const {
    Hit h;
    h.t = tmax;
    for (size_t i = 0; i < prims.size(); ++i)
      if (intersect(prims[i], int(i), o, d, 1e-6, h)) return true;
    return false;
  }
  // Laser irradiance factor (without albedo and power colour) at point p with normal n.
  // `sheet` (optional) receives the irradiance factor before the cosine (for specular terms).
  double laser_factor(const Laser& L, const cv::Vec3d& p, const cv::Vec3d& n, bool check_shadow = true,
                      double* sheet = nullptr) const {
    const double s = L.g.normal.dot(p) - L.g.d;
    const double sig = L.spec->sigma_mm;
    if (std::abs(s) > 5 * sig) return 0;
    const cv::Vec3d v = p - L.g.origin;
    const double along = v.dot(L.g.center_dir);
    if (along <= 0 || std::abs(v.dot(L.g.spread_dir)) > along * L.tan_half) return 0;
    const double r = std::sqrt(v.dot(v));
    const double cosi = std::abs(n.dot(v)) / r;
    if (check_shadow && occluded(L.g.origin, v, 1 - 1e-6)) return 0;
    const double profile = std::exp(-s * s / (2 * sig * sig));
    if (sheet) *sheet = profile * (L.spec->ref_mm / r);
    return profile * cosi * (L.spec->ref_mm / r);
  }
  bool lit(const Laser& L, const cv::Vec3d& p) const {
    const cv::Vec3d v = p - L.g.origin;
    const double along = v.dot(L.g.center_dir);
    if (along <= 0 || std::abs(v.dot(L.g.spread_dir)) > along * L.tan_half) return false;
    return !occluded(L.g.origin, v, 1 - 1e-6);
  }
};

inline uint64_t splitmix(uint64_t& x) {
  uint64_t z = (x += 0x9e3779b97f4a7c15ull);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}
struct Gauss {
  uint64_t state;
  bool have = false;
  double spare = 0;
  explicit Gauss(uint64_t seed) : state(seed) {}
  double uniform() { return (double(splitmix(state) >> 11) + 0.5) * (1.0 / 9007199254740992.0); }
  double operator()() {
    if (have) {
      have = false;
      return spare;
    }
    const double u1 = uniform(), u2 = uniform();
    const double r = std::sqrt(-2 * std::log(u1));
    spare = r * std::sin(2 * CV_PI * u2);
    have = true;
    return r * std::cos(2 * CV_PI * u2);
  }
};
uint64_t mix_seed(uint64_t a, uint64_t b, uint64_t c, uint64_t d, uint64_t e) {
  uint64_t x = a * 0x9e3779b97f4a7c15ull;
  uint64_t h = splitmix(x);
  for (uint64_t v : {b, c, d, e}) {
    x = h ^ (v + 0x632be59bd9b4e019ull);
    h = splitmix(x);
  }
  return h;
}

cv::Matx33d rodrigues(const cv::Vec3d& r) {
  cv::Matx33d R;
  cv::Rodrigues(r, R);
  return R;
}

// Sub-sample pattern of a pixel: a rank-1 lattice of N = S*S points {((i+.5)/N, frac(i*k/N))},
// with k chosen to maximise the shortest dual-lattice vector. Unlike a regular S x S grid it has N
// distinct x and N distinct y positions (edges get N+1 coverage levels, not S+1), and unlike
// random or N-rooks patterns it tiles the image plane as a true lattice, so the centroids of small
// features stay unbiased. For odd S the middle sample (sy = sx = S/2) is the pixel centre.
struct SamplePattern {
  std::vector<cv::Vec2d> offset;  // index sy*S + sx -> (dx, dy) from the pixel centre, px
  explicit SamplePattern(int S) {
    const int N = S * S;
    int best_k = 1;
    double best = -1;
    for (int k = 1; k < std::max(2, N); ++k) {
      if (std::gcd(k, N) != 1) continue;
      double shortest = 1e9;
      for (int n = -N; n <= N; ++n)
        for (int m = -N; m <= N; ++m)
          if ((m != 0 || n != 0) && ((m + k * n) % N + N) % N == 0) shortest = std::min(shortest, std::hypot(m, n));
      if (shortest > best + 1e-9) {
        best = shortest;
        best_k = k;
      }
    }
    const int ic = (N - 1) / 2;
    for (int i = 0; i < N; ++i) {
      const double x = (i + 0.5) / N - 0.5;
      double y = double((i - ic) * best_k) / N + 0.5;
      y = (N % 2 == 1) ? y - std::floor(y) - 0.5 : (i + 0.5) / N - 0.5;
      if (N % 2 == 0) y = std::fmod(double(i * best_k) / N + 0.5 / N, 1.0) - 0.5;
      offset.emplace_back(x, y);
    }
  }
};

std::string frame_name(int i) {
  char buf[16];
  std::snprintf(buf, sizeof buf, "%06d", i);
  return buf;
}

json vec_json(const cv::Vec3d& v) { return json::array({v[0], v[1], v[2]}); }

}  // namespace

// ---------------------------------------------------------------- simulator state
struct Simulator::Impl {
  const Scene* scene = nullptr;
  std::vector<CamModel> cams;                  // 0 left, 1 right
  std::vector<std::vector<cv::Vec2f>> rays;    // per camera, (H*S) x (W*S) normalized coordinates
  int S = 3;
  std::vector<cv::Vec2d> pattern;              // sub-sample offsets, index sy*S + sx
  // right camera in the left frame
  cv::Matx33d R_lr = cv::Matx33d::eye();       // left_from_right rotation (R^T)
  cv::Vec3d C_r{0, 0, 0};                      // right centre in the left frame

  Geometry build(const FrameState& st) const;
  void render_camera(const Geometry& g, int cam, uint64_t seed, int frame, RenderedFrame& out) const;
  // Optics and sensor of one image (`image` 0 laser-on, 1 laser-off): vignetting, defocus, motion
  // blur, noise, clipping, gamma, 8 bit, JPEG.
  cv::Mat expose(cv::Mat radiance, const cv::Mat& zcam, uint64_t seed, int frame, int cam, int image) const;
  cv::Mat defocus(const cv::Mat& radiance, const cv::Mat& zcam) const;
  void render_truth_maps(const Geometry& g, RenderedFrame& out) const;
  json stripes(const Geometry& g) const;
  json objects(const Geometry& g, double t) const;
  bool ray_at(int cam, double u, double v, cv::Vec3d& o, cv::Vec3d& d) const {
    double x, y;
    if (!cams[cam].undistort(u, v, x, y)) return false;
    if (cam == 0) {
      o = {0, 0, 0};
      d = {x, y, 1};
    } else {
      o = C_r;
      d = R_lr * cv::Vec3d(x, y, 1);
    }
    return true;
  }
  bool project(int cam, const cv::Vec3d& X_left, double& u, double& v) const {
    if (cam == 0) return cams[0].project(X_left, u, v);
    return cams[1].project(R_lr.t() * (X_left - C_r), u, v);
  }
};

bool SimOptions::validate(std::string* why) const {
  if (supersample < 0 || supersample > 16) {
    if (why) *why = "supersample must be in 1..16 (0 = the scene's)";
    return false;
  }
  return true;
}

json SimOptions::to_json() const { return *this; }

Simulator Simulator::from_file(const fs::path& scene_yaml, uint64_t seed) {
  SimOptions o;
  o.seed = seed;
  return from_file(scene_yaml, o);
}

Simulator Simulator::from_file(const fs::path& scene_yaml, const SimOptions& options) {
  std::string why;
  if (!options.validate(&why)) throw Error(ExitCode::usage, why);
  auto scene = std::make_unique<Scene>(parse_scene(scene_yaml));
  if (options.supersample > 0) scene->supersample = options.supersample;
  if (options.noise_free) {
    scene->sensor.noise_sigma = 0;
    scene->sensor.shot_gain = 0;
  }
  return Simulator(std::move(scene), options.seed);
}

Simulator::Simulator(std::unique_ptr<Scene> scene, uint64_t seed)
    : scene_(std::move(scene)), seed_(seed), impl_(std::make_unique<Impl>()) {
  Impl& im = *impl_;
  im.scene = scene_.get();
  im.S = scene_->supersample;
  im.pattern = SamplePattern(im.S).offset;
  const Rig& rig = scene_->rig;
  im.cams.emplace_back(rig.left);
  if (rig.is_stereo()) {
    im.cams.emplace_back(*rig.right);
    im.R_lr = rig.R.t();
    im.C_r = -(rig.R.t() * rig.T);
  }
  const int S = im.S, W = rig.image_size.width * S, H = rig.image_size.height * S;
  im.rays.resize(im.cams.size());
  for (size_t c = 0; c < im.cams.size(); ++c) {
    auto& table = im.rays[c];
    table.assign(size_t(W) * H, cv::Vec2f(NAN, NAN));
    const CamModel& cam = im.cams[c];
    cv::parallel_for_(cv::Range(0, H), [&](const cv::Range& r) {
      for (int y = r.start; y < r.end; ++y) {
        for (int x = 0; x < W; ++x) {
          const cv::Vec2d o = im.pattern[size_t((y % S) * S + x % S)];
          const double u = x / S + o[0], v = y / S + o[1];
          double nx, ny;
          if (cam.undistort(u, v, nx, ny)) table[size_t(y) * W + x] = cv::Vec2f(float(nx), float(ny));
        }
      }
    });
  }
}

Simulator::Simulator(Simulator&&) noexcept = default;
Simulator& Simulator::operator=(Simulator&&) noexcept = default;
Simulator::~Simulator() = default;

const Rig& Simulator::rig() const { return scene_->rig; }
int Simulator::frame_count() const { return scene_->frames; }
bool Simulator::has_lasers() const { return !scene_->lasers.empty(); }
const std::string& Simulator::scene_name() const { return scene_->name; }
int Simulator::supersample() const { return scene_->supersample; }
double Simulator::fps() const { return scene_->fps; }

std::vector<cv::Point2d> Simulator::project(int camera, const std::vector<cv::Point3d>& points) const {
  if (camera < 0 || camera >= int(impl_->cams.size())) throw_bad_input("", "no such camera");
  std::vector<cv::Point2d> out;
  for (const auto& p : points) {
    double u = NAN, v = NAN;
    impl_->project(camera, cv::Vec3d(p.x, p.y, p.z), u, v);
    out.emplace_back(u, v);
  }
  return out;
}

double Simulator::ray_table_error_px() const {
  const Impl& im = *impl_;
  const int S = im.S, W = scene_->rig.image_size.width * S, H = scene_->rig.image_size.height * S;
  double worst = 0;
  for (size_t c = 0; c < im.cams.size(); ++c)
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        const cv::Vec2f n = im.rays[c][size_t(y) * W + x];
        if (std::isnan(n[0])) continue;
        double u = 0, v = 0;
        if (!im.cams[c].project({n[0], n[1], 1.0}, u, v)) return kInf;  // a stored ray beyond the fold
        const cv::Vec2d o = im.pattern[size_t((y % S) * S + x % S)];
        const double u0 = x / S + o[0], v0 = y / S + o[1];
        worst = std::max(worst, std::hypot(u - u0, v - v0));
      }
  return worst;
}

FrameState Simulator::default_state(int index) const {
  FrameState st;
  st.index = index;
  st.t_s = index / scene_->fps;
  for (const auto& l : scene_->lasers) {
    LaserState ls;
    ls.pan_deg = l.pan_deg;
    ls.tilt_deg = l.tilt_deg;
    ls.on = l.on;
    if (l.sweep) {
      const double phase = double(index % l.sweep_period) / l.sweep_period;
      const double w = phase < 0.5 ? 2 * phase : 2 - 2 * phase;
      ls.pan_deg = l.sweep_pan[0] + (l.sweep_pan[1] - l.sweep_pan[0]) * w;
      ls.tilt_deg = l.sweep_tilt[0] + (l.sweep_tilt[1] - l.sweep_tilt[0]) * w;
    }
    st.lasers.push_back(ls);
  }
  return st;
}

// ---------------------------------------------------------------- scene -> primitives
Geometry Simulator::Impl::build(const FrameState& st) const {
  const Scene& s = *scene;
  Geometry g;
  const double t = st.t_s;
  cv::Matx33d M;  // world_from_camera rotation
  if (st.rig_pose_world) {
    M = st.rig_pose_world->rotation();
    g.P_w = st.rig_pose_world->translation();
  } else {
    cv::Vec3d ypr = s.pose.ypr_deg;
    ypr[0] += s.pose.yaw_rate_deg_s * t;
    M = camera_axes_in_world(ypr);
    g.P_w = s.pose.position + s.pose.velocity * t;
    g.cam_velocity_w = s.pose.velocity;
  }
  g.R_cw = M.t();
  auto to_cam = [&](const cv::Vec3d& Xw) { return g.R_cw * (Xw - g.P_w); };
  auto dir_cam = [&](const cv::Vec3d& dw) { return g.R_cw * dw; };

  g.board_pose.resize(s.objects.size());
  g.object_center.resize(s.objects.size());
  std::vector<cv::Vec4d> holes;  // world X, Z centre and half extents
  for (const auto& o : s.objects)
    if (o.kind == ObjectKind::hole) holes.emplace_back(o.hole.x, o.hole.z, o.hole.width / 2, o.hole.length / 2);

  auto add_box = [&](int obj, int mat, const cv::Vec3d& cw, const cv::Matx33d& Rw, const cv::Vec3d& size,
                     bool camera_frame) {
    Prim p;
    p.type = PrimType::box;
    p.object = obj;
    p.material = mat;
    p.c = camera_frame ? cw : to_cam(cw);
    for (int k = 0; k < 3; ++k) {
      const cv::Vec3d ax(Rw(0, k), Rw(1, k), Rw(2, k));
      p.a[k] = camera_frame ? ax : dir_cam(ax);
      p.h[k] = size[k] / 2;
    }
    g.prims.push_back(p);
  };
  auto add_quad = [&](int obj, int mat, const cv::Vec3d& cw, const cv::Vec3d& u, const cv::Vec3d& v, double hu,
                      double hv, bool camera_frame) {
    Prim p;
    p.type = PrimType::quad;
    p.object = obj;
    p.material = mat;
    p.c = camera_frame ? cw : to_cam(cw);
    p.a[0] = camera_frame ? u : dir_cam(u);
    p.a[1] = camera_frame ? v : dir_cam(v);
    p.a[2] = cv::normalize(p.a[0].cross(p.a[1]));
    p.h[0] = hu;
    p.h[1] = hv;
    g.prims.push_back(p);
  };

  for (size_t i = 0; i < s.objects.size(); ++i) {
    const Object& o = s.objects[i];
    const int oi = int(i);
    cv::Vec3d center = o.center + o.velocity * t;
    if (o.has_path && s.frames > 1) center = o.center + (o.path_to - o.center) * (double(st.index) / (s.frames - 1));
    g.object_center[i] = center;
    switch (o.kind) {
      case ObjectKind::floor: {
        Prim p;
        p.type = PrimType::plane;
        p.object = oi;
        p.material = o.material;
        p.c = to_cam({0, o.floor_y, 0});
        p.a[0] = dir_cam({1, 0, 0});
        p.a[1] = dir_cam({0, 0, 1});
        p.a[2] = dir_cam({0, 1, 0});
        p.holes = holes;
        g.prims.push_back(p);
        break;
      }
      case ObjectKind::wall: {
        const cv::Vec3d a(o.to[0] - o.from[0], 0, o.to[1] - o.from[1]);
        const double len = cv::norm(a);
        const cv::Vec3d c((o.from[0] + o.to[0]) / 2, o.bottom + o.height / 2, (o.from[1] + o.to[1]) / 2);
        add_quad(oi, o.material, c, a / len, {0, 1, 0}, len / 2, o.height / 2, false);
        break;
      }
      case ObjectKind::quad: {
        const cv::Matx33d R = object_rotation(o.ypr_deg);
        add_quad(oi, o.material, center, R * cv::Vec3d(1, 0, 0), R * cv::Vec3d(0, 1, 0), o.size[0] / 2,
                 o.size[1] / 2, o.camera_frame);
        break;
      }
      case ObjectKind::box:
      case ObjectKind::step:
        add_box(oi, o.material, center, object_rotation(o.ypr_deg), o.size, o.camera_frame);
        break;
      case ObjectKind::door: {
        const cv::Matx33d R = object_rotation(o.ypr_deg);
        auto at = [&](double x, double y, double z) { return center + R * cv::Vec3d(x, y, z); };
        const double H = o.door_height, Wj = o.jamb_width, hw = o.opening / 2;
        const double D = std::max(o.jamb_left, o.jamb_right);
        add_box(oi, o.material, at(-(hw + Wj / 2), H / 2, 0), R, {Wj, H, o.jamb_left}, false);
        add_box(oi, o.material, at(hw + Wj / 2, H / 2, 0), R, {Wj, H, o.jamb_right}, false);
        if (o.lintel > 0)
          add_box(oi, o.material, at(0, H + o.lintel / 2, 0), R, {o.opening + 2 * Wj, o.lintel, D}, false);
        if (o.wall_width > 0) {
          const double wh = H + o.lintel;
          add_box(oi, o.material2, at(-(hw + Wj + o.wall_width / 2), wh / 2, 0), R, {o.wall_width, wh, D}, false);
          add_box(oi, o.material2, at(hw + Wj + o.wall_width / 2, wh / 2, 0), R, {o.wall_width, wh, D}, false);
        }
        if (o.step_height > 0)
          add_box(oi, o.material3, at(0, o.step_height / 2, 0), R, {o.opening, o.step_height, o.step_depth}, false);
        if (!o.open) add_box(oi, o.material2, at(0, H / 2, 0), R, {o.opening, H, D}, false);
        break;
      }
      case ObjectKind::hole: {
        const HoleSpec& h = o.hole;
        const double y = -h.depth;
        add_quad(oi, o.material, {h.x, y, h.z}, {1, 0, 0}, {0, 0, 1}, h.width / 2, h.length / 2, false);
        // inner walls
        add_quad(oi, o.material, {h.x, y / 2, h.z - h.length / 2}, {1, 0, 0}, {0, 1, 0}, h.width / 2, h.depth / 2, false);
        add_quad(oi, o.material, {h.x, y / 2, h.z + h.length / 2}, {1, 0, 0}, {0, 1, 0}, h.width / 2, h.depth / 2, false);
        add_quad(oi, o.material, {h.x - h.width / 2, y / 2, h.z}, {0, 0, 1}, {0, 1, 0}, h.length / 2, h.depth / 2, false);
        add_quad(oi, o.material, {h.x + h.width / 2, y / 2, h.z}, {0, 0, 1}, {0, 1, 0}, h.length / 2, h.depth / 2, false);
        break;
      }
      case ObjectKind::chessboard:
      case ObjectKind::charuco:
      case ObjectKind::circles: {
        cv::Vec3d rvec = o.board.rvec, tvec = o.board.tvec;
        const BoardLayout lay = board_layout(o);
        const cv::Vec3d cb = lay.center();
        if (o.board.random) {
          std::mt19937_64 rng(mix_seed(s.scene_seed, o.seed, uint64_t(st.index), 17, 0));
          auto uni = [&](double a, double b) { return a + (b - a) * (double(rng() >> 11) * (1.0 / 9007199254740992.0)); };
          const cv::Size sz = s.rig.image_size;
          const int pe = o.board.partial_every;
          const bool partial = pe > 0 && st.index % pe == pe - 1;
          // a partial view puts the board's centre anywhere near the image, a whole one near the middle
          const double lo = partial ? -0.1 : o.board.center_range[0], hi = partial ? 1.1 : o.board.center_range[1];
          bool ok = false;
          for (int attempt = 0; attempt < (partial ? 5000 : 500) && !ok; ++attempt) {
            const double z = uni(o.board.dist_min, o.board.dist_max);
            const double tilt = o.board.tilt_max_deg * kDeg * std::sqrt(uni(0, 1));
            const double az = uni(0, 2 * CV_PI);
            const double roll = uni(-o.board.roll_max_deg, o.board.roll_max_deg) * kDeg;
            const cv::Matx33d Rt = rodrigues(cv::Vec3d(std::cos(az), std::sin(az), 0) * tilt);
            const cv::Matx33d Rr = rodrigues(cv::Vec3d(0, 0, roll));
            const cv::Matx33d R = Rt * Rr;
            // centre of the board at a random pixel of the left image
            double x, y;
            if (!cams[0].undistort(uni(lo, hi) * sz.width, uni(lo, hi) * sz.height, x, y)) continue;
            const cv::Vec3d tv = cv::Vec3d(x * z, y * z, z) - R * cb;
            ok = true;
            const cv::Vec3d n = R * cv::Vec3d(0, 0, 1);
            auto inside = [&](int cam, const cv::Vec3d& pb) {
              double u, v;
              return project(cam, R * pb + tv, u, v) && u >= o.board.margin_px && v >= o.board.margin_px &&
                     u <= sz.width - 1 - o.board.margin_px && v <= sz.height - 1 - o.board.margin_px;
            };
            for (int cam = 0; cam < int(cams.size()) && ok; ++cam) {
              const cv::Vec3d ctr = cam == 0 ? cv::Vec3d(0, 0, 0) : C_r;
              if (n.dot(R * cb + tv - ctr) <= 0) ok = false;  // must face the camera
              if (partial) {
                size_t in = 0;
                for (const auto& pb : lay.features) in += inside(cam, pb);
                const double f = double(in) / double(lay.features.size());
                if (f < o.board.partial_min || f > o.board.partial_max) ok = false;
                continue;
              }
              std::vector<cv::Vec3d> test = lay.features;
              for (double bx : {lay.x0, lay.x1})
                for (double by : {lay.y0, lay.y1}) test.emplace_back(bx, by, 0);
              for (const auto& pb : test)
                if (!inside(cam, pb)) {
                  ok = false;
                  break;
                }
            }
            if (ok) {
              cv::Rodrigues(R, rvec);
              tvec = tv;
            }
          }
          if (!ok)
            throw_bad_input(s.file, "object '" + o.name + "': no random pose keeps " +
                                        (partial ? std::string("the requested part of") : std::string("the whole")) +
                                        " board in view");
        }
        g.board_pose[i] = {rvec, tvec};
        const cv::Matx33d R = rodrigues(rvec);
        const cv::Vec3d c = R * cb + tvec;
        g.object_center[i] = c;
        add_quad(oi, o.material, c, R * cv::Vec3d(1, 0, 0), R * cv::Vec3d(0, 1, 0), (lay.x1 - lay.x0) / 2,
                 (lay.y1 - lay.y0) / 2, true);
        break;
      }
    }
  }

  for (size_t i = 0; i < s.lasers.size(); ++i) {
    Laser L;
    L.spec = &s.lasers[i];
    const LaserState ls = i < st.lasers.size() ? st.lasers[i] : LaserState{L.spec->pan_deg, L.spec->tilt_deg, L.spec->on};
    L.on = ls.on;
    L.g = L.spec->fixed ? laser_geometry(*L.spec, L.spec->pan_deg, L.spec->tilt_deg)
                        : laser_geometry(*L.spec, ls.pan_deg, ls.tilt_deg);
    L.tan_half = std::tan(L.spec->half_angle_deg * kDeg);
    g.lasers.push_back(L);
  }
  return g;
}

// ---------------------------------------------------------------- rendering
void Simulator::Impl::render_camera(const Geometry& g, int cam, uint64_t seed, int frame, RenderedFrame& out) const {
  const Scene& s = *scene;
  const int W = s.rig.image_size.width, H = s.rig.image_size.height, WS = W * S;
  const bool lasers = !s.lasers.empty();
  // Radiance (DN, before the sensor) of the laser-on and laser-off images.
  cv::Mat rad_on(H, W, CV_64FC3), rad_off;
  if (lasers) rad_off.create(H, W, CV_64FC3);
  cv::Mat depth;  // pixels whose centre sample has no ray (beyond the distortion's fold) stay +inf
  if (cam == 0) depth = cv::Mat(H, W, CV_32F, cv::Scalar(std::numeric_limits<float>::infinity()));
  const SensorSpec& sen = s.sensor;
  const bool focus = sen.defocus_px > 0 && sen.focus_mm > 0;
  cv::Mat zcam;  // mean Z (mm, this camera's frame) of the pixel's samples, for depth-dependent defocus
  if (focus) zcam.create(H, W, CV_64F);
  const auto& table = rays[cam];
  const cv::Vec3d origin = cam == 0 ? cv::Vec3d(0, 0, 0) : C_r;
  const double inv_n = 1.0 / (S * S);
  const bool odd = S % 2 == 1;

  cv::parallel_for_(cv::Range(0, H), [&](const cv::Range& range) {
    std::vector<double> base(size_t(W) * 3), las(size_t(W) * 3);
    for (int y = range.start; y < range.end; ++y) {
      std::fill(base.begin(), base.end(), 0.0);
      std::fill(las.begin(), las.end(), 0.0);
      for (int x = 0; x < W; ++x) {
        double* b = &base[size_t(x) * 3];
        double* l = &las[size_t(x) * 3];
        double zsum = 0;
        int zn = 0;
        for (int sy = 0; sy < S; ++sy) {
          for (int sx = 0; sx < S; ++sx) {
            const cv::Vec2f n = table[size_t(y * S + sy) * WS + (x * S + sx)];
            if (std::isnan(n[0])) continue;
            cv::Vec3d d(n[0], n[1], 1);
            if (cam == 1) d = R_lr * d;
            const Hit h = g.nearest(origin, d);
            if (cam == 0 && odd && sy == S / 2 && sx == S / 2)
              depth.at<float>(y, x) = h.prim >= 0 ? float(h.t) : std::numeric_limits<float>::infinity();
            if (h.prim < 0) continue;
            if (focus) {
              zsum += h.t;  // d has unit z in this camera's frame, so t is that camera's Z
              ++zn;
            }
            const Prim& p = g.prims[h.prim];
            const Material& m = s.materials[p.material];
            const double alb = albedo_at(m, h.s0, h.s1);
            const double cosv = std::abs(h.n.dot(d)) / std::sqrt(d.dot(d));
            const double shade = 255.0 * sen.exposure * alb * (sen.ambient + sen.headlight * cosv);
            // BGR order
            b[0] += shade * m.color[2];
            b[1] += shade * m.color[1];
            b[2] += shade * m.color[0];
            if (m.specular <= 0 && !lasers) continue;
            const cv::Vec3d P = origin + h.t * d;
            cv::Vec3d view, nv;  // unit direction to this camera; the normal on the viewer's side
            if (m.specular > 0) {
              view = cv::normalize(origin - P);
              nv = h.n.dot(view) >= 0 ? h.n : -h.n;
              // Blinn-Phong highlight of the headlight, which sits at the left camera (the rig's light)
              const cv::Vec3d half = cv::normalize(view + cv::normalize(-P));
              const double e = 255.0 * sen.exposure * sen.headlight * m.specular *
                               std::pow(std::max(0.0, nv.dot(half)), m.shininess);
              b[0] += e;
              b[1] += e;
              b[2] += e;
            }
            if (!lasers) continue;
            for (const Laser& L : g.lasers) {
              if (!L.on) continue;
              double sheet = 0;
              const double f = g.laser_factor(L, P, h.n, true, m.specular > 0 ? &sheet : nullptr);
              if (f <= 0) continue;
              const double e = sen.exposure * L.spec->power * alb * f;
              l[0] += e * L.spec->rgb[2] * m.color[2];
              l[1] += e * L.spec->rgb[1] * m.color[1];
              l[2] += e * L.spec->rgb[0] * m.color[0];
              if (m.specular > 0) {  // the laser's own highlight: the light's colour, not the surface's
                const cv::Vec3d half = cv::normalize(view + cv::normalize(L.g.origin - P));
                const double es = sen.exposure * L.spec->power * sheet * m.specular *
                                  std::pow(std::max(0.0, nv.dot(half)), m.shininess);
                l[0] += es * L.spec->rgb[2];
                l[1] += es * L.spec->rgb[1];
                l[2] += es * L.spec->rgb[0];
              }
            }
          }
        }
        if (focus) zcam.at<double>(y, x) = zn > 0 ? zsum / zn : kInf;
        if (cam == 0 && !odd) {
          double nx, ny;
          float z = std::numeric_limits<float>::infinity();
          if (cams[0].undistort(x, y, nx, ny)) {
            const Hit h = g.nearest({0, 0, 0}, {nx, ny, 1});
            if (h.prim >= 0) z = float(h.t);
          }
          depth.at<float>(y, x) = z;
        }
      }
      double* on_row = rad_on.ptr<double>(y);
      double* off_row = lasers ? rad_off.ptr<double>(y) : nullptr;
      for (size_t i = 0; i < size_t(W) * 3; ++i) {
        const double v = base[i] * inv_n;
        if (lasers) {
          off_row[i] = v;
          on_row[i] = v + las[i] * inv_n;
        } else {
          on_row[i] = v;
        }
      }
    }
  });
  const cv::Mat on = expose(rad_on, zcam, seed, frame, cam, 0);
  const cv::Mat off = lasers ? expose(rad_off, zcam, seed, frame, cam, 1) : cv::Mat();
  if (cam == 0) {
    out.left = on;
    out.left_off = off;
    out.depth_left = depth;
  } else {
    out.right = on;
    out.right_off = off;
  }
}

cv::Mat Simulator::Impl::expose(cv::Mat radiance, const cv::Mat& zcam, uint64_t seed, int frame, int cam,
                                int image) const {
  const SensorSpec& sen = scene->sensor;
  const int W = radiance.cols, H = radiance.rows;
  if (sen.vignetting > 0) {
    const CamModel& c = cams[size_t(cam)];
    double rc2 = 0;  // farthest image corner from the principal point
    for (const double u : {0.0, W - 1.0})
      for (const double v : {0.0, H - 1.0}) rc2 = std::max(rc2, (u - c.cx) * (u - c.cx) + (v - c.cy) * (v - c.cy));
    cv::parallel_for_(cv::Range(0, H), [&](const cv::Range& r) {
      for (int y = r.start; y < r.end; ++y) {
        cv::Vec3d* row = radiance.ptr<cv::Vec3d>(y);
        for (int x = 0; x < W; ++x)
          row[x] *= 1 - sen.vignetting * ((x - c.cx) * (x - c.cx) + (y - c.cy) * (y - c.cy)) / rc2;
      }
    });
  }
  if (sen.defocus_px > 0) radiance = defocus(radiance, zcam);
  if (sen.motion_blur_px > 0) {
    // A line of length motion_blur_px through the kernel's centre, splatted bilinearly.
    const double L = sen.motion_blur_px, th = sen.motion_blur_deg * kDeg;
    const int half = int(std::ceil(L / 2)) + 1;
    cv::Mat k = cv::Mat::zeros(2 * half + 1, 2 * half + 1, CV_64F);
    const int n = std::max(16, int(std::ceil(16 * L)));
    for (int i = 0; i < n; ++i) {
      const double t = ((i + 0.5) / n - 0.5) * L;
      const double x = half + t * std::cos(th), y = half + t * std::sin(th);
      const int x0 = int(std::floor(x)), y0 = int(std::floor(y));
      const double ax = x - x0, ay = y - y0;
      k.at<double>(y0, x0) += (1 - ax) * (1 - ay);
      k.at<double>(y0, x0 + 1) += ax * (1 - ay);
      k.at<double>(y0 + 1, x0) += (1 - ax) * ay;
      k.at<double>(y0 + 1, x0 + 1) += ax * ay;
    }
    k /= cv::sum(k)[0];
    cv::Mat blurred;
    cv::filter2D(radiance, blurred, -1, k, cv::Point(-1, -1), 0, cv::BORDER_REFLECT_101);
    radiance = blurred;
  }
  // sensor: exposure was applied; shot noise (variance gain * signal) + read noise, clipping,
  // gamma encoding, 8 bit
  cv::Mat img(H, W, CV_8UC3);
  const bool noisy = sen.noise_sigma > 0 || sen.shot_gain > 0;
  const bool encode = sen.gamma != 1.0;
  cv::parallel_for_(cv::Range(0, H), [&](const cv::Range& range) {
    for (int y = range.start; y < range.end; ++y) {
      Gauss rng(mix_seed(seed, uint64_t(frame), uint64_t(cam), uint64_t(image), uint64_t(y)));
      const double* in = radiance.ptr<double>(y);
      uchar* row = img.ptr<uchar>(y);
      for (int i = 0; i < W * 3; ++i) {
        double v = in[i];
        if (noisy) v += rng() * std::sqrt(sen.noise_sigma * sen.noise_sigma + sen.shot_gain * std::max(0.0, v));
        v = std::clamp(v, 0.0, 255.0);
        if (encode) v = 255.0 * std::pow(v / 255.0, 1.0 / sen.gamma);
        row[i] = cv::saturate_cast<uchar>(std::lround(v));
      }
    }
  });
  if (sen.jpeg_quality > 0) {
    std::vector<uchar> buf;
    if (!cv::imencode(".jpg", img, buf, {cv::IMWRITE_JPEG_QUALITY, sen.jpeg_quality}))
      throw Error(ExitCode::internal, "JPEG encoding failed");
    img = cv::imdecode(buf, cv::IMREAD_COLOR);
  }
  return img;
}

cv::Mat Simulator::Impl::defocus(const cv::Mat& radiance, const cv::Mat& zcam) const {
  const SensorSpec& sen = scene->sensor;
  cv::Mat out;
  if (zcam.empty()) {
    cv::GaussianBlur(radiance, out, cv::Size(0, 0), sen.defocus_px, sen.defocus_px, cv::BORDER_REFLECT_101);
    return out;
  }
  // Depth-dependent sigma: blur the image at evenly spaced sigmas and blend, per pixel, the two
  // levels around its own sigma (a gather approximation of the thin-lens blur).
  auto sigma_at = [&](double z) {
    return std::min(std::min(50.0, 4 * sen.defocus_px),
                    std::isfinite(z) ? sen.defocus_px * std::abs(1 - sen.focus_mm / z) : sen.defocus_px);
  };
  double smax = 1e-3;  // the largest sigma in this image: no level beyond it is needed
  for (int y = 0; y < zcam.rows; ++y)
    for (int x = 0; x < zcam.cols; ++x) smax = std::max(smax, sigma_at(zcam.at<double>(y, x)));
  const int levels = std::max(2, std::min(17, int(std::ceil(smax / 0.5)) + 1));
  const double step = smax / (levels - 1);
  std::vector<cv::Mat> blur(static_cast<size_t>(levels));
  blur[0] = radiance;
  for (int i = 1; i < levels; ++i)
    cv::GaussianBlur(radiance, blur[size_t(i)], cv::Size(0, 0), i * step, i * step, cv::BORDER_REFLECT_101);
  out.create(radiance.size(), radiance.type());
  cv::parallel_for_(cv::Range(0, radiance.rows), [&](const cv::Range& r) {
    for (int y = r.start; y < r.end; ++y)
      for (int x = 0; x < radiance.cols; ++x) {
        const double q = std::min(sigma_at(zcam.at<double>(y, x)), smax) / step;
        const int i0 = std::min(levels - 2, int(q));
        const double w = q - i0;
        out.at<cv::Vec3d>(y, x) = (1 - w) * blur[size_t(i0)].at<cv::Vec3d>(y, x) + w * blur[size_t(i0 + 1)].at<cv::Vec3d>(y, x);
      }
  });
  return out;
}

void Simulator::Impl::render_truth_maps(const Geometry& g, RenderedFrame& out) const {
  const Scene& s = *scene;
  const Rig& rig = s.rig;
  const int W = rig.image_size.width, H = rig.image_size.height;
  out.disparity_rect.create(H, W, CV_32F);
  out.visible_rect.create(H, W, CV_8U);
  out.material_rect.create(H, W, CV_8U);
  const cv::Matx33d R1(rig.R1), R1t = R1.t();
  const cv::Matx34d P1(rig.P1), P2(rig.P2);
  const double f = P1(0, 0), fy = P1(1, 1), cx1 = P1(0, 2), cy1 = P1(1, 2), cx2 = P2(0, 2), Txf = P2(0, 3);
  cv::parallel_for_(cv::Range(0, H), [&](const cv::Range& range) {
    for (int y = range.start; y < range.end; ++y) {
      float* disp = out.disparity_rect.ptr<float>(y);
      uchar* vis = out.visible_rect.ptr<uchar>(y);
      uchar* mat = out.material_rect.ptr<uchar>(y);
      for (int x = 0; x < W; ++x) {
        const cv::Vec3d d = R1t * cv::Vec3d((x - cx1) / f, (y - cy1) / fy, 1);
        const Hit h = g.nearest({0, 0, 0}, d);
        disp[x] = std::numeric_limits<float>::infinity();
        vis[x] = 0;
        mat[x] = 0;
        if (h.prim < 0) continue;
        const cv::Vec3d X = h.t * d, Xr = R1 * X;
        if (Xr[2] <= 0) continue;
        const double u1 = f * Xr[0] / Xr[2] + cx1, u2 = (f * Xr[0] + Txf) / Xr[2] + cx2;
        disp[x] = float(u1 - u2);
        mat[x] = uchar(material_class(s.materials[g.prims[h.prim].material].type));
        double u, v;
        if (project(1, X, u, v) && u >= -0.5 && v >= -0.5 && u <= W - 0.5 && v <= H - 0.5 &&
            !g.occluded(C_r, X - C_r, 1 - 1e-6))
          vis[x] = 255;
      }
    }
  });
}

json Simulator::Impl::stripes(const Geometry& g) const {
  const Scene& s = *scene;
  const int W = s.rig.image_size.width, H = s.rig.image_size.height;
  json out = json::array();
  for (size_t li = 0; li < g.lasers.size(); ++li) {
    const Laser& L = g.lasers[li];
    if (!L.on) continue;
    for (int cam = 0; cam < int(cams.size()); ++cam) {
      const cv::Vec3d n_cam = cam == 0 ? L.g.normal : R_lr.t() * L.g.normal;
      const bool per_column = std::abs(n_cam[1]) >= std::abs(n_cam[0]);
      const int lines = per_column ? W : H, len = per_column ? H : W;
      std::vector<std::vector<std::array<double, 5>>> found(static_cast<size_t>(lines));
      cv::parallel_for_(cv::Range(0, lines), [&](const cv::Range& range) {
        std::vector<Hit> hits(static_cast<size_t>(len));
        std::vector<double> sd(static_cast<size_t>(len));
        for (int line = range.start; line < range.end; ++line) {
          for (int k = 0; k < len; ++k) {
            cv::Vec3d o, d;
            hits[k] = Hit{};
            if (!ray_at(cam, per_column ? line : k, per_column ? k : line, o, d)) continue;
            hits[k] = g.nearest(o, d);
            if (hits[k].prim >= 0) sd[k] = L.g.normal.dot(o + hits[k].t * d) - L.g.d;
          }
          for (int k = 0; k + 1 < len; ++k) {
            const Hit &a = hits[k], &b = hits[k + 1];
            if (a.prim < 0 || a.prim != b.prim || a.face != b.face) continue;
            if (!(sd[k] * sd[k + 1] <= 0) || (sd[k] == 0 && sd[k + 1] == 0)) continue;
            if (sd[k + 1] == 0) continue;  // counted at the next pair
            const Prim& p = g.prims[a.prim];
            // bisection on the continuous pixel coordinate, intersecting this primitive only
            double lo = k, hi = k + 1, slo = sd[k];
            cv::Vec3d P;
            bool ok = true;
            for (int it = 0; it < 48; ++it) {
              const double mid = 0.5 * (lo + hi);
              cv::Vec3d o, d;
              if (!ray_at(cam, per_column ? line : mid, per_column ? mid : line, o, d)) {
                ok = false;
                break;
              }
              Hit h;
              if (!intersect(p, a.prim, o, d, 1e-9, h)) {
                ok = false;
                break;
              }
              P = o + h.t * d;
              const double sm = L.g.normal.dot(P) - L.g.d;
              if ((sm <= 0) == (slo <= 0)) {
                lo = mid;
                slo = sm;
              } else {
                hi = mid;
              }
            }
            if (!ok) continue;
            const double q = 0.5 * (lo + hi);
            cv::Vec3d o, d;
            if (!ray_at(cam, per_column ? line : q, per_column ? q : line, o, d)) continue;
            const Hit h = g.nearest(o, d);
            if (h.prim != a.prim || h.face != a.face) continue;  // occluded
            P = o + h.t * d;
            if (!g.lit(L, P)) continue;
            found[size_t(line)].push_back({per_column ? double(line) : q, per_column ? q : double(line), P[0], P[1], P[2]});
          }
        }
      });
      json pts = json::array();
      for (const auto& v : found)
        for (const auto& p : v) pts.push_back({p[0], p[1], p[2], p[3], p[4]});
      out.push_back({{"laser", li}, {"camera", cam == 0 ? "left" : "right"},
                     {"scan", per_column ? "columns" : "rows"}, {"points", pts}});
    }
  }
  return out;
}

json Simulator::Impl::objects(const Geometry& g, double t) const {
  (void)t;
  const Scene& s = *scene;
  json list = json::array();
  // Convex parts of each object (corner lists in the camera frame) from its primitives.
  std::vector<std::vector<const Prim*>> parts(s.objects.size());
  for (const auto& p : g.prims) parts[size_t(p.object)].push_back(&p);
  auto corners_of = [](const Prim& p) {
    std::vector<cv::Vec3d> c;
    if (p.type == PrimType::box) {
      for (int i = 0; i < 8; ++i)
        c.push_back(p.c + ((i & 1) ? 1 : -1) * p.h[0] * p.a[0] + ((i & 2) ? 1 : -1) * p.h[1] * p.a[1] +
                    ((i & 4) ? 1 : -1) * p.h[2] * p.a[2]);
    } else if (p.type == PrimType::quad) {
      for (int i = 0; i < 4; ++i)
        c.push_back(p.c + ((i & 1) ? 1 : -1) * p.h[0] * p.a[0] + ((i & 2) ? 1 : -1) * p.h[1] * p.a[1]);
    }
    return c;
  };
  auto nearest_point = [](const Prim& p) {
    cv::Vec3d q = p.c;
    const int n = p.type == PrimType::box ? 3 : 2;
    for (int k = 0; k < n; ++k) {
      const double l = std::clamp((-p.c).dot(p.a[k]), -p.h[k], p.h[k]);
      q += l * p.a[k];
    }
    return q;
  };
  auto measure = [&](json& j, const std::vector<const Prim*>& ps) {
    double zmin = kInf, rmin = kInf;
    cv::Vec3d near(0, 0, 0);
    cv::Vec3d lo(kInf, kInf, kInf), hi(-kInf, -kInf, -kInf);
    for (const Prim* p : ps) {
      if (p->type == PrimType::plane) continue;
      for (const auto& c : corners_of(*p)) {
        zmin = std::min(zmin, c[2]);
        const cv::Vec3d w = g.R_cw.t() * c;  // world-aligned extents
        for (int k = 0; k < 3; ++k) {
          lo[k] = std::min(lo[k], w[k]);
          hi[k] = std::max(hi[k], w[k]);
        }
      }
      const cv::Vec3d q = nearest_point(*p);
      if (cv::norm(q) < rmin) {
        rmin = cv::norm(q);
        near = q;
      }
    }
    if (!std::isfinite(zmin)) return;
    j["distance_mm"] = std::max(0.0, zmin);
    j["range_mm"] = rmin;
    j["bearing_deg"] = std::atan2(near[0], near[2]) / kDeg;
    j["width_mm"] = hi[0] - lo[0];
    j["height_mm"] = hi[1] - lo[1];
    j["depth_mm"] = hi[2] - lo[2];
  };
  const cv::Vec3d v_cam = g.R_cw * g.cam_velocity_w;
  for (size_t i = 0; i < s.objects.size(); ++i) {
    const Object& o = s.objects[i];
    json j;
    j["name"] = o.name;
    j["kind"] = to_string(o.kind);
    const bool cf = o.camera_frame;
    const cv::Vec3d center = cf ? g.object_center[i] : g.R_cw * (g.object_center[i] - g.P_w);
    cv::Vec3d vel_obj = o.velocity;
    if (o.has_path && s.frames > 1) vel_obj = (o.path_to - o.center) * (s.fps / (s.frames - 1));
    const cv::Vec3d vel = (cf ? vel_obj : g.R_cw * vel_obj) - v_cam;
    j["center_mm"] = vec_json(center);
    j["moving"] = o.moving();
    j["velocity_mm_s"] = vec_json(vel);
    measure(j, parts[i]);
    switch (o.kind) {
      case ObjectKind::floor: {
        const Prim& p = *parts[i][0];
        const cv::Vec3d n = p.a[2];
        j["plane"] = {n[0], n[1], n[2], n.dot(p.c)};
        j["center_mm"] = vec_json(p.c);
        break;
      }
      case ObjectKind::box:
      case ObjectKind::quad:
        j["size_mm"] = vec_json(o.size);
        break;
      case ObjectKind::step:
        j["size_mm"] = vec_json(o.size);
        j["height_mm"] = o.height;
        break;
      case ObjectKind::wall:
        j["size_mm"] = {cv::norm(o.to - o.from), o.height, 0};
        break;
      case ObjectKind::door: {
        j["size_mm"] = {o.opening + 2 * o.jamb_width, o.door_height, std::max(o.jamb_left, o.jamb_right)};
        j["jamb_thickness_mm"] = {o.jamb_left, o.jamb_right};
        j["gap_mm"] = o.opening;
        j["width_mm"] = o.opening;
        j["height_mm"] = o.door_height;
        j["open"] = o.open;
        j["step_height_mm"] = o.step_height;
        // the door's distance is that of its jambs (first two parts)
        json jambs;
        measure(jambs, {parts[i][0], parts[i][1]});
        for (const char* k : {"distance_mm", "range_mm", "bearing_deg"})
          if (jambs.contains(k)) j[k] = jambs[k];
        list.push_back(j);
        for (int side = 0; side < 2; ++side) {
          json jj;
          jj["name"] = o.name + (side == 0 ? ".jamb_left" : ".jamb_right");
          jj["kind"] = "jamb";
          jj["center_mm"] = vec_json(parts[i][size_t(side)]->c);
          jj["size_mm"] = {o.jamb_width, o.door_height, side == 0 ? o.jamb_left : o.jamb_right};
          jj["moving"] = false;
          jj["velocity_mm_s"] = vec_json(-v_cam);
          measure(jj, {parts[i][size_t(side)]});
          jj["thickness_mm"] = side == 0 ? o.jamb_left : o.jamb_right;
          list.push_back(jj);
        }
        if (o.step_height > 0) {
          const Prim* st = nullptr;
          for (const Prim* p : parts[i])
            if (p->material == o.material3 && p->type == PrimType::box && std::abs(p->h[1] * 2 - o.step_height) < 1e-9)
              st = p;
          if (st) {
            json js;
            js["name"] = o.name + ".step";
            js["kind"] = "step";
            js["center_mm"] = vec_json(st->c);
            js["size_mm"] = {o.opening, o.step_height, o.step_depth};
            js["moving"] = false;
            js["velocity_mm_s"] = vec_json(-v_cam);
            measure(js, {st});
            js["height_mm"] = o.step_height;
            list.push_back(js);
          }
        }
        continue;
      }
      case ObjectKind::hole: {
        const HoleSpec& h = o.hole;
        double zmin = kInf, rmin = kInf;
        cv::Vec3d near;
        for (double dx : {-1.0, 1.0})
          for (double dz : {-1.0, 1.0}) {
            const cv::Vec3d c = g.R_cw * (cv::Vec3d(h.x + dx * h.width / 2, 0, h.z + dz * h.length / 2) - g.P_w);
            zmin = std::min(zmin, c[2]);
          }
        // nearest point of the hole's rim rectangle on the floor
        const cv::Vec3d cam_w = g.P_w;
        const cv::Vec3d qw(std::clamp(cam_w[0], h.x - h.width / 2, h.x + h.width / 2), 0,
                           std::clamp(cam_w[2], h.z - h.length / 2, h.z + h.length / 2));
        near = g.R_cw * (qw - g.P_w);
        rmin = cv::norm(near);
        j["center_mm"] = vec_json(g.R_cw * (cv::Vec3d(h.x, 0, h.z) - g.P_w));
        j["size_mm"] = {h.width, h.depth, h.length};
        j["near_edge_mm"] = zmin;
        j["distance_mm"] = std::max(0.0, zmin);
        j["range_mm"] = rmin;
        j["bearing_deg"] = std::atan2(near[0], near[2]) / kDeg;
        j["extent_mm"] = {h.width, h.length};
        j["width_mm"] = h.width;
        j["depth_mm"] = h.depth;
        j.erase("height_mm");
        break;
      }
      case ObjectKind::chessboard:
      case ObjectKind::charuco:
      case ObjectKind::circles: {
        const BoardLayout lay = board_layout(o);
        j["size_mm"] = {lay.x1 - lay.x0, lay.y1 - lay.y0, 0};
        break;
      }
    }
    list.push_back(j);
  }
  return list;
}

RenderedFrame Simulator::render(const FrameState& st) const {
  const Impl& im = *impl_;
  const Scene& s = *scene_;
  const Geometry g = im.build(st);
  RenderedFrame out;
  out.name = frame_name(st.index);
  im.render_camera(g, 0, seed_, st.index, out);
  if (s.rig.is_stereo()) {
    im.render_camera(g, 1, seed_, st.index, out);
    im.render_truth_maps(g, out);
  }

  json truth;
  truth["format"] = "binocle.truth/1";
  truth["frame"] = out.name;
  truth["t"] = st.t_s;
  truth["scene"] = s.name;
  truth["objects"] = im.objects(g, st.t_s);
  truth["stripes"] = im.stripes(g);
  json moving = json::array();
  for (const auto& o : truth["objects"])
    if (o.value("moving", false))
      moving.push_back({{"name", o["name"]}, {"position_mm", o["center_mm"]}, {"velocity_mm_s", o["velocity_mm_s"]}});
  truth["moving"] = moving;
  for (size_t i = 0; i < s.objects.size(); ++i) {
    const Object& o = s.objects[i];
    if (!is_board(o.kind)) continue;
    const auto [rvec, tvec] = g.board_pose[i];
    const cv::Matx33d R = rodrigues(rvec);
    const BoardLayout lay = board_layout(o);
    const std::string key = to_string(o.kind);
    json cb;
    cb["name"] = o.name;
    if (o.kind == ObjectKind::charuco) {
      cb["squares_x"] = o.cols;
      cb["squares_y"] = o.rows;
      cb["marker_mm"] = o.marker_mm;
      cb["dict"] = o.dict;
      cb["order"] = "[id, u, v] of the inner corners inside the image; corner id at ((id % (squares_x-1)) + 1, "
                    "(id / (squares_x-1)) + 1) * square_mm, as OpenCV's CharucoBoard";
    } else {
      cb["cols"] = o.cols;
      cb["rows"] = o.rows;
      if (o.kind == ObjectKind::circles) {
        cb["diameter_mm"] = o.diameter_mm;
        cb["order"] = "row-major, circle (row i, col j) centre at ((2j + i%2) * square_mm, i * square_mm, 0) "
                      "(OpenCV's asymmetric grid); pixels are projections of the 3D centres";
      } else {
        cb["order"] = "row-major from the board's first inner corner: point (col*square_mm, row*square_mm, 0)";
      }
    }
    cb["square_mm"] = o.square_mm;
    bool visible = true;
    for (int cam = 0; cam < int(im.cams.size()); ++cam) {
      json pts = json::array();
      for (size_t k = 0; k < lay.features.size(); ++k) {
        const cv::Vec3d X = R * lay.features[k] + tvec;
        double u = NAN, v = NAN;
        const bool in = im.project(cam, X, u, v) && u >= 0 && v >= 0 && u <= s.rig.image_size.width - 1 &&
                        v <= s.rig.image_size.height - 1;
        if (!in) visible = false;
        if (o.kind == ObjectKind::charuco) {
          if (in) pts.push_back({int(k), u, v});
        } else {
          pts.push_back({u, v});
        }
      }
      cb[cam == 0 ? "left" : "right"] = pts;
    }
    cb["rvec"] = vec_json(rvec);
    cb["tvec"] = vec_json(tvec);
    cb["visible"] = visible;
    if (!truth.contains(key)) truth[key] = cb;  // the first board of each kind
  }
  out.truth = truth;

  json rec;
  rec["frame"] = out.name;
  rec["t"] = st.t_s;
  rec["left"] = "left/" + out.name + ".png";
  if (s.rig.is_stereo()) rec["right"] = "right/" + out.name + ".png";
  if (!s.lasers.empty()) {
    rec["left_off"] = "left_off/" + out.name + ".png";
    if (s.rig.is_stereo()) rec["right_off"] = "right_off/" + out.name + ".png";
  }
  json lasers = json::array();
  for (size_t i = 0; i < g.lasers.size(); ++i) {
    const Laser& L = g.lasers[i];
    const LaserState ls = i < st.lasers.size() ? st.lasers[i] : LaserState{};
    lasers.push_back({{"name", L.spec->name},
                      {"pan_deg", L.spec->fixed ? L.spec->pan_deg : ls.pan_deg},
                      {"tilt_deg", L.spec->fixed ? L.spec->tilt_deg : ls.tilt_deg},
                      {"on", L.on},
                      {"fixed", L.spec->fixed},
                      {"plane", {L.g.normal[0], L.g.normal[1], L.g.normal[2], L.g.d}}});
  }
  rec["lasers"] = lasers;
  const cv::Matx33d M = g.R_cw.t();
  rec["rig_pose_world"] = {{M(0, 0), M(0, 1), M(0, 2), g.P_w[0]},
                           {M(1, 0), M(1, 1), M(1, 2), g.P_w[1]},
                           {M(2, 0), M(2, 1), M(2, 2), g.P_w[2]},
                           {0, 0, 0, 1}};
  rec["truth"] = "truth/" + out.name + ".json";
  out.record = rec;
  return out;
}

}  // namespace binocle::synth
