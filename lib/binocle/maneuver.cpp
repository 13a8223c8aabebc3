#include "binocle/maneuver.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>

#include <spdlog/spdlog.h>

#include "binocle/error.hpp"
#include "binocle/interrupt.hpp"
#include "binocle/json_fields.hpp"
#include "binocle/run_context.hpp"

namespace binocle {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kDeg = M_PI / 180.0;

std::string fmt_mm(double v) { return cv::format("%.0f mm", v); }

// Field access that names the field in its error.
struct Fields {
  const json& j;
  std::string where, prefix;

  [[noreturn]] void fail(const std::string& key, const std::string& problem) const {
    throw_bad_input(where, prefix + key + ": " + problem);
  }
  bool has(const char* key) const { return j.contains(key) && !j[key].is_null(); }
  std::optional<double> number(const char* key) const {
    if (!has(key)) return std::nullopt;
    if (!j[key].is_number()) fail(key, "expected a number");
    return j[key].get<double>();
  }
  std::optional<std::string> string(const char* key) const {
    if (!has(key)) return std::nullopt;
    if (j[key].is_string()) return j[key].get<std::string>();
    if (j[key].is_number_integer()) return std::to_string(j[key].get<long long>());
    fail(key, "expected a string");
  }
  std::optional<std::vector<double>> numbers(const char* key, size_t n) const {
    if (!has(key)) return std::nullopt;
    const json& a = j[key];
    if (!a.is_array() || (n && a.size() != n))
      fail(key, n ? "expected an array of " + std::to_string(n) + " numbers" : "expected an array of numbers");
    std::vector<double> v;
    for (const auto& x : a) {
      if (!x.is_number()) fail(key, "expected numbers only");
      v.push_back(x.get<double>());
    }
    return v;
  }
};

}  // namespace

