// binocle-measure: obstacles from a disparity map (seeds 001, 002) or laser points (seeds 000, 004).
#include <iostream>

#include <CLI/CLI.hpp>
#include <spdlog/spdlog.h>

#include "common/tool.hpp"
#include "binocle/dataset.hpp"
#include "binocle/error.hpp"
#include "binocle/jamb_edges.hpp"
#include "binocle/laser_measure.hpp"
#include "binocle/laser_scanner.hpp"
#include "binocle/obstacles.hpp"
#include "binocle/rig.hpp"

using namespace binocle;

namespace {

struct Args {
  std::string input;        // DISP.pfm | DISP.png | "-"
  std::string points;       // laser mode
  std::string rig, left, depth_model, output = "-", overlay, grid;
  std::string right;        // disparity mode: the rectified right image (with --left)
  std::string image;        // laser mode: the left image the stripes came from (jamb edges)
  std::string right_image;  // and optionally the right one (both cameras' edges)
  laser::JambImageOptions jopt;
  bool dump_config = false;
  obstacles::Options opt;
  laser::Options lopt;
  laser::ScannerOptions sopt;
  bool no_scanner = false;
};

json run_disparity(const Args& a, const std::string& disp_path, const std::string& rig_path,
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
  const auto check_size = [&](const cv::Mat& img, const std::string& path, const std::string& which) {
    if (img.size() != disp.size())
      throw_bad_input(path, which + " image is " + std::to_string(img.cols) + "x" + std::to_string(img.rows) +
                                " but the disparity is " + std::to_string(disp.cols) + "x" + std::to_string(disp.rows) +
                                " (give the " + which + " image rectified with this rig)");
  };
  if (!left_path.empty() && (left_for_widths || !overlay.empty())) left = read_image(left_path);
  if (left_for_widths && !left.empty()) check_size(left, left_path, "left");
  cv::Mat right;
  if (left_for_widths && !right_path.empty()) {
    right = read_image(right_path);
    check_size(right, right_path, "right");
  }
  const obstacles::Result res =
      obstacles::detect(disp, rig, a.opt, depth, left_for_widths ? left : cv::Mat(), right);
  spdlog::info("{}: {} obstacles, floor {}", disp_path, res.obstacles.size(), res.floor_source);
  json out = res.to_json();
  out["depth_source"] = a.depth_model.empty() ? "rig_q" : "depth_model";
  out["grid"] = {{"cell_mm", a.opt.grid_cell_mm}, {"width_mm", a.opt.grid_width_mm}, {"depth_mm", a.opt.grid_depth_mm}};
  if (!grid.empty()) {
    write_image(grid, res.grid);
    out["grid"]["path"] = grid;
  }
  if (!overlay.empty()) {
    write_image(overlay, obstacles::draw_overlay(left, disp, res));
    out["overlay"] = overlay;
  }
  return out;
}

json run_points(const Args& a, const json& record, const std::string& name, const std::string& rig_path,
               const std::string& image_path, bool allow_empty = false) {
  // A mono binocle-stripes record (seed 004's fixed lasers): obstacles are displacements of each
  // laser line from its face.
  if (record.is_object() && record.value("mode", "") == "mono" && !a.no_scanner) {
    std::optional<obstacles::Plane> floor;
    if (!rig_path.empty()) floor = obstacles::floor_from_mount(load_rig(rig_path));
    const laser::ScanResult s =
        laser::analyze_scanner(laser::scan_stripes_from_json(record, name), laser::planes_from_json(record, name), floor, a.sopt);
    spdlog::info("{}: mono scanner, {} faces, {} obstacles", name, s.faces.size(), s.obstacles.size());
    json out = s.to_json();
    json scanner{{"faces", std::move(out["faces"])}, {"options", a.sopt.to_json()}};
    return {{"analysis", "scanner"}, {"scanner", std::move(scanner)}, {"obstacles", std::move(out["obstacles"])},
            {"door", nullptr}, {"step", nullptr}};
  }
  std::optional<obstacles::Plane> prior;
  if (!rig_path.empty()) prior = obstacles::floor_from_mount(load_rig(rig_path));
  // In a stream, a frame without laser points is an empty result (binocle-stripes: no stripe is
  // valid); a points file without points is bad input.
  const bool empty = allow_empty && record.contains("points3d") && record["points3d"].is_array() && record["points3d"].empty();
  const auto pts = empty ? std::vector<laser::LaserPoint>{} : laser::points_from_json(record, name);
  laser::Result res = laser::analyze(pts, a.lopt, prior);
  if (empty) return res.to_json();
  if (!image_path.empty()) {
    if (rig_path.empty()) throw Error(ExitCode::usage, "--image needs --rig (to rectify the image and place the floor)");
    const Rig rig = load_rig(rig_path);
    const cv::Mat img = read_image(image_path);
    const cv::Mat right = a.right_image.empty() ? cv::Mat() : read_image(a.right_image);
    try {
      laser::measure_jambs(res, img, rig, a.jopt, false, right);
    } catch (const Error& e) {
      if (e.code() != ExitCode::bad_input) throw;
      throw_bad_input(a.right_image.empty() ? image_path : image_path + " / " + a.right_image, e.what());
    }
  }
  json out = res.to_json();
  out["analysis"] = "stripes";
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "Detects, locates and measures obstacles from a rectified disparity map (floor plane, 3D\n"
      "clusters, holes, polar range profile, occupancy grid) or from laser 3D points (stripe\n"
      "discontinuities, obstacle clusters, door jambs, doorsteps). stdout: one JSON record\n"
      "(format binocle.obstacles/1 or binocle.laser_obstacles/1), or JSON Lines with `-`.\n\n"
      "Examples:\n"
      "  binocle-measure disp.pfm --rig rig.yaml --left left.png -o obstacles.json \\\n"
      "      --overlay overlay.png --grid grid.png\n"
      "  binocle-measure disp.pfm --rig rig.yaml --left left_rect.png --right right_rect.png -o obstacles.json\n"
      "  binocle-measure --points stripes.json --rig rig.yaml --max-step 40 -o door.json\n"
      "  binocle-measure --points stripes.json --rig rig.yaml --image left_off.png -o door.json\n"
      "      (jamb thickness from the inner faces' edges in the raw left image; jamb_method: image)\n"
      "  binocle-disparity data/ | binocle-measure - > records.jsonl\n",
      "binocle-measure"};
  Args a;
  app.add_option("input", a.input, "Disparity map (.pfm, KITTI .png) or - for JSON Lines records on stdin");
  app.add_option("--points", a.points, "Laser points JSON ({\"points3d\": [[X,Y,Z,stripe],...]}, mm)");
  app.add_option("--rig", a.rig, "Rig YAML (needs Q for disparity; mount_* seed the floor)");
  app.add_option("--left", a.left, "Rectified left image: widths' silhouette edges, and the overlay");
  app.add_option("--right", a.right,
                 "With --left: the rectified right image; a left edge's occluding contour is triangulated "
                 "from both images (widths)");
  app.add_option("--image", a.image,
                 "Laser mode: the raw left image of the stripes' pose (laser-off best; of BGR only blue + green "
                 "are used); measures the door jambs' thickness from their inner faces' edges (needs --rig)");
  app.add_option("--right-image", a.right_image,
                 "With --image: the right image of the same pose; the jamb edges are fitted in both and the "
                 "two cameras' thicknesses combined (jamb_edges gain thickness_left/right_mm, thickness_stereo_mm)");
  app.add_flag("--image-rectified", a.jopt.rectified, "--image (and --right-image) already rectified with the rig");
  app.add_option("--jamb-max-thickness", a.jopt.max_thickness_mm, "Jamb edges: back edge searched up to this, mm")
      ->capture_default_str();
  app.add_option("--jamb-min-rows", a.jopt.min_rows, "Jamb edges: image rows needed per jamb")->capture_default_str();
  app.add_flag("--jamb-front-stereo", a.jopt.front_from_stereo,
               "Jamb edges (with --right-image): the front plane through the corners triangulated from both images");
  app.add_flag("!--jamb-left-only", a.jopt.combine_right,
               "Jamb edges (with --right-image): the thickness from the left image's back edges alone");
  app.add_option("--depth-model", a.depth_model,
                 "Depth model Z(d) instead of the rig's Q (binocle-fitdepth's model.yaml, binocle.depth_model/1)");
  app.add_option("-o,--output", a.output, "Output JSON (- = stdout)");
  app.add_option("--overlay", a.overlay, "Overlay PNG: boxes and distances on --left");
  app.add_option("--grid", a.grid, "Top-down occupancy grid PNG (0 occupied, 255 free, 128 unknown)");
  app.add_option("--method", a.opt.method, "clusters (3D) | layers (seed 001 depth layers)")->capture_default_str();
  app.add_option("--step", a.opt.step_px, "Process every n-th pixel")->capture_default_str();
  app.add_option("--max-range", a.opt.max_range_mm, "Ignore points farther than this, mm")->capture_default_str();
  app.add_option("--min-height", a.opt.min_height_mm, "Drop obstacles lower than this, mm")->capture_default_str();
  app.add_option("--noise", a.opt.disparity_noise_px, "Disparity noise, px (1 sigma)")->capture_default_str();
  app.add_option("--cell", a.opt.grid_cell_mm, "Occupancy grid cell, mm")->capture_default_str();
  app.add_flag("--missing-floor-negative", a.opt.missing_floor_is_negative,
               "Invalid pixels where the floor should be seen are negative obstacles");
  app.add_option("--seed", a.opt.seed, "RANSAC seed")->capture_default_str();
  app.add_option("--floor-score", a.opt.floor_score,
                 "Floor RANSAC score: band (mm band around the plane) | disparity (within 3 noise of its disparity)")
      ->capture_default_str()
      ->check(CLI::IsMember({"band", "disparity"}));
  app.add_option("--negative-sigmas", a.opt.negative_sigmas,
                 "Hole evidence also below the floor by this many of a point's own height sigmas (0 = off)")
      ->capture_default_str();
  app.add_option("--hole-median-rows", a.opt.hole_median_rows,
                 "Hole evidence only where the median over +-rows of its column is evidence too (0 = off)")
      ->capture_default_str();
  app.add_option("--hole-edge-quantile", a.opt.hole_edge_quantile,
                 "Hole near edge: this quantile over columns of each column's lip (0 = the cells' 1st percentile)")
      ->capture_default_str();
  app.add_flag("--require-support", a.opt.require_support,
               "Drop obstacles that hover in front of what lies below them (mismatches; overhangs go too)");
  app.add_option("--max-step", a.lopt.max_step_height_mm, "Largest traversable step, mm")->capture_default_str();
  app.add_option("--jump", a.lopt.jump_mm, "Laser depth discontinuity, mm")->capture_default_str();
  app.add_option("--protrusion", a.sopt.min_protrusion_mm,
                 "Mono scanner: a laser line displaced from its face by more than this is an obstacle, mm")
      ->capture_default_str();
  app.add_flag("--no-scanner", a.no_scanner,
               "Treat mono records like stereo ones (floor, clusters, door, step) instead of seed 004's scanner");
  app.add_flag("--dump-config", a.dump_config, "Print the effective options as JSON and exit");
  add_common_flags(app);

