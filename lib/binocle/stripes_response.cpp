// Stripe responses: the image turned into the laser's light (channel, difference, ratio, HSV,
// chroma), the laser's colour and the automatic threshold.
#include "binocle/stripes.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numeric>

#include <opencv2/imgproc.hpp>

#include "binocle/error.hpp"
#include "binocle/image_size.hpp"
#include "binocle/io.hpp"
#include "binocle/stats.hpp"
#include "binocle/stripes_internal.hpp"

namespace binocle {
namespace stripes_detail {

cv::Mat pick_channel(const cv::Mat& image, const std::string& channel) {
  if (image.channels() == 1) return image;
  CV_Assert(image.channels() == 3);
  if (channel == "gray") return to_grey(image);
  std::vector<cv::Mat> ch;
  cv::split(image, ch);
  if (channel == "blue") return ch[0];
  if (channel == "green") return ch[1];
  if (channel == "red") return ch[2];
  cv::Mat m;
  cv::max(ch[0], ch[1], m);
  cv::max(m, ch[2], m);
  return m;
}

// Automatic threshold from a sparse sample: background median plus half the way to the bright
// tail (99.9th percentile), at least min_contrast above the background.
int auto_threshold(const cv::Mat& r, int min_contrast, int* background, double* sigma) {
  int hist[256] = {0};
  int n = 0;
  const int sy = r.rows >= 256 ? 4 : 1, sx = r.cols >= 256 ? 2 : 1;
  for (int y = 0; y < r.rows; y += sy) {
    const uint8_t* row = r.ptr<uint8_t>(y);
    for (int x = 0; x < r.cols; x += sx) ++hist[row[x]], ++n;
  }
  if (n == 0) return 255;
  int acc = 0, median = 0, p999 = 255;
  for (int i = 0; i < 256; ++i) {
    acc += hist[i];
    if (acc * 2 >= n) {
      median = i;
      break;
    }
  }
  acc = 0;
  for (int i = 255; i >= 0; --i) {
    acc += hist[i];
    if (acc * 1000 >= n) {
      p999 = i;
      break;
    }
  }
  if (background) *background = median;
  if (sigma) {
    // Noise of the response from its 50th-90th percentile spread (1.28 sigma for Gaussian noise),
    // grey level k counted as [k - 0.5, k + 0.5): a stripe covers a few % of the pixels at most.
    auto percentile = [&](double q) {
      double a = 0;
      for (int i = 0; i < 256; ++i) {
        if (a + hist[i] >= q * n) return i - 0.5 + (q * n - a) / std::max(1, hist[i]);
        a += hist[i];
      }
      return 255.0;
    };
    *sigma = (percentile(0.9) - percentile(0.5)) / 1.2816;
  }
  const int thr = median + std::max(min_contrast, (p999 - median) / 2);
  return std::clamp(thr, 1, 255);
}

}  // namespace stripes_detail

namespace {

// (on - off) * ref / max(off', floor): on = albedo (ambient + laser) and off = albedo ambient, so
// the albedo cancels and the stripe keeps its shape on texture. off' is the off frame lightly
// smoothed (sigma 0.8 px) against its noise; ref, one constant for the image (the off frame's
// median), keeps the response in grey levels.
cv::Mat ratio_response(const cv::Mat& on, const cv::Mat& off, int floor) {
  int hist[256] = {0};
  for (int y = 0; y < off.rows; y += 2) {
    const uint8_t* row = off.ptr<uint8_t>(y);
    for (int x = 0; x < off.cols; x += 2) ++hist[row[x]];
  }
  const int n = std::accumulate(hist, hist + 256, 0);
  int acc = 0, ref = 0;
  while (ref < 255 && (acc += hist[ref]) * 2 < n) ++ref;
  const float fref = float(std::max(ref, floor)), fl = float(floor);
  cv::Mat div;
  cv::GaussianBlur(off, div, {0, 0}, 0.8);
  cv::Mat r(on.size(), CV_8U);
  for (int y = 0; y < on.rows; ++y) {
    const uint8_t* a = on.ptr<uint8_t>(y);
    const uint8_t* b = off.ptr<uint8_t>(y);
    const uint8_t* dv = div.ptr<uint8_t>(y);
    uint8_t* o = r.ptr<uint8_t>(y);
    for (int x = 0; x < on.cols; ++x) {
      const int d = int(a[x]) - int(b[x]);
      o[x] = d <= 0 ? 0 : cv::saturate_cast<uint8_t>(float(d) * fref / std::max(float(dv[x]), fl));
    }
  }
  return r;
}

// The laser's light over its surroundings per pixel (float BGR): on minus off, else the image minus
// its local mean (a box of `box` px).
cv::Mat light_excess(const cv::Mat& image, const cv::Mat& off, int box) {
  // Per-thread buffers: large images freshly allocated on every frame cost their page faults again.
  thread_local cv::Mat f, b;
  image.convertTo(f, CV_32FC3);
  if (!off.empty() && off.size() == image.size() && off.type() == image.type())
    off.convertTo(b, CV_32FC3);
  else
    cv::blur(f, b, {box, box}, {-1, -1}, cv::BORDER_REFLECT);
  cv::subtract(f, b, b);
  return b;
}

// The image projected on the unit chroma direction c, less its local mean (a box of `box` px),
// smoothed with a Gaussian of `sigma` px first, times `gain`, as grey levels (CV_8U, negative parts 0).
cv::Mat chroma_response(const cv::Mat& image, const cv::Vec3d& c, double gain, int box, double sigma) {
  // The projection from the three 8-bit planes straight into one float plane (no float colour
  // image); per-thread buffers (see light_excess).
  thread_local std::vector<cv::Mat> ch;
  thread_local cv::Mat q, g, m, t;
  cv::split(image, ch);
  cv::addWeighted(ch[0], c[0], ch[1], c[1], 0.0, q, CV_32F);
  ch[2].convertTo(t, CV_32F, c[2]);
  cv::add(q, t, q);
  // JPEG and Bayer chroma is sampled at half resolution: smoothing it at that scale loses no stripe
  // detail and removes most of the chroma speckle.
  const cv::Mat* src = &q;
  if (sigma > 0) cv::GaussianBlur(q, g, {0, 0}, sigma), src = &g;
  cv::blur(*src, m, {box, box}, {-1, -1}, cv::BORDER_REFLECT);
  cv::subtract(*src, m, t);
  cv::Mat r;
  t.convertTo(r, CV_8U, gain);
  return r;
}

}  // namespace

using stripes_detail::pick_channel;

LaserColour estimate_laser_colour(const cv::Mat& image, const cv::Mat& off, const StripeOptions& o) {
  LaserColour out;
  if (image.empty() || image.channels() != 3) return out;
  const cv::Mat d = light_excess(image, off, o.chroma_box_px);
  // Chroma of the excess (its grey part removed) on every second pixel of every second row, where
  // the excess is light added (grey part >= 0).
  thread_local std::vector<cv::Vec3f> x;
  thread_local std::vector<float> mag, sorted;
  x.clear(), mag.clear();
  x.reserve(d.total() / 4);
  for (int y = 0; y < d.rows; y += 2) {
    const cv::Vec3f* row = d.ptr<cv::Vec3f>(y);
    for (int u = 0; u < d.cols; u += 2) {
      const cv::Vec3f& p = row[u];
      const float g = (p[0] + p[1] + p[2]) / 3;
      if (g < 0) continue;
      const cv::Vec3f c(p[0] - g, p[1] - g, p[2] - g);
      x.push_back(c);
      mag.push_back(float(cv::norm(c)));
    }
  }
  if (x.size() < 100) return out;
  const size_t k = std::max<size_t>(20, x.size() / 500);
  sorted.assign(mag.begin(), mag.end());
  const float cut = float(select_kth_inplace(sorted, sorted.size() - k));
  cv::Vec3d sum(0, 0, 0);
  int n = 0;
  for (size_t i = 0; i < x.size(); ++i)
    if (mag[i] >= cut && mag[i] > 0) sum += cv::Vec3d(x[i]) / double(mag[i]), ++n;
  if (n == 0) return out;
  const double resultant = cv::norm(sum) / n;
  if (!(resultant > 0)) return out;
  out.bgr = sum / cv::norm(sum);
  double along = 0;
  for (size_t i = 0; i < x.size(); ++i)
    if (mag[i] >= cut) along += cv::Vec3d(x[i]).dot(out.bgr);
  out.chroma = along / n;
  out.coloured = resultant >= 0.4 && out.chroma >= o.min_chroma;
  return out;
}

Segmentation resolve_segmentation(const cv::Mat& image, const cv::Mat& off, const StripeOptions& o,
                                  LaserColour* colour) {
  if (o.segmentation == Segmentation::chroma && colour) *colour = estimate_laser_colour(image, off, o);
  if (o.segmentation != Segmentation::automatic) return o.segmentation;
  if (!off.empty()) return Segmentation::difference;
  const LaserColour c = estimate_laser_colour(image, off, o);
  if (colour) *colour = c;
  return c.coloured ? Segmentation::chroma : Segmentation::brightness;
}

cv::Mat stripe_response(const cv::Mat& image, const cv::Mat& off, const StripeOptions& o_in, const LaserColour* colour) {
  CV_Assert(image.depth() == CV_8U && (image.channels() == 1 || image.channels() == 3));
  StripeOptions o = o_in;
  LaserColour lc;
  if (colour) lc = *colour;
  if (o.segmentation == Segmentation::automatic) o.segmentation = resolve_segmentation(image, off, o, colour ? nullptr : &lc);
  cv::Mat r;
  switch (o.segmentation) {
    case Segmentation::automatic:
    case Segmentation::brightness: r = pick_channel(image, o.channel); break;
    case Segmentation::chroma: {
      if (image.channels() != 3) throw_bad_input("", "chroma segmentation needs a colour (BGR) image");
      if (!colour && lc.chroma <= 0) lc = estimate_laser_colour(image, off, o);
      if (!(lc.chroma > 0)) {
        r = cv::Mat::zeros(image.size(), CV_8U);  // no colour at all: no stripe
        break;
      }
      // Gain: the laser's chroma excess at about 100 grey levels (min_contrast keeps its meaning).
      r = chroma_response(image, lc.bgr, std::clamp(100.0 / lc.chroma, 1.0, 4.0), o.chroma_box_px, o.chroma_sigma_px);
      break;
    }
    case Segmentation::difference:
    case Segmentation::ratio: {
      if (off.empty()) throw_bad_input("", to_string(o.segmentation) + " segmentation needs the laser-off frame");
      check_size(off.size(), image.size(), "", "the image is", "", "the laser-off frame");
      if (off.type() != image.type()) throw_bad_input("", "the laser-off frame is of another type than the image");
      const cv::Mat on1 = pick_channel(image, o.channel), off1 = pick_channel(off, o.channel);
      if (o.segmentation == Segmentation::difference) {
        cv::subtract(on1, off1, r);
      } else {
        r = ratio_response(on1, off1, o.ratio_floor);
      }
      break;
    }
    case Segmentation::red:
    case Segmentation::green: {
      if (image.channels() != 3) throw_bad_input("", "colour segmentation needs a colour (BGR) image");
      cv::Mat hsv, mask, mask2;
      cv::cvtColor(image, hsv, cv::COLOR_BGR2HSV);
      const bool red = o.segmentation == Segmentation::red;
      const std::vector<int> lo1 = red ? o.hsv_lo1 : std::vector<int>{40, 50, 50};
      const std::vector<int> hi1 = red ? o.hsv_hi1 : std::vector<int>{80, 255, 255};
      cv::inRange(hsv, cv::Scalar(lo1[0], lo1[1], lo1[2]), cv::Scalar(hi1[0], hi1[1], hi1[2]), mask);
      if (red && !o.hsv_lo2.empty()) {
        cv::inRange(hsv, cv::Scalar(o.hsv_lo2[0], o.hsv_lo2[1], o.hsv_lo2[2]),
                    cv::Scalar(o.hsv_hi2[0], o.hsv_hi2[1], o.hsv_hi2[2]), mask2);
        cv::bitwise_or(mask, mask2, mask);
      }
      std::vector<cv::Mat> ch;
      cv::split(hsv, ch);
      r = cv::Mat::zeros(image.size(), CV_8U);
      ch[2].copyTo(r, mask);
      break;
    }
  }
  if (o.median_ksize > 0) {
    cv::Mat t;
    cv::medianBlur(r, t, o.median_ksize);
    r = t;
  }
  if (o.tophat_px > 0) {
    cv::Mat t;
    cv::morphologyEx(r, t, cv::MORPH_TOPHAT,
                     cv::getStructuringElement(cv::MORPH_RECT, {o.tophat_px, o.tophat_px}));
    r = t;
  }
  if (o.clahe) {
    cv::Mat t;
    cv::createCLAHE(2.0, {8, 8})->apply(r, t);
    r = t;
  }
  return r;
}

}  // namespace binocle
