// Scene file parsing: every key is validated, unknown keys are errors (a typo must not
// silently render another scene).
#include <algorithm>
#include <cmath>
#include <map>
#include <optional>
#include <set>

#include <opencv2/aruco/charuco.hpp>
#include <opencv2/calib3d.hpp>

#include "binocle/yaml_file.hpp"
#include "binocle/board.hpp"
#include "binocle/error.hpp"
#include "binocle/io.hpp"
#include "binocle/synth_scene.hpp"

namespace binocle::synth {

std::string to_string(ObjectKind k) {
  switch (k) {
    case ObjectKind::floor: return "floor";
    case ObjectKind::wall: return "wall";
    case ObjectKind::quad: return "quad";
    case ObjectKind::box: return "box";
    case ObjectKind::door: return "door";
    case ObjectKind::step: return "step";
    case ObjectKind::hole: return "hole";
    case ObjectKind::chessboard: return "chessboard";
    case ObjectKind::charuco: return "charuco";
    case ObjectKind::circles: return "circles";
  }
  return "?";
}

namespace {

constexpr double kDeg = CV_PI / 180.0;

// A map node with its key path, remembering which keys were read.
class Map {
 public:
  Map(const std::string& file, cv::FileNode node, std::string path)
      : file_(file), node_(node), path_(std::move(path)) {
    if (!node_.isMap()) fail(path_.empty() ? "the document" : "key '" + path_ + "'", "must be a map");
  }
  Map(const std::string& file, std::string path) : file_(file), path_(std::move(path)), missing_(true) {}

  [[noreturn]] void fail(const std::string& what, const std::string& problem) const {
    throw_bad_input(file_, what + " " + problem);
  }
  std::string key(const std::string& k) const { return path_.empty() ? k : path_ + "." + k; }
  [[noreturn]] void fail_key(const std::string& k, const std::string& problem) const {
    fail("key '" + key(k) + "'", problem);
  }

