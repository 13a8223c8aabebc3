#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include <opencv2/imgcodecs.hpp>

#include "binocle/error.hpp"
#include "binocle/io.hpp"
#include "binocle/rig.hpp"
#include "binocle/yaml_file.hpp"
#include "testing.hpp"

using namespace binocle;
using binocle::testing::TempDir;

namespace {
cv::Mat random_disparity(cv::Size size, uint64_t seed) {
  cv::RNG rng(seed);
  cv::Mat d(size, CV_32F);
  rng.fill(d, cv::RNG::UNIFORM, 0.5, 200.0);
  d.at<float>(0, 0) = std::numeric_limits<float>::infinity();
  return d;
}
}  // namespace

TEST(Pfm, RoundTripIsIdentity) {
  TempDir tmp;
  const cv::Mat d = random_disparity({37, 23}, 1);
  write_pfm(tmp / "d.pfm", d);
  const cv::Mat back = read_pfm(tmp / "d.pfm");
  ASSERT_EQ(back.size(), d.size());
  ASSERT_EQ(back.type(), CV_32FC1);
  EXPECT_TRUE(std::isinf(back.at<float>(0, 0)));
  cv::Mat a = d.clone(), b = back.clone();
  a.at<float>(0, 0) = b.at<float>(0, 0) = 0;
  EXPECT_EQ(cv::norm(a, b, cv::NORM_INF), 0.0);
}

TEST(Pfm, RowsAreStoredBottomToTop) {
  TempDir tmp;
  cv::Mat d(2, 1, CV_32F);
  d.at<float>(0, 0) = 1.0f;  // top row
  d.at<float>(1, 0) = 2.0f;
  write_pfm(tmp / "d.pfm", d);
  std::ifstream in(tmp / "d.pfm", std::ios::binary);
  std::string magic, dims, scale;
  std::getline(in, magic);
  std::getline(in, dims);
  std::getline(in, scale);
  float first = 0;
  in.read(reinterpret_cast<char*>(&first), 4);
  EXPECT_EQ(magic, "Pf");
  EXPECT_EQ(scale, "-1");
  EXPECT_EQ(first, 2.0f);  // bottom row first (Middlebury)
}

TEST(Pfm, TruncatedAndGarbageFilesAreBadInput) {
  TempDir tmp;
  { std::ofstream(tmp / "bad.pfm") << "Pf\n10 10\n-1\nabc"; }
  { std::ofstream(tmp / "junk.pfm") << "hello"; }
  try {
    read_pfm(tmp / "bad.pfm");
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ExitCode::bad_input);
    EXPECT_NE(std::string(e.what()).find("bad.pfm"), std::string::npos);
  }
  EXPECT_THROW(read_pfm(tmp / "junk.pfm"), Error);
  EXPECT_THROW(read_pfm(tmp / "missing.pfm"), Error);
}

TEST(Png16, RoundTripWithinQuantisation) {
  TempDir tmp;
  const cv::Mat d = random_disparity({40, 30}, 2);
  write_disparity_png16(tmp / "d.png", d);
  const cv::Mat back = read_disparity_png16(tmp / "d.png");
  EXPECT_TRUE(std::isinf(back.at<float>(0, 0)));  // 0 = invalid
  for (int y = 0; y < d.rows; ++y)
    for (int x = (y == 0); x < d.cols; ++x) EXPECT_NEAR(back.at<float>(y, x), d.at<float>(y, x), 0.5 / 256 + 1e-6);
  const cv::Mat raw = cv::imread((tmp / "d.png").string(), cv::IMREAD_UNCHANGED);
  EXPECT_EQ(raw.type(), CV_16UC1);
}

