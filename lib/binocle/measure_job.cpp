#include "binocle/measure_job.hpp"

#include <spdlog/spdlog.h>

#include "binocle/error.hpp"
#include "binocle/inputs.hpp"
#include "binocle/interrupt.hpp"
#include "binocle/rig.hpp"
#include "binocle/run_context.hpp"

namespace binocle::measure {

bool Options::validate(std::string* why) const {
  return obstacles.validate(why) && laser.validate(why) && scanner.validate(why) && jamb_image.validate(why);
}

json run_disparity(const Options& a, const std::string& disp_path, const std::string& rig_path,
                   const std::string& left_path, const std::string& right_path, const std::string& overlay,
                   const std::string& grid, bool left_for_widths) {
  if (rig_path.empty()) throw Error(ExitCode::usage, "a disparity map needs --rig (or a `rig` field in the record)");
  const Rig rig = load_rig(rig_path);
  const cv::Mat disp = read_disparity(disp_path);
  obstacles::check_inputs(disp, rig, disp_path, rig_path);
  obstacles::DepthFunction depth;
  if (!a.depth_model.empty()) depth = obstacles::load_depth_function(a.depth_model);
  // --left (rectified) places the widths' silhouette edges; so does a record's `left` when the record
  // came through binocle-rectify (`left_raw` set), else it is only drawn on (it may be the raw image).
  cv::Mat left;
  const auto check_image = [&](const cv::Mat& img, const std::string& path, const std::string& which) {
    check_size(img.size(), disp.size(), path, "the disparity is", "give the " + which + " image rectified with this rig",
               which + " image");
  };
  if (!left_path.empty() && (left_for_widths || !overlay.empty())) left = read_image(left_path);
  if (left_for_widths && !left.empty()) check_image(left, left_path, "left");
  cv::Mat right;
  if (left_for_widths && !right_path.empty()) {
    right = read_image(right_path);
    check_image(right, right_path, "right");
  }
  const obstacles::Result res =
      obstacles::detect(disp, rig, a.obstacles, depth, left_for_widths ? left : cv::Mat(), right);
  spdlog::info("{}: {} obstacles, floor {}", disp_path, res.obstacles.size(), res.floor_source);
  json out = res.to_json();
  out["depth_source"] = a.depth_model.empty() ? "rig_q" : "depth_model";
  out["grid"] = {{"cell_mm", a.obstacles.grid_cell_mm}, {"width_mm", a.obstacles.grid_width_mm}, {"depth_mm", a.obstacles.grid_depth_mm}};
  OutputBatch outputs;  // the grid and the overlay: both or neither
  if (!grid.empty()) {
    write_image(grid, res.grid);
    out["grid"]["path"] = grid;
  }
  if (!overlay.empty()) {
    write_image(overlay, obstacles::draw_overlay(left, disp, res));
    out["overlay"] = overlay;
  }
  outputs.commit();
  return out;
}

json run_points(const Options& a, const json& record, const std::string& name, const std::string& rig_path,
               const std::string& image_path, bool allow_empty) {
  // A mono binocle-stripes record (seed 004's fixed lasers): obstacles are displacements of each
  // laser line from its face.
  if (record.is_object() && record.value("mode", "") == "mono" && !a.no_scanner) {
    std::optional<obstacles::Plane> floor;
    if (!rig_path.empty()) floor = obstacles::floor_from_mount(load_rig(rig_path));
    const laser::ScanResult s =
        laser::analyze_scanner(laser::scan_stripes_from_json(record, name), laser::planes_from_json(record, name), floor, a.scanner);
    spdlog::info("{}: mono scanner, {} faces, {} obstacles", name, s.faces.size(), s.obstacles.size());
    json out = s.to_json();
    json scanner{{"faces", std::move(out["faces"])}, {"options", a.scanner.to_json()}};
    return {{"analysis", "scanner"}, {"scanner", std::move(scanner)}, {"obstacles", std::move(out["obstacles"])},
            {"door", nullptr}, {"step", nullptr}};
  }
  std::optional<obstacles::Plane> prior;
  if (!rig_path.empty()) prior = obstacles::floor_from_mount(load_rig(rig_path));
  // In a stream, a frame without laser points is an empty result (binocle-stripes: no stripe is
  // valid); a points file without points is bad input.
  const bool empty = allow_empty && record.contains("points3d") && record["points3d"].is_array() && record["points3d"].empty();
  const auto pts = empty ? std::vector<laser::LaserPoint>{} : laser::points_from_json(record, name);
  laser::Result res = laser::analyze(pts, a.laser, prior);
  if (empty) return res.to_json();
  if (!image_path.empty()) {
    if (rig_path.empty()) throw Error(ExitCode::usage, "--image needs --rig (to rectify the image and place the floor)");
    const Rig rig = load_rig(rig_path);
    const cv::Mat img = read_image(image_path);
    const cv::Mat right = a.right_image.empty() ? cv::Mat() : read_image(a.right_image);
    try {
      laser::measure_jambs(res, img, rig, a.jamb_image, false, right);
    } catch (const Error& e) {
      if (e.code() != ExitCode::bad_input) throw;
      throw_bad_input(a.right_image.empty() ? image_path : image_path + " / " + a.right_image, e.what());
    }
  }
  json out = res.to_json();
  out["analysis"] = "stripes";
  return out;
}

namespace {

// Pipeline mode: records in, the same records with our fields added out.
void run_records(const Options& o, const Paths& p) {
  InputOptions io;
  io.rig = p.rig;
  io.need_left = false;
  Inputs in = open_inputs({"-"}, io);
  JsonLinesWriter out(p.output);
  while (auto f = in.next()) {
    if (interrupted()) break;
    PipelineRecord r{f->record};
    const std::string rig = f->rig.string();
    json res;
    if (r.has("points3d")) {
      res = run_points(o, r.j, f->where, rig, p.image, true);
      res["format"] = "binocle.laser_obstacles/1";
    } else if (r.has("disparity")) {
      // binocle-rectify's records (`left_raw` set) carry the rectified pair: widths from both.
      const bool rectified = r.has("left") && r.has("left_raw");
      // --overlay / --grid are directories here: one PNG per record, named by its frame.
      const auto png_in = [&](const std::string& dir) {
        return dir.empty() ? std::string() : file_in_dir(dir, f->name, ".png", f->where).string();
      };
      res = run_disparity(o, r.str("disparity"), rig, r.has("left") ? r.str("left") : p.left,
                          rectified && r.has("right") ? r.str("right") : "", png_in(p.overlay), png_in(p.grid),
                          rectified);
      res["format"] = "binocle.obstacles/1";
    } else {
      throw_bad_input(f->where, "record has no `disparity` or `points3d`");
    }
    // Our fields (and our format) replace the producer's; the rest passes through.
    for (auto& [k, v] : res.items()) r.j[k] = v;
    r.j["measure_meta"] = meta_json();
    out.write(r.j);
  }
  out.close();
}

}  // namespace

void run(const Options& o, const Paths& p) {
  if (p.input == "-") return run_records(o, p);
  json res;
  std::vector<std::string> inputs;
  if (!p.points.empty()) {
    const json rec = read_json(p.points);
    res = json{{"format", "binocle.laser_obstacles/1"}, {"points", p.points}};
    res.update(run_points(o, rec, p.points, p.rig, p.image));
    inputs = {p.points};
    if (!p.image.empty()) inputs.push_back(p.image);
    if (!o.right_image.empty()) inputs.push_back(o.right_image);
  } else {
    const json r = run_disparity(o, p.input, p.rig, p.left, p.right, p.overlay, p.grid, true);
    res = json{{"format", "binocle.obstacles/1"}, {"disparity", p.input}};
    res.update(r);
    inputs = {p.input};
  }
  if (!p.rig.empty()) inputs.push_back(p.rig);
  if (!o.depth_model.empty()) inputs.push_back(o.depth_model);
  res["meta"] = meta_json(inputs);
  write_json(p.output, res);
}

}  // namespace binocle::measure
