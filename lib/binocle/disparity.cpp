#include "binocle/disparity.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <string_view>

#if defined(__AVX2__)
#include <immintrin.h>
#endif

#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/ximgproc.hpp>

#include "binocle/run_context.hpp"
#include "binocle/disparity_post_kernels.hpp"
#include "binocle/error.hpp"
#include "binocle/io.hpp"
#include "binocle/stats.hpp"
#include "binocle/image_size.hpp"

namespace binocle {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

// OpenCV's ×16 fixed point (CV_16S, < 0 = invalid) -> px with +inf invalid.
cv::Mat from_fixed16(const cv::Mat& fixed) {
  cv::Mat out(fixed.size(), CV_32F);
  for (int y = 0; y < fixed.rows; ++y) {
    const int16_t* s = fixed.ptr<int16_t>(y);
    float* d = out.ptr<float>(y);
    for (int x = 0; x < fixed.cols; ++x) d[x] = s[x] < 0 ? kInf : float(s[x]) / 16.0f;
  }
  return out;
}

// OpenCV SGBM-3WAY with the options' (resolved) settings; preFilterCap 63.
cv::Ptr<cv::StereoSGBM> make_sgbm(const DisparityOptions& o) {
  return cv::StereoSGBM::create(0, o.max_disp, o.block_size, o.p1, o.p2, o.lr_check ? o.lr_max_diff : -1, 63,
                                o.uniqueness, o.speckle_window, int(std::lround(o.speckle_range)),
                                cv::StereoSGBM::MODE_SGBM_3WAY);
}

cv::Mat opencv_match(const cv::Mat& left, const cv::Mat& right, const DisparityOptions& o) {
  const int pad = o.left_margin ? o.max_disp : 0;
  cv::Mat l = left, r = right;
  if (pad > 0) {
    cv::copyMakeBorder(left, l, 0, 0, pad, 0, cv::BORDER_REPLICATE);
    cv::copyMakeBorder(right, r, 0, 0, pad, 0, cv::BORDER_REPLICATE);
  }
  cv::Mat fixed;
  if (o.method == DisparityMethod::bm) {
    auto bm = cv::StereoBM::create(o.max_disp, o.block_size);
    bm->setPreFilterCap(31);
    bm->setTextureThreshold(10);
    bm->setUniquenessRatio(o.uniqueness);
    bm->setSpeckleWindowSize(o.speckle_window);
    bm->setSpeckleRange(int(std::lround(o.speckle_range * 16)));
    bm->setDisp12MaxDiff(o.lr_check ? o.lr_max_diff : -1);
    bm->compute(l, r, fixed);
  } else {
    make_sgbm(o)->compute(l, r, fixed);
  }
  return from_fixed16(fixed(cv::Rect(pad, 0, left.cols, left.rows)));
}

// The fill's background along the rows: each run of invalid pixels takes the smaller of the medians of
// the up to `side` nearest valid disparities to its left and to its right (one side at the image
// border). A median, as the valid pixels at a hole's border often carry SGM's streaks or the nearer
// surface's fattening; the smaller, as an occluded pixel belongs to the farther surface.
cv::Mat fill_rows_background(const cv::Mat& disparity, int side) {
  cv::Mat out = disparity.clone();
  std::vector<double> lv, rv;
  for (int y = 0; y < out.rows; ++y) {
    const float* d = disparity.ptr<float>(y);
    float* o = out.ptr<float>(y);
    const int W = out.cols;
    for (int x = 0; x < W;) {
      if (d[x] < kInf) {
        ++x;
        continue;
      }
      const int start = x;
      while (x < W && !(d[x] < kInf)) ++x;
      lv.clear();
      rv.clear();
      for (int k = start - 1; k >= 0 && int(lv.size()) < side; --k)
        if (d[k] < kInf) lv.push_back(d[k]);
      for (int k = x; k < W && int(rv.size()) < side; ++k)
        if (d[k] < kInf) rv.push_back(d[k]);
      const double l = lv.empty() ? kInf : upper_median(lv), r = rv.empty() ? kInf : upper_median(rv);
      const float v = float(std::min(l, r));
      if (v < kInf) std::fill(o + start, o + x, v);
    }
  }
  return out;
}

// Invalidates connected regions (4-neighbours within speckle_range px) smaller than window px.
void remove_speckles(cv::Mat& disp, int window, double range) {
  if (window <= 0) return;
  thread_local cv::Mat fixed, buf;  // reused between calls (page faults of fresh buffers are costly)
  fixed.create(disp.size(), CV_16S);
  for (int y = 0; y < disp.rows; ++y) {
    const float* d = disp.ptr<float>(y);
    int16_t* f = fixed.ptr<int16_t>(y);
    // lround of d·16 (d >= 0): exact in double, and the loop vectorises (lround is a libm call).
    for (int x = 0; x < disp.cols; ++x) f[x] = d[x] < kInf ? int16_t(int(double(d[x]) * 16 + 0.5)) : int16_t(-16);
  }
  cv::filterSpeckles(fixed, -16, window, int(std::lround(range * 16)), buf);
  for (int y = 0; y < disp.rows; ++y) {
    float* d = disp.ptr<float>(y);
    const int16_t* f = fixed.ptr<int16_t>(y);
    for (int x = 0; x < disp.cols; ++x)
      if (f[x] == -16) d[x] = kInf;
  }
}

// 3×3 median over the valid neighbours of each valid pixel (invalid stays invalid). The nine
// values are sorted by a branch-free network (invalid = +inf sorts last), so with n valid
// neighbours the median is element n / 2; the x loop vectorises.
void median_valid(cv::Mat& disp_io) {
  thread_local cv::Mat copy;  // the input copy, reused between calls
  disp_io.copyTo(copy);
  const cv::Mat& disp = copy;  // a reference: the lambda below runs on other threads
  cv::Mat& out = disp_io;
  cv::parallel_for_(cv::Range(1, std::max(1, disp.rows - 1)), [&](const cv::Range& r) {
    for (int y = r.start; y < r.end; ++y) {
      const float* rows[3] = {disp.ptr<float>(y - 1), disp.ptr<float>(y), disp.ptr<float>(y + 1)};
      float* o = out.ptr<float>(y);
      for (int x = 1; x + 1 < disp.cols; ++x) {
        float v[9];
        int n = 0;
        for (int k = 0; k < 9; ++k) {
          v[k] = rows[k / 3][x + k % 3 - 1];
          n += v[k] < kInf;
        }
        auto cx = [&v](int i, int j) {
          const float a = std::min(v[i], v[j]), b = std::max(v[i], v[j]);
          v[i] = a;
          v[j] = b;
        };
        // Optimal 25-exchange sorting network for 9 values.
        cx(0, 3), cx(1, 7), cx(2, 5), cx(4, 8), cx(0, 7), cx(2, 4), cx(3, 8), cx(5, 6), cx(0, 2), cx(1, 3), cx(4, 5),
            cx(7, 8), cx(1, 4), cx(3, 6), cx(5, 7), cx(0, 1), cx(2, 4), cx(3, 5), cx(6, 8), cx(2, 3), cx(4, 5), cx(6, 7),
            cx(1, 2), cx(3, 4), cx(5, 6);
        float m = v[0];
        for (int k = 1; k < 9; ++k) m = k == n / 2 ? v[k] : m;
        o[x] = rows[1][x] < kInf ? m : rows[1][x];
      }
    }
  });
}

// Edge-aware post-filter: weighted median guided by the left image, on valid pixels only.
cv::Mat edge_filter(const cv::Mat& disp, const cv::Mat& guide_grey) {
  cv::Mat finite = disp.clone();
  cv::Mat mask = (disp == disp) & (disp < kInf);  // finite
  finite.setTo(0, ~mask);
  cv::Mat filtered;
  cv::ximgproc::weightedMedianFilter(guide_grey, finite, filtered, 3, 25.5f, cv::ximgproc::WMF_EXP, mask);
  filtered.setTo(kInf, ~mask);
  return filtered;
}

DisparityResult match_full(const cv::Mat& left, const cv::Mat& right, const DisparityOptions& o) {
  DisparityResult r;
  const cv::Mat lg = to_grey(left), rg = to_grey(right);
  thread_local cv::Mat match_cost;
  const bool exempt_matched = o.method == DisparityMethod::census_sgm && o.min_texture > 0 && o.flat_max_cost > 0;
  const bool keep_matched = o.method == DisparityMethod::census_sgm && o.min_texture > 0 && o.flat_keep_confidence > 0 &&
                            o.flat_keep_max_cost > 0;
  if (o.method == DisparityMethod::census_sgm) {
    detail::census_sgm(lg, rg, o, r.disparity, r.confidence, exempt_matched || keep_matched ? &match_cost : nullptr);
    if (o.median) median_valid(r.disparity);
    remove_speckles(r.disparity, o.speckle_window, o.speckle_range);
    detail::median_at_hole_borders(r.disparity, o.hole_median, o.hole_border, o.max_disp);
  } else {
    r.disparity = opencv_match(lg, rg, o);
    r.confidence = cv::Mat(r.disparity.size(), CV_32F, cv::Scalar(1.0));
  }
  if (o.edge_filter) r.disparity = edge_filter(r.disparity, lg);
  cv::Mat before_texture;  // fill: the values the texture rules take away
  if (o.method == DisparityMethod::census_sgm && o.min_texture > 0) {
    if (o.fill) before_texture = r.disparity.clone();
    // 9×7 grey-level variance in integers: 63² var = 63 Σg² - (Σg)² (sums < 2^28).
    thread_local cv::Mat g2, sum, sum2, flat, veryflat;  // reused between calls
    lg.convertTo(g2, CV_16U);
    cv::multiply(g2, g2, g2);
    cv::boxFilter(lg, sum, CV_32S, {9, 7}, {-1, -1}, false);
    cv::boxFilter(g2, sum2, CV_32S, {9, 7}, {-1, -1}, false);
    const double n2 = 63.0 * 63.0;
    double scale = 1.0;
    if (o.texture_noise_factor > 0)
      scale = std::min(1.0, o.texture_noise_factor * detail::noise_sigma(lg) / o.min_texture);
    const double min_texture = o.min_texture * scale, very_flat = o.flat_confidence_texture * scale;
    const int flat_below = int(std::ceil(n2 * min_texture * min_texture));
    const int veryflat_below = int(std::ceil(n2 * very_flat * very_flat));
    flat.create(lg.size(), CV_8U);
    veryflat.create(lg.size(), CV_8U);
    for (int y = 0; y < lg.rows; ++y) {
      const int* s1 = sum.ptr<int>(y);
      const int* s2 = sum2.ptr<int>(y);
      uint8_t* fl = flat.ptr<uint8_t>(y);
      uint8_t* vf = veryflat.ptr<uint8_t>(y);
      for (int x = 0; x < lg.cols; ++x) {
        const int v = 63 * s2[x] - s1[x] * s1[x];
        fl[x] = v < flat_below ? 255 : 0;
        vf[x] = v < veryflat_below ? 255 : 0;
      }
    }
    // A pixel the rules below would invalidate keeps its value when its weak texture matched
    // (flat_max_cost).
    const int max_cost = exempt_matched ? o.flat_max_cost : -1;
    auto invalidate = [&](const cv::Mat& mask) {
      for (int y = 0; y < lg.rows; ++y) {
        const uint8_t* m = mask.ptr<uint8_t>(y);
        const uint8_t* mc = exempt_matched ? match_cost.ptr<uint8_t>(y) : nullptr;
        float* d = r.disparity.ptr<float>(y);
        float* c = r.confidence.ptr<float>(y);
        for (int x = 0; x < lg.cols; ++x)
          if (m[x] && !(mc && mc[x] <= max_cost)) {
            d[x] = kInf;
            c[x] = 0;
          }
      }
    };
    // Near texture, a very flat pixel (sensor noise only) keeps SGM's value only when it is confident:
    // there the cost curve is flat and what SGM carried in from the edge can be off by pixels.
    if (o.flat_min_confidence > 0) {
      const float min_conf = float(o.flat_min_confidence);
      for (int y = 0; y < lg.rows; ++y) {
        uint8_t* vf = veryflat.ptr<uint8_t>(y);
        const float* c = r.confidence.ptr<float>(y);
        for (int x = 0; x < lg.cols; ++x) vf[x] = vf[x] && c[x] < min_conf ? 255 : 0;
      }
      invalidate(veryflat);
    }
    // Only the inside of a flat region: pixels within texture_radius of texture keep their value
    // (SGM carries it there reliably; on real images isolated low-variance pixels are common).
    if (o.texture_radius > 0)
      cv::erode(flat, flat, cv::getStructuringElement(cv::MORPH_RECT, {2 * o.texture_radius + 1, 2 * o.texture_radius + 1}));
    if (o.flat_keep_confidence > 0) {
      const float keep = float(o.flat_keep_confidence);
      const int keep_cost = keep_matched ? o.flat_keep_max_cost : 255;
      for (int y = 0; y < lg.rows; ++y) {
        uint8_t* fl = flat.ptr<uint8_t>(y);
        const float* c = r.confidence.ptr<float>(y);
        const uint8_t* mc = keep_matched ? match_cost.ptr<uint8_t>(y) : nullptr;
        for (int x = 0; x < lg.cols; ++x)
          fl[x] = fl[x] && (c[x] < keep || (mc && mc[x] > keep_cost)) ? 255 : 0;
      }
    }
    invalidate(flat);
  }
  if (o.fill) {
    // The texture rules only invalidate: the map before them holds every measured value as well.
    cv::Mat pre = before_texture.empty() ? r.disparity.clone() : before_texture;
    if (o.hole_median == 0) detail::median_at_hole_borders(pre, o.fill_hole_median, o.hole_border, o.max_disp);
    r.filled = fill_rows_background(pre, o.fill_row_median);
  }
  return r;
}

const char* method_names[] = {"bm", "sgbm", "census-sgm"};
const char* subpixel_names[] = {"none", "parabola", "equiangular"};

}  // namespace