ObstacleFrame parse_obstacle_frame(const json& rec, const std::string& where) {
  if (!rec.is_object()) throw_bad_input(where, "expected a JSON object per line");
  const Fields f{rec, where, ""};
  ObstacleFrame fr;
  fr.frame = f.string("frame").value_or("");
  fr.t_s = f.number("t");
  fr.image_width = f.has("image_width") ? json_int(rec["image_width"], where, "image_width") : 0;
  if (fr.image_width < 0) f.fail("image_width", "must be > 0");
  if (f.has("obstacles")) {
    if (!rec["obstacles"].is_array()) f.fail("obstacles", "expected an array");
    for (size_t i = 0; i < rec["obstacles"].size(); ++i) {
      const json& o = rec["obstacles"][i];
      const Fields g{o, where, "obstacles[" + std::to_string(i) + "]."};
      if (!o.is_object()) g.fail("", "expected an object");
      Obstacle ob;
      ob.id = g.string("id").value_or(std::to_string(i));
      ob.kind = g.string("kind").value_or("positive");
      if (ob.kind != "positive" && ob.kind != "negative") g.fail("kind", "expected positive or negative");
      if (auto b = g.numbers("bbox", 4)) ob.bbox = cv::Rect2d((*b)[0], (*b)[1], (*b)[2], (*b)[3]);
      if (auto c = g.numbers("centroid_mm", 3)) ob.centroid_mm = cv::Vec3d((*c)[0], (*c)[1], (*c)[2]);
      const auto dist = g.number("distance_mm"), range = g.number("range_mm");
      if (dist) {
        ob.distance_mm = *dist;
      } else if (range) {
        ob.distance_mm = *range;
      } else if (ob.centroid_mm) {
        ob.distance_mm = (*ob.centroid_mm)[2];
      } else {
        g.fail("distance_mm", "missing (and no range_mm or centroid_mm)");
      }
      if (!std::isfinite(ob.distance_mm) || ob.distance_mm < 0) g.fail("distance_mm", "must be finite and >= 0");
      if (auto b = g.number("bearing_deg")) {
        ob.bearing_deg = *b;
      } else if (ob.centroid_mm) {
        ob.bearing_deg = std::atan2((*ob.centroid_mm)[0], (*ob.centroid_mm)[2]) / kDeg;
      }
      ob.width_mm = g.number("width_mm").value_or(0);
      ob.height_mm = g.number("height_mm").value_or(0);
      ob.confidence = g.number("confidence").value_or(1);
      fr.obstacles.push_back(std::move(ob));
    }
  }
  if (f.has("profile")) {
    const Fields g{rec["profile"], where, "profile."};
    if (!rec["profile"].is_object()) f.fail("profile", "expected an object {bearing_deg, range_mm}");
    RangeProfile p;
    // range_mm entries may be null (no return in that bin, as binocle-measure writes them).
    std::optional<std::vector<double>> r;
    if (g.has("range_mm")) {
      const json& a = rec["profile"]["range_mm"];
      if (!a.is_array()) g.fail("range_mm", "expected an array of numbers");
      r.emplace();
      for (const auto& x : a) {
        if (x.is_null()) r->push_back(std::numeric_limits<double>::infinity());
        else if (x.is_number()) r->push_back(x.get<double>());
        else g.fail("range_mm", "expected numbers or null only");
      }
    }
    auto b = g.numbers("bearing_deg", 0);
    if (!r) g.fail("range_mm", "missing");
    if (!b) {
      // binocle-measure's compact form: bin centres from start_deg and bin_deg.
      const auto start = g.number("start_deg"), bin = g.number("bin_deg");
      if (!start || !bin) g.fail("bearing_deg", "missing (and no start_deg/bin_deg)");
      if (!(*bin > 0)) g.fail("bin_deg", "must be > 0");
      b.emplace();
      for (size_t i = 0; i < r->size(); ++i) b->push_back(*start + (double(i) + 0.5) * *bin);
    }
    if (b->size() != r->size())
      g.fail("range_mm", std::to_string(r->size()) + " values but bearing_deg has " + std::to_string(b->size()));
    p.bearing_deg = *b;
    p.range_mm = *r;
    fr.profile = std::move(p);
  }
  if (f.has("step")) {
    const Fields g{rec["step"], where, "step."};
    if (!rec["step"].is_object()) f.fail("step", "expected an object {height_mm, distance_mm, traversable}");
    StepMeasurement s;
    const auto h = g.number("height_mm"), d = g.number("distance_mm");
    if (!h) g.fail("height_mm", "missing");
    if (!d) g.fail("distance_mm", "missing");
    s.height_mm = *h;
    s.distance_mm = *d;
    if (g.has("traversable")) {
      if (!rec["step"]["traversable"].is_boolean()) g.fail("traversable", "expected true or false");
      s.traversable = rec["step"]["traversable"].get<bool>();
    }
    fr.step = s;
  }
  if (f.has("heading")) {
    const Fields g{rec["heading"], where, "heading."};
    if (!rec["heading"].is_object()) f.fail("heading", "expected an object {heading_deg, confidence}");
    fr.heading_deg = g.number("heading_deg");
    fr.heading_confidence = g.number("confidence").value_or(1);
  }
  if (f.has("targets")) {
    if (!rec["targets"].is_array()) f.fail("targets", "expected an array");
    for (size_t i = 0; i < rec["targets"].size(); ++i) {
      const Fields g{rec["targets"][i], where, "targets[" + std::to_string(i) + "]."};
      if (!rec["targets"][i].is_object()) g.fail("", "expected an object");
      MovingTarget t;
      t.id = g.string("id").value_or(std::to_string(i));
      t.ttc_s = g.number("ttc_s").value_or(0);
      t.distance_mm = g.number("distance_mm");
      t.bearing_deg = g.number("bearing_deg");
      fr.targets.push_back(std::move(t));
    }
  }
  return fr;
}

bool ManeuverOptions::validate(std::string* why) const {
  auto fail = [&](const std::string& w) {
    if (why) *why = w;
    return false;
  };
  if (!(near_mm > 0)) return fail("near_mm: must be > 0");
  if (!(far_mm > near_mm)) return fail("far_mm: must be > near_mm");
  if (!(robot_width_mm > 0)) return fail("robot_width_mm: must be > 0");
  if (!(clearance_mm >= 0)) return fail("clearance_mm: must be >= 0");
  if (!(overshoot_percent >= 0 && overshoot_percent <= 100)) return fail("overshoot_percent: must be in [0, 100]");
  if (windows < 2 || windows % 2) return fail("windows: an even number >= 2");
  if (!(hysteresis >= 0 && hysteresis < 1)) return fail("hysteresis: must be in [0, 1)");
  if (!(hysteresis_deg >= 0)) return fail("hysteresis_deg: must be >= 0");
  if (!(max_step_mm >= 0)) return fail("max_step_mm: must be >= 0");
  if (!(ttc_stop_s >= 0 && ttc_slow_s > ttc_stop_s)) return fail("ttc_slow_s: must be > ttc_stop_s >= 0");
  if (!(half_fov_deg > 0 && half_fov_deg < 90)) return fail("half_fov_deg: must be in (0, 90)");
  if (!(straight_deg >= 0 && straight_deg < half_fov_deg)) return fail("straight_deg: must be in [0, half_fov_deg)");
  if (!(forward_speed >= 0 && forward_speed <= 1)) return fail("forward_speed: must be in [0, 1]");
  if (!(turn_speed >= 0 && turn_speed <= 1)) return fail("turn_speed: must be in [0, 1]");
  return true;
}