  bool has(const std::string& k) const {
    const cv::FileNode n = node_[k];
    return !n.isNone();
  }
  std::optional<cv::FileNode> get(const std::string& k, bool required) {
    used_.insert(k);
    const cv::FileNode n = node_[k];
    if (n.isNone()) {
      if (required) fail_key(k, "is missing");
      return std::nullopt;
    }
    return n;
  }
  double num(const std::string& k, std::optional<double> def = std::nullopt) {
    const auto n = get(k, !def.has_value());
    if (!n) return *def;
    if (!n->isInt() && !n->isReal()) fail_key(k, "must be a number");
    const double v = n->real();
    if (!std::isfinite(v)) fail_key(k, "must be finite");
    return v;
  }
  double positive(const std::string& k, std::optional<double> def = std::nullopt) {
    const double v = num(k, def);
    if (!(v > 0)) fail_key(k, "must be > 0");
    return v;
  }
  double nonneg(const std::string& k, std::optional<double> def = std::nullopt) {
    const double v = num(k, def);
    if (v < 0) fail_key(k, "must be >= 0");
    return v;
  }
  int integer(const std::string& k, std::optional<int> def = std::nullopt) {
    const auto n = get(k, !def.has_value());
    if (!n) return *def;
    if (!n->isInt()) fail_key(k, "must be an integer");
    return int(*n);
  }
  bool boolean(const std::string& k, bool def) {
    const auto n = get(k, false);
    if (!n) return def;
    if (n->isInt()) return int(*n) != 0;
    if (n->isString()) {
      const std::string s = n->string();
      if (s == "true" || s == "yes" || s == "on") return true;
      if (s == "false" || s == "no" || s == "off") return false;
    }
    fail_key(k, "must be true/false or 1/0");
  }
  std::string str(const std::string& k, std::optional<std::string> def = std::nullopt) {
    const auto n = get(k, !def.has_value());
    if (!n) return *def;
    if (!n->isString()) fail_key(k, "must be a string");
    const std::string value = n->string();
    if (!is_valid_utf8(value)) fail_key(k, "is not valid UTF-8");
    return value;
  }
  std::vector<double> vec(const std::string& k, size_t min_n, size_t max_n, bool required) {
    const auto n = get(k, required);
    if (!n) return {};
    const std::string want = "a list of " + std::to_string(min_n) +
                             (max_n != min_n ? ".." + std::to_string(max_n) : "") + " numbers";
    if (!n->isSeq()) fail_key(k, "must be " + want);
    std::vector<double> out;
    for (size_t i = 0; i < n->size(); ++i) {
      const cv::FileNode e = (*n)[int(i)];
      if (!e.isInt() && !e.isReal()) fail_key(k, "must be " + want);
      out.push_back(e.real());
      if (!std::isfinite(out.back())) fail_key(k, "must contain finite numbers");
    }
    if (out.size() < min_n || out.size() > max_n)
      fail_key(k, "has " + std::to_string(out.size()) + " numbers, expected " + want);
    return out;
  }
  cv::Vec3d vec3(const std::string& k, std::optional<cv::Vec3d> def = std::nullopt) {
    const auto v = vec(k, 3, 3, !def.has_value());
    if (v.empty()) return *def;
    return {v[0], v[1], v[2]};
  }
  cv::Vec2d vec2(const std::string& k, std::optional<cv::Vec2d> def = std::nullopt) {
    const auto v = vec(k, 2, 2, !def.has_value());
    if (v.empty()) return *def;
    return {v[0], v[1]};
  }
  Map child(const std::string& k) { return Map(file_, *get(k, true), key(k)); }
  // An optional map: an empty map when missing.
  Map child_or_empty(const std::string& k) {
    const auto n = get(k, false);
    return n ? Map(file_, *n, key(k)) : Map(file_, key(k));
  }
  std::vector<Map> list(const std::string& k, bool required) {
    const auto n = get(k, required);
    std::vector<Map> out;
    if (!n) return out;
    if (!n->isSeq()) fail_key(k, "must be a list of maps");
    for (size_t i = 0; i < n->size(); ++i)
      out.emplace_back(file_, (*n)[int(i)], key(k) + "[" + std::to_string(i) + "]");
    return out;
  }
  // Every key present must have been read.
  void finish() const {
    if (missing_) return;
    for (const auto& k : node_.keys())
      if (!used_.count(k)) fail_key(k, "is not a known key here (typo?)");
  }
  const std::string& path() const { return path_; }