std::string to_string(DisparityMethod m) { return method_names[int(m)]; }
DisparityMethod disparity_method_from_string(const std::string& s) {
  for (int i = 0; i < 3; ++i)
    if (s == method_names[i]) return DisparityMethod(i);
  throw_bad_input("", "unknown disparity method '" + s + "' (bm, sgbm, census-sgm)");
}
std::string to_string(Subpixel s) { return subpixel_names[int(s)]; }
Subpixel subpixel_from_string(const std::string& s) {
  for (int i = 0; i < 3; ++i)
    if (s == subpixel_names[i]) return Subpixel(i);
  throw_bad_input("", "unknown sub-pixel method '" + s + "' (none, parabola, equiangular)");
}

DisparityOptions DisparityOptions::resolved() const {
  DisparityOptions o = *this;
  switch (method) {
    case DisparityMethod::bm:
      if (o.block_size == 0) o.block_size = 15;
      if (o.uniqueness == 0) o.uniqueness = 15;
      break;
    case DisparityMethod::sgbm:
      if (o.block_size == 0) o.block_size = 5;
      if (o.p1 == 0) o.p1 = 8 * o.block_size * o.block_size;
      if (o.p2 == 0) o.p2 = 32 * o.block_size * o.block_size;
      if (o.uniqueness == 0) o.uniqueness = 5;
      break;
    case DisparityMethod::census_sgm:
      if (o.p1 == 0) o.p1 = 10;
      if (o.p2 == 0) o.p2 = 120;
      if (o.uniqueness == 0) o.uniqueness = 5;
      break;
  }
  return o;
}

