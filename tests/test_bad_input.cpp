// Issue #27: hostile input and a faulty machine, through the real binaries. Each case: the exit code
// of docs/formats.md "Exit codes", one stderr line naming the file and the problem, nothing left
// behind in the work directory, special files intact.
#include <algorithm>
#include <chrono>
#include <csignal>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <set>
#include <sstream>
#include <thread>

#include <fcntl.h>
#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>
#include <zlib.h>

#include "binocle/error.hpp"
#include "binocle/io.hpp"
#include "binocle/json_fields.hpp"
#include "binocle/rig.hpp"
#include "testing.hpp"

using namespace binocle;
using namespace binocle::testing;

namespace {

// One boxes.yaml frame (stereo, rig with rectification), rendered once for all cases.
struct Fixture {
  TempDir dir;
  fs::path rig, left, right, disp;
  bool ok = false;
};

Fixture& fixture() {
  static Fixture f = [] {
    Fixture x;
    const auto r = run_tool("binocle-synth", {(source_dir() / "data/scenes/boxes.yaml").string(), "-o",
                                              (x.dir / "ds").string(), "--frames", "1"});
    x.rig = x.dir / "ds/rig.yaml";
    x.left = x.dir / "ds/left/000000.png";
    x.right = x.dir / "ds/right/000000.png";
    x.disp = x.dir / "ds/truth/000000_disp.pfm";
    x.ok = r.exit_code == 0 && fs::exists(x.rig) && fs::exists(x.left) && fs::exists(x.disp);
    return x;
  }();
  return f;
}

void write_file(const fs::path& p, const std::string& text) { std::ofstream(p, std::ios::binary) << text; }

// The fixture's rig with the first entry of `key`'s data replaced by `value`.
std::string rig_with(const std::string& key, const std::string& value) {
  std::string t = read_text(fixture().rig);
  const size_t k = t.find("\n" + key + ":");
  const size_t d = t.find("data: [", k);
  if (k == std::string::npos || d == std::string::npos) return t;
  const size_t b = d + 7, e = t.find_first_of(",]", b);
  return t.replace(b, e - b, " " + value);
}

// The fixture's rig with one matrix declaring rows x cols beyond its data (OpenCV would allocate them).
std::string rig_declaring(const std::string& key, int rows, int cols) {
  std::string t = read_text(fixture().rig);
  const size_t k = t.find("\n" + key + ":");
  const size_t r = t.find("rows:", k), c = t.find("cols:", k);
  if (k == std::string::npos || r == std::string::npos || c == std::string::npos) return t;
  t.replace(c + 5, t.find('\n', c) - c - 5, " " + std::to_string(cols));
  return t.replace(r + 5, t.find('\n', r) - r - 5, " " + std::to_string(rows));
}

std::string png_bytes(int w, int h) {
  std::vector<uchar> buf;
  cv::imencode(".png", cv::Mat(h, w, CV_8UC3, cv::Scalar(90, 120, 200)), buf);
  return {buf.begin(), buf.end()};
}

// A small PNG cut to half its bytes, with one IDAT byte flipped, or declaring another size (with a
// correct IHDR CRC): damage libpng would report on stderr by itself.
std::string png_cut() {
  const std::string png = png_bytes(64, 48);
  return png.substr(0, png.size() / 2);
}
std::string png_flipped() {
  std::string png = png_bytes(64, 48);
  png[png.find("IDAT") + 10] ^= 0x5A;
  return png;
}
std::string png_declaring(uint32_t w, uint32_t h) {
  std::string png = png_bytes(4, 4);
  for (int i = 0; i < 4; ++i) {
    png[size_t(16 + i)] = char((w >> (24 - 8 * i)) & 0xFF);
    png[size_t(20 + i)] = char((h >> (24 - 8 * i)) & 0xFF);
  }
  const uint32_t crc = uint32_t(crc32(0L, reinterpret_cast<const Bytef*>(png.data() + 12), 17));
  for (int i = 0; i < 4; ++i) png[size_t(29 + i)] = char((crc >> (24 - 8 * i)) & 0xFF);
  return png;
}

// The fixture's left image as a JPEG whose entropy-coded data has a run of 0xFF bytes at a third:
// complete (an end-of-image marker), decodable with garbage, and libjpeg warns on stderr.
std::string jpeg_damaged() {
  std::vector<uchar> jpg;
  cv::imencode(".jpg", cv::imread(fixture().left.string()), jpg);
  std::fill(jpg.begin() + std::ptrdiff_t(jpg.size() / 3), jpg.begin() + std::ptrdiff_t(jpg.size() / 3 + 50), uchar(0xFF));
  return {jpg.begin(), jpg.end()};
}

// The boxes scene with its name replaced by bytes that are not UTF-8.
std::string scene_with_bad_name() {
  std::string t = read_text(source_dir() / "data/scenes/boxes.yaml");
  const size_t k = t.find("\nname: ");
  return t.replace(k + 1, t.find('\n', k + 1) - k - 1, "name: \"bo\xff\xfexes\"");
}

std::set<std::string> listing(const fs::path& dir) {
  std::set<std::string> names;
  for (const auto& e : fs::recursive_directory_iterator(dir)) names.insert(e.path().lexically_relative(dir).string());  // links not resolved
  return names;
}

// stderr holds only the tool's own lines, exactly one of them an error, and ends with it.
void expect_one_error_line(const std::string& err, const std::string& tool) {
  std::istringstream in(err);
  int errors = 0;
  std::string line, last;
  while (std::getline(in, line)) {
    EXPECT_EQ(line.rfind(tool + ": ", 0), 0u) << "a line not from " << tool << ": " << line.substr(0, 300);
    errors += line.find(": error: ") != std::string::npos;
    last = line;
  }
  EXPECT_EQ(errors, 1) << err.substr(0, 600);
  EXPECT_EQ(last.rfind(tool + ": error: ", 0), 0u) << err.substr(0, 600);
}

struct Case {
  std::string name, tool;
  std::vector<std::string> args;  // "@/x" is the work directory's x
  std::string stdin_text;
  int exit_code;
  std::string err_has;            // the one stderr line must contain it
};

// Runs the case in a fresh work directory holding `files`; checks exit code, one stderr line and
// that the directory holds exactly `files` afterwards.
void run_case(const Case& c, const std::map<std::string, std::string>& files = {}) {
  SCOPED_TRACE(c.name);
  TempDir work;
  for (const auto& [n, text] : files) write_file(work / n, text);
  const auto before = listing(work.path());
  std::vector<std::string> args;
  for (auto a : c.args) {
    if (a.rfind("@/", 0) == 0) a = (work / a.substr(2)).string();
    args.push_back(a);
  }
  const auto r = run_tool(c.tool, args, c.stdin_text);
  EXPECT_EQ(r.exit_code, c.exit_code) << r.err.substr(0, 600);
  expect_one_error_line(r.err, c.tool);
  EXPECT_NE(r.err.find(c.err_has), std::string::npos) << r.err.substr(0, 600);
  EXPECT_LT(r.err.size(), 600u);
  EXPECT_TRUE(std::none_of(r.err.begin(), r.err.end(), [](char ch) {
    return (static_cast<unsigned char>(ch) < 0x20 && ch != '\n') || ch == 0x7f;
  })) << "control bytes on stderr";
  EXPECT_EQ(listing(work.path()), before) << "files left behind or removed";
}

// Records on stdin every streaming reader must refuse with exit 3 (findings 1, 2, 8).
std::vector<std::pair<std::string, std::string>> hostile_lines() {
  return {{"deep nesting", std::string(150000, '[') + "\n"},
          {"number overflow", "{\"t\":1e400}\n"},
          {"overflow in a nested field", "{\"a\":{\"b\":[1,-1e999]}}\n"},
          {"over-long line", "{\"x\":" + std::string(10 << 20, '9') + "x}\n"},
          {"control bytes", std::string("{\"left\":\x01\x02\x1b[31m}\n")}};
}

const std::map<std::string, std::vector<std::string>> kStdinTools = {
    {"binocle-measure", {"-", "-o", "@/out.jsonl"}},
    {"binocle-disparity", {"-", "-o", "@/out"}},
    {"binocle-stripes", {"-", "-o", "@/out.jsonl"}},
    {"binocle-heading", {"-"}},
    {"binocle-track", {"-", "-o", "@/out.jsonl"}},
    {"binocle-avoid", {"decide", "-", "-o", "@/out.jsonl"}},
};

}  // namespace

