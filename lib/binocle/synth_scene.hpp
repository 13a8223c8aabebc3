// Private part of the simulator: the parsed scene description (docs/formats.md#simulator).
// For the simulator floor only (synth*, scene_family, sim_robot); the public interface is synth.hpp.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/core/persistence.hpp>

#include "binocle/laser_geometry.hpp"
#include "binocle/rig.hpp"
#include "binocle/synth.hpp"

namespace binocle::synth {

enum class MaterialType { texture, plain, stripes, dot, dots, wallpaper, carpet, chessboard, charuco, circles };

struct Material {
  std::string name;
  MaterialType type = MaterialType::texture;
  double albedo = 0.5;        // mean reflectance, 0..1
  double contrast = 0.4;      // texture/stripe/dot amplitude, fraction of albedo range
  double scale_mm = 40;       // texture: cell size of the coarsest octave, mm
  int octaves = 4;            // texture: number of octaves (each half the size)
  double period_mm = 20;      // stripes: period, mm
  double orientation_deg = 0; // stripes: 0 = stripes vary along the surface's first axis
  bool square = true;         // stripes: square wave (else sinusoidal)
  double sigma_mm = 5;        // dot: Gaussian radius, mm
  double density = 0.5;       // dots: dots per cm^2 (one per jittered cell)
  double radius_mm = 2;       // dots: disc radius, mm
  int motif_cells = 6;        // wallpaper: value-noise cells per period (the motif's detail)
  double grain_mm = 1;        // carpet: grain cell size, mm
  double specular = 0;        // Blinn-Phong specular strength, 0..1 (0 = matte, no cost)
  double shininess = 20;      // Blinn-Phong exponent
  cv::Vec3d color{1, 1, 1};   // tint (R, G, B) multiplying the albedo
  uint64_t seed = 0;          // texture seed (derived from the object when 0)
  // chessboard (set by the chessboard object)
  int cols = 0, rows = 0;     // inner corners
  double square_mm = 0, border_mm = 0, black = 0.08, white = 0.9;
  // charuco and circles: board-frame coordinates (mm) of the quad's centre, so that a hit at
  // surface coordinates (s0, s1) is board point (s0, s1) + origin.
  cv::Vec2d origin{0, 0};
  // charuco (cols x rows squares): per square (row-major) the marker index or -1 (black square);
  // per marker its first corner and unit axes in the board frame and its cells (marker bits with
  // the one-cell black border, cells x cells, 1 = white).
  std::vector<int> square_marker;
  std::vector<cv::Vec2d> marker_origin, marker_u, marker_v;
  std::vector<uint8_t> marker_cells;
  int cells = 0;
  double marker_mm = 0;
  // circles: asymmetric grid of cols x rows dark discs, centre (row i, col j) at
  // ((2 j + i % 2) square_mm, i square_mm); disc radius.
  double disc_radius_mm = 0;
};

// Material class written into truth/<frame>_material.png.
inline int material_class(MaterialType t) {
  switch (t) {
    case MaterialType::texture: return 1;
    case MaterialType::chessboard: return 1;
    case MaterialType::charuco: return 1;
    case MaterialType::circles: return 1;
    case MaterialType::plain: return 2;
    case MaterialType::dot: return 2;
    case MaterialType::dots: return 1;
    case MaterialType::carpet: return 1;
    case MaterialType::stripes: return 3;
    case MaterialType::wallpaper: return 3;
  }
  return 0;
}

enum class ObjectKind { floor, wall, quad, box, door, step, hole, chessboard, charuco, circles };
// Calibration targets: posed in the left camera frame, truth features per camera.
inline bool is_board(ObjectKind k) {
  return k == ObjectKind::chessboard || k == ObjectKind::charuco || k == ObjectKind::circles;
}
std::string to_string(ObjectKind k);

struct HoleSpec {
  double x = 0, z = 0;        // centre on the floor (world X, Z), mm
  double width = 0, length = 0;  // extent along X and Z, mm
  double depth = 200;         // bottom at Y = -depth, mm
};

struct BoardPose {
  bool random = false;
  cv::Vec3d rvec{0, 0, 0};     // board -> left camera (radians)
  cv::Vec3d tvec{0, 0, 500};   // mm
  double dist_min = 400, dist_max = 1200, tilt_max_deg = 40, margin_px = 20, roll_max_deg = 20;
  cv::Vec2d center_range{0.3, 0.7};  // board centre at this fraction range of the left image (x and y)
  // charuco: every partial_every-th frame (index % partial_every == partial_every - 1) the board
  // is only partly in view: between partial_min and partial_max of its corners in both images.
  int partial_every = 0;
  double partial_min = 0.3, partial_max = 0.85;
};

struct Object {
  std::string name;
  ObjectKind kind = ObjectKind::box;
  int material = -1;                 // index into Scene::materials
  int material2 = -1;                // door: wall/lintel material; hole: walls/bottom material
  int material3 = -1;                // door: step material
  bool camera_frame = false;         // geometry given in the left camera frame instead of the world
  cv::Vec3d center{0, 0, 0};         // box/quad: centre (world or camera), mm
  cv::Vec3d size{0, 0, 0};           // box: w h d; quad: w h; step: w, height, depth
  cv::Vec3d ypr_deg{0, 0, 0};        // yaw, pitch, roll of the object (deg)
  cv::Vec3d velocity{0, 0, 0};       // mm/s (world or camera frame), constant
  bool has_path = false;             // path: centre moves linearly to path_to over the scene's frames
  cv::Vec3d path_to{0, 0, 0};
  // wall
  cv::Vec2d from{0, 0}, to{0, 0};    // world X, Z
  double height = 0, bottom = 0;
  // floor
  double floor_y = 0;
  // door
  // jamb_left/right: thickness along the door's axis (Z, the depth difference between the
  // jamb's front and back edges that seed 000 measures); jamb_width: extent across (X).
  double opening = 800, jamb_left = 20, jamb_right = 20, jamb_width = 40, door_height = 2000;
  double lintel = 0, wall_width = 0, step_height = 0, step_depth = 60;
  bool open = true;
  // hole
  HoleSpec hole;
  // chessboard (cols x rows inner corners), charuco (cols x rows squares), circles (cols per row,
  // rows rows, asymmetric)
  int cols = 9, rows = 6;
  double square_mm = 25, border_mm = 25;
  double marker_mm = 0, diameter_mm = 0;  // charuco marker side; circle diameter
  std::string dict;                       // charuco ArUco dictionary name
  BoardPose board;
  uint64_t seed = 1;
  bool moving() const { return has_path || cv::norm(velocity) > 0; }
};

struct LaserSpec {
  std::string name;
  cv::Vec3d origin{0, 0, 0};   // mm, left camera frame
  double roll_deg = 0;         // fan orientation: 0 = horizontal line (spread along x), 90 = vertical
  double pan_deg = 0, tilt_deg = 0;  // servo angles (tilt > 0 points down, pan > 0 right)
  double half_angle_deg = 45;  // fan half angle
  std::string color = "red";   // red | green | ir
  cv::Vec3d rgb{1, 0.12, 0.08};
  double sigma_mm = 1.0;       // Gaussian thickness of the sheet (1 sigma), mm
  double power = 150;          // peak irradiance in DN on albedo 1 at ref_mm, before falloff
  double ref_mm = 1000;        // falloff reference: irradiance ~ ref_mm / range
  bool fixed = false;          // fixed lasers go into rig.yaml laser_planes
  bool on = true;
  // scripted sweep (servo lasers): pan/tilt move linearly a -> b -> a with the given period
  bool sweep = false;
  cv::Vec2d sweep_pan{0, 0}, sweep_tilt{0, 0};
  int sweep_period = 8;
};

struct RigPose {
  cv::Vec3d position{0, 300, 0};   // left camera in the world, mm
  cv::Vec3d ypr_deg{0, 0, 0};      // yaw (right +), pitch (down +), roll
  cv::Vec3d velocity{0, 0, 0};     // mm/s world
  double yaw_rate_deg_s = 0;
};

struct SensorSpec {
  double noise_sigma = 1.0;  // Gaussian read noise, DN
  double shot_gain = 0.0;    // shot noise variance per DN of signal
  double ambient = 0.6;      // ambient illumination, 0..1
  double headlight = 0.3;    // light at the camera, Lambertian, 0..1
  double exposure = 1.0;     // multiplies the radiance before noise
  // Optics and encoding; the defaults are off and cost nothing.
  double vignetting = 0;     // radiance falloff 1 - vignetting * (r / r_corner)^2, r from the principal point
  double defocus_px = 0;     // Gaussian blur sigma (px); with focus_mm: the sigma at infinite depth
  double focus_mm = 0;       // > 0: sigma(Z) = defocus_px * |1 - focus_mm / Z| (thin lens), per pixel
  double motion_blur_px = 0; // length of a linear motion blur (px)
  double motion_blur_deg = 0;  // its direction in the image (0 = along +x, 90 = along +y)
  double gamma = 1.0;        // encoding: out = 255 (v / 255)^(1 / gamma), after noise and clipping
  int jpeg_quality = 0;      // 1..100: the image goes through an in-memory JPEG round trip; 0 = none
};

struct Scene {
  std::string file;
  std::string name;
  int frames = 1;
  double fps = 30;
  int supersample = 3;
  uint64_t scene_seed = 1;
  Rig rig;
  SensorSpec sensor;
  RigPose pose;
  std::vector<Material> materials;
  std::vector<Object> objects;
  std::vector<LaserSpec> lasers;
};

// Parses and validates a scene file; throws bad_input naming the file and the key.
Scene parse_scene(const fs::path& path);
// Opens a scene (or family) YAML file for reading; bad_input naming the file when it cannot.
cv::FileStorage open_scene_yaml(const fs::path& path);

// The light plane of a scene laser at given servo angles (binocle::laser_geometry's convention).
using binocle::LaserGeometry;
LaserGeometry laser_geometry(const LaserSpec& l, double pan_deg, double tilt_deg);

// world_from_camera linear part for yaw/pitch/roll (camera x right, y down, z forward; world X
// right, Y up, Z forward).
cv::Matx33d camera_axes_in_world(const cv::Vec3d& ypr_deg);
// Rotation of an object given yaw/pitch/roll (deg) in its frame (world: yaw about Y).
cv::Matx33d object_rotation(const cv::Vec3d& ypr_deg);

}  // namespace binocle::synth