bool DisparityOptions::validate(std::string* why) const {
  auto fail = [&](const std::string& s) {
    if (why) *why = s;
    return false;
  };
  const DisparityOptions o = resolved();
  const std::string m = to_string(method);
  if (max_disp <= 0 || max_disp % 16 != 0)
    return fail("max_disp " + std::to_string(max_disp) + " is not a positive multiple of 16 (method " + m + ")");
  if (downscale < 0 || downscale > 3) return fail("downscale must be 0..3 (pyrDown levels)");
  if (fill_row_median < 1 || fill_row_median > 64) return fail("fill_row_median must be 1..64 (valid pixels per side)");
  if ((max_disp >> downscale) % 16 != 0 || (max_disp >> downscale) == 0)
    return fail("max_disp " + std::to_string(max_disp) + " / 2^downscale is not a multiple of 16 (use a multiple of " +
                std::to_string(16 << downscale) + ")");
  if (method == DisparityMethod::bm) {
    if (o.block_size < 5 || o.block_size > 255 || o.block_size % 2 == 0)
      return fail("block_size must be odd in 5..255 for bm");
  } else if (method == DisparityMethod::sgbm) {
    if (o.block_size < 1 || o.block_size > 31 || o.block_size % 2 == 0)
      return fail("block_size must be odd in 1..31 for sgbm");
    if (o.p2 <= o.p1) return fail("p2 must be larger than p1 for sgbm");
  } else {
    if (max_disp > 512) return fail("max_disp must be at most 512 for census-sgm");
    if (o.p1 < 0 || o.p2 < o.p1 || o.p2 > 8000) return fail("census-sgm needs 0 <= p1 <= p2 <= 8000");
    if (paths != 4 && paths != 8) return fail("paths must be 4 or 8");
    if (cost_window != 1 && cost_window != 3) return fail("cost_window must be 1 or 3");
    if (ad_cap < 0 || ad_cap > 192) return fail("ad_cap must be 0..192 grey levels");
    if (o.p2 + ad_cap > 8000) return fail("census-sgm needs p2 + ad_cap <= 8000");
  }
  if (o.uniqueness < 0 || o.uniqueness > 100) return fail("uniqueness must be a percentage 0..100");
  if (lr_max_diff < 0) return fail("lr_max_diff must be >= 0");
  if (speckle_window < 0 || speckle_range < 0) return fail("speckle_window and speckle_range must be >= 0");
  if (min_confidence < 0 || min_confidence > 1) return fail("min_confidence must be in 0..1");
  if (min_texture < 0) return fail("min_texture must be >= 0");
  if (texture_radius < 0 || texture_radius > 100) return fail("texture_radius must be 0..100");
  if (flat_confidence_texture < 0) return fail("flat_confidence_texture must be >= 0");
  if (flat_min_confidence < 0 || flat_min_confidence > 1) return fail("flat_min_confidence must be 0..1");
  if (flat_keep_confidence < 0 || flat_keep_confidence > 1) return fail("flat_keep_confidence must be 0..1");
  if (flat_keep_max_cost < 0 || flat_keep_max_cost > 85) return fail("flat_keep_max_cost must be 0..85 (matching cost units)");
  if (texture_noise_factor < 0 || texture_noise_factor > 100) return fail("texture_noise_factor must be 0..100");
  if (flat_max_cost < 0 || flat_max_cost > 85) return fail("flat_max_cost must be 0..85 (matching cost units)");
  if (p2_gradient < 0) return fail("p2_gradient must be >= 0");
  if (hole_median < 0 || hole_median > 15) return fail("hole_median must be 0..15 px");
  if (fill_hole_median < 0 || fill_hole_median > 15) return fail("fill_hole_median must be 0..15 px");
  if (hole_border < 0 || hole_border > 15) return fail("hole_border must be 0..15 px");
  if (threads < 0) return fail("threads must be >= 0");
  if (roi.width < 0 || roi.height < 0 || roi.x < 0 || roi.y < 0) return fail("roi must be x,y,width,height >= 0");
  return true;
}