TEST(BadInput, HostileStdinRecordsExit3InEveryReader) {
  for (const auto& [tool, args] : kStdinTools)
    for (const auto& [what, text] : hostile_lines()) {
      const std::string want = what == "deep nesting" ? "nested deeper than"
                               : what == "number overflow" ? "field 't': number 1e400 is out of range"
                               : what == "overflow in a nested field" ? "field 'a.b[]'"
                                                                       : "<stdin>";
      run_case({tool + ": " + what, tool, args, text, 3, want});
    }
}

// fuzz_records_measure / fuzz_records_avoid: a record number a tool casts to int (a stripe id, an
// image width) outside int's range, or a point so far that a height band's index overflowed, was
// undefined behaviour (UBSan: float-cast-overflow); now exit 3.
TEST(BadInput, RecordNumbersBeyondIntAreBadInput) {
  run_case({"measure: stripe id 1e300", "binocle-measure", {"-", "-o", "@/out.jsonl"},
            "{\"points3d\":[[1,2,300,1e300],[1,2,301,1],[1,2,302,1]]}\n", 3,
            "points3d[0][3] (stripe id) must be a number in int's range"});
  run_case({"measure: mono stripe id 1e300", "binocle-measure", {"-", "-o", "@/out.jsonl"},
            "{\"mode\":\"mono\",\"stripes\":[{\"id\":1,\"laser\":0}],\"points3d\":[[1,2,3,-1e300]]}\n", 3,
            "points3d[0][3] (stripe id) must be a number in int's range"});
  run_case({"measure: a point 1e308 mm away", "binocle-measure", {"-", "-o", "@/out.jsonl"},
            "{\"points3d\":[[1,2,300],[-5e306,2,301],[1,2,302]]}\n", 3, "points3d[1] is not finite or beyond 1e9 mm"});
  run_case({"avoid: image_width 1e300", "binocle-avoid", {"decide", "-", "-o", "@/out.jsonl"},
            "{\"image_width\":1e300,\"obstacles\":[]}\n", 3, "image_width must be a number in int's range"});
  EXPECT_EQ(json_int(json(-2147483648.0), "r", "f"), std::numeric_limits<int>::min());
  EXPECT_EQ(json_int(json(2147483647.9), "r", "f"), std::numeric_limits<int>::max());
  EXPECT_EQ(json_int(json(-3.7), "r", "f"), -3);
  for (const json& bad : {json(2147483648.0), json(-2147483649.0), json(1e300), json("7"), json(nullptr)})
    EXPECT_THROW(json_int(bad, "r", "f"), Error) << bad.dump();
}

