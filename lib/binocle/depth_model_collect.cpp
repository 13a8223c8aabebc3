// Depth pairs collected from a dataset: a target at known distances, its region's disparity from
// SGBM or given maps, refined to sub-pixel by aligning the rectified pair.
#include "binocle/depth_model.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include "binocle/error.hpp"
#include "binocle/image_size.hpp"
#include "binocle/input_path.hpp"
#include "binocle/interrupt.hpp"
#include "binocle/rig.hpp"
#include "binocle/stats.hpp"

namespace binocle {

// --- Collect mode -----------------------------------------------------------------------

bool DepthCollectOptions::validate(std::string* why) const {
  auto fail = [&](const std::string& w) {
    if (why) *why = w;
    return false;
  };
  if (!(roi_fraction > 0 && roi_fraction <= 1)) return fail("roi_fraction: must be in (0, 1]");
  if (roi.width < 0 || roi.height < 0) return fail("roi: width and height must be >= 0");
  if (num_disparities < 16 || num_disparities % 16 != 0) return fail("num_disparities: a positive multiple of 16");
  if (block_size < 1 || block_size % 2 == 0) return fail("block_size: must be odd and >= 1");
  if (!(min_valid_fraction >= 0 && min_valid_fraction <= 1)) return fail("min_valid_fraction: must be in [0, 1]");
  return true;
}

json DepthCollectOptions::to_json() const { return json(*this); }

std::optional<double> robust_region_disparity(const cv::Mat& disparity, const cv::Rect& roi_in,
                                              double min_valid_fraction) {
  CV_Assert(disparity.type() == CV_32F);
  const cv::Rect roi = roi_in & cv::Rect(0, 0, disparity.cols, disparity.rows);
  if (roi.area() == 0) return std::nullopt;
  std::vector<float> v;
  v.reserve(size_t(roi.area()));
  for (int y = roi.y; y < roi.y + roi.height; ++y) {
    const float* row = disparity.ptr<float>(y);
    for (int x = roi.x; x < roi.x + roi.width; ++x)
      if (std::isfinite(row[x]) && row[x] > 0) v.push_back(row[x]);
  }
  if (v.empty() || double(v.size()) < min_valid_fraction * roi.area()) return std::nullopt;
  const double m0 = median_inplace(v);
  std::vector<float> dev(v.size());
  for (size_t i = 0; i < v.size(); ++i) dev[i] = std::abs(v[i] - float(m0));
  const double mad = median_inplace(dev);
  const double lim = std::max(3.0 * kMadToSigma * mad, 0.25);
  std::vector<float> kept;
  for (float x : v)
    if (std::abs(x - m0) <= lim) kept.push_back(x);
  if (kept.empty()) return m0;
  // Mean of the inliers keeps SGBM's 1/16 px steps from quantizing the estimate.
  return std::accumulate(kept.begin(), kept.end(), 0.0) / double(kept.size());
}

std::optional<double> refine_region_disparity(const cv::Mat& left_rect, const cv::Mat& right_rect,
                                              const cv::Mat& disparity, const cv::Rect& roi_in, double d_init) {
  const cv::Rect roi = roi_in & cv::Rect(1, 1, left_rect.cols - 2, left_rect.rows - 2);
  if (roi.area() == 0 || !std::isfinite(d_init)) return std::nullopt;
  cv::Mat L, R;
  left_rect.convertTo(L, CV_32F);
  right_rect.convertTo(R, CV_32F);
  // Pixels that belong to the target: SGBM within 1 px of the region's estimate, textured.
  cv::Mat mask(roi.size(), CV_8U, cv::Scalar(0));
  for (int y = 0; y < roi.height; ++y)
    for (int x = 0; x < roi.width; ++x) {
      const float v = disparity.at<float>(roi.y + y, roi.x + x);
      if (std::isfinite(v) && std::abs(v - d_init) <= 1.0) mask.at<uchar>(y, x) = 255;
    }
  if (cv::countNonZero(mask) < 16) return std::nullopt;
  const cv::Mat Lr = L(roi);
  cv::Mat mx(roi.size(), CV_32F), my(roi.size(), CV_32F), Rw, gx;
  double d = d_init;
  for (int it = 0; it < 20; ++it) {
    for (int y = 0; y < roi.height; ++y)
      for (int x = 0; x < roi.width; ++x) {
        mx.at<float>(y, x) = float(roi.x + x - d);
        my.at<float>(y, x) = float(roi.y + y);
      }
    cv::remap(R, Rw, mx, my, cv::INTER_CUBIC, cv::BORDER_CONSTANT, cv::Scalar(-1));
    cv::Sobel(Rw, gx, CV_32F, 1, 0, 1, 0.5);  // d Rw / dx, central difference
    // r = L(x) − R(x − d);  dr/dd = +R'(x − d).
    double JtJ = 0, Jtr = 0;
    for (int y = 1; y < roi.height - 1; ++y)
      for (int x = 1; x < roi.width - 1; ++x) {
        if (!mask.at<uchar>(y, x) || Rw.at<float>(y, x) < 0) continue;
        const double g = gx.at<float>(y, x), r = Lr.at<float>(y, x) - Rw.at<float>(y, x);
        JtJ += g * g;
        Jtr += g * r;
      }
    if (JtJ <= 0) return std::nullopt;
    const double step = -Jtr / JtJ;
    d += std::clamp(step, -0.5, 0.5);
    if (std::abs(step) < 1e-4) break;
  }
  if (std::abs(d - d_init) > 1.0) return std::nullopt;  // wandered off: keep SGBM's figure
  return d;
}

DepthCollectResult collect_depth_samples(const Dataset& ds, const DepthCollectOptions& o) {
  std::string why;
  if (!o.validate(&why)) throw Error(ExitCode::usage, why);
  DepthCollectResult out;
  std::optional<Rig> rig;
  std::optional<RectifyMaps> maps;
  cv::Ptr<cv::StereoSGBM> sgbm;

  for (const Frame& f : ds.frames) {
    if (interrupted()) break;
    // Distance.
    std::optional<double> distance;
    for (const char* key : {"distance_mm", "distance"})
      if (!distance && f.record.contains(key) && f.record[key].is_number()) distance = f.record[key].get<double>();
    if (!distance) {
      const fs::path tp = ds.truth_dir() / (f.name + ".json");
      if (input_path_kind(tp) != PathKind::missing) {
        const json t = read_json(tp);
        if (t.contains("objects") && t["objects"].is_array() && !t["objects"].empty() &&
            t["objects"][0].contains("distance_mm") && t["objects"][0]["distance_mm"].is_number())
          distance = t["objects"][0]["distance_mm"].get<double>();
      }
    }
    if (!distance) {
      out.skipped.push_back(f.name + ": no known distance (frames.jsonl distance_mm, truth objects[0].distance_mm)");
      continue;
    }
    // Disparity.
    std::optional<double> disparity;
    cv::Mat map, lr, rr;  // lr, rr: the rectified pair when SGBM ran
    if (!o.disparity_dir.empty()) {
      for (const char* ext : {".pfm", ".png"}) {
        const fs::path p = fs::path(o.disparity_dir) / (f.name + ext);
        if (map.empty() && input_path_kind(p) != PathKind::missing) map = read_disparity(p);
      }
    }
    if (map.empty() && f.record.contains("disparity")) {
      const json& d = f.record["disparity"];
      if (d.is_number()) {
        disparity = d.get<double>();
      } else if (d.is_string()) {
        fs::path p = d.get<std::string>();
        if (p.is_relative()) p = ds.root / p;
        map = read_disparity(p);
      }
    }
    if (!disparity && map.empty()) {
      if (!ds.stereo) throw_bad_input(ds.root.string(), "collect mode needs disparity maps or a stereo dataset");
      if (!rig) {
        if (!ds.rig_path) throw_bad_input(ds.root.string(), "no rig.yaml (needed to rectify for SGBM)");
        rig = load_rig(*ds.rig_path);
        if (!rig->is_stereo()) throw_bad_input(ds.rig_path->string(), "not a stereo rig");
        if (!rig->has_rectification()) rig->compute_rectification(0.0);
        maps = make_rectify_maps(*rig);
        sgbm = cv::StereoSGBM::create(0, o.num_disparities, o.block_size, 8 * o.block_size * o.block_size,
                                      32 * o.block_size * o.block_size, 1, 0, 10, 100, 2,
                                      cv::StereoSGBM::MODE_SGBM);
      }
      cv::Mat l = read_image(f.left, cv::IMREAD_GRAYSCALE), r = read_image(f.right, cv::IMREAD_GRAYSCALE);
      check_size(l.size(), rig->image_size, f.left.string(), ds.rig_path->string() + " says");
      check_size(r.size(), rig->image_size, f.right.string(), ds.rig_path->string() + " says");
      cv::Mat d16;
      rectify_pair(*maps, l, r, lr, rr);
      sgbm->compute(lr, rr, d16);
      d16.convertTo(map, CV_32F, 1.0 / 16.0);
      map.setTo(std::numeric_limits<float>::infinity(), d16 <= 0);
    }
    if (!disparity) {
      cv::Rect roi = o.roi;
      if (roi.area() == 0) {
        const int w = int(std::lround(map.cols * o.roi_fraction)), h = int(std::lround(map.rows * o.roi_fraction));
        roi = cv::Rect((map.cols - w) / 2, (map.rows - h) / 2, w, h);
      }
      disparity = robust_region_disparity(map, roi, o.min_valid_fraction);
      if (!disparity) {
        out.skipped.push_back(f.name + ": too few valid disparities in the target region");
        continue;
      }
      if (o.subpixel_refine && !lr.empty()) {
        if (const auto refined = refine_region_disparity(lr, rr, map, roi, *disparity)) disparity = refined;
      }
    }
    out.samples.push_back({*disparity, *distance, f.name});
  }
  return out;
}

}  // namespace binocle