json DisparityOptions::to_json() const {
  return json{{"method", to_string(method)},
              {"max_disp", max_disp},
              {"block_size", block_size},
              {"p1", p1},
              {"p2", p2},
              {"p2_gradient", p2_gradient},
              {"paths", paths},
              {"cost_window", cost_window},
              {"ad_cap", ad_cap},
              {"uniqueness", uniqueness},
              {"lr_check", lr_check},
              {"lr_max_diff", lr_max_diff},
              {"subpixel", to_string(subpixel)},
              {"speckle_window", speckle_window},
              {"speckle_range", speckle_range},
              {"median", median},
              {"hole_median", hole_median},
              {"hole_border", hole_border},
              {"edge_filter", edge_filter},
              {"min_confidence", min_confidence},
              {"min_texture", min_texture},
              {"texture_radius", texture_radius},
              {"flat_confidence_texture", flat_confidence_texture},
              {"flat_min_confidence", flat_min_confidence},
              {"flat_keep_confidence", flat_keep_confidence},
              {"flat_keep_max_cost", flat_keep_max_cost},
              {"texture_noise_factor", texture_noise_factor},
              {"flat_max_cost", flat_max_cost},
              {"downscale", downscale},
              {"roi", {roi.x, roi.y, roi.width, roi.height}},
              {"left_margin", left_margin},
              {"fill", fill},
              {"fill_row_median", fill_row_median},
              {"fill_hole_median", fill_hole_median},
              {"threads", threads}};
}

DisparityOptions DisparityOptions::from_json(const json& j, const std::string& name) {
  DisparityOptions o;
  if (!j.is_object()) throw_bad_input(name, "disparity options must be a JSON object");
  try {
    for (const auto& [key, v] : j.items()) {
      if (key == "method") o.method = disparity_method_from_string(v.get<std::string>());
      else if (key == "max_disp") o.max_disp = v.get<int>();
      else if (key == "block_size") o.block_size = v.get<int>();
      else if (key == "p1") o.p1 = v.get<int>();
      else if (key == "p2") o.p2 = v.get<int>();
      else if (key == "p2_gradient") o.p2_gradient = v.get<int>();
      else if (key == "paths") o.paths = v.get<int>();
      else if (key == "cost_window") o.cost_window = v.get<int>();
      else if (key == "ad_cap") o.ad_cap = v.get<int>();
      else if (key == "uniqueness") o.uniqueness = v.get<int>();
      else if (key == "lr_check") o.lr_check = v.get<bool>();
      else if (key == "lr_max_diff") o.lr_max_diff = v.get<int>();
      else if (key == "subpixel") o.subpixel = subpixel_from_string(v.get<std::string>());
      else if (key == "speckle_window") o.speckle_window = v.get<int>();
      else if (key == "speckle_range") o.speckle_range = v.get<double>();
      else if (key == "median") o.median = v.get<bool>();
      else if (key == "hole_median") o.hole_median = v.get<int>();
      else if (key == "hole_border") o.hole_border = v.get<int>();
      else if (key == "edge_filter") o.edge_filter = v.get<bool>();
      else if (key == "min_confidence") o.min_confidence = v.get<double>();
      else if (key == "min_texture") o.min_texture = v.get<double>();
      else if (key == "texture_radius") o.texture_radius = v.get<int>();
      else if (key == "flat_confidence_texture") o.flat_confidence_texture = v.get<double>();
      else if (key == "flat_min_confidence") o.flat_min_confidence = v.get<double>();
      else if (key == "flat_keep_confidence") o.flat_keep_confidence = v.get<double>();
      else if (key == "flat_keep_max_cost") o.flat_keep_max_cost = v.get<int>();
      else if (key == "texture_noise_factor") o.texture_noise_factor = v.get<double>();
      else if (key == "flat_max_cost") o.flat_max_cost = v.get<int>();
      else if (key == "downscale") o.downscale = v.get<int>();
      else if (key == "roi") {
        const auto a = v.get<std::vector<int>>();
        if (a.size() != 4) throw_bad_input(name, "roi must be [x, y, width, height]");
        o.roi = cv::Rect(a[0], a[1], a[2], a[3]);
      } else if (key == "left_margin") o.left_margin = v.get<bool>();
      else if (key == "fill") o.fill = v.get<bool>();
      else if (key == "fill_row_median") o.fill_row_median = v.get<int>();
      else if (key == "fill_hole_median") o.fill_hole_median = v.get<int>();
      else if (key == "threads") o.threads = v.get<int>();
      else throw_bad_input(name, "unknown disparity option '" + key + "'");
    }
  } catch (const json::exception& e) {
    throw_bad_input(name, std::string("bad disparity option value: ") + e.what());
  }
  return o;
}

DisparityOptions accurate_preset() {
  DisparityOptions o;
  o.method = DisparityMethod::census_sgm;
  o.ad_cap = 40;
  o.hole_median = 5;
  o.flat_max_cost = 16;
  o.median = false;  // the hole-border median does its work where it matters (Aloe 5.606 -> 5.602 % filled)
  return o;
}

DisparityOptions realtime_preset() {
  DisparityOptions o;
  o.method = DisparityMethod::census_sgm;
  o.paths = 4;
  o.downscale = 1;
  o.median = false;
  o.hole_median = 0;
  return o;
}