// fuzz_records_frames: a record naming a file whose name is longer than NAME_MAX made
// std::filesystem throw (exit 1); now it is bad input naming the path, in every reader.
TEST(BadInput, NamesTooLongToLookUpAreBadInput) {
  const std::string name = std::string(300, 'a');
  run_case({"heading: left too long", "binocle-heading", {"-"}, "{\"left\":\"" + name + ".png\"}\n", 3,
            "cannot be looked up: File name too long"});
  run_case({"measure: rig too long", "binocle-measure", {"-", "-o", "@/out.jsonl"},
            "{\"disparity\":\"d.pfm\",\"rig\":\"" + name + ".yaml\"}\n", 3, "cannot be looked up: File name too long"});
  for (const auto& read : std::vector<std::function<void(const fs::path&)>>{
           [](const fs::path& p) { read_image(p); }, [](const fs::path& p) { read_pfm(p); },
           [](const fs::path& p) { read_ply(p); }, [](const fs::path& p) { load_rig(p); },
           [](const fs::path& p) { read_disparity(p); }})
    try {
      read(fs::path("/tmp") / (name + ".pfm"));
      FAIL() << "no throw";
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ExitCode::bad_input);
      EXPECT_NE(std::string(e.what()).find("File name too long"), std::string::npos) << e.what();
    }
}

TEST(BadInput, RectifyReadsNothingBeforeItsInputAndLeavesNoOutdir) {
  if (!fixture().ok) GTEST_SKIP() << "binocle-synth fixture not rendered";
  run_case({"rectify deep nesting", "binocle-rectify", {"--rig", fixture().rig.string(), "-o", "@/out", "-"},
            std::string(150000, '[') + "\n", 3, "nested deeper than"});
  run_case({"rectify missing image", "binocle-rectify",
            {"--rig", fixture().rig.string(), "-o", "@/out", "@/nope.png", fixture().right.string()}, "", 3,
            "nope.png: no such file"});
}

