// binocle-measure: obstacles from a disparity map (seeds 001, 002) or laser points (seeds 000, 004).
#include <iostream>

#include <CLI/CLI.hpp>

#include "common/tool.hpp"
#include "binocle/error.hpp"
#include "binocle/measure_job.hpp"

using namespace binocle;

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
  measure::Paths p;
  measure::Options m;
  ConfigFlags cfg;
  app.add_option("input", p.input, "Disparity map (.pfm, KITTI .png) or - for JSON Lines records on stdin");
  app.add_option("--points", p.points, "Laser points JSON ({\"points3d\": [[X,Y,Z,stripe],...]}, mm)");
  app.add_option("--rig", p.rig, "Rig YAML (needs Q for disparity; mount_* seed the floor)");
  app.add_option("--left", p.left, "Rectified left image: widths' silhouette edges, and the overlay");
  app.add_option("--right", p.right,
                 "With --left: the rectified right image; a left edge's occluding contour is triangulated "
                 "from both images (widths)");
  app.add_option("--image", p.image,
                 "Laser mode: the raw left image of the stripes' pose (laser-off best; of BGR only blue + green "
                 "are used); measures the door jambs' thickness from their inner faces' edges (needs --rig)");
  app.add_option("--right-image", m.right_image,
                 "With --image: the right image of the same pose; the jamb edges are fitted in both and the "
                 "two cameras' thicknesses combined (jamb_edges gain thickness_left/right_mm, thickness_stereo_mm)");
  app.add_flag("--image-rectified", m.jamb_image.rectified, "--image (and --right-image) already rectified with the rig");
  app.add_option("--jamb-max-thickness", m.jamb_image.max_thickness_mm, "Jamb edges: back edge searched up to this, mm")
      ->capture_default_str();
  app.add_option("--jamb-min-rows", m.jamb_image.min_rows, "Jamb edges: image rows needed per jamb")->capture_default_str();
  app.add_flag("--jamb-front-stereo", m.jamb_image.front_from_stereo,
               "Jamb edges (with --right-image): the front plane through the corners triangulated from both images");
  app.add_flag("!--jamb-left-only", m.jamb_image.combine_right,
               "Jamb edges (with --right-image): the thickness from the left image's back edges alone");
  app.add_option("--depth-model", m.depth_model,
                 "Depth model Z(d) instead of the rig's Q (binocle-fitdepth's model.yaml, binocle.depth_model/1)");
  app.add_option("-o,--output", p.output, "Output JSON (- = stdout)");
  app.add_option("--overlay", p.overlay, "Overlay PNG: boxes and distances on --left");
  app.add_option("--grid", p.grid, "Top-down occupancy grid PNG (0 occupied, 255 free, 128 unknown)");
  app.add_option("--method", m.obstacles.method, "clusters (3D) | layers (seed 001 depth layers)")->capture_default_str();
  app.add_option("--step", m.obstacles.step_px, "Process every n-th pixel")->capture_default_str();
  app.add_option("--max-range", m.obstacles.max_range_mm, "Ignore points farther than this, mm")->capture_default_str();
  app.add_option("--min-height", m.obstacles.min_height_mm, "Drop obstacles lower than this, mm")->capture_default_str();
  app.add_option("--noise", m.obstacles.disparity_noise_px, "Disparity noise, px (1 sigma)")->capture_default_str();
  app.add_option("--cell", m.obstacles.grid_cell_mm, "Occupancy grid cell, mm")->capture_default_str();
  app.add_flag("--missing-floor-negative", m.obstacles.missing_floor_is_negative,
               "Invalid pixels where the floor should be seen are negative obstacles");
  auto* o_seed = app.add_option("--seed", m.obstacles.seed, "RANSAC seed (floor and laser)")->capture_default_str();
  app.add_option("--floor-score", m.obstacles.floor_score,
                 "Floor RANSAC score: band (mm band around the plane) | disparity (within 3 noise of its disparity)")
      ->capture_default_str()
      ->check(CLI::IsMember({"band", "disparity"}));
  app.add_option("--negative-sigmas", m.obstacles.negative_sigmas,
                 "Hole evidence also below the floor by this many of a point's own height sigmas (0 = off)")
      ->capture_default_str();
  app.add_option("--hole-median-rows", m.obstacles.hole_median_rows,
                 "Hole evidence only where the median over +-rows of its column is evidence too (0 = off)")
      ->capture_default_str();
  app.add_option("--hole-edge-quantile", m.obstacles.hole_edge_quantile,
                 "Hole near edge: this quantile over columns of each column's lip (0 = the cells' 1st percentile)")
      ->capture_default_str();
  app.add_flag("--require-support", m.obstacles.require_support,
               "Drop obstacles that hover in front of what lies below them (mismatches; overhangs go too)");
  app.add_option("--max-step", m.laser.max_step_height_mm, "Largest traversable step, mm")->capture_default_str();
  app.add_option("--jump", m.laser.jump_mm, "Laser depth discontinuity, mm")->capture_default_str();
  app.add_option("--protrusion", m.scanner.min_protrusion_mm,
                 "Mono scanner: a laser line displaced from its face by more than this is an obstacle, mm")
      ->capture_default_str();
  app.add_flag("--no-scanner", m.no_scanner,
               "Treat mono records like stereo ones (floor, clusters, door, step) instead of seed 004's scanner");
  add_config_flags(app, cfg);
  add_common_flags(app);

  return tool_main(app, argc, argv, [&]() -> int {
    apply_config(app, cfg, json(m), [&](const json& j) { j.get_to(m); });
    if (cfg.path.empty() || *o_seed) m.laser.seed = m.obstacles.seed;
    std::string why;
    if (!m.validate(&why)) throw option_error(app, cfg, why);
    if (!p.right.empty() && p.left.empty())
      throw Error(ExitCode::usage, "--right needs --left (the rectified left image the disparity came from)");
    if (!m.right_image.empty() && p.image.empty())
      throw Error(ExitCode::usage, "--right-image needs --image (the left image of the same pose)");
    if (cfg.dump) {
      std::cout << json(m).dump(2) << "\n";
      return 0;
    }
    if (p.input.empty() == p.points.empty())
      throw Error(ExitCode::usage, "give exactly one of DISPARITY (or -) and --points (see --help)");
    measure::run(m, p);
    return 0;
  });
}