DisparityResult compute_disparity(const cv::Mat& left, const cv::Mat& right, const DisparityOptions& options) {
  std::string why;
  if (!options.validate(&why)) throw_bad_input("", why);
  if (left.empty() || right.empty()) throw_bad_input("", "empty image");
  check_size(left.size(), right.size(), "", "right is", "", "left");
  if (left.depth() != CV_8U || right.depth() != CV_8U) throw_bad_input("", "images must be 8-bit");
  const DisparityOptions o = options.resolved();
  const auto t0 = std::chrono::steady_clock::now();

  // ROI: the left rectangle plus max_disp columns of the right image to its left.
  cv::Rect roi = o.roi.area() > 0 ? o.roi : cv::Rect(0, 0, left.cols, left.rows);
  roi &= cv::Rect(0, 0, left.cols, left.rows);
  if (roi.area() == 0) throw_bad_input("", "roi is outside the image");
  const int x0 = std::max(0, roi.x - o.max_disp);
  const cv::Rect work(x0, roi.y, roi.x + roi.width - x0, roi.height);
  cv::Mat l = left(work), r = right(work);

  DisparityOptions so = o;
  const int f = 1 << o.downscale;
  for (int i = 0; i < o.downscale; ++i) {
    cv::pyrDown(l, l);
    cv::pyrDown(r, r);
  }
  so.max_disp = o.max_disp / f;
  so.speckle_window = o.speckle_window / (f * f);
  so.speckle_range = o.speckle_range / f;
  if (l.cols < 8 || l.rows < 8) throw_bad_input("", "image (or roi) too small for matching");
  DisparityResult small = match_full(l, r, so);
  if (f > 1) {
    small.disparity *= float(f);  // inf stays inf
    cv::resize(small.disparity, small.disparity, work.size(), 0, 0, cv::INTER_NEAREST);
    cv::resize(small.confidence, small.confidence, work.size(), 0, 0, cv::INTER_NEAREST);
    if (o.fill) {
      small.filled *= float(f);
      cv::resize(small.filled, small.filled, work.size(), 0, 0, cv::INTER_NEAREST);
    }
  }
  if (o.min_confidence > 0) small.disparity.setTo(kInf, small.confidence < o.min_confidence);

  DisparityResult res;
  const cv::Rect inner(roi.x - x0, 0, roi.width, roi.height);
  if (roi.size() == left.size() && small.disparity.size() == left.size()) {
    res.disparity = small.disparity;
    res.confidence = small.confidence;
    res.filled = small.filled;
  } else {
    res.disparity = cv::Mat(left.size(), CV_32F, cv::Scalar(kInf));
    res.confidence = cv::Mat(left.size(), CV_32F, cv::Scalar(0));
    small.disparity(inner).copyTo(res.disparity(roi));
    small.confidence(inner).copyTo(res.confidence(roi));
    if (o.fill) {
      res.filled = cv::Mat(left.size(), CV_32F, cv::Scalar(kInf));
      small.filled(inner).copyTo(res.filled(roi));
    }
  }
  if (o.fill) res.filled_mask = (res.filled < kInf) & ((res.disparity == kInf) | (res.filled != res.disparity));
  long long valid = 0;
  for (int y = 0; y < res.disparity.rows; ++y) {
    float* d = res.disparity.ptr<float>(y);
    float* c = res.confidence.ptr<float>(y);
    for (int x = 0; x < res.disparity.cols; ++x) {
      if (std::isfinite(d[x])) ++valid;
      else c[x] = 0;
    }
  }
  res.valid_fraction = double(valid) / double(left.total());
  res.time_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return res;
}

cv::Mat sgbm_wls_disparity(const cv::Mat& left, const cv::Mat& right, const DisparityOptions& options) {
  DisparityOptions o = options;
  o.method = DisparityMethod::sgbm;
  std::string why;
  if (!o.validate(&why)) throw_bad_input("", why);
  if (left.size() != right.size()) throw_bad_input("", "left and right differ in size");
  o = o.resolved();
  const cv::Mat lg = to_grey(left), rg = to_grey(right);
  const int pad = o.left_margin ? o.max_disp : 0;
  cv::Mat l = lg, r = rg;
  if (pad > 0) {
    cv::copyMakeBorder(lg, l, 0, 0, pad, 0, cv::BORDER_REPLICATE);
    cv::copyMakeBorder(rg, r, 0, 0, pad, 0, cv::BORDER_REPLICATE);
  }
  const cv::Ptr<cv::StereoSGBM> sgbm = make_sgbm(o);
  // The filter weighs the raw matches by its own left-right confidence: no invalidation before it
  // (invalid pixels would enter as disparity -1), as in OpenCV's sample.
  sgbm->setSpeckleWindowSize(0);
  sgbm->setUniquenessRatio(0);
  sgbm->setDisp12MaxDiff(-1);
  const cv::Ptr<cv::StereoMatcher> right_matcher = cv::ximgproc::createRightMatcher(sgbm);
  cv::Mat dl, dr, filtered;
  sgbm->compute(l, r, dl);
  right_matcher->compute(r, l, dr);
  const cv::Ptr<cv::ximgproc::DisparityWLSFilter> wls = cv::ximgproc::createDisparityWLSFilter(sgbm);
  wls->setLambda(8000.0);  // OpenCV's sample defaults
  wls->setSigmaColor(1.5);
  wls->filter(dl, l, filtered, dr, cv::Rect(), r);
  return from_fixed16(filtered(cv::Rect(pad, 0, left.cols, left.rows)));
}

cv::Mat depth_from_disparity(const cv::Mat& disparity, const Rig& rig) {
  if (!rig.has_rectification()) throw_bad_input("", "rig has no rectification (P1, P2, Q)");
  const double f = rig.Q.at<double>(2, 3), a = rig.Q.at<double>(3, 2), b = rig.Q.at<double>(3, 3);
  cv::Mat depth(disparity.size(), CV_32F);
  for (int y = 0; y < disparity.rows; ++y) {
    const float* d = disparity.ptr<float>(y);
    float* z = depth.ptr<float>(y);
    for (int x = 0; x < disparity.cols; ++x) {
      const double w = a * d[x] + b;
      z[x] = (std::isfinite(d[x]) && w > 0) ? float(f / w) : kInf;
    }
  }
  return depth;
}

PointCloud point_cloud_from_disparity(const cv::Mat& disparity, const cv::Mat& left_bgr, const Rig& rig,
                                      double max_depth_mm) {
  if (!rig.has_rectification()) throw_bad_input("", "rig has no rectification (P1, P2, Q)");
  cv::Matx44d Q;
  rig.Q.convertTo(cv::Mat(4, 4, CV_64F, Q.val), CV_64F);
  cv::Mat colour = left_bgr;
  if (!colour.empty() && colour.channels() == 1) cv::cvtColor(left_bgr, colour, cv::COLOR_GRAY2BGR);
  PointCloud cloud;
  for (int y = 0; y < disparity.rows; ++y) {
    const float* d = disparity.ptr<float>(y);
    for (int x = 0; x < disparity.cols; ++x) {
      if (!std::isfinite(d[x])) continue;
      const cv::Vec4d h = Q * cv::Vec4d(x, y, d[x], 1.0);
      if (h[3] <= 0) continue;
      const cv::Point3f p(float(h[0] / h[3]), float(h[1] / h[3]), float(h[2] / h[3]));
      if (!(p.z > 0) || p.z > max_depth_mm) continue;
      cloud.points.push_back(p);
      if (!colour.empty()) cloud.colors_bgr.push_back(colour.at<cv::Vec3b>(y, x));
    }
  }
  return cloud;
}

