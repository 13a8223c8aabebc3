#include "binocle/stripes_job.hpp"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include "binocle/error.hpp"
#include "binocle/inputs.hpp"
#include "binocle/interrupt.hpp"
#include "binocle/run_context.hpp"

namespace binocle {
namespace {

std::string size_str(const cv::Mat& m) { return std::to_string(m.cols) + "x" + std::to_string(m.rows); }

cv::Mat side_by_side(const cv::Mat& a, const cv::Mat& b) {
  if (b.empty()) return a;
  cv::Mat out;
  cv::hconcat(a, b, out);
  return out;
}

StripeSet extract(const cv::Mat& img, const cv::Mat& off, const StripeOptions& o, bool stereo, const std::string& name,
                  const std::string& off_name) {
  if (!off.empty() && (off.size() != img.size() || off.type() != img.type()))
    throw_bad_input(off_name, "is " + size_str(off) + " but " + name + " is " + size_str(img) +
                                  " (a laser-off frame must match its image)");
  StripeOptions eff = o;
  if (eff.refit_narrow < 0) eff.refit_narrow = stereo ? 1 : 0;
  if (stereo) eff.end_edge_px = 0;  // stripe ends serve mono triangulation only: no off-image edge search
  // Auto hysteresis: stereo pairs with laser-off frames (whose response is the laser light alone).
  if (eff.hysteresis < 0) eff.hysteresis = stereo && !off.empty() ? 1 : 0;
  if (eff.noise_contrast < 0) eff.noise_contrast = stereo && !off.empty() ? 8.0 : 0.0;
  // With a laser-off frame: stereo measures the centres on the ratio (the albedo of a textured
  // surface cancels; corridor_door_near 0.27 mm against 0.56 mm with difference), mono keeps the
  // difference its obstacle widths were measured with.
  if (!off.empty() && (o.segmentation == Segmentation::brightness || o.segmentation == Segmentation::automatic))
    eff.segmentation = stereo ? Segmentation::ratio : Segmentation::difference;
  if (off.empty() && (o.segmentation == Segmentation::difference || o.segmentation == Segmentation::ratio))
    throw_bad_input(name, to_string(o.segmentation) + " segmentation needs its laser-off frame");
  try {
    return extract_stripes(img, off, eff);
  } catch (const Error& e) {
    throw_bad_input(name, e.what());
  }
}

}  // namespace

bool StripesJobOptions::validate(std::string* why) const {
  return stripes.validate(why) && stereo.validate(why) && mono.validate(why);
}

json to_json(const StripesJobOptions& o) {
  return json{{"stripes", to_json(o.stripes)},
              {"stereo",
               {{"min_disparity_px", o.stereo.min_disparity_px},
                {"max_disparity_px", o.stereo.max_disparity_px},
                {"min_row_slope", o.stereo.min_row_slope},
                {"max_jump_px", o.stereo.max_jump_px},
                {"smooth_half_px", o.stereo.smooth_half_px},
                {"smooth_rows", o.stereo.smooth_rows},
                {"max_turn_deg", o.stereo.max_turn_deg},
                {"plane_check_px", o.stereo.plane_check_px},
                {"plane_filter", o.stereo.plane_filter},
                {"plane_fuse", o.stereo.plane_fuse},
                {"plane_only", o.stereo.plane_only},
                {"plane_agree_px", o.stereo.plane_agree_px},
                {"diagonal_deg", o.stereo.diagonal_deg}}},
              {"mono", {{"min_range_mm", o.mono.min_range_mm}, {"max_range_mm", o.mono.max_range_mm}}},
              {"rectified", o.rectified}};
}

void from_json(const json& j, StripesJobOptions& o, const std::string& name) {
  if (!j.is_object()) throw_bad_input(name, "options must be a JSON object");
  auto get = [&](const json& obj, const char* key, auto& field) {
    if (!obj.contains(key)) return;
    try {
      obj.at(key).get_to(field);
    } catch (const json::exception&) {
      throw_bad_input(name, std::string("bad value for '") + key + "'");
    }
  };
  if (j.contains("stripes")) from_json(j["stripes"], o.stripes, name);
  if (j.contains("stereo")) {
    const json& s = j["stereo"];
    get(s, "min_disparity_px", o.stereo.min_disparity_px);
    get(s, "max_disparity_px", o.stereo.max_disparity_px);
    get(s, "min_row_slope", o.stereo.min_row_slope);
    get(s, "max_jump_px", o.stereo.max_jump_px);
    get(s, "smooth_half_px", o.stereo.smooth_half_px);
    get(s, "smooth_rows", o.stereo.smooth_rows);
    get(s, "max_turn_deg", o.stereo.max_turn_deg);
    get(s, "plane_check_px", o.stereo.plane_check_px);
    get(s, "plane_filter", o.stereo.plane_filter);
    get(s, "plane_fuse", o.stereo.plane_fuse);
    get(s, "plane_only", o.stereo.plane_only);
    get(s, "plane_agree_px", o.stereo.plane_agree_px);
    get(s, "diagonal_deg", o.stereo.diagonal_deg);
  }
  if (j.contains("mono")) {
    get(j["mono"], "min_range_mm", o.mono.min_range_mm);
    get(j["mono"], "max_range_mm", o.mono.max_range_mm);
  }
  get(j, "rectified", o.rectified);
}

std::vector<cv::Vec4d> planes_from_record(const json& record, const std::string& where) {
  std::vector<cv::Vec4d> out;
  if (!record.is_object() || !record.contains("lasers") || !record["lasers"].is_array()) return out;
  const json& lasers = record["lasers"];
  for (size_t i = 0; i < lasers.size(); ++i) {
    const json& l = lasers[i];
    if (!l.is_object() || (l.contains("on") && l["on"].is_boolean() && !l["on"].get<bool>())) continue;
    if (!l.contains("plane") || !l["plane"].is_array() || l["plane"].size() != 4) continue;
    const std::string field = "lasers[" + std::to_string(i) + "].plane";
    cv::Vec4d p;
    for (int k = 0; k < 4; ++k) {
      const json& v = l["plane"][size_t(k)];
      if (!v.is_number() || !std::isfinite(v.get<double>()))
        throw_bad_input(where, "field '" + field + "' must hold four finite numbers");
      p[k] = v.get<double>();
    }
    if (std::hypot(p[0], p[1], p[2]) < 1e-9) throw_bad_input(where, "field '" + field + "' has a zero normal");
    out.push_back(p);
  }
  return out;
}

StripesFrameResult run_stripes_frame(const Rig* rig, const StripesFrame& f, const StripesJobOptions& o) {
  std::string why;
  if (!o.validate(&why)) throw_bad_input("", "options: " + why);
  if (f.left.empty()) throw_bad_input(f.left_path, "empty image");
  StripesFrameResult res;
  res.is_stereo = !f.right.empty();
  json rec = json::object();
  rec["format"] = "binocle.stripes/1";
  if (!f.name.empty()) rec["frame"] = f.name;

  if (res.is_stereo) {
    if (f.right.size() != f.left.size())
      throw_bad_input(f.right_path, "is " + size_str(f.right) + " but " + f.left_path + " is " + size_str(f.left) +
                                        " (a stereo pair must have one size)");
    if (!rig) throw_bad_input(f.left_path, "a stereo pair needs a rig (--rig rig.yaml)");
    if (!rig->has_rectification())
      throw_bad_input(f.left_path, std::string(o.rectified ? "rectified" : "raw") +
                                       " stereo images need a rig with rectification (R1, R2, P1, P2, Q); "
                                       "run binocle-calibrate stereo or binocle-rectify first");
    if (rig->image_size != f.left.size())
      throw_bad_input(f.left_path, "is " + size_str(f.left) + " but the rig says " +
                                       std::to_string(rig->image_size.width) + "x" +
                                       std::to_string(rig->image_size.height));
  } else {
    if (!rig) throw_bad_input(f.left_path, "mono triangulation needs a rig with laser_planes (--rig rig.yaml)");
    if (rig->image_size != f.left.size())
      throw_bad_input(f.left_path, "is " + size_str(f.left) + " but the rig says " +
                                       std::to_string(rig->image_size.width) + "x" +
                                       std::to_string(rig->image_size.height));
    if (f.planes.empty() && rig->laser_planes.empty())
      throw_bad_input(f.left_path, "no laser plane: the rig has no laser_planes (run binocle-calibrate laser)");
  }

  res.left = extract(f.left, f.left_off, o.stripes, res.is_stereo, f.left_path, "left laser-off frame");
  json stripes = to_json(res.left, "left");
  if (res.is_stereo) {
    res.right = extract(f.right, f.right_off, o.stripes, true, f.right_path, "right laser-off frame");
    const json r = to_json(res.right, "right");
    for (const auto& s : r["stripes"]) stripes["stripes"].push_back(s);
    for (const auto& s : r["crossings"]) stripes["crossings"].push_back(s);
    const StripeSet lr = o.rectified ? res.left : rectify_stripes(*rig, false, res.left);
    const StripeSet rr = o.rectified ? res.right : rectify_stripes(*rig, true, res.right);
    // Laser planes (the frame's, else the rig's) resolve stripes that run along the rectified rows.
    const auto planes_cam = f.planes.empty() ? planes_from_mat(rig->laser_planes) : f.planes;
    StereoMatchOptions so = o.stereo;
    if (so.plane_only < 0) so.plane_only = !f.left_off.empty() && !f.right_off.empty() ? 1 : 0;
    // Issue 21's second-pass steps were measured on pairs with laser-off frames (planes as
    // calibrated); the live door loop (colour segmentation, servo-steered planes known roughly)
    // lost its step and jamb figures with them (test_live_sim): off without laser-off frames.
    if (f.left_off.empty() || f.right_off.empty()) so.smooth_rows = false, so.plane_fuse = false, so.max_turn_deg = 0;
    res.stereo = match_stereo(lr, rr, rig->Q, so, planes_to_rectified(*rig, planes_cam));
    json pairs = json::array();
    for (const auto& p : res.stereo.pairs)
      pairs.push_back({p.left.x, p.left.y, p.right.x, p.right.y, p.left_id, p.right_id});
    rec["mode"] = "stereo";
    rec["points3d_frame"] = "left_rectified";
    rec["stripes"] = std::move(stripes["stripes"]);
    rec["crossings"] = std::move(stripes["crossings"]);
    rec["pairs"] = std::move(pairs);
    rec["flat_unmatched"] = res.stereo.flat_unmatched;
    rec["plane_only"] = std::count(res.stereo.from_plane.begin(), res.stereo.from_plane.end(), char(2));
  } else {
    const auto planes = f.planes.empty() ? planes_from_mat(rig->laser_planes) : f.planes;
    res.mono = triangulate_mono(rig->left, rig->model, res.left, planes, o.mono);
    rec["mode"] = "mono";
    rec["points3d_frame"] = "left_camera";
    json lp = json::array();  // the planes the stripes' `laser` indices refer to
    for (const auto& p : planes) lp.push_back({p[0], p[1], p[2], p[3]});
    rec["laser_planes"] = std::move(lp);
    rec["stripes"] = std::move(stripes["stripes"]);
    rec["crossings"] = std::move(stripes["crossings"]);
    for (size_t i = 0; i < res.mono.plane_of_stripe.size(); ++i) {
      rec["stripes"][i]["laser"] = res.mono.plane_of_stripe[i] >= 0 ? json(res.mono.plane_of_stripe[i]) : json();
      json ends = json::array();
      for (const auto& e : res.mono.stripe_ends[i])
        ends.push_back(std::isfinite(e.x) ? json{e.x, e.y, e.z} : json());
      rec["stripes"][i]["ends3d"] = std::move(ends);
    }
  }
  const auto& pts = res.is_stereo ? res.stereo.points3d : res.mono.points3d;
  json p3 = json::array();
  for (const auto& p : pts) {
    p3.push_back({p[0], p[1], p[2], int(p[3])});
    res.cloud.points.emplace_back(float(p[0]), float(p[1]), float(p[2]));
  }
  rec["points3d"] = std::move(p3);
  rec["threshold"] = res.left.threshold_used;
  // What the segmentation was (auto resolves per image) and, for chroma, the laser colour it estimated.
  auto seg = [](const StripeSet& s) {
    json j{{"method", to_string(s.segmentation_used)}};
    if (s.segmentation_used == Segmentation::chroma) j["laser_bgr"] = {s.laser_bgr[0], s.laser_bgr[1], s.laser_bgr[2]};
    return j;
  };
  rec["segmentation"] = {{"left", seg(res.left)}};
  if (res.is_stereo) rec["segmentation"]["right"] = seg(res.right);
  res.record = std::move(rec);
  res.overlay = side_by_side(draw_stripes(f.left, res.left), res.is_stereo ? draw_stripes(f.right, res.right) : cv::Mat());
  return res;
}

void run_stripes(const StripesJobOptions& o, const StripesPaths& p) {
  InputOptions io;
  io.rig = p.rig;
  io.left_off = p.left_off;
  io.right_off = p.right_off;
  Inputs frames = open_inputs(p.inputs, io);
  const bool sequence = frames.sequence() || frames.size() != 1;
  if (sequence) {
    if (!p.ply.empty()) fs::create_directories(p.ply);
    if (!p.overlay.empty()) fs::create_directories(p.overlay);
  }
  RigCache rigs;
  JsonLinesWriter out(p.output);
  size_t done = 0;
  Progress progress("stripes", frames.size());
  while (auto j = frames.next()) {
    if (interrupted()) break;
    StripesFrame f;
    f.name = j->name;
    f.left_path = j->left.string();
    f.right_path = j->right.string();
    f.left = read_image(j->left, 1 /* colour */);
    if (!j->right.empty()) f.right = read_image(j->right, 1);
    if (!j->left_off.empty()) f.left_off = read_image(j->left_off, 1);
    if (!j->right_off.empty()) f.right_off = read_image(j->right_off, 1);
    f.planes = planes_from_record(j->record, "record of frame " + j->name);
    auto jo = o;
    // a binocle-rectify record (it has `left_raw`): the pair is rectified already
    const PipelineRecord pr{j->record};
    jo.rectified = o.rectified || (frames.kind() == Inputs::Kind::records && pr.has("left_raw") && !j->right.empty());
    StripesFrameResult r = run_stripes_frame(rigs.find(j->rig), f, jo);
    json rec = j->record.is_object() ? j->record : json::object();
    for (auto& [k, v] : r.record.items()) rec[k] = v;
    rec["left"] = j->left.string();
    if (!j->right.empty()) rec["right"] = j->right.string();
    if (!j->rig.empty()) rec["rig"] = j->rig.string();
    std::vector<std::string> ins{j->left.string()};
    if (!j->right.empty()) ins.push_back(j->right.string());
    if (!j->rig.empty()) ins.push_back(j->rig.string());
    OutputBatch outputs;  // this frame's PLY and overlay: both or neither
    if (!p.ply.empty()) {
      const fs::path path = sequence ? file_in_dir(p.ply, j->name, ".ply", "frame " + j->name) : fs::path(p.ply);
      write_ply(path, r.cloud, provenance().to_line());
      rec["ply"] = path.string();
    }
    if (!p.overlay.empty()) {
      const fs::path path = sequence ? file_in_dir(p.overlay, j->name, ".png", "frame " + j->name) : fs::path(p.overlay);
      write_image(path, r.overlay);
      rec["overlay"] = path.string();
    }
    outputs.commit();
    rec["meta"] = meta_json(ins);
    spdlog::debug("{}: {} stripes, {} points", j->name, rec["stripes"].size(), rec["points3d"].size());
    out.write(rec);
    ++done;
    if (frames.kind() != Inputs::Kind::records) progress.tick();
  }
  out.close();
  spdlog::debug("{} frame(s)", done);
}

}  // namespace binocle