json ManeuverOptions::to_json() const { return *this; }

json ManeuverDecision::to_json(const std::string& frame) const {
  json j{{"format", "binocle.maneuver/1"}, {"frame", frame},   {"action", action},
         {"turn_percent", turn_percent},   {"speed", speed},   {"reason", reason}};
  j["nearest"] = nearest_distance_mm ? json{{"distance_mm", *nearest_distance_mm},
                                            {"bearing_deg", nearest_bearing_deg.value_or(0)}}
                                     : json(nullptr);
  if (heading_deg) j["heading_deg"] = *heading_deg;
  if (ttc_s) j["ttc_s"] = *ttc_s;
  return j;
}

double seed_turn_percent(const cv::Rect2d& bbox, int image_width, bool turn_left, double overshoot_percent) {
  const double mid = image_width / 2.0;
  // Turning left away from an obstacle on the right: x_l = its left edge, from the middle.
  // Turning right away from one on the left: x_r = the middle minus its right edge.
  const double x = turn_left ? bbox.x - mid : mid - (bbox.x + bbox.width);
  if (x <= 0) return overshoot_percent;  // the edge overshoots the middle
  return std::min(100.0, x / mid * 100.0);
}

std::optional<double> freest_heading(const RangeProfile& profile, const ManeuverOptions& o, double goal_deg,
                                     double lookahead_mm, int prefer_side, double side_penalty_deg) {
  const double half = o.robot_width_mm / 2 + o.clearance_mm;
  double bmin = kInf, bmax = -kInf;
  std::vector<std::pair<double, double>> pts;  // (bearing rad, range) of near returns
  for (size_t i = 0; i < profile.bearing_deg.size(); ++i) {
    const double b = profile.bearing_deg[i], r = profile.range_mm[i];
    if (!std::isfinite(b)) continue;
    bmin = std::min(bmin, b);
    bmax = std::max(bmax, b);
    if (std::isfinite(r) && r > 0 && r < lookahead_mm) pts.push_back({b * kDeg, r});
  }
  if (!(bmin <= bmax)) return std::nullopt;
  // Search the measured sector only (beyond it nothing is known).
  const double lo = std::max(-o.half_fov_deg, bmin), hi = std::min(o.half_fov_deg, bmax);
  std::optional<double> best;
  double best_cost = kInf;
  auto consider = [&](double theta) {
    if (theta < lo - 1e-9 || theta > hi + 1e-9) return;
    for (const auto& [b, r] : pts) {
      const double a = b - theta * kDeg;
      if (r * std::cos(a) > 0 && r * std::abs(std::sin(a)) < half) return;  // in the robot's corridor
    }
    double cost = std::abs(theta - goal_deg);
    const int side = std::abs(theta) < o.straight_deg ? 0 : (theta < 0 ? -1 : 1);
    if (prefer_side != 0 && side == -prefer_side) cost += side_penalty_deg;
    if (cost < best_cost - 1e-9 || (std::abs(cost - best_cost) <= 1e-9 && best && std::abs(theta) < std::abs(*best))) {
      best_cost = cost;
      best = theta;
    }
  };
  for (double t = std::ceil(lo); t <= hi; t += 1.0) consider(t);
  consider(std::clamp(goal_deg, lo, hi));
  return best;
}

ManeuverPlanner::ManeuverPlanner(ManeuverOptions options) : options_(options) {
  std::string why;
  if (!options_.validate(&why)) throw Error(ExitCode::usage, why);
}