TEST(Ply, RoundTrip) {
  TempDir tmp;
  PointCloud c;
  c.points = {{1, 2, 3}, {-4.5f, 5, 6000}};
  c.colors_bgr.push_back(cv::Vec3b(1, 2, 3));
  c.colors_bgr.push_back(cv::Vec3b(250, 0, 7));
  write_ply(tmp / "c.ply", c, "test");
  const PointCloud back = read_ply(tmp / "c.ply");
  ASSERT_EQ(back.points.size(), 2u);
  EXPECT_EQ(back.points[1], c.points[1]);
  EXPECT_EQ(back.colors_bgr[1], c.colors_bgr[1]);
}

// A PLY header whose vertex count is not a number, or more than the file holds, is bad input
// (named file, before anything is allocated).
TEST(Ply, BrokenVertexCountsAreBadInput) {
  TempDir tmp;
  PointCloud c;
  c.points = {{1, 2, 3}, {4, 5, 6}};
  write_ply(tmp / "c.ply", c, "test");
  const std::string good = read_text_file(tmp / "c.ply");
  const size_t at = good.find("element vertex 2");
  ASSERT_NE(at, std::string::npos);
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"element vertex 2x", "vertex count '2x' is not a number"},
      {"element vertex -1", "vertex count '-1' is not a number"},
      {"element vertex 99999999999999999999999", "is not a number"},
      {"element vertex 1000000000000", "truncated PLY data (the header declares 1000000000000 vertices, the file holds 2)"},
  };
  for (const auto& [header, message] : cases) {
    SCOPED_TRACE(header);
    std::string broken = good;
    broken.replace(at, std::string("element vertex 2").size(), header);
    std::ofstream(tmp / "b.ply", std::ios::binary) << broken;
    try {
      (void)read_ply(tmp / "b.ply");
      ADD_FAILURE() << "no error";
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ExitCode::bad_input);
      const std::string what = e.what();
      EXPECT_NE(what.find((tmp / "b.ply").string()), std::string::npos) << what;
      EXPECT_NE(what.find(message), std::string::npos) << what;
    }
  }
}

TEST(AtomicWrite, FailedWriteLeavesNoFile) {
  TempDir tmp;
  EXPECT_THROW(write_atomically(tmp / "out.txt",
                                [](const fs::path& t) {
                                  std::ofstream(t) << "half";
                                  throw std::runtime_error("boom");
                                }),
               std::runtime_error);
  EXPECT_TRUE(fs::is_empty(tmp.path()));
}

TEST(JsonLines, MalformedLineNamesItsNumber) {
  TempDir tmp;
  { std::ofstream(tmp / "r.jsonl") << "{\"a\":1}\n\n{oops}\n"; }
  JsonLinesReader r((tmp / "r.jsonl").string());
  ASSERT_TRUE(r.next().has_value());
  try {
    r.next();
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("line 3"), std::string::npos) << e.what();
  }
}

TEST(JsonLines, WriterIsAtomic) {
  TempDir tmp;
  {
    JsonLinesWriter w((tmp / "a.jsonl").string());
    w.write({{"x", 1}});
  }  // not closed: discarded
  EXPECT_FALSE(fs::exists(tmp / "a.jsonl"));
  {
    JsonLinesWriter w((tmp / "b.jsonl").string());
    w.write({{"x", 1}});
    w.close();
  }
  JsonLinesReader r((tmp / "b.jsonl").string());
  EXPECT_EQ((*r.next())["x"], 1);
}

namespace {
// A rectified stereo rig with one laser plane and a mount height.
Rig sample_rig() {
  Rig rig;
  rig.image_size = {640, 480};
  rig.left.K = cv::Matx33d(500, 0, 320, 0, 501, 240, 0, 0, 1);
  rig.left.D = (cv::Mat_<double>(1, 5) << -0.1, 0.01, 0.001, -0.002, 0.0);
  rig.right = rig.left;
  rig.T = {-60, 0.5, 0.2};
  rig.R = cv::Matx33d::eye();
  rig.update_essential();
  rig.compute_rectification(0);
  rig.laser_planes = (cv::Mat_<double>(1, 4) << 0, 0.6, 0.8, 300);
  rig.mount_height_mm = 250;
  return rig;
}
}  // namespace