 private:
  std::string file_;
  cv::FileNode node_;
  std::string path_;
  std::set<std::string> used_;
  bool missing_ = false;
};

Camera read_camera(Map m, const std::string& model_name, DistortionModel model) {
  Camera c;
  c.K = cv::Matx33d(m.positive("fx"), 0, m.num("cx"), 0, m.positive("fy"), m.num("cy"), 0, 0, 1);
  const size_t n_max = model == DistortionModel::rational ? 8 : 5;
  auto d = m.vec("dist", 4, n_max, false);
  if (d.empty()) d.assign(n_max, 0.0);
  d.resize(n_max, 0.0);
  c.D = cv::Mat(1, int(n_max), CV_64F);
  for (size_t i = 0; i < n_max; ++i) c.D.at<double>(0, int(i)) = d[i];
  (void)model_name;
  m.finish();
  return c;
}

Material read_material(Map m, size_t index) {
  Material mat;
  mat.name = m.str("name");
  const std::string type = m.str("type", "texture");
  if (type == "texture") mat.type = MaterialType::texture;
  else if (type == "plain" || type == "textureless") mat.type = MaterialType::plain;
  else if (type == "stripes" || type == "repetitive") mat.type = MaterialType::stripes;
  else if (type == "dot") mat.type = MaterialType::dot;
  else if (type == "dots") mat.type = MaterialType::dots;
  else if (type == "wallpaper") mat.type = MaterialType::wallpaper;
  else if (type == "carpet") mat.type = MaterialType::carpet;
  else m.fail_key("type", "is '" + type + "', expected texture|plain|stripes|dot|dots|wallpaper|carpet");
  mat.albedo = m.num("albedo", 0.5);
  if (mat.albedo < 0 || mat.albedo > 1) m.fail_key("albedo", "must be in [0, 1]");
  mat.contrast = m.nonneg("contrast", 0.4);
  mat.scale_mm = m.positive("scale_mm", 40);
  mat.octaves = m.integer("octaves", 4);
  if (mat.octaves < 1 || mat.octaves > 8) m.fail_key("octaves", "must be in 1..8");
  mat.period_mm = m.positive("period_mm", 20);
  mat.orientation_deg = m.num("orientation_deg", 0);
  mat.square = m.boolean("square", true);
  mat.sigma_mm = m.positive("sigma_mm", 5);
  mat.density = m.positive("density", 0.5);
  mat.radius_mm = m.positive("radius_mm", 2);
  if (mat.type == MaterialType::dots && mat.radius_mm * std::sqrt(mat.density) > 5)
    m.fail_key("radius_mm", "must be <= 5 / sqrt(density) (a disc must fit its cell of 10 / sqrt(density) mm)");
  mat.motif_cells = m.integer("motif_cells", 6);
  if (mat.motif_cells < 1 || mat.motif_cells > 64) m.fail_key("motif_cells", "must be in 1..64");
  mat.grain_mm = m.positive("grain_mm", 1);
  mat.specular = m.num("specular", 0);
  if (mat.specular < 0 || mat.specular > 1) m.fail_key("specular", "must be in [0, 1]");
  mat.shininess = m.positive("shininess", 20);
  mat.color = m.vec3("color", cv::Vec3d(1, 1, 1));
  mat.seed = uint64_t(m.integer("seed", int(index + 1)));
  m.finish();
  return mat;
}

int material_index(Map& m, const std::string& key, const std::map<std::string, int>& by_name,
                   std::optional<std::string> def = std::nullopt) {
  const std::string name = m.str(key, def);
  const auto it = by_name.find(name);
  if (it == by_name.end()) m.fail_key(key, "names material '" + name + "', which is not in 'materials'");
  return it->second;
}

}  // namespace

cv::Matx33d camera_axes_in_world(const cv::Vec3d& ypr_deg) {
  const double y = ypr_deg[0] * kDeg, p = ypr_deg[1] * kDeg, r = ypr_deg[2] * kDeg;
  // Yaw about world Y (positive turns right, toward +X).
  cv::Vec3d x(std::cos(y), 0, -std::sin(y)), dn(0, -1, 0), z(std::sin(y), 0, std::cos(y));
  // Pitch about the camera x axis (positive looks down).
  const cv::Vec3d z2 = std::cos(p) * z + std::sin(p) * dn, y2 = std::cos(p) * dn - std::sin(p) * z;
  // Roll about the optical axis (positive turns the image clockwise as seen by the camera).
  const cv::Vec3d x3 = std::cos(r) * x + std::sin(r) * y2, y3 = -std::sin(r) * x + std::cos(r) * y2;
  return cv::Matx33d(x3[0], y3[0], z2[0], x3[1], y3[1], z2[1], x3[2], y3[2], z2[2]);
}

cv::Matx33d object_rotation(const cv::Vec3d& ypr_deg) {
  // Object axes in the world (X right, Y up, Z forward): yaw about Y, pitch about X, roll about Z.
  const double y = ypr_deg[0] * kDeg, p = ypr_deg[1] * kDeg, r = ypr_deg[2] * kDeg;
  const cv::Matx33d Ry(std::cos(y), 0, std::sin(y), 0, 1, 0, -std::sin(y), 0, std::cos(y));
  const cv::Matx33d Rx(1, 0, 0, 0, std::cos(p), -std::sin(p), 0, std::sin(p), std::cos(p));
  const cv::Matx33d Rz(std::cos(r), -std::sin(r), 0, std::sin(r), std::cos(r), 0, 0, 0, 1);
  return Ry * Rx * Rz;
}

LaserGeometry laser_geometry(const LaserSpec& l, double pan_deg, double tilt_deg) {
  return binocle::laser_geometry(LaserMount{l.origin, l.roll_deg}, pan_deg, tilt_deg);
}

cv::FileStorage open_scene_yaml(const fs::path& path) { return open_yaml_file(path, "a scene YAML"); }

Scene parse_scene(const fs::path& path) {
  const std::string file = path.string();
  cv::FileStorage storage = open_scene_yaml(path);
  Scene s;
  s.file = file;
  Map root(file, storage.root(), "");
  std::string stem = path.stem().string();
  if (!is_valid_utf8(stem))  // the default name goes into JSON: a non-UTF-8 file name's bytes become '?'
    for (char& c : stem)
      if (static_cast<unsigned char>(c) >= 0x80) c = '?';
  s.name = root.str("name", stem);
  s.frames = root.integer("frames", 1);
  if (s.frames < 1) root.fail_key("frames", "must be >= 1");
  s.fps = root.positive("fps", 30);
  s.scene_seed = uint64_t(root.integer("seed", 1));

  {
    Map r = root.child_or_empty("render");
    s.supersample = r.integer("supersample", 3);
    if (s.supersample < 1 || s.supersample > 16) r.fail_key("supersample", "must be in 1..16");
    r.finish();
  }

  // --- rig
  {
    Map r = root.child("rig");
    Rig& rig = s.rig;
    rig.image_size = {r.integer("image_width"), r.integer("image_height")};
    if (rig.image_size.width < 8 || rig.image_size.height < 8 || rig.image_size.width > 8192 ||
        rig.image_size.height > 8192)
      r.fail_key("image_width", "and image_height must be in 8..8192");
    const std::string model = r.str("distortion_model", "plumb_bob");
    if (model == "plumb_bob") rig.model = DistortionModel::plumb_bob;
    else if (model == "rational") rig.model = DistortionModel::rational;
    else r.fail_key("distortion_model", "is '" + model + "', the simulator supports plumb_bob|rational");
    rig.left = read_camera(r.child("left"), "left", rig.model);
    const bool stereo = r.boolean("stereo", r.has("right") || r.has("baseline_mm") || r.has("right_position_mm"));
    if (stereo) {
      Camera right = r.has("right") ? read_camera(r.child("right"), "right", rig.model) : rig.left;
      cv::Vec3d c_right;  // right camera centre in the left frame
      if (r.has("right_position_mm")) {
        c_right = r.vec3("right_position_mm");
      } else {
        c_right = {r.positive("baseline_mm"), 0, 0};
      }
      if (cv::norm(c_right) <= 0) r.fail_key("right_position_mm", "must be non-zero");
      const cv::Vec3d rot_deg = r.vec3("right_rotation_deg", cv::Vec3d(0, 0, 0));
      cv::Matx33d R;
      cv::Rodrigues(rot_deg * kDeg, R);
      rig.right = right;
      rig.R = R;
      rig.T = -(R * c_right);
      rig.update_essential();
      rig.compute_rectification(0.0);
    }
    Map n = r.child_or_empty("sensor");
    s.sensor.noise_sigma = n.nonneg("noise_sigma", 1.0);
    s.sensor.shot_gain = n.nonneg("shot_gain", 0.0);
    s.sensor.ambient = n.nonneg("ambient", 0.6);
    s.sensor.headlight = n.nonneg("headlight", 0.3);
    s.sensor.exposure = n.positive("exposure", 1.0);
    s.sensor.vignetting = n.num("vignetting", 0);
    if (s.sensor.vignetting < 0 || s.sensor.vignetting > 1) n.fail_key("vignetting", "must be in [0, 1]");
    s.sensor.defocus_px = n.nonneg("defocus_px", 0);
    s.sensor.focus_mm = n.nonneg("focus_mm", 0);
    s.sensor.motion_blur_px = n.nonneg("motion_blur_px", 0);
    s.sensor.motion_blur_deg = n.num("motion_blur_deg", 0);
    if (s.sensor.defocus_px > 50) n.fail_key("defocus_px", "must be <= 50 px");
    if (s.sensor.motion_blur_px > 50) n.fail_key("motion_blur_px", "must be <= 50 px");
    s.sensor.gamma = n.positive("gamma", 1.0);
    if (n.has("jpeg_quality")) {  // a number (a family may draw it from a range), rounded
      const double q = n.num("jpeg_quality");
      if (!(q >= 1 && q <= 100)) n.fail_key("jpeg_quality", "must be in 1..100 (omit the key for no JPEG)");
      s.sensor.jpeg_quality = int(std::lround(q));
    } else {
      n.get("jpeg_quality", false);
    }
    n.finish();
    if (r.has("mount_height_mm")) rig.mount_height_mm = r.num("mount_height_mm");
    if (r.has("mount_pitch_deg")) rig.mount_pitch_deg = r.num("mount_pitch_deg");
    r.finish();
  }

  // --- rig pose (defaults from the mount)
  {
    s.pose.position = {0, s.rig.mount_height_mm.value_or(300), 0};
    s.pose.ypr_deg = {0, s.rig.mount_pitch_deg.value_or(0), 0};
    if (root.has("rig_pose")) {
      Map p = root.child("rig_pose");
      s.pose.position = p.vec3("position_mm", s.pose.position);
      s.pose.ypr_deg = {p.num("yaw_deg", s.pose.ypr_deg[0]), p.num("pitch_deg", s.pose.ypr_deg[1]),
                        p.num("roll_deg", 0)};
      s.pose.velocity = p.vec3("velocity_mm_s", cv::Vec3d(0, 0, 0));
      s.pose.yaw_rate_deg_s = p.num("yaw_rate_deg_s", 0);
      p.finish();
    } else {
      root.get("rig_pose", false);
    }
  }

  // --- materials
  std::map<std::string, int> by_name;
  for (auto& m : root.list("materials", true)) {
    Material mat = read_material(m, s.materials.size());
    if (by_name.count(mat.name)) m.fail_key("name", "'" + mat.name + "' is used by two materials");
    by_name[mat.name] = int(s.materials.size());
    s.materials.push_back(mat);
  }

  // --- objects
  std::set<std::string> names;
  int floors = 0;
  for (auto& m : root.list("objects", true)) {
    Object o;
    const std::string kind = m.str("kind");
    o.name = m.str("name", kind + std::to_string(s.objects.size()));
    if (names.count(o.name)) m.fail_key("name", "'" + o.name + "' is used by two objects");
    names.insert(o.name);
    o.seed = uint64_t(m.integer("seed", int(s.objects.size() + 1)));
    if (kind == "floor") {
      o.kind = ObjectKind::floor;
      o.material = material_index(m, "material", by_name);
      o.floor_y = m.num("y_mm", 0);
      if (++floors > 1) m.fail_key("kind", "floor appears twice (one floor per scene)");
    } else if (kind == "wall") {
      o.kind = ObjectKind::wall;
      o.material = material_index(m, "material", by_name);
      o.from = m.vec2("from_mm");
      o.to = m.vec2("to_mm");
      if (cv::norm(o.from - o.to) <= 0) m.fail_key("to_mm", "must differ from from_mm");
      o.height = m.positive("height_mm");
      o.bottom = m.num("bottom_mm", 0);
    } else if (kind == "quad" || kind == "box") {
      o.kind = kind == "quad" ? ObjectKind::quad : ObjectKind::box;
      o.material = material_index(m, "material", by_name);
      o.camera_frame = m.str("frame", "world") == "camera";
      o.center = m.vec3("center_mm");
      if (o.kind == ObjectKind::quad) {
        const cv::Vec2d sz = m.vec2("size_mm");
        o.size = {sz[0], sz[1], 0};
        if (!(sz[0] > 0 && sz[1] > 0)) m.fail_key("size_mm", "must be positive");
      } else {
        o.size = m.vec3("size_mm");
        if (!(o.size[0] > 0 && o.size[1] > 0 && o.size[2] > 0)) m.fail_key("size_mm", "must be positive");
      }
      o.ypr_deg = {m.num("yaw_deg", 0), m.num("pitch_deg", 0), m.num("roll_deg", 0)};
      o.velocity = m.vec3("velocity_mm_s", cv::Vec3d(0, 0, 0));
      if (m.has("path_to_mm")) {
        o.has_path = true;
        o.path_to = m.vec3("path_to_mm");
      }
    } else if (kind == "door") {
      o.kind = ObjectKind::door;
      o.material = material_index(m, "material", by_name);
      const cv::Vec2d c = m.vec2("center_mm");
      o.center = {c[0], 0, c[1]};
      o.opening = m.positive("opening_mm");
      const cv::Vec2d jt = m.vec2("jamb_thickness_mm");
      o.jamb_left = jt[0];
      o.jamb_right = jt[1];
      if (!(jt[0] > 0 && jt[1] > 0)) m.fail_key("jamb_thickness_mm", "must be positive");
      o.jamb_width = m.positive("jamb_width_mm", 40);
      o.door_height = m.positive("height_mm", 2000);
      o.lintel = m.nonneg("lintel_mm", 0);
      o.wall_width = m.nonneg("wall_width_mm", 0);
      o.step_height = m.nonneg("step_height_mm", 0);
      o.step_depth = m.positive("step_depth_mm", 60);
      o.open = m.boolean("open", true);
      o.ypr_deg = {m.num("yaw_deg", 0), 0, 0};
      o.material2 = m.has("wall_material") ? material_index(m, "wall_material", by_name) : o.material;
      o.material3 = m.has("step_material") ? material_index(m, "step_material", by_name) : o.material;
    } else if (kind == "step") {
      o.kind = ObjectKind::step;
      o.material = material_index(m, "material", by_name);
      const cv::Vec2d c = m.vec2("center_mm");
      const cv::Vec2d sz = m.vec2("size_mm");
      o.height = m.positive("height_mm");
      o.center = {c[0], o.height / 2, c[1]};
      o.size = {sz[0], o.height, sz[1]};
      if (!(sz[0] > 0 && sz[1] > 0)) m.fail_key("size_mm", "must be positive");
      o.ypr_deg = {m.num("yaw_deg", 0), 0, 0};
    } else if (kind == "hole") {
      o.kind = ObjectKind::hole;
      o.material = material_index(m, "material", by_name);
      const cv::Vec2d c = m.vec2("center_mm");
      const cv::Vec2d sz = m.vec2("size_mm");
      if (!(sz[0] > 0 && sz[1] > 0)) m.fail_key("size_mm", "must be positive");
      o.hole = {c[0], c[1], sz[0], sz[1], m.positive("depth_mm", 200)};
    } else if (kind == "chessboard" || kind == "charuco" || kind == "circles") {
      o.camera_frame = true;
      Material board;
      board.name = kind + ":" + o.name;
      if (kind == "chessboard") {
        o.kind = ObjectKind::chessboard;
        board.type = MaterialType::chessboard;
        o.cols = m.integer("cols");
        o.rows = m.integer("rows");
        if (o.cols < 2 || o.rows < 2) m.fail_key("cols", "and rows (inner corners) must be >= 2");
        o.square_mm = m.positive("square_mm");
      } else if (kind == "charuco") {
        o.kind = ObjectKind::charuco;
        board.type = MaterialType::charuco;
        o.cols = m.integer("squares_x");
        o.rows = m.integer("squares_y");
        if (o.cols < 3 || o.rows < 3) m.fail_key("squares_x", "and squares_y must be >= 3");
        o.square_mm = m.positive("square_mm");
        o.marker_mm = m.positive("marker_mm");
        if (o.marker_mm >= o.square_mm) m.fail_key("marker_mm", "must be smaller than square_mm");
        o.dict = m.str("dict", "DICT_4X4_50");
        const int id = calib::aruco_dictionary_id(o.dict);
        if (id < 0) m.fail_key("dict", "is '" + o.dict + "', not a known ArUco dictionary (e.g. DICT_4X4_50)");
        const auto cb = cv::aruco::CharucoBoard::create(o.cols, o.rows, float(o.square_mm), float(o.marker_mm),
                                                        cv::aruco::getPredefinedDictionary(id));
        if (int(cb->ids.size()) > cb->dictionary->bytesList.rows)
          m.fail_key("dict", "has " + std::to_string(cb->dictionary->bytesList.rows) + " markers, the board needs " +
                                 std::to_string(cb->ids.size()));
        // Marker geometry from OpenCV's own board, so ids and corners agree with its detector.
        const int n = cb->dictionary->markerSize;
        board.cells = n + 2;
        board.marker_mm = o.marker_mm;
        board.square_marker.assign(size_t(o.cols * o.rows), -1);
        for (size_t k = 0; k < cb->ids.size(); ++k) {
          const auto& c = cb->objPoints[k];
          const cv::Vec2d c0(c[0].x, c[0].y), c1(c[1].x, c[1].y), c3(c[3].x, c[3].y);
          board.marker_origin.push_back(c0);
          board.marker_u.push_back((c1 - c0) / cv::norm(c1 - c0));
          board.marker_v.push_back((c3 - c0) / cv::norm(c3 - c0));
          const cv::Vec2d mid = 0.5 * (c0 + cv::Vec2d(c[2].x, c[2].y));
          const int sx = int(std::floor(mid[0] / o.square_mm)), sy = int(std::floor(mid[1] / o.square_mm));
          board.square_marker[size_t(sy * o.cols + sx)] = int(k);
          cv::Mat bits = cv::aruco::Dictionary::getBitsFromByteList(
              cb->dictionary->bytesList.rowRange(cb->ids[k], cb->ids[k] + 1), n);
          for (int r = 0; r < board.cells; ++r)
            for (int q = 0; q < board.cells; ++q) {
              const bool inner = r > 0 && q > 0 && r <= n && q <= n;
              board.marker_cells.push_back(inner && bits.at<uint8_t>(r - 1, q - 1) ? 1 : 0);
            }
        }
      } else {
        o.kind = ObjectKind::circles;
        board.type = MaterialType::circles;
        o.cols = m.integer("cols");
        o.rows = m.integer("rows");
        if (o.cols < 2 || o.rows < 3) m.fail_key("cols", "(circles per row) must be >= 2 and rows >= 3");
        o.square_mm = m.positive("square_mm");
        o.diameter_mm = m.positive("diameter_mm");
        if (o.diameter_mm >= std::sqrt(2.0) * o.square_mm)
          m.fail_key("diameter_mm", "must be smaller than the diagonal spacing sqrt(2) * square_mm");
        board.disc_radius_mm = o.diameter_mm / 2;
      }
      o.border_mm = m.nonneg("border_mm", kind == "charuco" ? 0.5 * o.square_mm : o.square_mm);
      if (m.has("random")) {
        Map rnd = m.child("random");
        o.board.random = true;
        const cv::Vec2d dist = rnd.vec2("distance_mm", cv::Vec2d(400, 1200));
        o.board.dist_min = dist[0];
        o.board.dist_max = dist[1];
        if (!(dist[0] > 0 && dist[1] >= dist[0])) rnd.fail_key("distance_mm", "must be 0 < min <= max");
        o.board.tilt_max_deg = rnd.nonneg("tilt_max_deg", 40);
        o.board.roll_max_deg = rnd.nonneg("roll_max_deg", 20);
        o.board.margin_px = rnd.nonneg("margin_px", 20);
        o.board.center_range = rnd.vec2("center_range", cv::Vec2d(0.3, 0.7));
        if (!(o.board.center_range[0] >= 0 && o.board.center_range[1] >= o.board.center_range[0] &&
              o.board.center_range[1] <= 1))
          rnd.fail_key("center_range", "must be 0 <= min <= max <= 1");
        if (o.kind == ObjectKind::charuco) {
          o.board.partial_every = rnd.integer("partial_every", 0);
          if (o.board.partial_every < 0) rnd.fail_key("partial_every", "must be >= 0");
          const cv::Vec2d pf = rnd.vec2("partial_fraction", cv::Vec2d(0.3, 0.85));
          if (!(pf[0] > 0 && pf[1] >= pf[0] && pf[1] < 1)) rnd.fail_key("partial_fraction", "must be 0 < min <= max < 1");
          o.board.partial_min = pf[0];
          o.board.partial_max = pf[1];
        }
        rnd.finish();
        m.get("rotation_deg", false);
        m.get("tvec_mm", false);
      } else {
        o.board.rvec = m.vec3("rotation_deg", cv::Vec3d(0, 0, 0)) * kDeg;
        o.board.tvec = m.vec3("tvec_mm");
      }
      board.cols = o.cols;
      board.rows = o.rows;
      board.square_mm = o.square_mm;
      board.border_mm = o.border_mm;
      // board-frame centre of the quad (see BoardLayout in synth.cpp)
      if (o.kind == ObjectKind::charuco) board.origin = {o.cols * o.square_mm / 2, o.rows * o.square_mm / 2};
      if (o.kind == ObjectKind::circles) board.origin = {(2 * o.cols - 1) * o.square_mm / 2, (o.rows - 1) * o.square_mm / 2};
      board.black = m.num("black", 0.08);
      board.white = m.num("white", 0.9);
      o.material = int(s.materials.size());
      s.materials.push_back(board);
    } else {
      m.fail_key("kind", "is '" + kind + "', expected floor|wall|quad|box|door|step|hole|chessboard|charuco|circles");
    }
    m.finish();
    s.objects.push_back(o);
  }
  for (const auto& o : s.objects)
    if (o.kind == ObjectKind::hole && floors == 0)
      throw_bad_input(file, "object '" + o.name + "' is a hole but the scene has no floor");

  // --- lasers
  for (auto& m : root.list("lasers", false)) {
    LaserSpec l;
    l.name = m.str("name", "laser" + std::to_string(s.lasers.size()));
    l.origin = m.vec3("origin_mm");
    l.roll_deg = m.num("roll_deg", 0);
    l.pan_deg = m.num("pan_deg", 0);
    l.tilt_deg = m.num("tilt_deg", 0);
    l.half_angle_deg = m.positive("half_angle_deg", 45);
    if (l.half_angle_deg >= 89) m.fail_key("half_angle_deg", "must be < 89");
    l.color = m.str("color", "red");
    if (l.color == "red") l.rgb = {1.0, 0.12, 0.08};
    else if (l.color == "green") l.rgb = {0.1, 1.0, 0.15};
    else if (l.color == "ir" || l.color == "gray") l.rgb = {1, 1, 1};
    else m.fail_key("color", "is '" + l.color + "', expected red|green|ir");
    l.sigma_mm = m.positive("sigma_mm", 1.0);
    l.power = m.nonneg("power", 150);
    l.ref_mm = m.positive("ref_mm", 1000);
    l.fixed = m.boolean("fixed", false);
    l.on = m.boolean("on", true);
    if (m.has("sweep")) {
      if (l.fixed) m.fail_key("sweep", "is not allowed for a fixed laser");
      Map sw = m.child("sweep");
      l.sweep = true;
      l.sweep_pan = sw.vec2("pan_deg", cv::Vec2d(l.pan_deg, l.pan_deg));
      l.sweep_tilt = sw.vec2("tilt_deg", cv::Vec2d(l.tilt_deg, l.tilt_deg));
      l.sweep_period = sw.integer("period_frames", 8);
      if (l.sweep_period < 2) sw.fail_key("period_frames", "must be >= 2");
      sw.finish();
    }
    m.finish();
    s.lasers.push_back(l);
  }
  root.finish();

  // Fixed laser planes go into the true calibration.
  int fixed = 0;
  for (const auto& l : s.lasers) fixed += l.fixed;
  if (fixed > 0) {
    s.rig.laser_planes = cv::Mat(fixed, 4, CV_64F);
    int row = 0;
    for (const auto& l : s.lasers) {
      if (!l.fixed) continue;
      const LaserGeometry g = laser_geometry(l, l.pan_deg, l.tilt_deg);
      for (int k = 0; k < 3; ++k) s.rig.laser_planes.at<double>(row, k) = g.normal[k];
      s.rig.laser_planes.at<double>(row, 3) = g.d;
      ++row;
    }
  }
  std::string why;
  if (!s.rig.validate(&why)) throw_bad_input(file, "rig: " + why);
  return s;
}

}  // namespace binocle::synth