TEST(BadInput, FileInputs) {
  if (!fixture().ok) GTEST_SKIP() << "binocle-synth fixture not rendered";
  const std::string rig = fixture().rig.string(), disp = fixture().disp.string();
  const std::vector<std::pair<Case, std::map<std::string, std::string>>> cases = {
      {{"PFM declaring 100000x100000", "binocle-measure", {"@/huge.pfm", "--rig", rig}, "", 3, "huge.pfm: PFM header declares 100000x100000"},
       {{"huge.pfm", "Pf\n100000 100000\n-1\n"}}},
      {{"PFM declaring more than it holds", "binocle-measure", {"@/short.pfm", "--rig", rig}, "", 3, "short.pfm: truncated PFM data"},
       {{"short.pfm", "Pf\n4000 3000\n-1\n" + std::string(64, '\0')}}},
      {{"rig declaring 100000x100000", "binocle-measure", {disp, "--rig", "@/rig.yaml"}, "", 3, "rig.yaml: image_width x image_height 100000x100000"},
       {{"rig.yaml", "%YAML:1.0\n---\nimage_width: 100000\nimage_height: 100000\n"}}},
      {{"empty rig", "binocle-measure", {disp, "--rig", "@/rig.yaml"}, "", 3, "rig.yaml: empty file"}, {{"rig.yaml", ""}}},
      {{"rig K1 NaN", "binocle-measure", {disp, "--rig", "@/rig.yaml"}, "", 3, "rig.yaml: key 'K1' has a NaN"},
       {{"rig.yaml", rig_with("K1", ".Nan")}}},
      {{"rig T inf", "binocle-measure", {disp, "--rig", "@/rig.yaml"}, "", 3, "rig.yaml: key 'T' has a NaN or infinite"},
       {{"rig.yaml", rig_with("T", ".Inf")}}},
      {{"rig Q NaN", "binocle-measure", {disp, "--rig", "@/rig.yaml"}, "", 3, "rig.yaml: key 'Q' has a NaN"},
       {{"rig.yaml", rig_with("Q", ".Nan")}}},
      {{"rig matrix declaring 100000x100000", "binocle-measure", {disp, "--rig", "@/rig.yaml"}, "", 3,
        "rig.yaml: key 'K1' is not a matrix (rows x cols must match its data)"},
       {{"rig.yaml", rig_declaring("K1", 100000, 100000)}}},
      {{"rig matrix declaring more than its data", "binocle-measure", {disp, "--rig", "@/rig.yaml"}, "", 3,
        "rig.yaml: key 'K1' is not a matrix (rows x cols must match its data)"},
       {{"rig.yaml", rig_declaring("K1", 4, 4)}}},
      {{"--points overflow", "binocle-measure", {"--points", "@/p.json"}, "", 3, "p.json: field 'points3d[][]': number 1e400 is out of range"},
       {{"p.json", "{\"points3d\":[[1,2,1e400,0]]}"}}},
      {{"--points deep", "binocle-measure", {"--points", "@/p.json"}, "", 3, "p.json: JSON nested deeper"},
       {{"p.json", std::string(100000, '[')}}},
      {{"--config overflow", "binocle-disparity", {"--config", "@/c.json", "--dump-config"}, "", 3, "c.json: field 'max_disp'"},
       {{"c.json", "{\"max_disp\": 1e400}"}}},
      {{"1x1 image to heading", "binocle-heading", {"@/one.png"}, "", 3, "one.png: image is 1x1, too small"}, {}},
      {{"truncated JPEG", "binocle-heading", {"@/cut.jpg"}, "", 3, "cut.jpg: truncated JPEG"}, {}},
      {{"frame name with ..", "binocle-disparity", {"-", "-o", "@/out"},
        "{\"left\":\"" + fixture().left.string() + "\",\"right\":\"" + fixture().right.string() +
            "\",\"frame\":\"../evil\"}\n",
        3, "frame name '../evil' is not a plain file name"},
       {}},
      {{"measure grid frame traversal", "binocle-measure", {"-", "--rig", rig, "--grid", "@/g"},
        "{\"disparity\":\"" + disp + "\",\"frame\":\"a/../../b\"}\n", 3, "is not a plain file name"},
       {}},
      {{"wrong JSON type", "binocle-disparity", {"-", "-o", "@/out"}, "{\"left\":123,\"right\":\"r.png\"}\n", 3, "field 'left' must be a string"}, {}},
      {{"--max-disp 17 is a usage error", "binocle-disparity", {"a.png", "b.png", "-o", "@/d.pfm", "--max-disp", "17"}, "", 2, "--max-disp"}, {}},
      {{"--depth without --rig", "binocle-disparity", {"a.png", "b.png", "-o", "@/d.pfm", "--depth", "@/z.pfm"}, "", 2, "--depth needs --rig"}, {}},
      {{"fitdepth on 8 identical pairs", "binocle-fitdepth", {"@/same.csv", "--inverse-offset", "-o", "@/m.yaml"}, "", 4,
        "8 pairs at 1 distinct disparity but model poly3 has 4 parameters"},
       {{"same.csv", "10,1000\n10,1000\n10,1000\n10,1000\n10,1000\n10,1000\n10,1000\n10,1000\n"}}},
      {{"fitdepth JSON Lines overflow", "binocle-fitdepth", {"@/p.jsonl", "-o", "@/m.yaml"}, "", 3,
        "p.jsonl: line 2: field 'distance_mm': number 1e999 is out of range"},
       {{"p.jsonl", "{\"disparity_px\":10,\"distance_mm\":1000}\n{\"disparity_px\":20,\"distance_mm\":1e999}\n"}}},
      {{"measure --left of another size", "binocle-measure", {disp, "--rig", rig, "--left", "@/small.png"}, "", 3,
        "small.png: left image is 2x2 but the disparity is"},
       {{"small.png", png_bytes(2, 2)}}},
      {{"avoid decide reads a directory", "binocle-avoid", {"decide", "@/", "-o", "@/d.jsonl"}, "", 3, "is a directory"}, {}},
      {{"unwritable output directory", "binocle-measure", {disp, "--rig", rig, "-o", "/proc/self/x/out.json"}, "", 3, "/proc/self/x"}, {}},
      {{"JPEG with damaged data", "binocle-heading", {"@/bad.jpg"}, "", 3, "bad.jpg: corrupt JPEG: "},
       {{"bad.jpg", jpeg_damaged()}}},
      {{"truncated PNG", "binocle-heading", {"@/cut.png"}, "", 3, "cut.png: truncated PNG"}, {{"cut.png", png_cut()}}},
      {{"PNG with a damaged chunk", "binocle-heading", {"@/bad.png"}, "", 3, "bad.png: damaged PNG: CRC mismatch in chunk 'IDAT'"},
       {{"bad.png", png_flipped()}}},
      {{"PNG declaring 100000x100000", "binocle-heading", {"@/huge.png"}, "", 3, "huge.png: PNG header declares 100000x100000"},
       {{"huge.png", png_declaring(100000, 100000)}}},
      {{"disparity --color with no image format", "binocle-disparity",
        {fixture().left.string(), fixture().right.string(), "-o", "@/d.pfm", "--color", "@/v.xyz"}, "", 2,
        "--color " }, {}},
      {{"fitdepth --plot with no image format", "binocle-fitdepth", {"@/p.csv", "-o", "@/m.yaml", "--plot", "@/f.xyz"},
        "", 2, "--plot "},
       {{"p.csv", "10,1000\n20,500\n30,333\n40,250\n50,200\n"}}},
      {{"stripes mono image of another size than the rig", "binocle-stripes", {"@/small.png", "--rig", rig}, "", 3,
        "small.png: is 32x24 but the rig says"},
       {{"small.png", png_bytes(32, 24)}}},
      {{"record laser plane with a zero normal", "binocle-stripes", {"-", "--rig", rig},
        "{\"left\":\"" + fixture().left.string() + "\",\"lasers\":[{\"plane\":[0,0,0,100]}]}\n", 3,
        "field 'lasers[0].plane' has a zero normal"},
       {}},
      // fuzz_png16: a 144-byte file OpenCV handed to GDCM, whose DICOM reader allocated gigabytes.
      {{"DICOM file as an image", "binocle-heading", {"@/scan.png"}, "", 3,
        "scan.png: not an image Binocle reads (PNG, JPEG, BMP, TIFF, PNM, WebP)"},
       {{"scan.png", std::string(128, '\0') + "DICM" + std::string(16, '\xFF')}}},
      {{"BMP declaring 100000x100000", "binocle-heading", {"@/huge.bmp"}, "", 3, "huge.bmp: BMP header declares 100000x100000"},
       {{"huge.bmp", std::string("BM") + std::string(16, '\0') + std::string("\xA0\x86\x01\x00\xA0\x86\x01\x00", 8) +
                         std::string(32, '\0')}}},
      {{"PGM declaring 100000x100000", "binocle-heading", {"@/huge.pgm"}, "", 3, "huge.pgm: PNM header declares 100000x100000"},
       {{"huge.pgm", "P5\n# made by hand\n100000 100000\n255\n" + std::string(64, '\0')}}},
      {{"an endless device as an image", "binocle-heading", {"/dev/zero"}, "", 3, "/dev/zero: more than 1024 MiB: not an image file"}, {}},
      {{"scene name that is not UTF-8", "binocle-synth", {"@/s.yaml", "-o", "@/out"}, "", 3,
        "s.yaml: key 'name' is not valid UTF-8"},
       {{"s.yaml", scene_with_bad_name()}}},
  };
  for (const auto& [c, files] : cases) {
    if (c.name == "1x1 image to heading" || c.name == "truncated JPEG") {
      // Images are binary: made here, checked by the same rules.
      SCOPED_TRACE(c.name);
      TempDir work;
      if (c.name == "1x1 image to heading") {
        cv::imwrite((work / "one.png").string(), cv::Mat(1, 1, CV_8UC1, cv::Scalar(7)));
      } else {
        std::vector<uchar> jpg;
        cv::imencode(".jpg", cv::imread(fixture().left.string()), jpg);
        jpg.resize(jpg.size() / 2);
        write_file(work / "cut.jpg", std::string(jpg.begin(), jpg.end()));
      }
      const auto before = listing(work.path());
      const auto r = run_tool(c.tool, {(work / c.args[0].substr(2)).string()});
      EXPECT_EQ(r.exit_code, c.exit_code) << r.err;
      expect_one_error_line(r.err, c.tool);
      EXPECT_NE(r.err.find(c.err_has), std::string::npos) << r.err;
      EXPECT_EQ(listing(work.path()), before);
      continue;
    }
    run_case(c, files);
  }
}

