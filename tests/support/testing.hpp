// Shared test helpers: paths, temp dirs, running the real binaries.
#pragma once
#include <map>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "binocle/io.hpp"
#include "binocle/rig.hpp"

namespace binocle::testing {

fs::path source_dir();          // the repository
fs::path bin_dir();             // build/bin
fs::path opencv_data_dir();     // /usr/share/doc/opencv-doc/examples/data
bool have_opencv_data();
fs::path realdata_dir();        // ../shared/realdata beside the repository (may be absent)

// realdata/laser/redline_floor's camera and laser plane (its README: the source's calibration) as a
// mono rig: K, plumb-bob distortion, and the plane A x + B y + C z + D = 0 (metres) as n . X = d (mm).
Rig redline_floor_rig();

constexpr double kDeg = 180.0 / 3.14159265358979323846;  // degrees per radian

// The angle of the rotation a * b^T (deg): how far apart two rotation matrices are.
double rotation_angle_deg(const cv::Matx33d& a, const cv::Matx33d& b);

// A fresh empty directory, removed at destruction.
class TempDir {
 public:
  TempDir();
  ~TempDir();
  const fs::path& path() const { return path_; }
  fs::path operator/(const std::string& name) const { return path_ / name; }

 private:
  fs::path path_;
};

struct RunResult {
  int exit_code = -1;
  std::string out, err;
};
// Parses a tool's stdout (or a .jsonl file's text) as JSON Lines (blank lines skipped).
std::vector<json> parse_records(const std::string& out);
// A whole file as text ("" when it cannot be read).
std::string read_text(const fs::path& path);
// Every file under `dir` by relative path, for comparing two runs' outputs: bytes as they are,
// except what names the run: YAML comment lines and top-level `meta:` lines (provenance), and
// JSON / JSON Lines records' "meta" (argv, time).
std::map<std::string, std::string> files_without_run_names(const fs::path& dir);

// Runs build/bin/<tool> with arguments (no shell), capturing stdout and stderr; `stdin_text`
// is fed on standard input.

// In a forked child: replaces the process with build/bin/<tool> (exit 127 when it cannot).
[[noreturn]] void exec_tool(const std::string& tool, const std::vector<std::string>& args);

RunResult run_tool(const std::string& tool, const std::vector<std::string>& args,
                   const std::string& stdin_text = "");

// True when BINOCLE_TARGET_TESTS=1: the tests of targets not met yet run instead of skipping.
bool run_target_tests();

}  // namespace binocle::testing

// First line of a test whose issue target the code does not meet yet: the test is skipped with
// `why` (one line: what is measured against what) unless BINOCLE_TARGET_TESTS=1, so ctest lists
// it and `BINOCLE_TARGET_TESTS=1 ctest -R NAME` shows how far off it is. Figures: docs/results.md.
#define BINOCLE_TARGET_NOT_MET(why)                                              \
  do {                                                                           \
    if (!binocle::testing::run_target_tests())                                   \
      GTEST_SKIP() << "target not met yet: " << why << " (docs/results.md)";     \
  } while (0)
