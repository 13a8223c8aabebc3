// Obstacles from a disparity map: detect's outline and its first phase, the records, the overlay.
// The other phases: obstacles_floor, obstacles_clusters, obstacles_measures, obstacles_width,
// obstacles_map (shared types in obstacles_internal.hpp).
#include "binocle/obstacles.hpp"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>

#include "binocle/depth_model.hpp"
#include "binocle/error.hpp"
#include "binocle/obstacles_internal.hpp"
#include "binocle/image_size.hpp"

namespace binocle::obstacles {
namespace detail {

Workspace& workspace() {
  static thread_local Workspace w;
  return w;
}

std::optional<cv::Vec3d> floor_hit(const Grid& g, const Plane& p, int i) {
  const cv::Vec3d r = g.ray(i);
  const double nr = p.n.dot(r);
  if (nr <= 1e-9) return std::nullopt;
  return r * (p.d / nr);
}

// The grid of (possibly subsampled) cells: the rig's rectified intrinsics, then every column's depth
// by the rig's Q or the depth model, each cell's 3D point and class (kOther where kept), and the
// kept cells listed in ws.valid.
void fill_cells(const cv::Mat& disparity, const Rig& rig, const Options& o, const DepthFunction& depth,
                Workspace& ws, Result& res) {
  cv::Mat q;
  rig.Q.convertTo(q, CV_64F);

  Grid& g = ws.g;
  g.step = o.step_px;
  g.cols = (disparity.cols + g.step - 1) / g.step;
  g.rows = (disparity.rows + g.step - 1) / g.step;
  g.inv_cols = 1.0 / g.cols;
  g.f = q.at<double>(2, 3);
  g.cx = -q.at<double>(0, 3);
  g.cy = -q.at<double>(1, 3);
  g.q32 = q.at<double>(3, 2);
  // Q33 = (cx1 - cx2)/Tx: fold it into the disparity, so Z = f / (q32 * d').
  g.doff = std::abs(g.q32) > 0 ? q.at<double>(3, 3) / g.q32 : 0.0;
  if (g.q32 < 0) g.q32 = -g.q32;  // B > 0 whichever way T points (disparity is x_l - x_r >= 0)
  const size_t n = size_t(g.cols) * size_t(g.rows);
  g.X.resize(n);  // read at valid cells only (and by the clustering's bounds, used at obstacles)
  g.disp.assign(n, 0.f);
  g.cls.assign(n, kInvalid);

  const double inv_f = 1.0 / g.f;
  std::vector<int>& valid = ws.valid;
  valid.resize(n);
  // Locals: the class stores (bytes) could alias the grid's and options' fields, reloaded per pixel.
  const int cols = g.cols, step = g.step;
  const double q32 = g.q32, doff = g.doff, f = g.f, cx = g.cx, min_disp = o.min_disparity_px,
               min_range = o.min_range_mm, max_range = o.max_range_mm;
  float* const disp_out = g.disp.data();
  cv::Vec3f* const X_out = g.X.data();
  uint8_t* const cls_out = g.cls.data();
  int* const valid_out = valid.data();
  size_t n_valid = 0;
  ws.zrow.resize(size_t(cols));
  // Left margin that no matcher can see: below the horizon, every surface on a pixel's ray lies at or
  // in front of the floor, so its disparity is at least the floor's; where that exceeds the column x,
  // the match lies outside the right image and any disparity found there is a guess.
  const std::optional<Plane> margin_prior = o.skip_unmatchable_margin ? floor_from_mount(rig) : std::nullopt;
  auto unmatchable = [&](double x, double yrow) {
    if (!margin_prior) return false;
    const double nr = margin_prior->n[0] * (x - g.cx) * inv_f + margin_prior->n[1] * yrow * inv_f + margin_prior->n[2];
    if (nr <= 1e-9 || margin_prior->d <= 0) return false;  // at or above the horizon
    const double z_floor = margin_prior->d / nr;
    const double d_floor = g.f / (g.q32 * z_floor) - g.doff;
    return x < d_floor;
  };
  for (int r = 0; r < g.rows; ++r) {
    const float* row = disparity.ptr<float>(r * g.step);
    const double yrow = r * g.step - g.cy;
    // The floor's disparity falls faster along a row than x grows, so the unmatchable columns are a
    // prefix of the row: find its end once per row (binary search) instead of testing every pixel.
    int first_matchable = 0;
    if (margin_prior) {
      int lo = 0, hi = g.cols;
      while (lo < hi) {
        const int mid = (lo + hi) / 2;
        if (unmatchable(double(mid * g.step), yrow)) lo = mid + 1;
        else hi = mid;
      }
      first_matchable = lo;
    }
    // Every column's depth first, NaN where the cell is not kept: by the rig's Q in a loop without
    // branches (it vectorizes, and the division is most of the cost), or one depth model call per cell.
    double* const zrow = ws.zrow.data();
    if (depth) {
      for (int cidx = first_matchable; cidx < cols; ++cidx) {
        const float d = row[cidx * step];
        double z = kNaN;
        if (std::isfinite(d) && d > 0 && d >= min_disp) {
          z = depth(double(d));
          if (!(z >= min_range && z <= max_range)) z = kNaN;  // also drops NaN
        }
        zrow[cidx] = z;
      }
    } else {
      for (int cidx = first_matchable; cidx < cols; ++cidx) {
        const double dd = row[cidx * step];
        const double w = q32 * (dd + doff);
        const double z = f / w;  // kept only where w > 0 (a conditional division would not vectorize)
        const bool keep = std::isfinite(dd) & (dd > 0) & (dd >= min_disp) & (w > 0) & (z >= min_range) & (z <= max_range);
        zrow[cidx] = keep ? z : kNaN;
      }
    }
    // Then every cell written, without branches (X is NaN at cells not kept; only kept cells are read).
    for (int cidx = first_matchable; cidx < cols; ++cidx) {
      const size_t i = size_t(r) * size_t(cols) + size_t(cidx);
      const double z = zrow[cidx];
      const bool keep = !std::isnan(z);
      const double zf = z * inv_f;
      disp_out[i] = keep ? row[cidx * step] : 0.f;
      X_out[i] = cv::Vec3f(float((cidx * step - cx) * zf), float(yrow * zf), float(z));
      cls_out[i] = keep ? uint8_t(kOther) : uint8_t(kInvalid);
      valid_out[n_valid] = int(i);
      n_valid += keep;
    }
  }
  valid.resize(n_valid);
  res.valid_points = int(valid.size()) * g.step * g.step;
}

}  // namespace detail

using namespace detail;

namespace {

json num_or_null(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

// 8-bit BGR (a view when it already is).
cv::Mat to_bgr8(const cv::Mat& image) {
  cv::Mat img8, out;
  if (image.depth() == CV_8U) img8 = image;
  else image.convertTo(img8, CV_8U, image.depth() == CV_16U ? 1.0 / 256 : 1.0);
  if (img8.channels() == 1) cv::cvtColor(img8, out, cv::COLOR_GRAY2BGR);
  else if (img8.channels() == 4) cv::cvtColor(img8, out, cv::COLOR_BGRA2BGR);
  else out = img8;
  return out;
}

// Each cluster measured (positive ones large enough, resting on something and tall enough; negative
// ones in front of the camera), the obstacles sorted by distance and numbered; kept_*: their cells.
void measure_clusters(Context& ctx, Workspace& ws, const Clusters& clusters, Result& res,
                      std::vector<const std::vector<int>*>& kept_pos, std::vector<const std::vector<int>*>& kept_neg) {
  const Options& o = ctx.o;
  const Grid& g = ws.g;
  const size_t n = size_t(g.cols) * size_t(g.rows);
  const int min_cells = min_cluster_cells(o, g);
  const std::vector<std::vector<int>>& pos_clusters = clusters.pos;
  const std::vector<std::vector<int>>& neg_clusters = clusters.neg;
  ws.label.assign(n, -1);
  for (size_t k = 0; k < pos_clusters.size(); ++k)
    for (int i : pos_clusters[k]) ws.label[size_t(i)] = int(k);
  ctx.label = &ws.label;

  for (const auto& cl : pos_clusters) {
    if (int(cl.size()) < (o.method == "clusters" ? min_cells : 1)) continue;
    if (o.method == "clusters" && o.require_support && ctx.floor && !supported(ctx, cl)) continue;
    Obstacle ob = positive_stats(ctx, cl);
    if (ctx.floor && ob.height_mm < o.min_height_mm) continue;
    res.obstacles.push_back(ob);
    kept_pos.push_back(&cl);
  }
  if (ctx.floor) {
    for (const auto& cl : neg_clusters) {
      if (int(cl.size()) < min_cells) continue;
      Obstacle ob = negative_stats(ctx, cl);
      if (ob.distance_mm <= 0) continue;
      res.obstacles.push_back(ob);
      kept_neg.push_back(&cl);
    }
  }
  std::stable_sort(res.obstacles.begin(), res.obstacles.end(),
                   [](const Obstacle& a, const Obstacle& b) { return a.distance_mm < b.distance_mm; });
  for (size_t k = 0; k < res.obstacles.size(); ++k) res.obstacles[k].id = int(k) + 1;
}

}  // namespace

json Plane::to_json() const { return json{{"normal", {n[0], n[1], n[2]}}, {"d_mm", d}}; }

json Obstacle::to_json() const {
  return json{{"id", id},
              {"kind", kind},
              {"bbox", {bbox.x, bbox.y, bbox.width, bbox.height}},
              {"centroid_mm", {centroid_mm[0], centroid_mm[1], centroid_mm[2]}},
              {"distance_mm", distance_mm},
              {"range_mm", range_mm},
              {"bearing_deg", bearing_deg},
              {"width_mm", width_mm},
              {"height_mm", height_mm},
              {"points", points},
              {"confidence", confidence},
              {"distance_sigma_mm", num_or_null(distance_sigma_mm)},
              {"width_sigma_mm", num_or_null(width_sigma_mm)},
              {"height_sigma_mm", num_or_null(height_sigma_mm)}};
}

json RangeProfile::to_json() const {
  json r = json::array();
  for (double v : range_mm) r.push_back(num_or_null(v));
  return json{{"start_deg", start_deg}, {"bin_deg", bin_deg}, {"range_mm", r}};
}

bool Options::validate(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (method != "clusters" && method != "layers") return fail("method must be clusters or layers");
  if (step_px < 1 || step_px > 16) return fail("step_px must be in 1..16");
  if (!(min_disparity_px >= 0)) return fail("min_disparity_px must be >= 0");
  if (!(min_range_mm >= 0 && max_range_mm > min_range_mm)) return fail("max_range_mm must exceed min_range_mm >= 0");
  if (!(disparity_noise_px >= 0)) return fail("disparity_noise_px must be >= 0");
  if (!(floor_tolerance_mm > 0)) return fail("floor_tolerance_mm must be > 0");
  if (!(floor_max_tilt_deg > 0 && floor_max_tilt_deg < 90)) return fail("floor_max_tilt_deg must be in (0, 90)");
  if (!(floor_max_height_ratio >= 1)) return fail("floor_max_height_ratio must be >= 1");
  if (floor_score != "band" && floor_score != "disparity") return fail("floor_score must be band or disparity");
  if (ransac_iterations < 1 || ransac_samples < 3) return fail("ransac_iterations >= 1 and ransac_samples >= 3");
  if (!(min_floor_fraction >= 0 && min_floor_fraction <= 1)) return fail("min_floor_fraction must be in [0, 1]");
  if (!(min_obstacle_height_mm >= 0 && max_obstacle_height_mm > min_obstacle_height_mm))
    return fail("max_obstacle_height_mm must exceed min_obstacle_height_mm >= 0");
  if (!(cluster_step_mm >= 0 && cluster_step_sigmas >= 0)) return fail("cluster_step_mm and cluster_step_sigmas must be >= 0");
  if (min_points < 1) return fail("min_points must be >= 1");
  if (!(merge_gap_mm >= 0)) return fail("merge_gap_mm must be >= 0");
  if (!(near_quantile >= 0.5 && near_quantile <= 1)) return fail("near_quantile must be in [0.5, 1]");
  if (width_edge_rows < 1 || width_edge_rows > 101) return fail("width_edge_rows must be in 1..101");
  if (width_snap_px < 0 || width_snap_px > 32) return fail("width_snap_px must be in 0..32");
  if (width_snap_occluded_px < 0 || width_snap_occluded_px > 64) return fail("width_snap_occluded_px must be in 0..64");
  if (!(layer_width_px > 0)) return fail("layer_width_px must be > 0");
  if (erode_px < 0) return fail("erode_px must be >= 0");
  if (!(min_area_px >= 0 && max_area_px > min_area_px)) return fail("max_area_px must exceed min_area_px >= 0");
  if (!(negative_depth_mm > 0)) return fail("negative_depth_mm must be > 0");
  if (!(negative_sigmas >= 0)) return fail("negative_sigmas must be >= 0");
  if (hole_median_rows < 0 || hole_median_rows > 31) return fail("hole_median_rows must be in 0..31");
  if (!(hole_edge_quantile >= 0 && hole_edge_quantile <= 1)) return fail("hole_edge_quantile must be in [0, 1]");
  if (!(profile_bin_deg > 0 && profile_bin_deg <= 45)) return fail("profile_bin_deg must be in (0, 45]");
  if (!(grid_cell_mm > 0 && grid_width_mm >= grid_cell_mm && grid_depth_mm >= grid_cell_mm))
    return fail("grid_cell_mm must be > 0 and not exceed grid_width_mm, grid_depth_mm");
  if (grid_width_mm / grid_cell_mm * grid_depth_mm / grid_cell_mm > 4e7) return fail("grid_cell_mm too small: grid over 40M cells");
  return true;
}

json Options::to_json() const { return json(*this); }

json Result::to_json() const {
  json obs = json::array();
  for (const auto& o : obstacles) obs.push_back(o.to_json());
  json fl = nullptr;
  if (floor) {
    fl = floor->to_json();
    fl["source"] = floor_source;
    fl["points"] = floor_points;
  }
  return json{{"floor", fl},
              {"valid_points", valid_points},
              {"disparity_sigma_px", disparity_sigma_px},
              {"disparity_sigma_source", disparity_sigma_source},
              {"obstacles", obs},
              {"profile", profile.to_json()}};
}

DepthFunction load_depth_function(const fs::path& path) {
  const DepthModel model = load_depth_model(path);  // throws bad_input naming the file and key
  return [model](double d) { return model.distance_mm(d); };
}

std::optional<Plane> floor_from_mount(const Rig& rig) {
  if (!rig.mount_height_mm || *rig.mount_height_mm <= 0) return std::nullopt;
  const double p = rig.mount_pitch_deg.value_or(0.0) / kDeg;
  cv::Vec3d n(0, std::cos(p), std::sin(p));  // world down in the raw left camera frame
  if (!rig.R1.empty()) {
    cv::Mat r1;
    rig.R1.convertTo(r1, CV_64F);
    n = cv::Matx33d(r1.ptr<double>()) * n;
  }
  return Plane{n * (1.0 / cv::norm(n)), *rig.mount_height_mm};
}

void check_inputs(const cv::Mat& disparity, const Rig& rig, const std::string& disparity_name,
                  const std::string& rig_name) {
  if (rig.Q.empty() || rig.Q.rows != 4 || rig.Q.cols != 4)
    throw_bad_input(rig_name, "rig has no rectification Q (calibrate it with binocle-calibrate stereo, or rectify the pair with binocle-rectify first)");
  if (disparity.empty()) throw_bad_input(disparity_name, "empty disparity map");
  if (disparity.channels() != 1) throw_bad_input(disparity_name, "disparity must have one channel");
  check_size(disparity.size(), rig.image_size, disparity_name, rig_name + " says",
             "compute disparity on images rectified with this rig", "disparity");
}

Result detect(const cv::Mat& disparity_in, const Rig& rig, const Options& o, const DepthFunction& depth,
              const cv::Mat& left_image, const cv::Mat& right_image) {
  std::string why;
  if (!o.validate(&why)) throw Error(ExitCode::usage, "bad options: " + why);
  check_inputs(disparity_in, rig, "", "");
  cv::Mat disparity = disparity_in;
  if (disparity.type() != CV_32F) disparity_in.convertTo(disparity, CV_32F);

  Workspace& ws = workspace();
  Result res;
  // Every cell's depth and 3D point; the valid cells.
  fill_cells(disparity, rig, o, depth, ws, res);
  Context ctx{o, ws.g, depth, std::nullopt, nullptr, {}, {}};
  // The images the width's silhouette edges snap to.
  if (!left_image.empty() && left_image.size() == disparity.size() && o.width_snap_px > 0) {
    ctx.image = to_bgr8(left_image);
    if (o.width_occlusion && !right_image.empty() && right_image.size() == disparity.size())
      ctx.right = to_bgr8(right_image);
  }
  // The floor plane and the disparity noise.
  find_floor(ctx, rig, ws.valid, res);
  // Each valid cell: floor, obstacle or hole; the floor missing where a hole hides it.
  res.floor_points = classify_cells(ctx, ws) * ws.g.step * ws.g.step;
  // Connected cells into clusters.
  Clusters clusters = cluster_cells(ctx, ws);
  // The faces of one object joined.
  if (o.method == "clusters" && o.merge_gap_mm > 0 && clusters.pos.size() > 1) merge_faces(ctx, clusters.pos);
  // Each cluster measured, the kept ones sorted by distance.
  std::vector<const std::vector<int>*> kept_pos, kept_neg;
  measure_clusters(ctx, ws, clusters, res, kept_pos, kept_neg);
  // The polar range profile and the occupancy grid.
  map_obstacles(ctx, ws, kept_pos, kept_neg, disparity.cols, res);
  return res;
}

cv::Mat draw_overlay(const cv::Mat& image, const cv::Mat& disparity, const Result& result) {
  cv::Mat out;
  if (!image.empty() && image.size() == disparity.size()) {
    out = to_bgr8(image).clone();  // drawn on: never the caller's pixels
  } else {
    cv::Mat d = disparity.clone();
    cv::Mat bad = (d != d) | (d <= 0) | (d == std::numeric_limits<float>::infinity());
    d.setTo(0, bad);
    double mx = 0;
    cv::minMaxLoc(d, nullptr, &mx);
    cv::Mat d8;
    d.convertTo(d8, CV_8U, mx > 0 ? 255.0 / mx : 1.0);
    cv::applyColorMap(d8, out, cv::COLORMAP_JET);
    out.setTo(cv::Scalar(0, 0, 0), bad);
  }
  for (const auto& o : result.obstacles) {
    const cv::Scalar colour = o.kind == "negative" ? cv::Scalar(0, 0, 255) : cv::Scalar(0, 255, 0);
    cv::rectangle(out, o.bbox, colour, 2);
    const std::string label = cv::format("#%d %ld mm", o.id, std::lround(o.distance_mm));
    cv::putText(out, label, {o.bbox.x + 2, std::max(12, o.bbox.y - 4)}, cv::FONT_HERSHEY_SIMPLEX, 0.45, colour, 1,
                cv::LINE_AA);
  }
  return out;
}

}  // namespace binocle::obstacles