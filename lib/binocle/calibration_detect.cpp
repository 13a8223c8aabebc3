// Board detection: chessboard, ChArUco and circle-grid corners, the saddle-point refinement.
#include "binocle/calibration.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <thread>

#include <opencv2/aruco/charuco.hpp>
#include <opencv2/calib3d.hpp>
#include <Eigen/Dense>
#include <opencv2/imgproc.hpp>

#include "binocle/interrupt.hpp"
#include "binocle/run_context.hpp"
#include "binocle/error.hpp"
#include "binocle/io.hpp"

namespace binocle::calib {
namespace {

constexpr double kPi = 3.14159265358979323846;

cv::Ptr<cv::aruco::CharucoBoard> make_charuco(const Board& b) {
  auto dict = cv::aruco::getPredefinedDictionary(aruco_dictionary_id(b.dict));
  const double marker = b.marker > 0 ? b.marker : 0.7 * b.square;
  return cv::aruco::CharucoBoard::create(b.cols, b.rows, float(b.square), float(marker), dict);
}

cv::Mat to_gray(const cv::Mat& image) {
  cv::Mat gray = to_grey(image);
  if (gray.depth() != CV_8U) {
    double lo, hi;
    cv::minMaxLoc(gray, &lo, &hi);
    gray.convertTo(gray, CV_8U, hi > lo ? 255.0 / (hi - lo) : 1.0, hi > lo ? -lo * 255.0 / (hi - lo) : 0.0);
  }
  return gray;
}

// Smallest distance between grid-adjacent chessboard corners (px).
double min_adjacent_px(const std::vector<cv::Point2f>& c, int cols, int rows) {
  double m = 1e9;
  for (int y = 0; y < rows; ++y)
    for (int x = 0; x < cols; ++x) {
      const int i = y * cols + x;
      if (x + 1 < cols) m = std::min(m, double(cv::norm(c[i] - c[i + 1])));
      if (y + 1 < rows) m = std::min(m, double(cv::norm(c[i] - c[i + cols])));
    }
  return m;
}

// Refines a chessboard-type saddle near q (px) by fitting I(x) = a + b tanh(n1.(x-q)/s) tanh(n2.(x-q)/s)
// to the raw pixels within +-min(w, 6) px, each pixel's model averaged over 2 x 2 sub-samples (its area).
// No image resampling, so no pixel locking. Levenberg-Marquardt on (qx, qy, theta1, theta2, a, b, s);
// the line directions start from the sign changes of the image on a circle around q. Returns false
// (q unchanged) when the neighbourhood is not a clean saddle or the fit wanders off.
bool refine_saddle(const cv::Mat& gray, cv::Point2f& q_inout, int w) {
  w = std::min(w, 6);  // the edges near the corner carry the information; wider only costs time
  const cv::Point2d q0(q_inout);
  const int cx = int(std::lround(q0.x)), cy = int(std::lround(q0.y));
  if (w < 2 || cx - w < 1 || cy - w < 1 || cx + w >= gray.cols - 1 || cy + w >= gray.rows - 1) return false;
  // Line directions: sign changes around a circle of radius 0.7 w (bilinear samples).
  const auto bilinear = [&](double x, double y) {
    const int x0 = int(std::floor(x)), y0 = int(std::floor(y));
    const double fx = x - x0, fy = y - y0;
    const float* r0 = gray.ptr<float>(y0) + x0;
    const float* r1 = gray.ptr<float>(y0 + 1) + x0;
    return (1 - fy) * ((1 - fx) * r0[0] + fx * r0[1]) + fy * ((1 - fx) * r1[0] + fx * r1[1]);
  };
  constexpr int kRing = 72;
  std::array<double, kRing> ring{};
  double mean = 0;
  for (int k = 0; k < kRing; ++k) {
    const double t = 2 * kPi * k / kRing, r = 0.7 * w;
    ring[size_t(k)] = bilinear(q0.x + r * std::cos(t), q0.y + r * std::sin(t));
    mean += ring[size_t(k)] / kRing;
  }
  std::vector<double> cross;
  for (int k = 0; k < kRing; ++k) {
    const double a = ring[size_t(k)] - mean, b = ring[size_t((k + 1) % kRing)] - mean;
    if ((a < 0) != (b < 0)) cross.push_back(2 * kPi * (k + a / (a - b)) / kRing);
  }
  if (cross.size() != 4) return false;
  // Each line runs through opposite crossings; its normal is 90 deg on.
  using Vec7 = Eigen::Matrix<double, 7, 1>;
  using Mat7 = Eigen::Matrix<double, 7, 7>;
  Vec7 p;
  p << q0.x, q0.y, 0.5 * (cross[0] + cross[2] - kPi) + kPi / 2, 0.5 * (cross[1] + cross[3] - kPi) + kPi / 2, 0, 1,
      0.7;
  constexpr double kSub[2] = {-0.25, 0.25};
  // Sum of squared residuals, and the normal equations J^T J, J^T r, at pp (each pixel's model is
  // the mean over its 2 x 2 sub-samples).
  struct Normal {
    double cost = 0;
    Mat7 H = Mat7::Zero();
    Vec7 g = Vec7::Zero();
  };
  const auto evaluate = [&](const Vec7& pp) {
    Normal out;
    const double c1 = std::cos(pp[2]), s1 = std::sin(pp[2]), c2 = std::cos(pp[3]), s2 = std::sin(pp[3]);
    const double inv_s = 1 / pp[6], b = pp[5];
    // tanh(u) = 1 - 2 / (exp(2u) + 1): one exp per pixel and line, the sub-samples' factors fixed.
    std::array<double, 4> k1{}, k2{};
    for (int k = 0; k < 4; ++k) {
      const double ox = kSub[k % 2], oy = kSub[k / 2];
      k1[size_t(k)] = std::exp(2 * (c1 * ox + s1 * oy) * inv_s);
      k2[size_t(k)] = std::exp(2 * (c2 * ox + s2 * oy) * inv_s);
    }
    constexpr double kClamp = 40;  // tanh is +-1 in double well before; keeps exp finite
    for (int y = cy - w; y <= cy + w; ++y) {
      const float* row = gray.ptr<float>(y);
      for (int x = cx - w; x <= cx + w; ++x) {
        const double dx0 = x - pp[0], dy0 = y - pp[1];
        const double e1 = std::exp(2 * std::clamp((c1 * dx0 + s1 * dy0) * inv_s, -kClamp, kClamp));
        const double e2 = std::exp(2 * std::clamp((c2 * dx0 + s2 * dy0) * inv_s, -kClamp, kClamp));
        double m = 0;
        Vec7 gr = Vec7::Zero();
        for (int k = 0; k < 4; ++k) {
          const double dx = dx0 + kSub[k % 2], dy = dy0 + kSub[k / 2];
          const double l1 = c1 * dx + s1 * dy, l2 = c2 * dx + s2 * dy;
          const double t1 = 1 - 2 / (e1 * k1[size_t(k)] + 1), t2 = 1 - 2 / (e2 * k2[size_t(k)] + 1);
          m += pp[4] + b * t1 * t2;
          const double d1 = (1 - t1 * t1) * inv_s, d2 = (1 - t2 * t2) * inv_s;
          gr[0] += b * (d1 * -c1 * t2 + t1 * d2 * -c2);
          gr[1] += b * (d1 * -s1 * t2 + t1 * d2 * -s2);
          gr[2] += b * d1 * (-s1 * dx + c1 * dy) * t2;
          gr[3] += b * t1 * d2 * (-s2 * dx + c2 * dy);
          gr[4] += 1;
          gr[5] += t1 * t2;
          gr[6] += b * (-d1 * l1 * inv_s * t2 - t1 * d2 * l2 * inv_s);
        }
        const double r = m / 4 - row[x];
        out.cost += r * r;
        gr /= 4;
        out.H.selfadjointView<Eigen::Lower>().rankUpdate(gr);
        out.g += gr * r;
      }
    }
    out.H = out.H.selfadjointView<Eigen::Lower>();
    return out;
  };
  // a, b by linear least squares for the initial lines (the model is linear in them).
  {
    Eigen::Matrix2d AtA = Eigen::Matrix2d::Zero();
    Eigen::Vector2d Atv = Eigen::Vector2d::Zero();
    const double c1 = std::cos(p[2]), s1 = std::sin(p[2]), c2 = std::cos(p[3]), s2 = std::sin(p[3]);
    for (int y = cy - w; y <= cy + w; ++y)
      for (int x = cx - w; x <= cx + w; ++x) {
        double tt = 0;
        for (double oy : kSub)
          for (double ox : kSub) {
            const double dx = x + ox - p[0], dy = y + oy - p[1];
            tt += std::tanh((c1 * dx + s1 * dy) / p[6]) * std::tanh((c2 * dx + s2 * dy) / p[6]);
          }
        const Eigen::Vector2d row(1, tt / 4);
        AtA += row * row.transpose();
        Atv += row * double(gray.at<float>(y, x));
      }
    const Eigen::Vector2d ab = AtA.ldlt().solve(Atv);
    p[4] = ab[0];
    p[5] = ab[1];
  }
  if (!std::isfinite(p[5]) || std::abs(p[5]) < 5) return false;  // too little contrast (8-bit levels)
  // Levenberg-Marquardt; a trial's normal equations are kept for the next step when it is taken.
  Normal cur = evaluate(p);
  double lambda = 1e-3;
  for (int it = 0; it < 30; ++it) {
    Mat7 A = cur.H;
    A.diagonal() += lambda * cur.H.diagonal();
    const Vec7 step = A.ldlt().solve(-cur.g);
    Vec7 p2 = p + step;
    if (!(p2[6] > 0.05)) p2[6] = 0.05;
    Normal trial = evaluate(p2);
    if (trial.cost < cur.cost) {
      const bool done = cur.cost - trial.cost < 1e-10 * cur.cost || std::hypot(step[0], step[1]) < 1e-5;
      p = p2;
      cur = trial;
      lambda = std::max(1e-7, lambda * 0.3);
      if (done) break;
    } else {
      lambda *= 10;
      if (lambda > 1e6) break;
    }
  }
  const cv::Point2d q(p[0], p[1]);
  if (!std::isfinite(q.x) || !std::isfinite(q.y) || cv::norm(q - q0) > 1.0 || p[6] > w) return false;
  q_inout = cv::Point2f(q);
  return true;
}

}  // namespace

bool DetectOptions::validate(std::string* why) const {
  if (!(subpix_window_fraction > 0 && subpix_window_fraction <= 1)) {
    if (why) *why = "subpix_window_fraction must be in (0, 1]";
    return false;
  }
  if (!(subpix_blur_sigma >= 0 && subpix_blur_sigma <= 5)) {
    if (why) *why = "subpix_blur_sigma must be in [0, 5] px";
    return false;
  }
  if (!(charuco_window_fraction > 0 && charuco_window_fraction <= 2)) {
    if (why) *why = "charuco_window_fraction must be in (0, 2]";
    return false;
  }
  if (threads < 0) {
    if (why) *why = "threads must be >= 0";
    return false;
  }
  return true;
}

json DetectOptions::to_json() const {
  return {{"sector_based", sector_based},
          {"subpix_window_fraction", subpix_window_fraction},
          {"subpix_blur_sigma", subpix_blur_sigma},
          {"saddle_fit", saddle_fit},
          {"charuco_window_fraction", charuco_window_fraction},
          {"threads", threads}};
}
Detection detect_board(const cv::Mat& image, const Board& board, const DetectOptions& o) {
  Detection d;
  d.image_size = image.size();
  const cv::Mat gray = to_gray(image);
  if (board.pattern == Pattern::chessboard) {
    const cv::Size ps(board.cols, board.rows);
    std::vector<cv::Point2f> c;
    bool ok;
    if (o.sector_based) {
      ok = cv::findChessboardCornersSB(gray, ps, c, cv::CALIB_CB_ACCURACY | cv::CALIB_CB_NORMALIZE_IMAGE);
    } else {
      ok = cv::findChessboardCorners(gray, ps, c, cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE | cv::CALIB_CB_FAST_CHECK);
      if (ok) {
        const int w = std::clamp(int(min_adjacent_px(c, board.cols, board.rows) * o.subpix_window_fraction), 3, 11);
        cv::Mat g = gray;  // see DetectOptions::subpix_blur_sigma
        if (o.subpix_blur_sigma > 0) cv::GaussianBlur(gray, g, cv::Size(), o.subpix_blur_sigma);
        cv::cornerSubPix(g, c, cv::Size(w, w), cv::Size(-1, -1),
                         cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 40, 0.001));
        if (o.saddle_fit) {
          cv::Mat gf;
          gray.convertTo(gf, CV_32F);
          for (auto& q : c) refine_saddle(gf, q, w);
        }
      }
    }
    if (ok && int(c.size()) == board.cols * board.rows) {
      d.found = true;
      d.points = c;
      d.ids.resize(c.size());
      std::iota(d.ids.begin(), d.ids.end(), 0);
    }
  } else if (board.pattern == Pattern::circles) {
    std::vector<cv::Point2f> c;
    const int flags = board.asymmetric ? cv::CALIB_CB_ASYMMETRIC_GRID : cv::CALIB_CB_SYMMETRIC_GRID;
    if (cv::findCirclesGrid(gray, cv::Size(board.cols, board.rows), c, flags) &&
        int(c.size()) == board.cols * board.rows) {
      d.found = true;
      d.points = c;
      d.ids.resize(c.size());
      std::iota(d.ids.begin(), d.ids.end(), 0);
    }
  } else {
    const auto cb = make_charuco(board);
    std::vector<std::vector<cv::Point2f>> mc;
    std::vector<int> mid;
    cv::aruco::detectMarkers(gray, cb->dictionary, mc, mid);
    if (!mid.empty()) {
      std::vector<cv::Point2f> cc;
      std::vector<int> cid;
      cv::aruco::interpolateCornersCharuco(mc, mid, gray, cb, cc, cid);
      // OpenCV 4.6 returns these corners about +0.5 px off in x and y (measured against rendered
      // truth, tests/test_synth.cpp): refine them again, with a window kept inside the white gap
      // between the corner and the nearest marker so that marker edges do not pull on it; the
      // saddle fit (same window) then removes cornerSubPix's pixel locking.
      if (!cc.empty()) {
        double side = 1e9;
        for (const auto& q : mc)
          for (int k = 0; k < 4; ++k) side = std::min(side, double(cv::norm(q[size_t(k)] - q[size_t((k + 1) % 4)])));
        const double marker = board.marker > 0 ? board.marker : 0.7 * board.square;
        const double gap_px = side * (board.square - marker) / (2 * marker);
        const int w = std::clamp(int(gap_px * o.charuco_window_fraction), 2, 11);
        cv::cornerSubPix(gray, cc, cv::Size(w, w), cv::Size(-1, -1),
                         cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 40, 0.001));
        if (o.saddle_fit) {
          cv::Mat gf;
          gray.convertTo(gf, CV_32F);
          for (auto& q : cc) refine_saddle(gf, q, w);
        }
      }
      if (cc.size() >= 6) {
        d.found = true;
        d.points = cc;
        d.ids = cid;
      }
    }
  }
  if (!d.found) d.problem = "no board found";
  return d;
}

std::vector<Detection> detect_all(const std::vector<fs::path>& files, const Board& board, const DetectOptions& o,
                                  Progress* progress) {
  std::vector<Detection> out(files.size());
  std::atomic<size_t> next{0};
  auto work = [&] {
    for (size_t i = next++; i < files.size() && !interrupted(); i = next++) {
      Detection d;
      try {
        d = detect_board(read_image(files[i], 1 /*IMREAD_COLOR*/), board, o);
      } catch (const Error& e) {
        d.problem = std::string("unreadable: ") + e.what();
      } catch (const cv::Exception& e) {
        d.problem = std::string("detection failed: ") + e.err;
      }
      d.file = files[i];
      out[i] = std::move(d);
      if (progress) progress->tick();
    }
  };
  const int n = std::max(1, std::min<int>(o.threads > 0 ? o.threads : int(std::thread::hardware_concurrency()),
                                          int(files.size())));
  std::vector<std::thread> pool;
  for (int t = 1; t < n; ++t) pool.emplace_back(work);
  work();
  for (auto& t : pool) t.join();
  if (interrupted()) throw Error(ExitCode::interrupted, "interrupted");
  return out;
}


}  // namespace binocle::calib