// A frame named by more digits than a long long holds numbers no sequence: tracked, not exit 1.
TEST(BadInput, TrackFrameNamesBeyondLongLong) {
  if (!fixture().ok) GTEST_SKIP() << "binocle-synth fixture not rendered";
  TempDir work;
  const std::string name = "123456789012345678901234567890";
  fs::create_directories(work / "ds/left");
  fs::create_directories(work / "ds/right");
  fs::copy_file(fixture().left, work / "ds/left" / (name + ".png"));
  fs::copy_file(fixture().right, work / "ds/right" / (name + ".png"));
  fs::copy_file(fixture().rig, work / "ds/rig.yaml");
  const auto r = run_tool("binocle-track", {(work / "ds").string()});
  EXPECT_EQ(r.exit_code, 0) << r.err.substr(0, 600);
  const auto recs = parse_records(r.out);
  ASSERT_EQ(recs.size(), 1u);
  EXPECT_EQ(recs[0].value("frame", ""), name);
}

TEST(BadInput, MeasurePointsDirectory) {
  TempDir work;
  fs::create_directories(work / "d");
  const auto r = run_tool("binocle-measure", {"--points", (work / "d").string()});
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_NE(r.err.find("d: is a directory"), std::string::npos) << r.err;
}

// Finding 3: -o naming a device is written in place; a symlink is followed and stays a link.
TEST(BadInput, OutputsRespectWhatTheyReplace) {
  if (!fixture().ok) GTEST_SKIP() << "binocle-synth fixture not rendered";
  const std::string rig = fixture().rig.string(), disp = fixture().disp.string();
  for (const char* opt : {"-o", "--grid"}) {
    const auto r = run_tool("binocle-measure", {disp, "--rig", rig, opt, "/dev/null"});
    EXPECT_EQ(r.exit_code, 0) << r.err;
    struct stat st {};
    ASSERT_EQ(::stat("/dev/null", &st), 0);
    EXPECT_TRUE(S_ISCHR(st.st_mode)) << "/dev/null replaced by " << opt;
  }
  TempDir work;
  fs::create_directories(work / "real");
  fs::create_symlink("real/out.json", work / "link.json");
  const auto r = run_tool("binocle-measure", {disp, "--rig", rig, "-o", (work / "link.json").string()});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(fs::is_symlink(work / "link.json"));
  const json out = json::parse(read_text(work / "real/out.json"));
  EXPECT_EQ(out.value("format", ""), "binocle.obstacles/1");
  EXPECT_EQ(listing(work.path()), (std::set<std::string>{"link.json", "real", "real/out.json"}));
  // A JSON Lines -o that is a symlink, from stdin records.
  fs::create_symlink("real/recs.jsonl", work / "recs.jsonl");
  const auto s = run_tool("binocle-measure", {"-", "--rig", rig, "-o", (work / "recs.jsonl").string()},
                          "{\"disparity\":\"" + disp + "\"}\n");
  EXPECT_EQ(s.exit_code, 0) << s.err;
  EXPECT_TRUE(fs::is_symlink(work / "recs.jsonl"));
  EXPECT_EQ(parse_records(read_text(work / "real/recs.jsonl")).size(), 1u);
}