cv::Mat colorize_disparity(const cv::Mat& disparity, double max_disp) {
  CV_Assert(disparity.type() == CV_32FC1);
  if (max_disp <= 0) {
    max_disp = 1;
    for (int y = 0; y < disparity.rows; ++y)
      for (int x = 0; x < disparity.cols; ++x) {
        const float v = disparity.at<float>(y, x);
        if (std::isfinite(v)) max_disp = std::max(max_disp, double(v));
      }
  }
  cv::Mat scaled(disparity.size(), CV_8U), valid(disparity.size(), CV_8U);
  for (int y = 0; y < disparity.rows; ++y)
    for (int x = 0; x < disparity.cols; ++x) {
      const float v = disparity.at<float>(y, x);
      valid.at<uint8_t>(y, x) = std::isfinite(v) ? 255 : 0;
      scaled.at<uint8_t>(y, x) = cv::saturate_cast<uint8_t>(std::isfinite(v) ? v * 255.0 / max_disp : 0);
    }
  cv::Mat colour;
  cv::applyColorMap(scaled, colour, cv::COLORMAP_TURBO);
  colour.setTo(cv::Scalar::all(0), ~valid);
  // Scale bar: a gradient strip and tick labels in px.
  const int bar_h = 14, label_h = 20, margin = 6;
  const int W = disparity.cols;
  cv::Mat canvas(disparity.rows + bar_h + label_h + 2 * margin, W, CV_8UC3, cv::Scalar::all(255));
  colour.copyTo(canvas(cv::Rect(0, 0, W, disparity.rows)));
  cv::Mat ramp(1, W, CV_8U);
  for (int x = 0; x < W; ++x) ramp.at<uint8_t>(0, x) = uint8_t(x * 255 / std::max(1, W - 1));
  cv::Mat ramp_c;
  cv::applyColorMap(ramp, ramp_c, cv::COLORMAP_TURBO);
  cv::resize(ramp_c, ramp_c, cv::Size(W, bar_h), 0, 0, cv::INTER_NEAREST);
  const int bar_y = disparity.rows + margin;
  ramp_c.copyTo(canvas(cv::Rect(0, bar_y, W, bar_h)));
  const double scale = std::clamp(W / 900.0, 0.3, 0.6);
  const int ticks = 4;
  for (int i = 0; i <= ticks; ++i) {
    const int x = (W - 1) * i / ticks;
    const std::string label = std::to_string(int(std::lround(max_disp * i / ticks))) + (i == ticks ? " px" : "");
    int base = 0;
    const cv::Size ts = cv::getTextSize(label, cv::FONT_HERSHEY_SIMPLEX, scale, 1, &base);
    const int tx = std::clamp(x - ts.width / 2, 0, std::max(0, W - ts.width));
    cv::line(canvas, {x, bar_y}, {x, bar_y + bar_h + 3}, cv::Scalar::all(0), 1);
    cv::putText(canvas, label, {tx, bar_y + bar_h + 4 + ts.height}, cv::FONT_HERSHEY_SIMPLEX, scale,
                cv::Scalar::all(0), 1, cv::LINE_AA);
  }
  return canvas;
}

cv::Mat fill_invalid_rowwise(const cv::Mat& disparity) {
  CV_Assert(disparity.type() == CV_32FC1);
  return fill_rows_background(disparity, 1);
}

json DisparityErrors::to_json() const {
  return json{{"bad", bad}, {"bad_filled", bad_filled}, {"bad_valid", bad_valid}, {"density", density}, {"count", count}};
}

DisparityErrors evaluate_disparity(const cv::Mat& est, const cv::Mat& truth, double thr, const cv::Mat& mask) {
  CV_Assert(est.size() == truth.size() && est.type() == CV_32FC1 && truth.type() == CV_32FC1);
  const cv::Mat filled = fill_invalid_rowwise(est);
  long long n = 0, bad = 0, bad_f = 0, answered = 0, bad_v = 0;
  for (int y = 0; y < est.rows; ++y)
    for (int x = 0; x < est.cols; ++x) {
      const float g = truth.at<float>(y, x);
      if (!std::isfinite(g) || g <= 0) continue;
      if (!mask.empty() && mask.at<uint8_t>(y, x) == 0) continue;
      ++n;
      const float e = est.at<float>(y, x), ef = filled.at<float>(y, x);
      const bool ok = std::isfinite(e) && std::abs(e - g) <= thr;
      bad += !ok;
      bad_f += !(std::isfinite(ef) && std::abs(ef - g) <= thr);
      if (std::isfinite(e)) {
        ++answered;
        bad_v += !ok;
      }
    }
  DisparityErrors r;
  r.count = n;
  if (n > 0) {
    r.bad = double(bad) / n;
    r.bad_filled = double(bad_f) / n;
    r.density = double(answered) / n;
  }
  if (answered > 0) r.bad_valid = double(bad_v) / answered;
  return r;
}

