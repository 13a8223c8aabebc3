// Scene families: draw nodes, repeats, placement helpers and constraints, drawn into a plain
// scene file. The drawn value of a node depends only on (draw index, attempt, key path), so
// adding a key to a family leaves the other draws of the same index unchanged.
#include "binocle/scene_family.hpp"

#include <functional>

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <optional>
#include <set>
#include <vector>
#include <unistd.h>

#include <opencv2/core.hpp>

#include "binocle/error.hpp"
#include "binocle/io.hpp"
#include "binocle/synth_scene.hpp"

namespace binocle::synth {

namespace {

using tree = nlohmann::ordered_json;
constexpr double kDeg = CV_PI / 180.0;
const std::array<std::string, 6> kDrawKinds{"uniform", "log_uniform", "int", "choice", "sequence", "var"};

tree from_node(const cv::FileNode& n) {
  if (n.isMap()) {
    tree o = tree::object();
    for (auto it = n.begin(); it != n.end(); ++it) o[(*it).name()] = from_node(*it);
    return o;
  }
  if (n.isSeq()) {
    tree a = tree::array();
    for (auto it = n.begin(); it != n.end(); ++it) a.push_back(from_node(*it));
    return a;
  }
  if (n.isInt()) return int(n);
  if (n.isReal()) return n.real();
  if (n.isString()) return n.string();
  return nullptr;
}

tree read_tree(const fs::path& path) {
  cv::FileStorage storage = open_scene_yaml(path);
  tree t = from_node(storage.root());
  if (!t.is_object()) throw_bad_input(path.string(), "the document must be a map");
  // Drawn values and names go into JSON, which must be UTF-8.
  std::function<void(const tree&, const std::string&)> check = [&](const tree& n, const std::string& at) {
    if (n.is_string() && !is_valid_utf8(n.get<std::string>()))
      throw_bad_input(path.string(), "key '" + at + "' is not valid UTF-8");
    if (n.is_object())
      for (const auto& [k, v] : n.items()) {
        if (!is_valid_utf8(k)) throw_bad_input(path.string(), "a key under '" + at + "' is not valid UTF-8");
        check(v, at.empty() ? k : at + "." + k);
      }
    if (n.is_array())
      for (size_t i = 0; i < n.size(); ++i) check(n[i], at + "[" + std::to_string(i) + "]");
  };
  check(t, "");
  return t;
}

// A map whose one key (beside choice's `weights`) names a distribution.
std::optional<std::string> draw_kind(const tree& n) {
  if (!n.is_object() || n.empty() || n.size() > 3) return std::nullopt;
  for (const auto& k : kDrawKinds) {
    if (!n.contains(k)) continue;
    if (n.size() == 1 || (k == "choice" && n.size() == 2 && n.contains("weights"))) return k;
    if (k == "var" && n.size() == size_t(1) + n.contains("scale") + n.contains("offset")) return k;
  }
  return std::nullopt;
}

bool holds_draws(const tree& n) {
  if (draw_kind(n)) return true;
  if (n.is_object()) {
    if (n.contains("repeat")) return true;
    for (const auto& [k, v] : n.items())
      if (k == "on_floor" || k == "beside_previous" || holds_draws(v)) return true;
  }
  if (n.is_array())
    for (const auto& v : n)
      if (holds_draws(v)) return true;
  return false;
}

uint64_t splitmix(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

enum class Mode { random, low, high };

class Drawer {
 public:
  Drawer(std::string file, uint64_t index, uint64_t attempt, Mode mode)
      : file_(std::move(file)), index_(index), attempt_(attempt), mode_(mode) {}

  tree draw(const tree& n, const std::string& path) {
    if (const auto kind = draw_kind(n)) return draw_value(*kind, n, path);
    if (n.is_object()) {
      if (n.contains("repeat") || n.contains("item")) fail(path, "'repeat' and 'item' belong in a list item");
      tree out = tree::object();
      for (const auto& [k, v] : n.items()) out[k] = draw(v, join(path, k));
      return out;
    }
    if (n.is_array()) {
      tree out = tree::array();
      for (size_t i = 0; i < n.size(); ++i) {
        const std::string p = path + "[" + std::to_string(i) + "]";
        const tree& e = n[i];
        if (!e.is_object() || !e.contains("repeat")) {
          out.push_back(draw(e, p));
          continue;
        }
        if (e.size() != 2 || !e.contains("item")) fail(p, "a repeat needs exactly the keys 'repeat' and 'item'");
        const tree count = draw(e["repeat"], p + ".repeat");
        if (!count.is_number_integer() || count.get<int>() < 0 || count.get<int>() > 1000)
          fail(p + ".repeat", "must be an integer in 0..1000 (or an int range)");
        for (int k = 0; k < count.get<int>(); ++k) {
          copy_.push_back(k);
          tree item = draw(e["item"], p + "#" + std::to_string(k));
          copy_.pop_back();
          if (item.is_object() && item.contains("name") && item["name"].is_string())
            item["name"] = item["name"].get<std::string>() + "_" + std::to_string(k);
          out.push_back(std::move(item));
        }
      }
      return out;
    }
    return n;
  }

  tree values;

  // The family's `vars`: drawn once, in order, each usable by the later ones and by the scene.
  void draw_vars(const tree& vars) {
    if (!vars.is_object()) fail("vars", "must be a map of named values");
    for (const auto& [k, v] : vars.items()) vars_[k] = draw(v, "vars." + k);
  }

  [[noreturn]] void fail(const std::string& path, const std::string& problem) const {
    throw_bad_input(file_, "key '" + path + "' " + problem);
  }

 private:
  static std::string join(const std::string& path, const std::string& k) { return path.empty() ? k : path + "." + k; }

  double unit(const std::string& path) const {
    uint64_t h = 1469598103934665603ull;  // FNV-1a of the key path
    for (const unsigned char c : path) h = (h ^ c) * 1099511628211ull;
    const uint64_t r = splitmix(splitmix(splitmix(h) ^ index_) ^ (attempt_ * 0x2545F4914F6CDD1Dull));
    return double(r >> 11) * (1.0 / 9007199254740992.0);
  }

  std::pair<double, double> bounds(const tree& n, const std::string& kind, const std::string& path) const {
    const tree& b = n[kind];
    if (!b.is_array() || b.size() != 2 || !b[0].is_number() || !b[1].is_number())
      fail(path, kind + " needs [min, max], two numbers");
    const double lo = b[0].get<double>(), hi = b[1].get<double>();
    if (!std::isfinite(lo) || !std::isfinite(hi)) fail(path, kind + " bounds must be finite");
    if (lo > hi) fail(path, kind + " range has min " + b[0].dump() + " > max " + b[1].dump());
    return {lo, hi};
  }

  tree draw_value(const std::string& kind, const tree& n, const std::string& path) {
    const double u = mode_ == Mode::low ? 0.0 : mode_ == Mode::high ? std::nextafter(1.0, 0.0) : unit(path);
    tree v;
    if (kind == "var") {
      const tree& name = n["var"];
      if (!name.is_string() || !vars_.contains(name.get<std::string>()))
        fail(path, "var names " + name.dump() + ", which is not an earlier key of 'vars'");
      const tree& x = vars_[name.get<std::string>()];
      const tree scale = n.value("scale", tree(1)), offset = n.value("offset", tree(0));
      if (!scale.is_number() || !offset.is_number()) fail(path, "var's scale and offset must be numbers");
      if (!x.is_number()) return x;
      if (x.is_number_integer() && scale.is_number_integer() && offset.is_number_integer())
        return x.get<int64_t>() * scale.get<int64_t>() + offset.get<int64_t>();
      return x.get<double>() * scale.get<double>() + offset.get<double>();
    }
    if (kind == "sequence") {
      const tree& b = n["sequence"];
      if (!b.is_array() || b.size() != 2 || !b[0].is_number() || !b[1].is_number())
        fail(path, "sequence needs [first, step], two numbers");
      const int k = copy_.empty() ? 0 : copy_.back();
      if (b[0].is_number_integer() && b[1].is_number_integer()) v = b[0].get<int64_t>() + k * b[1].get<int64_t>();
      else v = b[0].get<double>() + k * b[1].get<double>();
      return v;
    }
    if (kind == "choice") {
      const tree& c = n["choice"];
      if (!c.is_array() || c.empty()) fail(path, "choice needs a non-empty list");
      std::vector<double> w(c.size(), 1.0);
      if (n.contains("weights")) {
        const tree& wt = n["weights"];
        if (!wt.is_array() || wt.size() != c.size()) fail(path, "weights must be a list as long as choice");
        for (size_t i = 0; i < w.size(); ++i) {
          if (!wt[i].is_number() || !(wt[i].get<double>() >= 0)) fail(path, "weights must be numbers >= 0");
          w[i] = wt[i].get<double>();
        }
      }
      double total = 0;
      for (const double x : w) total += x;
      if (!(total > 0)) fail(path, "weights must not all be 0");
      size_t pick = c.size() - 1;
      double acc = 0;
      for (size_t i = 0; i < c.size(); ++i) {
        acc += w[i] / total;
        if (u < acc) {
          pick = i;
          break;
        }
      }
      if (mode_ == Mode::low) pick = 0;
      v = draw(c[pick], path + "~" + std::to_string(pick));
    } else {
      const auto [lo, hi] = bounds(n, kind, path);
      if (kind == "uniform") {
        v = lo + (hi - lo) * u;
      } else if (kind == "log_uniform") {
        if (!(lo > 0)) fail(path, "log_uniform needs min > 0");
        v = std::exp(std::log(lo) + (std::log(hi) - std::log(lo)) * u);
      } else {
        if (lo != std::floor(lo) || hi != std::floor(hi) || std::abs(lo) > 1e9 || std::abs(hi) > 1e9)
          fail(path, "int needs integer bounds within +-1e9");
        v = int(lo + std::floor((hi - lo + 1) * u));
      }
    }
    values[path] = v;
    return v;
  }

  std::string file_;
  uint64_t index_, attempt_;
  Mode mode_;
  std::vector<int> copy_;  // the copy number of each enclosing repeat
  tree vars_ = tree::object();
};

// The scene of one draw: vars first, then every other key but the family's own blocks.
tree draw_family(Drawer& d, const tree& family) {
  if (family.contains("vars")) d.draw_vars(family["vars"]);
  tree body = family;
  body.erase("vars");
  body.erase("draw");
  return d.draw(body, "");
}

// ---------------------------------------------------------------- placement helpers
struct Footprint {  // an oriented rectangle on the floor (world X, Z)
  cv::Vec2d c, ax, az;
  double hw = 0, hd = 0;
};

bool is_num3(const tree& v) { return v.is_array() && v.size() == 3 && v[0].is_number() && v[1].is_number() && v[2].is_number(); }

cv::Vec3d vec3(const tree& v) { return {v[0].get<double>(), v[1].get<double>(), v[2].get<double>()}; }

Footprint footprint(const tree& box, double grow) {
  const cv::Vec3d c = vec3(box["center_mm"]), s = vec3(box["size_mm"]);
  const double yaw = box.value("yaw_deg", 0.0) * kDeg;
  // the box's local +X and +Z axes on the floor (object_rotation's yaw about world Y)
  return {{c[0], c[2]}, {std::cos(yaw), -std::sin(yaw)}, {std::sin(yaw), std::cos(yaw)}, s[0] / 2 + grow, s[2] / 2 + grow};
}

// Separating-axis test of two oriented rectangles.
bool overlap(const Footprint& a, const Footprint& b) {
  const cv::Vec2d d = b.c - a.c;
  for (const cv::Vec2d& axis : {a.ax, a.az, b.ax, b.az}) {
    const double ra = a.hw * std::abs(a.ax.dot(axis)) + a.hd * std::abs(a.az.dot(axis));
    const double rb = b.hw * std::abs(b.ax.dot(axis)) + b.hd * std::abs(b.az.dot(axis));
    if (std::abs(d.dot(axis)) > ra + rb) return false;
  }
  return true;
}

bool is_box(const tree& o) { return o.is_object() && o.value("kind", "") == "box"; }

// on_floor and beside_previous: boxes resting on the floor, and boxes placed against the previous
// box along its own +X axis (same yaw). Returns the pairs so joined (exempt from `separate`).
std::set<std::pair<size_t, size_t>> place_objects(tree& objects, const Drawer& d) {
  std::set<std::pair<size_t, size_t>> joined;
  if (!objects.is_array()) return joined;
  std::optional<size_t> previous_box;
  for (size_t i = 0; i < objects.size(); ++i) {
    tree& o = objects[i];
    const std::string path = "objects[" + std::to_string(i) + "]";
    const bool box = is_box(o);
    if (box && (!is_num3(o.value("center_mm", tree())) || !is_num3(o.value("size_mm", tree())))) {
      if (o.contains("on_floor") || o.contains("beside_previous")) d.fail(path, "needs center_mm and size_mm of 3 numbers");
    }
    if (o.is_object() && o.contains("beside_previous")) {
      if (!box || !previous_box) d.fail(path + ".beside_previous", "needs a box after another box");
      const tree& spec = o["beside_previous"];
      const tree gap_node = spec.is_object() ? spec.value("gap_mm", tree(0.0)) : spec;
      if (!gap_node.is_number()) d.fail(path + ".beside_previous", "must be a gap in mm or { gap_mm: G }");
      const tree& prev = objects[*previous_box];
      const double yaw = prev.value("yaw_deg", 0.0);
      const cv::Vec3d pc = vec3(prev["center_mm"]), ps = vec3(prev["size_mm"]), s = vec3(o["size_mm"]);
      const double dist = ps[0] / 2 + s[0] / 2 + gap_node.get<double>();
      const cv::Vec3d c = pc + dist * cv::Vec3d(std::cos(yaw * kDeg), 0, -std::sin(yaw * kDeg));
      o["center_mm"] = tree::array({c[0], s[1] / 2, c[2]});
      o["yaw_deg"] = yaw;
      o.erase("beside_previous");
      joined.insert({*previous_box, i});
    }
    if (o.is_object() && o.contains("on_floor")) {
      if (!box) d.fail(path + ".on_floor", "applies to boxes only");
      const bool on = o["on_floor"].is_number() ? o["on_floor"].get<double>() != 0 : o["on_floor"] == "true";
      if (on) o["center_mm"][1] = vec3(o["size_mm"])[1] / 2;
      o.erase("on_floor");
    }
    if (box) previous_box = i;
  }
  return joined;
}

std::set<std::string> kinds_of(const tree& spec, const Drawer& d, const std::string& path) {
  std::set<std::string> out;
  const tree k = spec.value("kinds", tree::array({"box"}));
  if (!k.is_array()) d.fail(path + ".kinds", "must be a list of object kinds");
  for (const auto& e : k) {
    if (!e.is_string()) d.fail(path + ".kinds", "must be a list of object kinds");
    out.insert(e.get<std::string>());
  }
  return out;
}

// The family's `draw:` constraints; false when this draw must be tried again.
bool constraints_hold(const tree& scene, const tree& rules, const std::set<std::pair<size_t, size_t>>& joined,
                      const Drawer& d) {
  const tree& objects = scene.value("objects", tree::array());
  if (rules.contains("separate")) {
    const tree& sep = rules["separate"];
    const auto kinds = kinds_of(sep, d, "draw.separate");
    const double gap = sep.value("gap_mm", 0.0);
    for (size_t i = 0; i < objects.size(); ++i)
      for (size_t j = i + 1; j < objects.size(); ++j) {
        const tree &a = objects[i], &b = objects[j];
        if (!is_box(a) || !is_box(b) || !kinds.count("box") || joined.count({i, j})) continue;
        if (overlap(footprint(a, gap / 2), footprint(b, gap / 2))) return false;
      }
  }
  if (rules.contains("visible")) {
    const tree& vis = rules["visible"];
    const auto kinds = kinds_of(vis, d, "draw.visible");
    const double margin = vis.value("margin_px", 0.0);
    const tree& rig = scene.value("rig", tree::object());
    const tree& left = rig.value("left", tree::object());
    const double fx = left.value("fx", 0.0), fy = left.value("fy", 0.0), cx = left.value("cx", 0.0),
                 cy = left.value("cy", 0.0);
    const double W = rig.value("image_width", 0), H = rig.value("image_height", 0);
    cv::Vec3d pos(0, rig.value("mount_height_mm", 300.0), 0), ypr(0, rig.value("mount_pitch_deg", 0.0), 0);
    if (scene.contains("rig_pose")) {
      const tree& p = scene["rig_pose"];
      if (p.contains("position_mm") && is_num3(p["position_mm"])) pos = vec3(p["position_mm"]);
      ypr = {p.value("yaw_deg", ypr[0]), p.value("pitch_deg", ypr[1]), p.value("roll_deg", 0.0)};
    }
    const double min_depth = vis.value("min_depth_mm", 50.0);
    const cv::Matx33d world_from_cam = camera_axes_in_world(ypr);
    for (const auto& o : objects) {
      if (!o.is_object() || !kinds.count(o.value("kind", "")) || !o.contains("center_mm") || !is_num3(o["center_mm"]))
        continue;
      const cv::Vec3d pc = world_from_cam.t() * (vec3(o["center_mm"]) - pos);
      if (pc[2] < min_depth) return false;
      if (is_box(o) && is_num3(o.value("size_mm", tree()))) {  // every footprint corner beyond min_depth
        const Footprint f = footprint(o, 0);
        for (const double sx : {-1.0, 1.0})
          for (const double sz : {-1.0, 1.0}) {
            const cv::Vec2d q = f.c + sx * f.hw * f.ax + sz * f.hd * f.az;
            if ((world_from_cam.t() * (cv::Vec3d(q[0], pos[1], q[1]) - pos))[2] < min_depth) return false;
          }
      }
      const double u = cx + fx * pc[0] / pc[2], v = cy + fy * pc[1] / pc[2];
      if (u < -margin || u > W - 1 + margin || v < -margin || v > H - 1 + margin) return false;
    }
  }
  return true;
}

// ---------------------------------------------------------------- YAML out
std::string real_text(double v) {
  char buf[64];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  std::string s(buf, r.ptr);
  if (s.find_first_of(".en") == std::string::npos) s += ".0";
  else if (s.find('.') == std::string::npos && s.find('e') != std::string::npos) s.insert(s.find('e'), ".0");
  return s;
}

std::string quoted(const std::string& s) {
  std::string out = "\"";
  for (const char c : s) {
    if (c == '"' || c == '\\') out += '\\';
    out += c;
  }
  return out + "\"";
}

std::string flow(const tree& v) {
  if (v.is_object()) {
    std::string s = "{ ";
    bool first = true;
    for (const auto& [k, e] : v.items()) {
      s += (first ? "" : ", ") + k + ": " + flow(e);
      first = false;
    }
    return v.empty() ? "{}" : s + " }";
  }
  if (v.is_array()) {
    std::string s = "[ ";
    for (size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + flow(v[i]);
    return v.empty() ? "[]" : s + " ]";
  }
  if (v.is_number_integer()) return std::to_string(v.get<int64_t>());
  if (v.is_number()) return real_text(v.get<double>());
  if (v.is_string()) return quoted(v.get<std::string>());
  if (v.is_boolean()) return v.get<bool>() ? "1" : "0";
  return "\"\"";
}

std::string to_yaml(const tree& scene, const std::string& header) {
  std::string s = "%YAML:1.0\n---\n" + header;
  for (const auto& [k, v] : scene.items()) {
    if (v.is_object() && !v.empty()) {
      s += k + ":\n";
      for (const auto& [k2, v2] : v.items()) s += "  " + k2 + ": " + flow(v2) + "\n";
    } else if (v.is_array() && !v.empty() && v[0].is_object()) {
      s += k + ":\n";
      for (const auto& e : v) s += "  - " + flow(e) + "\n";
    } else {
      s += k + ": " + flow(v) + "\n";
    }
  }
  return s;
}

// ---------------------------------------------------------------- validation
std::string strip_file(const std::string& message, const std::string& file) {
  const std::string prefix = file + ": ";
  return message.rfind(prefix, 0) == 0 ? message.substr(prefix.size()) : message;
}

void check_parses(const std::string& file, const tree& family, Mode mode) {
  Drawer d(file, 0, 0, mode);
  tree scene = draw_family(d, family);
  if (scene.contains("objects")) place_objects(scene["objects"], d);
  char tmpl[] = "/tmp/binocle-family-XXXXXX";
  const int fd = mkstemp(tmpl);
  if (fd < 0) throw Error(ExitCode::internal, "cannot create a temporary file to check " + file);
  ::close(fd);
  const std::string tmp = tmpl;
  {
    std::ofstream out(tmp);
    out << to_yaml(scene, "");
  }
  try {
    parse_scene(tmp);
  } catch (const Error& e) {
    std::remove(tmp.c_str());
    throw_bad_input(file, std::string("with every range at its ") + (mode == Mode::low ? "minimum" : "maximum") +
                              ": " + strip_file(e.what(), tmp));
  }
  std::remove(tmp.c_str());
}

}  // namespace

bool is_family(const fs::path& scene_yaml) {
  const tree t = read_tree(scene_yaml);
  return t.contains("draw") || t.contains("vars") || holds_draws(t);
}

DrawnScene draw_scene(const fs::path& family_yaml, uint64_t index) {
  const std::string file = family_yaml.string();
  const tree family = read_tree(family_yaml);
  if (family.contains("objects") && !family["objects"].is_array()) throw_bad_input(file, "key 'objects' must be a list");
  const tree rules = family.value("draw", tree::object());
  if (!rules.is_object()) throw_bad_input(file, "key 'draw' must be a map");
  for (const auto& [k, v] : rules.items())
    if (k != "attempts" && k != "separate" && k != "visible")
      throw_bad_input(file, "key 'draw." + k + "' is not a known key here (attempts|separate|visible)");
  const int attempts = rules.value("attempts", 200);
  if (attempts < 1 || attempts > 100000) throw_bad_input(file, "key 'draw.attempts' must be in 1..100000");
  check_parses(file, family, Mode::low);
  check_parses(file, family, Mode::high);

  for (int a = 0; a < attempts; ++a) {
    Drawer d(file, index, uint64_t(a), Mode::random);
    tree scene = draw_family(d, family);
    std::set<std::pair<size_t, size_t>> joined;
    if (scene.contains("objects")) joined = place_objects(scene["objects"], d);
    if (!constraints_hold(scene, rules, joined, d)) continue;
    DrawnScene out;
    out.attempts = a + 1;
    out.values = json::object();
    std::string header = "# Drawn from " + file + ", draw " + std::to_string(index) + " (attempt " +
                         std::to_string(a + 1) + "). Drawn values:\n";
    for (const auto& [k, v] : d.values.items()) {
      out.values[k] = v;
      header += "#   " + k + " = " + flow(v) + "\n";
    }
    out.yaml = to_yaml(scene, header);
    return out;
  }
  throw_bad_input(file, "no draw satisfied the 'draw' constraints in " + std::to_string(attempts) +
                            " attempts (draw " + std::to_string(index) + "); widen the ranges or loosen the constraints");
}

}  // namespace binocle::synth
