// binocle-measure: obstacles from a disparity map (seeds 001, 002) or laser points (seeds 000, 004).
#include <iostream>

#include <CLI/CLI.hpp>
#include <spdlog/spdlog.h>

#include "common/tool.hpp"
#include "binocle/error.hpp"
#include "binocle/inputs.hpp"
#include "binocle/measure_job.hpp"

using namespace binocle;

namespace {

struct Args {
  std::string input;        // DISP.pfm | DISP.png | "-"
  std::string points;       // laser mode
  std::string rig, left, output = "-", overlay, grid;
  std::string right;        // disparity mode: the rectified right image (with --left)
  std::string image;        // laser mode: the left image the stripes came from (jamb edges)
  bool dump_config = false;
  measure::Options m;
};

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
  app.add_option("--right-image", a.m.right_image,
                 "With --image: the right image of the same pose; the jamb edges are fitted in both and the "
                 "two cameras' thicknesses combined (jamb_edges gain thickness_left/right_mm, thickness_stereo_mm)");
  app.add_flag("--image-rectified", a.m.jamb.rectified, "--image (and --right-image) already rectified with the rig");
  app.add_option("--jamb-max-thickness", a.m.jamb.max_thickness_mm, "Jamb edges: back edge searched up to this, mm")
      ->capture_default_str();
  app.add_option("--jamb-min-rows", a.m.jamb.min_rows, "Jamb edges: image rows needed per jamb")->capture_default_str();
  app.add_flag("--jamb-front-stereo", a.m.jamb.front_from_stereo,
               "Jamb edges (with --right-image): the front plane through the corners triangulated from both images");
  app.add_flag("!--jamb-left-only", a.m.jamb.combine_right,
               "Jamb edges (with --right-image): the thickness from the left image's back edges alone");
  app.add_option("--depth-model", a.m.depth_model,
                 "Depth model Z(d) instead of the rig's Q (binocle-fitdepth's model.yaml, binocle.depth_model/1)");
  app.add_option("-o,--output", a.output, "Output JSON (- = stdout)");
  app.add_option("--overlay", a.overlay, "Overlay PNG: boxes and distances on --left");
  app.add_option("--grid", a.grid, "Top-down occupancy grid PNG (0 occupied, 255 free, 128 unknown)");
  app.add_option("--method", a.m.obstacles.method, "clusters (3D) | layers (seed 001 depth layers)")->capture_default_str();
  app.add_option("--step", a.m.obstacles.step_px, "Process every n-th pixel")->capture_default_str();
  app.add_option("--max-range", a.m.obstacles.max_range_mm, "Ignore points farther than this, mm")->capture_default_str();
  app.add_option("--min-height", a.m.obstacles.min_height_mm, "Drop obstacles lower than this, mm")->capture_default_str();
  app.add_option("--noise", a.m.obstacles.disparity_noise_px, "Disparity noise, px (1 sigma)")->capture_default_str();
  app.add_option("--cell", a.m.obstacles.grid_cell_mm, "Occupancy grid cell, mm")->capture_default_str();
  app.add_flag("--missing-floor-negative", a.m.obstacles.missing_floor_is_negative,
               "Invalid pixels where the floor should be seen are negative obstacles");
  app.add_option("--seed", a.m.obstacles.seed, "RANSAC seed")->capture_default_str();
  app.add_option("--floor-score", a.m.obstacles.floor_score,
                 "Floor RANSAC score: band (mm band around the plane) | disparity (within 3 noise of its disparity)")
      ->capture_default_str()
      ->check(CLI::IsMember({"band", "disparity"}));
  app.add_option("--negative-sigmas", a.m.obstacles.negative_sigmas,
                 "Hole evidence also below the floor by this many of a point's own height sigmas (0 = off)")
      ->capture_default_str();
  app.add_option("--hole-median-rows", a.m.obstacles.hole_median_rows,
                 "Hole evidence only where the median over +-rows of its column is evidence too (0 = off)")
      ->capture_default_str();
  app.add_option("--hole-edge-quantile", a.m.obstacles.hole_edge_quantile,
                 "Hole near edge: this quantile over columns of each column's lip (0 = the cells' 1st percentile)")
      ->capture_default_str();
  app.add_flag("--require-support", a.m.obstacles.require_support,
               "Drop obstacles that hover in front of what lies below them (mismatches; overhangs go too)");
  app.add_option("--max-step", a.m.laser.max_step_height_mm, "Largest traversable step, mm")->capture_default_str();
  app.add_option("--jump", a.m.laser.jump_mm, "Laser depth discontinuity, mm")->capture_default_str();
  app.add_option("--protrusion", a.m.scanner.min_protrusion_mm,
                 "Mono scanner: a laser line displaced from its face by more than this is an obstacle, mm")
      ->capture_default_str();
  app.add_flag("--no-scanner", a.m.no_scanner,
               "Treat mono records like stereo ones (floor, clusters, door, step) instead of seed 004's scanner");
  app.add_flag("--dump-config", a.dump_config, "Print the effective options as JSON and exit");
  add_common_flags(app);