namespace detail {

#if defined(__AVX2__)
// For each 8-bit lane mask, the permutation that moves the set lanes to the front, in order.
struct LeftPackTable {
  __m256i idx[256];
  LeftPackTable() {
    for (unsigned m = 0; m < 256; ++m) {
      alignas(32) int32_t lanes[8] = {0, 0, 0, 0, 0, 0, 0, 0};
      int n = 0;
      for (int i = 0; i < 8; ++i)
        if (m >> i & 1u) lanes[n++] = i;
      idx[m] = _mm256_load_si256(reinterpret_cast<const __m256i*>(lanes));
    }
  }
};
const LeftPackTable kLeftPack;
#endif

// The hand-written AVX2 kernel the portable one replaced (disparity_post_hwy.cpp has its twin).
// The k-th smallest of v[0, n) (v has room for 16 values). Up to 16 values: the one whose count of
// smaller values is <= k < its count of smaller-or-equal values, by 16-lane compares; else
// nth_element.
float select_kth(float* v, size_t n, int k) {
#if defined(__AVX2__)
  if (n <= 16) {
    for (size_t i = n; i < 16; ++i) v[i] = kInf;  // never below or equal to a finite value
    const __m256 a = _mm256_loadu_ps(v), b = _mm256_loadu_ps(v + 8);
    for (size_t i = 0; i < n; ++i) {
      const __m256 c = _mm256_set1_ps(v[i]);
      const int lt = __builtin_popcount(unsigned(_mm256_movemask_ps(_mm256_cmp_ps(a, c, _CMP_LT_OQ)))) +
                     __builtin_popcount(unsigned(_mm256_movemask_ps(_mm256_cmp_ps(b, c, _CMP_LT_OQ))));
      const int le = __builtin_popcount(unsigned(_mm256_movemask_ps(_mm256_cmp_ps(a, c, _CMP_LE_OQ)))) +
                     __builtin_popcount(unsigned(_mm256_movemask_ps(_mm256_cmp_ps(b, c, _CMP_LE_OQ))));
      if (lt <= k && k < le) return v[i];
    }
  }
#endif
  std::nth_element(v, v + k, v + n);
  return v[k];
}

double noise_sigma(const cv::Mat& grey) {
  // Immerkær's mask N = [1 -2 1; -2 4 -2; 1 -2 1] cancels planes and ramps; on noise of std sigma its response
  // has std 6 sigma. The median of |N * I| (0.6745 std for a Gaussian) ignores the edges and texture a mean
  // would count, as long as most pixels are smooth; on a fully textured image it overestimates (safe here).
  if (grey.rows < 3 || grey.cols < 3) return 0;
  static const cv::Mat N = (cv::Mat_<float>(3, 3) << 1, -2, 1, -2, 4, -2, 1, -2, 1);
  cv::Mat r;
  cv::filter2D(grey, r, CV_16S, N, {-1, -1}, 0, cv::BORDER_REPLICATE);
  r = cv::abs(r);
  // histogram median over the inner pixels (|response| <= 16 * 255)
  std::vector<int> hist(16 * 255 + 1, 0);
  long n = 0;
  for (int y = 1; y + 1 < r.rows; ++y) {
    const int16_t* p = r.ptr<int16_t>(y);
    for (int x = 1; x + 1 < r.cols; ++x, ++n) ++hist[p[x]];
  }
  long acc = 0;
  for (size_t v = 0; v < hist.size(); ++v)
    if ((acc += hist[v]) * 2 >= n) return double(v) / (0.6745 * 6.0);
  return 0;
}

// Valid pixels within `border` px of an invalid one take the median (element n / 2) of the n valid
// disparities in the (2·radius + 1)² window around them; the others keep their value. Only rows
// with such pixels are visited. A histogram of the window's values in 1/16 px bins (three levels:
// 1/16 px, 1 px, 16 px; invalid pixels in a bin of their own, values clamped to [0, max_disp + 16))
// slides from one such pixel to the next (rebuilt when a jump is cheaper) and finds the median's
// 1/16 px bin and its rank there; only that bin's few values are gathered and selected.
void median_at_hole_borders(cv::Mat& disp_io, int radius, int border, int max_disp) {
  if (radius <= 0 || border <= 0) return;
  // Columns of no_bin either side of each row: the window slides without range checks (counts in
  // the invalid bin are never read) and the gather loads whole vectors (the copy is padded too).
  const int pad = std::max(radius + 1, 16);
  thread_local cv::Mat copy_full, invalid, near, bin_full;
  copy_full.create(disp_io.rows, disp_io.cols + 2 * pad, CV_32F);
  copy_full.colRange(0, pad).setTo(0);
  copy_full.colRange(disp_io.cols + pad, disp_io.cols + 2 * pad).setTo(0);
  cv::Mat copy = copy_full.colRange(pad, disp_io.cols + pad);
  disp_io.copyTo(copy);
  cv::compare(copy, kInf, invalid, cv::CMP_EQ);
  cv::dilate(invalid, near, cv::getStructuringElement(cv::MORPH_RECT, {2 * border + 1, 2 * border + 1}));
  const int groups = (max_disp + 16) / 16, px_bins = groups * 16, bins = px_bins * 16;
  const uint16_t no_bin = uint16_t(bins);  // the invalid pixels' bin (its own 1 px and 16 px bins)
  bin_full.create(copy.rows, copy.cols + 2 * pad, CV_16U);
  const cv::Mat& disp = copy;
  cv::Mat& binw = bin_full;  // the lambdas run on other threads: no thread_local inside them
  cv::parallel_for_(cv::Range(0, disp.rows), [&](const cv::Range& r) {
    for (int y = r.start; y < r.end; ++y) {
      const float* d = disp.ptr<float>(y);
      uint16_t* b = binw.ptr<uint16_t>(y) + pad;
      for (int x = 0; x < disp.cols; ++x)
        b[x] = d[x] == kInf ? no_bin : uint16_t(std::clamp(int(d[x] * 16.0f), 0, bins - 1));
      std::fill(b - pad, b, no_bin);
      std::fill(b + disp.cols, b + disp.cols + pad, no_bin);
    }
  });
  const cv::Mat& nearm = near;
  const cv::Mat& binm = binw;
  cv::Mat& out = disp_io;
  const int span = 2 * radius + 1;
  // The portable kernel (disparity_post_hwy.cpp), or with BINOCLE_SIMD=avx2 the hand-written AVX2
  // gather and select below, kept for comparison.
  const char* simd = std::getenv("BINOCLE_SIMD");
  const post::BinKth portable = simd && std::string_view(simd) == "avx2" ? nullptr : post::bin_kth();
  cv::parallel_for_(cv::Range(0, disp.rows), [&](const cv::Range& r) {
    // Counts <= (2·radius + 1)², in 16 bits: the histograms' footprint and their resets halve.
    std::vector<int16_t> h0(size_t(bins) + 1), h1(size_t(px_bins) + 1), h2(size_t(groups) + 1);
    std::vector<float> v(size_t(span) * size_t(span) + 16);
    for (int y = r.start; y < r.end; ++y) {
      const uint8_t* m = nearm.ptr<uint8_t>(y);
      const uint16_t* bc = binm.ptr<uint16_t>(y) + pad;
      float* o = out.ptr<float>(y);
      const int y0 = std::max(0, y - radius), y1 = std::min(disp.rows - 1, y + radius);
      auto bins_of = [&](int yy) { return binm.ptr<uint16_t>(yy) + pad; };
      auto column = [&](int xx) {
        for (int yy = y0; yy <= y1; ++yy) {
          const uint16_t b = bins_of(yy)[xx];
          ++h0[b], ++h1[b >> 4], ++h2[b >> 8];
        }
      };
      // Column xx in, column xx - span out.
      auto slide = [&](int xx) {
        for (int yy = y0; yy <= y1; ++yy) {
          const uint16_t* row = bins_of(yy);
          const uint16_t a = row[xx], d = row[xx - span];
          ++h0[a], --h0[d], ++h1[a >> 4], --h1[d >> 4], ++h2[a >> 8], --h2[d >> 8];
        }
      };
      int wx = -1;  // the window's centre column (-1: empty)
      for (int x = 0; x < disp.cols; ++x) {
        if (!m[x] || bc[x] == no_bin) continue;
        if (wx < 0 || x - wx > span) {
          std::fill(h0.begin(), h0.end(), 0);
          std::fill(h1.begin(), h1.end(), 0);
          std::fill(h2.begin(), h2.end(), 0);
          for (int xx = x - radius; xx <= x + radius; ++xx) column(xx);
        } else {
          for (int c = wx + 1; c <= x; ++c) slide(c + radius);
        }
        wx = x;
        const int n = (y1 - y0 + 1) * span - h0[no_bin];  // the window holds its padding columns too
        int k = n / 2;  // rank of the median among the window's valid values
        int b = 0;
        while (k >= h2[size_t(b)]) k -= h2[size_t(b++)];
        b *= 16;
        while (k >= h1[size_t(b)]) k -= h1[size_t(b++)];
        b *= 16;
        while (k >= h0[size_t(b)]) k -= h0[size_t(b++)];
        const int x0 = std::max(0, x - radius), x1 = std::min(disp.cols - 1, x + radius);
        if (portable) {
          o[x] = portable(disp.ptr<float>(y0), disp.step1(), bins_of(y0), binm.step1(), y1 - y0 + 1, x0, x1,
                          uint16_t(b), k, v.data());
          continue;
        }
        size_t cnt = 0;
        for (int yy = y0; yy <= y1; ++yy) {
          const float* row = disp.ptr<float>(yy);
          const uint16_t* brow = bins_of(yy);
#if defined(__AVX2__)
          // 8 lanes at a time, branch-free: the hits' lanes packed to the front by a permutation
          // from a table (left-packing), stored at v + cnt; lanes past x1 never match.
          const __m256i vb = _mm256_set1_epi32(b);
          for (int xx = x0; xx <= x1; xx += 8) {
            const __m256i q = _mm256_cvtepu16_epi32(_mm_loadu_si128(reinterpret_cast<const __m128i*>(brow + xx)));
            unsigned hit = unsigned(_mm256_movemask_ps(_mm256_castsi256_ps(_mm256_cmpeq_epi32(q, vb))));
            if (x1 - xx < 7) hit &= (1u << (x1 - xx + 1)) - 1u;
            const __m256 vals = _mm256_loadu_ps(row + xx);
            _mm256_storeu_ps(v.data() + cnt, _mm256_permutevar8x32_ps(vals, kLeftPack.idx[hit]));
            cnt += size_t(__builtin_popcount(hit));
          }
#else
          for (int xx = x0; xx <= x1; ++xx) {
            v[cnt] = row[xx];
            cnt += brow[xx] == b;
          }
#endif
        }
        o[x] = select_kth(v.data(), cnt, k);
      }
    }
  });
}

}  // namespace detail
}  // namespace binocle

