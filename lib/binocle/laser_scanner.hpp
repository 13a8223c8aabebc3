// Seed 004's fixed four-laser scanner: each laser line lies on one face of the tunnel (floor,
// ceiling, a wall) unless something stands in front of that face; an obstacle is a run of the line
// displaced from its face toward the camera. The rigorous form of the seed's displacement (distance)
// and line-length (width) formulas, on ray-plane triangulated points (camera frame, mm).
#pragma once
#include <array>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "binocle/io.hpp"
#include "binocle/obstacles.hpp"

namespace binocle::laser {

// One stripe of a mono frame: its laser (plane index), 3D points in order along it, and its
// sub-pixel ends on its plane (binocle-stripes' `ends3d`), when measured.
struct ScanStripe {
  int id = 0;
  int laser = -1;
  std::vector<cv::Vec3d> points;
  std::array<std::optional<cv::Vec3d>, 2> ends;
};

// Reads a mono binocle-stripes record: `stripes` [{id, laser, ends3d}] and `points3d`
// [[X, Y, Z, stripe_id]]. Stripes without a laser are left out. Throws bad_input naming `name`.
std::vector<ScanStripe> scan_stripes_from_json(const json& record, const std::string& name);

// The record's `laser_planes` [[nx, ny, nz, d], ...] (n·X = d), which its stripes' `laser` index.
std::vector<cv::Vec4d> planes_from_json(const json& record, const std::string& name);

struct ScannerOptions {
  double face_tolerance_mm = 1.0;  // RANSAC inlier band of a laser's face line
  int ransac_iterations = 400;
  uint64_t seed = 0;
  double min_protrusion_mm = 3.0;  // points nearer the camera than their face by more are obstacle points
  double link_mm = 4.0;            // obstacle points closer than this are one obstacle
  int min_points = 4;
  double front_band_mm = 1.5;      // an obstacle's front: points within this of its largest protrusion
  double min_width_mm = 1.5;       // a front narrower than this along the face is not an obstacle
  double max_front_angle_deg = 30; // a front more oblique to its face is a tunnel corner, not an obstacle
  bool validate(std::string* why) const;
  json to_json() const;
};
// The one field list of ScannerOptions: to_json (--dump-config, records) and from_json (--config).
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(ScannerOptions, face_tolerance_mm, ransac_iterations, seed, min_protrusion_mm, link_mm, min_points, front_band_mm, min_width_mm, max_front_angle_deg)

struct ScanFace {
  int laser = 0;
  std::string kind = "fitted";                    // floor (from the rig's mount) | fitted
  cv::Vec3d point{0, 0, 0}, direction{1, 0, 0};  // the face line on the laser's plane
  int points = 0, inliers = 0;
  double distance_mm = 0;                         // Z of the line where it crosses the image centre column/row
  json to_json() const;
};

struct ScanObstacle {
  obstacles::Obstacle obstacle;  // distance = median Z of the front; width along the face; height = protrusion
  int laser = 0;
  std::string face;              // the face it stands in front of: floor | fitted
  double protrusion_mm = 0;      // largest displacement from the face (floor laser: height of the line on it)
  int front_points = 0;
  std::array<std::string, 2> edges{"point", "point"};  // how each width edge was found: end | side | point
  json to_json() const;
};

struct ScanResult {
  std::vector<ScanFace> faces;
  std::vector<ScanObstacle> obstacles;
  json to_json() const;  // {"faces": [...], "obstacles": [...]} (obstacles in the obstacles.json shape)
};

// planes: the lasers' planes (n·X = d, camera frame), indexed by ScanStripe::laser; floor: the
// floor plane from the rig's mount, when known (faces along it need no points on it).
ScanResult analyze_scanner(const std::vector<ScanStripe>& stripes, const std::vector<cv::Vec4d>& planes,
                           const std::optional<obstacles::Plane>& floor, const ScannerOptions& options = {});

}  // namespace binocle::laser