ManeuverDecision ManeuverPlanner::decide(const ObstacleFrame& fr) {
  const ManeuverOptions& o = options_;
  ManeuverDecision d;
  std::vector<const Obstacle*> obs;
  for (const auto& ob : fr.obstacles)
    if (ob.confidence >= o.min_confidence) obs.push_back(&ob);
  const Obstacle* nearest = nullptr;
  for (const Obstacle* ob : obs)
    if (!nearest || ob->distance_mm < nearest->distance_mm) nearest = ob;
  if (nearest) {
    d.nearest_distance_mm = nearest->distance_mm;
    d.nearest_bearing_deg = nearest->bearing_deg;
  }
  auto stop = [&](const std::string& why) {
    d.action = "stop";
    d.turn_percent = 0;
    d.speed = 0;
    d.reason = why;
    return d;
  };

  // Moving obstacles: time to collision.
  double speed_factor = 1.0;
  const MovingTarget* soonest = nullptr;
  for (const auto& t : fr.targets)
    if (t.ttc_s > 0 && (!soonest || t.ttc_s < soonest->ttc_s)) soonest = &t;
  std::string ttc_note;
  if (soonest) {
    d.ttc_s = soonest->ttc_s;
    if (soonest->ttc_s < o.ttc_stop_s)
      return stop(cv::format("moving obstacle %s: time to collision %.2f s < %.2f s", soonest->id.c_str(),
                             soonest->ttc_s, o.ttc_stop_s));
    if (soonest->ttc_s < o.ttc_slow_s) {
      speed_factor = (soonest->ttc_s - o.ttc_stop_s) / (o.ttc_slow_s - o.ttc_stop_s);
      ttc_note = cv::format("; slowed for %s, time to collision %.2f s", soonest->id.c_str(), soonest->ttc_s);
    }
  }

  // Step traversability (laser).
  bool step_blocks = false;
  if (fr.step) {
    step_blocks = (fr.step->traversable && !*fr.step->traversable) || std::abs(fr.step->height_mm) > o.max_step_mm;
    if (step_blocks && fr.step->distance_mm < o.near_mm)
      return stop(cv::format("step of %.0f mm at %.0f mm is not traversable (max %.0f mm)", fr.step->height_mm,
                             fr.step->distance_mm, o.max_step_mm));
  }

  if (nearest && nearest->distance_mm < o.near_mm)
    return stop("obstacle " + nearest->id + " at " + fmt_mm(nearest->distance_mm) + " < near " + fmt_mm(o.near_mm));

  const double step_dist = step_blocks ? fr.step->distance_mm : kInf;
  const double closest = std::min(nearest ? nearest->distance_mm : kInf, step_dist);
  if (!(closest < o.far_mm)) {
    d.action = "forward";
    d.speed = o.forward_speed * speed_factor;
    d.reason = (nearest ? "nearest obstacle at " + fmt_mm(nearest->distance_mm) + " >= far " + fmt_mm(o.far_mm)
                        : std::string("no obstacle")) + ttc_note;
    last_side_ = 0;
    return d;
  }

  // Between near and far: turn (or pass, when the path is clear).
  if (fr.profile && o.use_profile) {
    const double goal = fr.heading_deg && fr.heading_confidence >= o.heading_min_confidence ? *fr.heading_deg : 0.0;
    RangeProfile p = *fr.profile;
    if (step_blocks) {  // a step across the path closes every heading at its distance
      for (double b = -90; b <= 90; b += 0.5) {
        p.bearing_deg.push_back(b);
        p.range_mm.push_back(fr.step->distance_mm / std::max(std::cos(b * kDeg), 1e-3));
      }
    }
    const auto h = freest_heading(p, o, goal, o.far_mm, last_side_, o.hysteresis_deg);
    if (!h) return stop("no heading within ±" + cv::format("%.0f", o.half_fov_deg) + " deg wide enough for " +
                        fmt_mm(o.robot_width_mm + 2 * o.clearance_mm));
    d.heading_deg = *h;
    if (std::abs(*h) < o.straight_deg) {
      d.action = "forward";
      d.speed = o.forward_speed * speed_factor;
      d.reason = cv::format("path %.0f deg is clear past the obstacle at %.0f mm", *h, closest) + ttc_note;
      last_side_ = 0;
      return d;
    }
    const int side = *h < 0 ? -1 : 1;
    d.action = side < 0 ? "left" : "right";
    d.turn_percent = std::min(100.0, std::abs(*h) / o.half_fov_deg * 100.0);
    d.speed = o.turn_speed * speed_factor;
    d.reason = cv::format("freest heading %.0f deg wide enough for the robot (obstacle at %.0f mm)", *h, closest) +
               ttc_note;
    last_side_ = side;
    return d;
  }

  // Seed 002: windows across the image, the freer side wins; percentage by eq. 5/6.
  const int iw = fr.image_width;
  auto box_of = [&](const Obstacle& ob) -> std::optional<cv::Rect2d> {
    if (ob.bbox && iw > 0) return ob.bbox;
    return std::nullopt;
  };
  double free_side[2] = {0, 0};  // left, right
  bool have_windows = iw > 0;
  for (const Obstacle* ob : obs) have_windows &= ob->bbox.has_value();
  if (have_windows) {
    const double ww = double(iw) / o.windows;
    for (int w = 0; w < o.windows; ++w) {
      double clear = step_blocks ? step_dist : kInf;
      for (const Obstacle* ob : obs) {
        const cv::Rect2d& b = *ob->bbox;
        if (ob->distance_mm < o.far_mm && b.x < (w + 1) * ww && b.x + b.width > w * ww)
          clear = std::min(clear, ob->distance_mm);
      }
      free_side[w < o.windows / 2 ? 0 : 1] += std::min(clear, o.far_mm) / o.far_mm / (o.windows / 2);
    }
  } else {
    // Without boxes: each side by its nearest obstacle, bearing < 0 left.
    double clear[2] = {o.far_mm, o.far_mm};
    for (const Obstacle* ob : obs) {
      const int s = ob->bearing_deg < 0 ? 0 : 1;
      clear[s] = std::min(clear[s], ob->distance_mm);
    }
    for (int s = 0; s < 2; ++s) free_side[s] = clear[s] / o.far_mm;
  }
  // Away from the nearest obstacle (from its box centre or its bearing) unless the other side
  // is freer; hysteresis keeps the previous side on unclear evidence.
  int away = -1;  // turn left by default (obstacle on the right, or a step straight ahead)
  if (nearest && nearest->distance_mm <= step_dist) {
    const auto b = box_of(*nearest);
    const double offset = b ? (b->x + b->width / 2) - iw / 2.0 : nearest->bearing_deg;
    away = offset >= 0 ? -1 : 1;
  }
  int side = away;
  const double margin = 1e-9;
  if (free_side[0] > free_side[1] + margin) side = -1;
  if (free_side[1] > free_side[0] + margin) side = 1;
  if (last_side_ != 0 && side != last_side_) {
    // The evidence for switching: how much freer the new side is or, on a tie, how far the
    // obstacle's centre has moved across the middle (fraction of the half image / half FOV).
    double gain = free_side[side < 0 ? 0 : 1] - free_side[last_side_ < 0 ? 0 : 1];
    if (std::abs(gain) <= margin && nearest) {
      const auto b = box_of(*nearest);
      gain = b ? std::abs((b->x + b->width / 2) - iw / 2.0) / (iw / 2.0)
               : std::abs(nearest->bearing_deg) / o.half_fov_deg;
    }
    if (gain <= o.hysteresis && o.hysteresis > 0) side = last_side_;
  }
  const bool left = side < 0;
  double percent = o.overshoot_percent;
  std::string how = "overshoots the middle";
  if (nearest && nearest->distance_mm <= step_dist) {
    if (const auto b = box_of(*nearest)) {
      percent = seed_turn_percent(*b, iw, left, o.overshoot_percent);
      const double x = left ? b->x - iw / 2.0 : iw / 2.0 - (b->x + b->width);
      if (x > 0) how = cv::format(left ? "a_l = x_l / (I_w/2) = %.1f%%" : "a_r = x_r / (I_w/2) = %.1f%%", percent);
    } else {
      // No box: the obstacle's near edge as an angle from the axis, over the half field of view.
      const double half_deg = std::atan2(nearest->width_mm / 2, std::max(nearest->distance_mm, 1.0)) / kDeg;
      const double edge = left ? nearest->bearing_deg - half_deg : -nearest->bearing_deg - half_deg;
      if (edge > 0) {
        percent = std::min(100.0, edge / o.half_fov_deg * 100.0);
        how = cv::format("edge %.1f deg off axis", edge);
      }
    }
  } else {
    how = "step across the path";
  }
  d.action = left ? "left" : "right";
  d.turn_percent = percent;
  d.speed = o.turn_speed * speed_factor;
  d.reason = cv::format("obstacle at %.0f mm between near %.0f and far %.0f mm; %s side freer (%.2f vs %.2f); %s",
                        closest, o.near_mm, o.far_mm, left ? "left" : "right", free_side[left ? 0 : 1],
                        free_side[left ? 1 : 0], how.c_str()) +
             ttc_note;
  last_side_ = side;
  return d;
}

int decide_records(const ManeuverOptions& options, const std::string& input, const std::string& output) {
  ManeuverPlanner planner(options);
  JsonLinesReader in(input);
  JsonLinesWriter out(output);
  int n = 0;
  std::map<std::string, int> counts;
  while (auto rec = in.next()) {
    if (interrupted()) break;
    const ObstacleFrame fr = parse_obstacle_frame(*rec, in.name() + ": line " + std::to_string(in.line_number()));
    const ManeuverDecision d = planner.decide(fr);
    json j = d.to_json(fr.frame.empty() ? std::to_string(n) : fr.frame);
    if (n == 0) j["meta"] = meta_json({input});
    out.write(j);
    ++counts[d.action];
    ++n;
  }
  out.close();
  spdlog::info("{} frames: {} forward, {} left, {} right, {} stop", n, counts["forward"], counts["left"],
               counts["right"], counts["stop"]);
  return n;
}

}  // namespace binocle