namespace binocle {

json process_pair(const PairInput& in, const DisparityOptions& options, const DisparityOutputs& out) {
  std::string why;
  if (!options.validate(&why)) throw_bad_input("", why);
  if ((!out.depth.empty() || !out.ply.empty()) && !in.rig)
    throw_bad_input("", "--depth and --ply need a rig (--rig rig.yaml)");
  cv::Mat left = read_image(in.left, cv::IMREAD_COLOR), right = read_image(in.right, cv::IMREAD_COLOR);
  check_size(left.size(), right.size(), in.left.string(), in.right.string() + " is", "a stereo pair must have one size");
  if (in.rig) {
    if (!in.rig->is_stereo()) throw_bad_input(in.rig_name, "is not a stereo rig");
    check_size(left.size(), in.rig->image_size, in.left.string(), in.rig_name + " says",
               in.rectify ? "use the rig of this camera" : "rectify with this rig first");
    if ((in.rectify || !out.depth.empty() || !out.ply.empty()) && !in.rig->has_rectification())
      throw_bad_input(in.rig_name, "has no rectification (P1, P2, Q); run binocle-rectify first");
  } else if (in.rectify) {
    throw_bad_input("", "--rectify needs a rig");
  }
  if (in.rectify) {
    const RectifyMaps maps = make_rectify_maps(*in.rig);
    cv::Mat lr, rr;
    rectify_pair(maps, left, right, lr, rr);
    left = lr;
    right = rr;
  }
  if (!out.filled_mask.empty() && out.filled.empty()) throw_bad_input("", "--fill-mask needs --fill");
  DisparityOptions o = options;
  o.fill = o.fill || !out.filled.empty();
  const DisparityResult r = compute_disparity(left, right, o);
  // Everything computed: now write, every file or none (a failed later write removes the earlier).
  OutputBatch outputs;
  json rec;
  write_pfm(out.disparity, r.disparity);
  rec["disparity"] = out.disparity.string();
  if (!out.png16.empty()) {
    write_disparity_png16(out.png16, r.disparity);
    rec["png16"] = out.png16.string();
  }
  if (!out.color.empty()) {
    write_image(out.color, colorize_disparity(r.disparity, options.max_disp));
    rec["color"] = out.color.string();
  }
  if (!out.confidence.empty()) {
    write_pfm(out.confidence, r.confidence);
    rec["confidence"] = out.confidence.string();
  }
  if (!out.depth.empty()) {
    write_pfm(out.depth, depth_from_disparity(r.disparity, *in.rig));
    rec["depth"] = out.depth.string();
  }
  if (!out.ply.empty()) {
    const PointCloud cloud = point_cloud_from_disparity(r.disparity, left, *in.rig);
    write_ply(out.ply, cloud, provenance().to_line());
    rec["ply"] = out.ply.string();
    rec["points"] = cloud.points.size();
  }
  if (!out.filled.empty()) {
    write_pfm(out.filled, r.filled);
    rec["filled"] = out.filled.string();
    rec["filled_fraction"] = double(cv::countNonZero(r.filled_mask)) / double(r.filled_mask.total());
  }
  if (!out.filled_mask.empty()) {
    write_image(out.filled_mask, r.filled_mask);
    rec["filled_mask"] = out.filled_mask.string();
  }
  rec["valid_fraction"] = r.valid_fraction;
  rec["time_ms"] = r.time_ms;
  rec["width"] = left.cols;
  rec["height"] = left.rows;
  rec["method"] = to_string(options.method);
  outputs.commit();
  return rec;
}

}  // namespace binocle