namespace {

struct Spawned {
  pid_t pid = -1;
  int stdin_fd = -1;  // our end of the child's stdin pipe
};

// Starts a tool with stdin a pipe we hold, stdout to `out_path`, stderr to `err_path`.
Spawned spawn(const std::string& tool, const std::vector<std::string>& args, const std::string& out_path,
              const std::string& err_path) {
  int p[2];
  if (::pipe(p) != 0) return {};
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::dup2(p[0], 0);
    ::close(p[1]);
    const int out = ::open(out_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int err = ::open(err_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ::dup2(out, 1);
    ::dup2(err, 2);
    exec_tool(tool, args);
  }
  ::close(p[0]);
  return {pid, p[1]};
}

int wait_exit(pid_t pid) {
  int status = 0;
  ::waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

}  // namespace

// Finding 5: a tool blocked reading stdin stops at SIGTERM/SIGINT within 0.5 s, exit 130, its -o
// file absent (never partial under its final name) and no temporary left.
// Waits until the process sleeps in poll() (its handlers are installed and it waits for input),
// by the kernel's wait channel; a fixed second where /proc has no wait channel. At most 30 s (a
// loaded machine, a sanitizer build).
void wait_until_blocked_in_poll(pid_t pid) {
  const fs::path wchan = fs::path("/proc") / std::to_string(pid) / "wchan";
  const auto t0 = std::chrono::steady_clock::now();
  while (std::chrono::steady_clock::now() - t0 < std::chrono::seconds(30)) {
    const std::string w = read_text(wchan);  // "0" while it runs
    if (w.empty()) {
      std::this_thread::sleep_for(std::chrono::milliseconds(1000));
      return;
    }
    if (w.find("poll") != std::string::npos) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
      return;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
}

TEST(BadInput, SignalInterruptsABlockedStdinRead) {
  for (const auto& [tool, args0] : kStdinTools) {
    for (const int sig : {SIGTERM, SIGINT}) {
      SCOPED_TRACE(tool + " signal " + std::to_string(sig));
      TempDir work;
      std::vector<std::string> args;
      for (auto a : args0) args.push_back(a.rfind("@/", 0) == 0 ? (work / a.substr(2)).string() : a);
      const Spawned s = spawn(tool, args, (work / "stdout").string(), (work / "stderr").string());
      ASSERT_GT(s.pid, 0);
      wait_until_blocked_in_poll(s.pid);
      const auto t0 = std::chrono::steady_clock::now();
      ::kill(s.pid, sig);
      const int rc = wait_exit(s.pid);
      const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      ::close(s.stdin_fd);
      EXPECT_EQ(rc, 130) << read_text(work / "stderr");
      // Under the sanitizers the exit itself includes LeakSanitizer's scan of the heap.
      EXPECT_LT(ms, getenv("BINOCLE_SANITIZED") ? 3000.0 : 500.0);
      EXPECT_EQ(listing(work.path()), (std::set<std::string>{"stderr", "stdout"}));
    }
  }
}

// Finding 4: a full stdout is an error (exit 3, one line); a closed pipe is quiet exit 141.
TEST(BadInput, StdoutFailuresAreReported) {
  if (!fixture().ok) GTEST_SKIP() << "binocle-synth fixture not rendered";
  const std::vector<std::pair<std::string, std::vector<std::string>>> writers = {
      {"binocle-measure", {fixture().disp.string(), "--rig", fixture().rig.string()}},
      {"binocle-heading", {fixture().left.string()}},
      {"binocle-disparity", {"--dump-config"}},
      {"binocle-measure", {"--dump-config"}},
  };
  for (const auto& [tool, args] : writers) {
    SCOPED_TRACE(tool + " " + args[0]);
    TempDir work;
    {
      const Spawned s = spawn(tool, args, "/dev/full", (work / "err").string());
      ::close(s.stdin_fd);
      EXPECT_EQ(wait_exit(s.pid), 3);
      const std::string err = read_text(work / "err");
      expect_one_error_line(err, tool);
      EXPECT_NE(err.find("<stdout>: write failed"), std::string::npos) << err;
    }
    {
      // stdout a pipe nobody reads: EPIPE on the first write.
      int p[2];
      ASSERT_EQ(::pipe(p), 0);
      const pid_t pid = ::fork();
      if (pid == 0) {
        ::close(p[0]);
        ::dup2(p[1], 1);
        const int err = ::open((work / "err2").c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
        ::dup2(err, 2);
        const int devnull = ::open("/dev/null", O_RDONLY);
        ::dup2(devnull, 0);
        exec_tool(tool, args);
      }
      ::close(p[0]);
      ::close(p[1]);
      EXPECT_EQ(wait_exit(pid), 141);
      EXPECT_EQ(read_text(work / "err2").find("error"), std::string::npos) << read_text(work / "err2");
    }
    EXPECT_EQ(listing(work.path()), (std::set<std::string>{"err", "err2"}));
  }
}

// A 1e308 mm pair is not a measurement: rejected like a negative one, the fit stays finite.
TEST(BadInput, FitdepthRejectsAbsurdDistances) {
  TempDir work;
  write_file(work / "p.csv", "10,1000\n20,500\n30,1e308\n40,250\n50,200\n25,400\n");
  const auto r = run_tool("binocle-fitdepth", {(work / "p.csv").string(), "--degree", "1", "-q"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json out = json::parse(r.out);
  EXPECT_EQ(out["samples"], 5);
  EXPECT_EQ(out["rejected"]["distance"], 1);
  for (const auto& m : out["models"]) EXPECT_TRUE(m["r2"].is_number()) << m.dump();
}

// The library side of the same rules, without processes.
TEST(BadInput, ParseJsonLimits) {
  EXPECT_NO_THROW(parse_json(std::string(kMaxJsonDepth, '[') + std::string(kMaxJsonDepth, ']'), "x"));
  EXPECT_THROW(parse_json(std::string(kMaxJsonDepth + 1, '[') + std::string(kMaxJsonDepth + 1, ']'), "x"), Error);
  try {
    parse_json("{\"a\":[{\"b\":1e400}]}", "f.json: line 2");
    FAIL() << "no throw";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ExitCode::bad_input);
    EXPECT_EQ(std::string(e.what()), "f.json: line 2: field 'a[].b': number 1e400 is out of range");
  }
  EXPECT_EQ(parse_json("{\"a\":[1,2.5,\"s\",null,true]}", "x"), json::parse("{\"a\":[1,2.5,\"s\",null,true]}"));
  EXPECT_THROW(file_in_dir("", "..", ".png", "x"), Error);
  EXPECT_THROW(file_in_dir("", "a/b", ".png", "x"), Error);
  EXPECT_THROW(file_in_dir("", "a\\b", ".png", "x"), Error);
  EXPECT_THROW(file_in_dir("", std::string("a\nb"), ".png", "x"), Error);
  EXPECT_EQ(file_in_dir("", "000001", "_disp.pfm", "x"), fs::path("000001_disp.pfm"));
}
