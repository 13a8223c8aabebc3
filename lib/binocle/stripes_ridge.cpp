#include "binocle/stripes_ridge.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "binocle/stats.hpp"

namespace binocle {
namespace {

// Bilinear sample of a CV_32F image, coordinates clamped to the image.
float sample(const cv::Mat& g, float x, float y) {
  x = std::clamp(x, 0.f, float(g.cols - 1));
  y = std::clamp(y, 0.f, float(g.rows - 1));
  const int x0 = std::min(int(x), g.cols - 2 < 0 ? 0 : g.cols - 2), y0 = std::min(int(y), g.rows - 2 < 0 ? 0 : g.rows - 2);
  const int x1 = std::min(x0 + 1, g.cols - 1), y1 = std::min(y0 + 1, g.rows - 1);
  const float fx = x - float(x0), fy = y - float(y0);
  const float* r0 = g.ptr<float>(y0);
  const float* r1 = g.ptr<float>(y1);
  return (1 - fy) * ((1 - fx) * r0[x0] + fx * r0[x1]) + fy * ((1 - fx) * r1[x0] + fx * r1[x1]);
}

struct Centre {
  int x, y;
  float nx, ny;  // unit normal (across the ridge)
  float s;       // integrated strength
};

}  // namespace

RidgeSupport ridge_support(const cv::Mat& response, const RidgeSupportOptions& o) {
  RidgeSupport out;
  out.mask = cv::Mat::zeros(response.size(), CV_8U);
  if (response.rows < 3 || response.cols < 3) return out;
  cv::Mat f, g;
  response.convertTo(f, CV_32F);
  cv::GaussianBlur(f, g, {0, 0}, o.sigma_px);
  const int h = o.half_length_px;
  const float w = float(o.side_px);
  std::vector<Centre> centres;
  for (int y = 1; y + 1 < g.rows; ++y) {
    const float* a = g.ptr<float>(y - 1);
    const float* c = g.ptr<float>(y);
    const float* b = g.ptr<float>(y + 1);
    for (int x = 1; x + 1 < g.cols; ++x) {
      const float gxx = c[x + 1] - 2 * c[x] + c[x - 1], gyy = b[x] - 2 * c[x] + a[x];
      const float gxy = 0.25f * (b[x + 1] - b[x - 1] - a[x + 1] + a[x - 1]);
      const float m = 0.5f * (gxx + gyy), d = std::sqrt(0.25f * (gxx - gyy) * (gxx - gyy) + gxy * gxy);
      const float lam = m - d;  // most negative curvature: across a bright ridge
      if (lam >= 0) continue;
      // Its eigenvector (the normal), from whichever row of H - lam I is the better conditioned.
      float nx, ny;
      if (std::abs(gxx - lam) > std::abs(gyy - lam)) nx = -gxy, ny = gxx - lam;
      else nx = gyy - lam, ny = -gxy;
      const float nn = std::hypot(nx, ny);
      if (nn < 1e-12f) continue;
      nx /= nn, ny /= nn;
      // Ridge centre within half a pixel along the normal (Steger).
      const float gn = 0.5f * ((c[x + 1] - c[x - 1]) * nx + (b[x] - a[x]) * ny);
      const float t = -gn / lam;
      if (std::abs(t * nx) > 0.5f || std::abs(t * ny) > 0.5f) continue;
      const float tx = -ny, ty = nx;
      float s = 0;
      for (int k = -h; k <= h; ++k) {
        const float px = float(x) + float(k) * tx, py = float(y) + float(k) * ty;
        s += sample(g, px, py) - 0.5f * (sample(g, px + w * nx, py + w * ny) + sample(g, px - w * nx, py - w * ny));
      }
      centres.push_back({x, y, nx, ny, s / float(2 * h + 1)});
    }
  }
  out.centres = int(centres.size());
  if (centres.size() < 16) return out;
  std::vector<double> sv(centres.size());
  for (size_t i = 0; i < centres.size(); ++i) sv[i] = centres[i].s;
  const double med = median_or(sv, 0.0);
  out.noise_sigma = mad_sigma(std::move(sv));
  out.threshold = med + o.z * out.noise_sigma;
  for (const auto& q : centres) {
    if (q.s < out.threshold) continue;
    out.mask.at<uint8_t>(q.y, q.x) = 255;
    // The ridge's core across it, down to half its centre's contrast over the sides.
    const float top = g.at<float>(q.y, q.x);
    const float side = 0.5f * (sample(g, float(q.x) + w * q.nx, float(q.y) + w * q.ny) +
                               sample(g, float(q.x) - w * q.nx, float(q.y) - w * q.ny));
    const float half = side + 0.5f * (top - side);
    // Half-pixel steps: the band has no holes along the scan lines (a hole would split its run).
    for (int dir = -1; dir <= 1; dir += 2)
      for (int j = 1; j <= int(2 * w); ++j) {
        const int x = int(std::lround(float(q.x) + 0.5f * float(dir * j) * q.nx));
        const int y = int(std::lround(float(q.y) + 0.5f * float(dir * j) * q.ny));
        if (x < 0 || y < 0 || x >= g.cols || y >= g.rows || g.at<float>(y, x) < half) break;
        out.mask.at<uint8_t>(y, x) = 255;
      }
  }
  return out;
}

}  // namespace binocle