  return tool_main(app, argc, argv, [&]() -> int {
    a.lopt.seed = a.opt.seed;
    std::string why;
    if (!a.opt.validate(&why) || !a.lopt.validate(&why) || !a.sopt.validate(&why) ||
        !a.jopt.validate(&why))
      throw Error(ExitCode::usage, "bad option: " + why);
    if (!a.right.empty() && a.left.empty())
      throw Error(ExitCode::usage, "--right needs --left (the rectified left image the disparity came from)");
    if (!a.right_image.empty() && a.image.empty())
      throw Error(ExitCode::usage, "--right-image needs --image (the left image of the same pose)");
    if (a.dump_config) {
      std::cout << json{{"obstacles", a.opt.to_json()}, {"laser", a.lopt.to_json()}, {"scanner", a.sopt.to_json()},
                        {"jamb_image", a.jopt.to_json()}}
                       .dump(2)
                << "\n";
      return 0;
    }
    if (a.input.empty() == a.points.empty())
      throw Error(ExitCode::usage, "give exactly one of DISPARITY (or -) and --points (see --help)");

    if (a.input == "-") {
      // Pipeline mode: records in, the same records with our fields added out.
      JsonLinesReader in("-");
      JsonLinesWriter out(a.output);
      while (auto rec = in.next()) {
        if (interrupted()) break;
        PipelineRecord r{*rec};
        const std::string rig = r.has("rig") ? r.str("rig") : a.rig;
        json res;
        if (r.has("points3d")) {
          res = run_points(a, r.j, "stdin line " + std::to_string(in.line_number()), rig, a.image, true);
          res["format"] = "binocle.laser_obstacles/1";
        } else if (r.has("disparity")) {
          // binocle-rectify's records (`left_raw` set) carry the rectified pair: widths from both.
          const bool rectified = r.has("left") && r.has("left_raw");
          // --overlay / --grid are directories here: one PNG per record, named by its frame.
          const std::string frame = r.has("frame") ? r.str("frame") : fmt::format("{:06d}", in.line_number() - 1);
          const auto png_in = [&](const std::string& dir) {
            return dir.empty() ? std::string() : file_in_dir(dir, frame, ".png", in.name() + ": line " + std::to_string(in.line_number())).string();
          };
          res = run_disparity(a, r.str("disparity"), rig, r.has("left") ? r.str("left") : a.left,
                              rectified && r.has("right") ? r.str("right") : "", png_in(a.overlay), png_in(a.grid),
                              rectified);
          res["format"] = "binocle.obstacles/1";
        } else {
          throw_bad_input("stdin line " + std::to_string(in.line_number()), "record has no `disparity` or `points3d`");
        }
        // Our fields (and our format) replace the producer's; the rest passes through.
        for (auto& [k, v] : res.items()) r.j[k] = v;
        r.j["measure_meta"] = meta_json();
        out.write(r.j);
      }
      out.close();
      return 0;
    }

    json res;
    std::vector<std::string> inputs;
    if (!a.points.empty()) {
      const json rec = read_json(a.points);
      json head{{"format", "binocle.laser_obstacles/1"}, {"points", a.points}};
      head.update(run_points(a, rec, a.points, a.rig, a.image));
      res = head;
      inputs = {a.points};
      if (!a.image.empty()) inputs.push_back(a.image);
      if (!a.right_image.empty()) inputs.push_back(a.right_image);
    } else {
      res = run_disparity(a, a.input, a.rig, a.left, a.right, a.overlay, a.grid, true);
      json head{{"format", "binocle.obstacles/1"}, {"disparity", a.input}};
      head.update(res);
      res = head;
      inputs = {a.input};
    }
    if (!a.rig.empty()) inputs.push_back(a.rig);
    if (!a.depth_model.empty()) inputs.push_back(a.depth_model);
    res["meta"] = meta_json(inputs);
    write_json(a.output, res);
    return 0;
  });
}