TEST(Rig, YamlRoundTripReadableByFileStorage) {
  TempDir tmp;
  const Rig rig = sample_rig();
  save_rig(tmp / "rig.yaml", rig, "test");

  cv::FileStorage fs((tmp / "rig.yaml").string(), cv::FileStorage::READ);
  ASSERT_TRUE(fs.isOpened());
  EXPECT_EQ(int(fs["image_width"]), 640);
  cv::Mat K1;
  fs["K1"] >> K1;
  EXPECT_DOUBLE_EQ(K1.at<double>(1, 1), 501);

  const Rig back = load_rig(tmp / "rig.yaml");
  ASSERT_TRUE(back.is_stereo());
  EXPECT_NEAR(back.baseline_mm(), rig.baseline_mm(), 1e-9);
  EXPECT_NEAR(cv::norm(back.Q, rig.Q, cv::NORM_INF), 0, 1e-9);
  EXPECT_EQ(*back.mount_height_mm, 250);
  EXPECT_NEAR(back.depth_from_disparity(back.disparity_from_depth(1234.5)), 1234.5, 1e-6);
  // Z = f B / d for a rectified pair.
  const double f = back.rectified_focal_px();
  EXPECT_NEAR(back.depth_from_disparity(f * back.baseline_mm() / 1000.0), 1000.0, 1e-6);
}

TEST(Rig, MissingKeyIsNamed) {
  TempDir tmp;
  { std::ofstream(tmp / "rig.yaml") << "%YAML:1.0\nimage_width: 640\nimage_height: 480\n"; }
  try {
    load_rig(tmp / "rig.yaml");
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ExitCode::bad_input);
    EXPECT_NE(std::string(e.what()).find("K1"), std::string::npos) << e.what();
  }
  { std::ofstream(tmp / "bad.yaml") << "%YAML:1.0\n{[[[\n"; }
  EXPECT_THROW(load_rig(tmp / "bad.yaml"), Error);
  EXPECT_THROW(load_rig(tmp / "none.yaml"), Error);
}

// OpenCV 4.6's YAML parser never returns on these (found by fuzz_scene and fuzz_camera_info; the
// first is the fuzzer's input reduced by line and character deletion): each must be bad input at
// once, naming the file and the line.
TEST(YamlFile, TextsThatHangOpenCVAreRefusedFirst) {
  TempDir tmp;
  for (const auto& [text, line] : std::vector<std::pair<std::string, std::string>>{
           {"%YAML:1.\n h:0\n--\n-", "line 3: indented less"},
           {"%YAML:1.0\n h: 0\n---\n-", "line 3: a second YAML document ('---')"},
           {"%YAML:1.0\n  h: 0\n k: 1\n", "line 3: indented less than the document's first line (line 2)"},
           {"%YAML:1.0\nK: [1, 2,\n---\n-\n", "line 3: a second YAML document ('---')"},
           {"%YAML:1.0\n---\nh: 0\n...\n-", "line 4: a second YAML document ('...')"},
           // the second fuzz_scene finding (after 25,000 runs), reduced
           {"%YAML:1.\n---...-}, { un_0, box_1 ] }\n", "line 2: text after '---'"},
           {"%YAML:1.0\nh: 0\n---x\n-", "line 3: a second YAML document ('---')"},
           // a 10-minute fuzz_camera_info run (camera_info text gets "%YAML:1.0\n" put first), and reduced
           {"%YAML:1.0\n --- ow!s: 1\n $\xd8:-\n ~--- d", "line 2: an indented '---'"},
           {"%YAML:1.0\n --- a: 1\n $b:-\n x", "line 2: an indented '---'"},
           {"%YAML:1.0\n...\nh: 0\n", "line 2: '...' before the document's first node"}}) {
    { std::ofstream(tmp / "hang.yaml") << text; }
    try {
      load_rig(tmp / "hang.yaml");
      ADD_FAILURE() << text;
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ExitCode::bad_input);
      EXPECT_NE(std::string(e.what()).find("hang.yaml: " + line), std::string::npos) << e.what();
    }
    EXPECT_THROW(open_yaml_text(text, "mem.yaml", "a rig YAML"), Error) << text;
  }
}