  return tool_main(app, argc, argv, [&]() -> int {
    a.m.laser.seed = a.m.obstacles.seed;
    std::string why;
    if (!a.m.obstacles.validate(&why) || !a.m.laser.validate(&why) || !a.m.scanner.validate(&why) ||
        !a.m.jamb.validate(&why))
      throw Error(ExitCode::usage, "bad option: " + why);
    if (!a.right.empty() && a.left.empty())
      throw Error(ExitCode::usage, "--right needs --left (the rectified left image the disparity came from)");
    if (!a.m.right_image.empty() && a.image.empty())
      throw Error(ExitCode::usage, "--right-image needs --image (the left image of the same pose)");
    if (a.dump_config) {
      std::cout << json{{"obstacles", a.m.obstacles.to_json()}, {"laser", a.m.laser.to_json()}, {"scanner", a.m.scanner.to_json()},
                        {"jamb_image", a.m.jamb.to_json()}}
                       .dump(2)
                << "\n";
      return 0;
    }
    if (a.input.empty() == a.points.empty())
      throw Error(ExitCode::usage, "give exactly one of DISPARITY (or -) and --points (see --help)");

    if (a.input == "-") {
      // Pipeline mode: records in, the same records with our fields added out.
      InputOptions io;
      io.rig = a.rig;
      io.need_left = false;
      Inputs in = open_inputs({"-"}, io);
      JsonLinesWriter out(a.output);
      while (auto f = in.next()) {
        if (interrupted()) break;
        PipelineRecord r{f->record};
        const std::string rig = f->rig.string();
        json res;
        if (r.has("points3d")) {
          res = measure::run_points(a.m, r.j, f->where, rig, a.image, true);
          res["format"] = "binocle.laser_obstacles/1";
        } else if (r.has("disparity")) {
          // binocle-rectify's records (`left_raw` set) carry the rectified pair: widths from both.
          const bool rectified = r.has("left") && r.has("left_raw");
          // --overlay / --grid are directories here: one PNG per record, named by its frame.
          const auto png_in = [&](const std::string& dir) {
            return dir.empty() ? std::string() : file_in_dir(dir, f->name, ".png", f->where).string();
          };
          res = measure::run_disparity(a.m, r.str("disparity"), rig, r.has("left") ? r.str("left") : a.left,
                              rectified && r.has("right") ? r.str("right") : "", png_in(a.overlay), png_in(a.grid),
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
      return 0;
    }

    json res;
    std::vector<std::string> inputs;
    if (!a.points.empty()) {
      const json rec = read_json(a.points);
      json head{{"format", "binocle.laser_obstacles/1"}, {"points", a.points}};
      head.update(measure::run_points(a.m, rec, a.points, a.rig, a.image));
      res = head;
      inputs = {a.points};
      if (!a.image.empty()) inputs.push_back(a.image);
      if (!a.m.right_image.empty()) inputs.push_back(a.m.right_image);
    } else {
      res = measure::run_disparity(a.m, a.input, a.rig, a.left, a.right, a.overlay, a.grid, true);
      json head{{"format", "binocle.obstacles/1"}, {"disparity", a.input}};
      head.update(res);
      res = head;
      inputs = {a.input};
    }
    if (!a.rig.empty()) inputs.push_back(a.rig);
    if (!a.m.depth_model.empty()) inputs.push_back(a.m.depth_model);
    res["meta"] = meta_json(inputs);
    write_json(a.output, res);
    return 0;
  });
}
