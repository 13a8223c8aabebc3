// The tools' one input reader (lib/binocle/inputs) and options replay (--config / --dump-config).
#include <fstream>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "binocle/disparity.hpp"
#include "binocle/error.hpp"
#include "binocle/inputs.hpp"
#include "binocle/obstacles.hpp"
#include "binocle/stripes.hpp"
#include "testing.hpp"

using namespace binocle;
using binocle::testing::run_tool;
using binocle::testing::TempDir;

namespace {

void write_png(const fs::path& p, int w = 32, int h = 24) {
  fs::create_directories(p.parent_path());
  cv::imwrite(p.string(), cv::Mat(h, w, CV_8UC1, cv::Scalar(100)));
}

void write_text(const fs::path& p, const std::string& text) { std::ofstream(p) << text; }

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(Inputs, DatasetFramesCarryLaserOffFramesAndTheRigByOneRule) {
  TempDir tmp;
  const fs::path ds = tmp / "ds";
  for (const char* d : {"left", "right"})
    for (const char* f : {"000000.png", "000001.png"}) write_png(ds / d / f);
  write_png(ds / "left_off" / "000001.png");
  write_png(ds / "right_off" / "000001.png");
  write_text(ds / "rig.yaml", "%YAML:1.0\n");
  write_text(ds / "frames.jsonl", R"({"frame": "000000", "t": 0.5, "left_off": "left_off/000001.png"})" "\n");

  Inputs in = open_inputs({ds.string()});
  EXPECT_EQ(in.kind(), Inputs::Kind::dataset);
  EXPECT_TRUE(in.sequence());
  EXPECT_EQ(in.size(), 2u);
  auto a = in.next(), b = in.next();
  ASSERT_TRUE(a && b);
  EXPECT_FALSE(in.next());
  EXPECT_EQ(a->name, "000000");
  EXPECT_EQ(a->record["t"], 0.5);
  EXPECT_EQ(a->left_off, ds / "left_off/000001.png");  // frames.jsonl's path, relative to the dataset
  EXPECT_TRUE(a->right_off.empty());                    // no right_off/000000.png
  EXPECT_EQ(b->left_off, ds / "left_off" / "000001.png");  // found beside left/
  EXPECT_EQ(b->right_off, ds / "right_off" / "000001.png");
  EXPECT_EQ(a->rig, ds / "rig.yaml");  // the dataset's rig without --rig

  InputOptions o;
  o.rig = (tmp / "flag.yaml").string();
  Inputs with_flag = open_inputs({ds.string()}, o);
  EXPECT_EQ(with_flag.next()->rig, tmp / "flag.yaml");  // --rig wins over the dataset's

  // A mono dataset where a pair is needed is bad input naming the directory.
  fs::remove_all(ds / "right");
  o.need_right = true;
  EXPECT_NE(error_of([&] { open_inputs({ds.string()}, o); }).find("dataset has no right/ directory"), std::string::npos);
}

TEST(Inputs, RecordsOnAFileExplicitRigWinsAndNamesFallBack) {
  TempDir tmp;
  const fs::path recs = tmp / "records.jsonl";
  write_text(recs, R"({"frame": "f0", "left": "a/l.png", "right": "a/r.png", "rig": "record.yaml"})" "\n"
                   "\n"
                   R"({"left": "b/0007.png"})" "\n"
                   R"({"right": "c.png"})" "\n");
  {
    Inputs in = open_inputs({recs.string()});
    EXPECT_EQ(in.kind(), Inputs::Kind::records);
    const auto a = in.next();
    EXPECT_EQ(a->name, "f0");
    EXPECT_EQ(a->rig, "record.yaml");  // the record's rig without --rig
    EXPECT_EQ(a->right, "a/r.png");
    const auto b = in.next();
    EXPECT_EQ(b->name, "0007");  // no frame: the left image's stem
    EXPECT_EQ(b->index, 1);
    EXPECT_TRUE(b->rig.empty());
    EXPECT_EQ(error_of([&] { in.next(); }),
              recs.string() + " line 4: record has no \"left\" image path");
  }
  InputOptions o;
  o.rig = "flag.yaml";
  o.need_left = false;
  Inputs in = open_inputs({recs.string()}, o);
  EXPECT_EQ(in.next()->rig, "flag.yaml");  // --rig wins over the record's rig
  in.next();
  const auto c = in.next();
  EXPECT_EQ(c->name, "000002");  // neither frame nor left: the index
}

TEST(Inputs, ImagesAndImageDirectories) {
  TempDir tmp;
  write_png(tmp / "L" / "x.png");
  write_png(tmp / "R" / "x.png");
  InputOptions o;
  o.left_off = "off.png";
  Inputs one = open_inputs({(tmp / "L" / "x.png").string()}, o);
  EXPECT_FALSE(one.sequence());
  const auto f = one.next();
  EXPECT_EQ(f->name, "x");
  EXPECT_TRUE(f->right.empty());
  EXPECT_EQ(f->left_off, "off.png");
  Inputs dirs = open_inputs({(tmp / "L").string(), (tmp / "R").string()});
  EXPECT_EQ(dirs.kind(), Inputs::Kind::image_dirs);
  EXPECT_EQ(dirs.next()->right, tmp / "R" / "x.png");
  EXPECT_EQ(error_of([&] { open_inputs({"a", "b", "c"}); }).substr(0, 4), "give");
}

TEST(Inputs, OneSizeMessage) {
  EXPECT_NO_THROW(check_size({640, 480}, {640, 480}, "l.png", "the rig says"));
  EXPECT_EQ(error_of([] { check_size({320, 240}, {640, 480}, "l.png", "the rig says"); }),
            "l.png: is 320x240 but the rig says 640x480");
  EXPECT_EQ(error_of([] { check_size({2, 2}, {4, 3}, "s.png", "the disparity is", "rectify it", "left image"); }),
            "s.png: left image is 2x2 but the disparity is 4x3 (rectify it)");
}

// The stages' own size checks give the same form (no "<file>: " where the stage has no file name).
TEST(Inputs, StagesUseTheOneSizeMessage) {
  EXPECT_EQ(error_of([] { check_size({4, 3}, {8, 6}, "", "the image is", "", "the laser-off frame"); }),
            "the laser-off frame is 4x3 but the image is 8x6");
  StripeOptions so;
  so.segmentation = Segmentation::difference;
  EXPECT_EQ(error_of([&] { stripe_response(cv::Mat(6, 8, CV_8UC3), cv::Mat(3, 4, CV_8UC3), so); }),
            "the laser-off frame is 4x3 but the image is 8x6");
  EXPECT_EQ(error_of([] { compute_disparity(cv::Mat(6, 8, CV_8UC1), cv::Mat(3, 4, CV_8UC1), {}); }),
            "left is 8x6 but right is 4x3");
  Rig rig;
  rig.image_size = {8, 6};
  rig.Q = cv::Mat::eye(4, 4, CV_64F);
  EXPECT_EQ(error_of([&] { obstacles::check_inputs(cv::Mat(3, 4, CV_32F), rig, "d.pfm", "rig.yaml"); }),
            "d.pfm: disparity is 4x3 but rig.yaml says 8x6 (compute disparity on images rectified with this rig)");
}

// Every tool that reads records follows the one rule: --rig wins over the record's rig, which
// applies without --rig. Shown by which missing rig file the error names.
TEST(InputsCli, ExplicitRigWinsOverTheRecordsInEveryTool) {
  TempDir tmp;
  write_png(tmp / "l.png");
  write_png(tmp / "r.png");
  cv::Mat disp(24, 32, CV_32F, cv::Scalar(4));
  write_pfm(tmp / "d.pfm", disp);
  const std::string flag_rig = (tmp / "flag_rig.yaml").string(), record_rig = (tmp / "record_rig.yaml").string();
  const json rec{{"frame", "f"}, {"left", (tmp / "l.png").string()}, {"right", (tmp / "r.png").string()},
                 {"disparity", (tmp / "d.pfm").string()}, {"rig", record_rig}};
  const std::vector<std::pair<std::string, std::vector<std::string>>> tools = {
      {"binocle-disparity", {"-", "-o", (tmp / "out").string()}},
      {"binocle-stripes", {"-"}},
      {"binocle-heading", {"-"}},
      {"binocle-track", {"-"}},
      {"binocle-measure", {"-"}},
  };
  for (const auto& [tool, args] : tools) {
    auto with_flag = args;
    with_flag.insert(with_flag.end(), {"--rig", flag_rig});
    const auto a = run_tool(tool, with_flag, rec.dump() + "\n");
    EXPECT_EQ(a.exit_code, 3) << tool << ": " << a.err;
    EXPECT_NE(a.err.find("flag_rig.yaml"), std::string::npos) << tool << ": " << a.err;
    EXPECT_EQ(a.err.find("record_rig.yaml"), std::string::npos) << tool << ": " << a.err;
    const auto b = run_tool(tool, args, rec.dump() + "\n");
    EXPECT_EQ(b.exit_code, 3) << tool << ": " << b.err;
    EXPECT_NE(b.err.find("record_rig.yaml"), std::string::npos) << tool << ": " << b.err;
  }
}

// --dump-config fed back with --config gives the same options; a flag beside --config wins; an
// unknown key is bad input naming the file and the key.
TEST(ConfigCli, DumpedConfigReplaysFlagsWinUnknownKeysAreBadInput) {
  TempDir tmp;
  write_png(tmp / "x.png");
  struct Case {
    std::string tool;
    std::vector<std::string> args;  // what the tool needs besides the options
    std::string flag, value;        // a flag and the value it sets
    std::vector<std::string> key;   // where the value lands in the dump
  };
  const std::vector<Case> cases = {
      {"binocle-rectify", {"--rig", "r.yaml", "-o", (tmp / "o").string()}, "--threshold", "0.75", {"check_options", "threshold_px"}},
      {"binocle-track", {}, "--fps", "12.5", {"fps"}},
      {"binocle-heading", {(tmp / "x.png").string()}, "--seed", "7", {"seed"}},
      {"binocle-stripes", {}, "--max-range", "999", {"mono", "max_range_mm"}},
      {"binocle-measure", {}, "--max-step", "35", {"laser", "max_step_height_mm"}},
      {"binocle-disparity", {}, "--speckle-range", "3", {"speckle_range"}},
      {"binocle-fitdepth", {}, "--loss-scale", "30", {"fit", "loss_scale_mm"}},
  };
  for (const auto& c : cases) {
    auto args = c.args;
    args.push_back("--dump-config");
    const auto dump = run_tool(c.tool, args);
    ASSERT_EQ(dump.exit_code, 0) << c.tool << ": " << dump.err;
    const fs::path cfg = tmp / (c.tool + ".json");
    write_text(cfg, dump.out);
    auto replay = args;
    replay.insert(replay.end(), {"--config", cfg.string()});
    const auto again = run_tool(c.tool, replay);
    ASSERT_EQ(again.exit_code, 0) << c.tool << ": " << again.err;
    EXPECT_EQ(again.out, dump.out) << c.tool;

    // The file sets the value to something else; the flag given beside it wins.
    json file = json::parse(dump.out);
    json* field = &file;
    for (const auto& k : c.key) field = &(*field)[k];
    const double in_file = 2 * std::stod(c.value);
    *field = in_file;
    write_text(cfg, file.dump());
    const auto from_file = run_tool(c.tool, replay);
    ASSERT_EQ(from_file.exit_code, 0) << c.tool << ": " << from_file.err;
    json got = json::parse(from_file.out);
    for (const auto& k : c.key) got = got[k];
    EXPECT_EQ(got.get<double>(), in_file) << c.tool;
    auto flagged = replay;
    flagged.insert(flagged.end(), {c.flag, c.value});
    const auto with_flag = run_tool(c.tool, flagged);
    ASSERT_EQ(with_flag.exit_code, 0) << c.tool << ": " << with_flag.err;
    got = json::parse(with_flag.out);
    for (const auto& k : c.key) got = got[k];
    EXPECT_EQ(got.get<double>(), std::stod(c.value)) << c.tool;

    write_text(cfg, R"({"no_such_option": 1})");
    const auto bad = run_tool(c.tool, replay);
    EXPECT_EQ(bad.exit_code, 3) << c.tool;
    EXPECT_NE(bad.err.find(cfg.string() + ": unknown key 'no_such_option'"), std::string::npos) << c.tool << ": " << bad.err;
  }
}

// What a run wrote that a replay must reproduce: stdout and the named files, with what legitimately
// differs between two runs removed: in JSON (Lines) `meta` and `measure_meta` (provenance: argv,
// time) and `time_ms` (timing), in a PLY its header's provenance comment. The rest byte for byte.
std::string outputs_of(const binocle::testing::RunResult& r, const std::vector<fs::path>& files) {
  const auto strip = [](json j) {
    for (const char* k : {"meta", "measure_meta", "time_ms"}) j.erase(k);
    return j.dump() + "\n";
  };
  const auto normal = [&](const std::string& text) {
    const json whole = json::parse(text, nullptr, false);  // one JSON document (-o FILE) ...
    if (!whole.is_discarded() && whole.is_object()) return strip(whole);
    std::string out;
    try {
      for (const json& j : binocle::testing::parse_records(text)) out += strip(j);  // ... or JSON Lines
      return out;
    } catch (const std::exception&) {
      // PFM, PLY: byte for byte, but for the PLY header's provenance comment (argv, time).
      std::string t = text;
      if (t.rfind("ply\n", 0) == 0)
        if (const size_t c = t.find("\ncomment "); c != std::string::npos) t.erase(c, t.find('\n', c + 1) - c);
      return t;
    }
  };
  std::string all = "exit " + std::to_string(r.exit_code) + "\nstdout\n" + normal(r.out);
  for (const auto& f : files) all += f.filename().string() + "\n" + normal(binocle::testing::read_text(f));
  return all;
}

// Per tool, on a small input with some non-default flags: --dump-config replayed with --config
// gives the same output as the flags, and a flag given beside --config wins (the same output as
// the flags with it; a different one from the flags without it).
TEST(ConfigCli, DumpedConfigGivesTheSameOutput) {
  TempDir tmp;
  // Heading: a corridor-like picture, lines converging on (200, 110).
  cv::Mat img(240, 320, CV_8UC1, cv::Scalar(40));
  for (int i = 0; i < 12; ++i) {
    const double a = (i + 0.5) * CV_PI / 12;
    cv::line(img, {200, 110}, {int(200 + 400 * std::cos(a)), int(110 + 400 * std::sin(a))}, 220, 2);
    cv::line(img, {200, 110}, {int(200 - 400 * std::cos(a)), int(110 - 400 * std::sin(a))}, 220, 2);
  }
  cv::imwrite((tmp / "h.png").string(), img);
  // Stripes: a mono camera and a floor laser plane y = 30 mm drawing row 240 + 600 * 30 / 120.
  Rig rig;
  rig.image_size = {640, 480};
  rig.left.K = cv::Matx33d(600, 0, 320, 0, 600, 240, 0, 0, 1);
  rig.laser_planes = (cv::Mat_<double>(1, 4) << 0, 1, 0, 30);
  save_rig(tmp / "mono.yaml", rig);
  cv::Mat laser(480, 640, CV_8UC3, cv::Scalar(10, 10, 10));
  cv::line(laser, {40, 390}, {600, 390}, cv::Scalar(30, 30, 250), 3);
  cv::GaussianBlur(laser, laser, {0, 0}, 1.2);
  cv::imwrite((tmp / "s.png").string(), laser);
  // Disparity and measure: the simulator's boxes scene (its truth disparity for measure).
  const fs::path ds = tmp / "boxes";
  ASSERT_EQ(run_tool("binocle-synth", {(binocle::testing::source_dir() / "data/scenes/boxes.yaml").string(), "-o",
                                       ds.string(), "--frames", "1"}).exit_code, 0);
  const std::string csv = (binocle::testing::source_dir() / "data/seed002_table3.csv").string();

  struct Run {
    std::string tool;
    std::vector<std::string> args, flags, override_flag;  // inputs/outputs; non-default options; the winner
    std::vector<fs::path> files;                          // outputs compared besides stdout
  };
  const std::vector<Run> runs = {
      {"binocle-heading", {(tmp / "h.png").string()}, {}, {}, {}},
      {"binocle-stripes", {"--rig", (tmp / "mono.yaml").string(), (tmp / "s.png").string(), "--ply", (tmp / "s.ply").string()},
       {"--method", "centroid", "--max-width", "15"}, {"--min-range", "200"}, {tmp / "s.ply"}},
      {"binocle-disparity", {(ds / "left/000000.png").string(), (ds / "right/000000.png").string(), "-o", (tmp / "d.pfm").string()},
       {"--max-disp", "64", "--downscale", "1", "--paths", "4", "--no-median"}, {"--p2", "200"}, {tmp / "d.pfm"}},
      {"binocle-measure", {(ds / "truth/000000_disp.pfm").string(), "--rig", (ds / "rig.yaml").string(), "-o", (tmp / "m.json").string()},
       {"--step", "2", "--min-height", "60", "--floor-score", "band"}, {"--cell", "40"}, {tmp / "m.json"}},
      {"binocle-fitdepth", {csv}, {"--degree", "2", "--loss", "huber", "--folds", "3", "--no-inverse"}, {"--seed", "9"}, {}},
  };
  const fs::path cfg = tmp / "cfg.json";
  for (const auto& r : runs) {
    const auto with = [&](std::vector<std::string> a, const std::vector<std::string>& more) {
      a.insert(a.end(), more.begin(), more.end());
      return a;
    };
    const auto dump = run_tool(r.tool, with(with(r.args, r.flags), {"--dump-config"}));
    ASSERT_EQ(dump.exit_code, 0) << r.tool << ": " << dump.err;
    write_text(cfg, dump.out);
    const auto plain = run_tool(r.tool, with(r.args, r.flags));
    ASSERT_EQ(plain.exit_code, 0) << r.tool << ": " << plain.err;
    const std::string expected = outputs_of(plain, r.files);
    const auto replayed = run_tool(r.tool, with(r.args, {"--config", cfg.string()}));
    EXPECT_EQ(outputs_of(replayed, r.files), expected) << r.tool << ": " << replayed.err;
    // The small inputs give real results (not an empty output replayed as empty).
    if (r.tool == "binocle-stripes") {
      EXPECT_GT(json::parse(plain.out)["points3d"].size(), 100u) << plain.out.substr(0, 300);
    } else if (r.tool == "binocle-heading") {
      EXPECT_TRUE(json::parse(plain.out)["heading"]["found"].get<bool>()) << plain.out;
    } else if (r.tool == "binocle-measure") {
      EXPECT_FALSE(read_json(tmp / "m.json")["obstacles"].empty());
    } else if (r.tool == "binocle-fitdepth") {
      EXPECT_EQ(json::parse(plain.out)["models"].size(), 1u) << plain.out;
    }
    if (r.override_flag.empty()) continue;
    const auto flagged = run_tool(r.tool, with(with(r.args, r.flags), r.override_flag));
    ASSERT_EQ(flagged.exit_code, 0) << r.tool << ": " << flagged.err;
    const std::string expected_flagged = outputs_of(flagged, r.files);
    EXPECT_NE(expected_flagged, expected) << r.tool << ": " << r.override_flag[0] << " changes nothing here";
    const auto beside = run_tool(r.tool, with(with(r.args, {"--config", cfg.string()}), r.override_flag));
    EXPECT_EQ(outputs_of(beside, r.files), expected_flagged) << r.tool << ": " << beside.err;
  }
}

// An out-of-range value is a usage error naming the flag when it comes from a flag, bad input naming
// the file when it comes from --config; a value the options' own parser rejects is the file's too.
TEST(ConfigCli, OutOfRangeValuesNameTheFileOrTheFlag) {
  TempDir tmp;
  const fs::path cfg = tmp / "c.json";
  struct Case {
    std::string tool, file;
    std::vector<std::string> flag;
    std::string flag_error;
  };
  const std::vector<Case> cases = {
      {"binocle-measure", R"({"obstacles": {"step_px": 99}})", {"--step", "99"}, "step_px must be in 1..16"},
      {"binocle-fitdepth", R"({"fit": {"folds": 1}})", {"--folds", "1"}, "--folds: folds: 0 (leave-one-out) or >= 2"},
      {"binocle-fitdepth", R"({"fit": {"loss": "bogus"}})", {"--loss", "bogus"}, "expected none, huber or cauchy"},
      {"binocle-disparity", R"({"max_disp": 17})", {"--max-disp", "17"}, "--max-disp: max_disp"},
      {"binocle-stripes", R"({"stripes": {"max_width_px": -1}})", {"--max-width", "-1"}, "max_width_px"},
  };
  for (const auto& c : cases) {
    write_text(cfg, c.file);
    // No input: the options are checked first.
    const auto from_file = run_tool(c.tool, {"--config", cfg.string()});
    EXPECT_EQ(from_file.exit_code, 3) << c.tool << " " << c.file << ": " << from_file.err;
    EXPECT_NE(from_file.err.find(cfg.string() + ": "), std::string::npos) << c.tool << ": " << from_file.err;
    const auto from_flag = run_tool(c.tool, c.flag);
    EXPECT_EQ(from_flag.exit_code, 2) << c.tool << " " << c.flag[0] << ": " << from_flag.err;
    EXPECT_NE(from_flag.err.find(c.flag_error), std::string::npos) << c.tool << ": " << from_flag.err;
  }
}