// The rule refuses nothing the project reads: OpenCV's own output, every YAML file in the source
// tree, and the real data's when present.
TEST(YamlFile, StructureRuleAcceptsEveryFileWeRead) {
  TempDir tmp;
  Rig rig = sample_rig();
  rig.laser_planes = (cv::Mat_<double>(2, 4) << 0, 0.6, 0.8, 300, 0.6, 0, 0.8, -40);
  save_rig(tmp / "rig.yaml", rig, "test");
  EXPECT_EQ(yaml_structure_problem(read_text_file(tmp / "rig.yaml")), "");
  size_t seen = 0;
  for (const fs::path root : {fs::path(BINOCLE_SOURCE_DIR), fs::path(BINOCLE_SOURCE_DIR) / "../shared/realdata"}) {
    if (!fs::is_directory(root)) continue;
    for (auto it = fs::recursive_directory_iterator(root); it != fs::recursive_directory_iterator(); ++it) {
      const std::string name = it->path().filename().string();
      if (it->is_directory() && (name.rfind("build", 0) == 0 || name == ".git")) {
        it.disable_recursion_pending();
        continue;
      }
      const auto ext = it->path().extension();
      if (!it->is_regular_file() || (ext != ".yaml" && ext != ".yml")) continue;
      ++seen;
      EXPECT_EQ(yaml_structure_problem(read_text_file(it->path())), "") << it->path();
    }
  }
  EXPECT_GT(seen, 20u);
}

// Several outputs appear together or not at all (issue #27: a full disk left the first ones).
TEST(OutputBatch, CommitsAllOrLeavesNothing) {
  TempDir tmp;
  {
    OutputBatch batch;
    write_text_atomically(tmp / "a.txt", "a");
    write_text_atomically(tmp / "new" / "deeper" / "b.txt", "b");
    EXPECT_FALSE(fs::exists(tmp / "a.txt"));  // staged, not yet in place
    OutputBatch inner;                        // joins: its commit is the outer one's
    write_text_atomically(tmp / "c.txt", "c");
    inner.commit();
    EXPECT_FALSE(fs::exists(tmp / "c.txt"));
    batch.commit();
  }
  EXPECT_EQ(read_text_file(tmp / "a.txt"), "a");
  EXPECT_EQ(read_text_file(tmp / "new" / "deeper" / "b.txt"), "b");
  EXPECT_EQ(read_text_file(tmp / "c.txt"), "c");

  TempDir tmp2;
  try {
    OutputBatch batch;
    write_text_atomically(tmp2 / "a.txt", "a");
    write_image(tmp2 / "out" / "grid.png", cv::Mat(4, 4, CV_8UC1, cv::Scalar(7)));
    write_atomically(tmp2 / "c.ply", [](const fs::path&) { throw_bad_input("c.ply", "disk full"); });
    batch.commit();
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ExitCode::bad_input);
  }
  EXPECT_TRUE(fs::is_empty(tmp2.path())) << "temporaries, outputs or created directories left behind";

  TempDir tmp3;  // an exception other than ours (an encoder's, a bug) cleans up as well
  try {
    OutputBatch batch;
    write_text_atomically(tmp3 / "a.txt", "a");
    write_atomically(tmp3 / "b.txt", [](const fs::path&) { throw std::runtime_error("x"); });
  } catch (const std::runtime_error&) {
  }
  EXPECT_TRUE(fs::is_empty(tmp3.path()));
  write_text_atomically(tmp3 / "d.txt", "d");  // no batch any more: written at once
  EXPECT_EQ(read_text_file(tmp3 / "d.txt"), "d");
}
