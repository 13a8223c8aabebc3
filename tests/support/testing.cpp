#include "testing.hpp"

#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <fstream>
#include <random>
#include <sstream>

#include <opencv2/calib3d.hpp>

namespace binocle::testing {

double rotation_angle_deg(const cv::Matx33d& a, const cv::Matx33d& b) {
  cv::Vec3d r;
  cv::Rodrigues(a * b.t(), r);
  return cv::norm(r) * kDeg;
}

fs::path source_dir() { return BINOCLE_SOURCE_DIR; }
fs::path bin_dir() { return BINOCLE_BIN_DIR; }
fs::path opencv_data_dir() { return BINOCLE_OPENCV_DATA; }
bool run_target_tests() {
  const char* v = std::getenv("BINOCLE_TARGET_TESTS");
  return v != nullptr && std::string(v) == "1";
}
bool have_opencv_data() { return fs::exists(opencv_data_dir() / "left01.jpg"); }
fs::path realdata_dir() { return source_dir().parent_path() / "shared" / "realdata"; }

Rig redline_floor_rig() {
  Rig rig;
  rig.image_size = {640, 480};
  rig.left.K = cv::Matx33d(514.41205, 0, 329.83671, 0, 685.92876, 237.71471, 0, 0, 1);
  rig.left.D = (cv::Mat_<double>(1, 5) << -0.350373, 0.158447, 0.000735, -0.000231, 0);
  const cv::Vec3d n(0.04493705, -0.93709475, 0.3461706);
  const double D = -0.16562456, s = cv::norm(n);
  rig.laser_planes = (cv::Mat_<double>(1, 4) << n[0] / s, n[1] / s, n[2] / s, -D * 1000.0 / s);
  return rig;
}

TempDir::TempDir() {
  std::random_device rd;
  path_ = fs::temp_directory_path() / ("binocle-test-" + std::to_string(::getpid()) + "-" + std::to_string(rd()));
  fs::create_directories(path_);
}
TempDir::~TempDir() {
  std::error_code ec;
  fs::remove_all(path_, ec);
}

namespace {
std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}
}  // namespace

std::vector<json> parse_records(const std::string& out) {
  std::vector<json> recs;
  std::istringstream lines(out);
  std::string line;
  while (std::getline(lines, line))
    if (line.find_first_not_of(" \t\r") != std::string::npos) recs.push_back(json::parse(line));
  return recs;
}

std::string read_text(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

std::map<std::string, std::string> files_without_run_names(const fs::path& dir) {
  std::map<std::string, std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (!e.is_regular_file()) continue;
    std::string text = read_text(e.path());
    const auto ext = e.path().extension();
    if (ext == ".json") {
      json j = json::parse(text);
      if (j.is_object()) j.erase("meta");
      text = j.dump();
    } else if (ext == ".yaml" || ext == ".jsonl") {
      std::istringstream in(text);
      std::string kept;
      for (std::string line; std::getline(in, line);) {
        if (ext == ".yaml" && (line.rfind("#", 0) == 0 || line.rfind("meta:", 0) == 0)) continue;
        if (ext == ".jsonl" && !line.empty()) {
          json j = json::parse(line);
          j.erase("meta");
          line = j.dump();
        }
        kept += line + "\n";
      }
      text = kept;
    }
    files[fs::relative(e.path(), dir).string()] = text;
  }
  return files;
}

void exec_tool(const std::string& tool, const std::vector<std::string>& args) {
  const std::string exe = (bin_dir() / tool).string();
  std::vector<std::string> argv_s{exe};
  argv_s.insert(argv_s.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& a : argv_s) argv.push_back(a.data());
  argv.push_back(nullptr);
  ::execv(exe.c_str(), argv.data());
  ::_exit(127);
}

RunResult run_tool(const std::string& tool, const std::vector<std::string>& args, const std::string& stdin_text) {
  TempDir io;
  const fs::path in_path = io / "stdin", out_path = io / "stdout", err_path = io / "stderr";
  { std::ofstream(in_path, std::ios::binary) << stdin_text; }
  const pid_t pid = ::fork();
  if (pid == 0) {
    const int in = ::open(in_path.c_str(), O_RDONLY);
    const int out = ::open(out_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int err = ::open(err_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ::dup2(in, 0);
    ::dup2(out, 1);
    ::dup2(err, 2);
    exec_tool(tool, args);
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  RunResult r;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  r.out = slurp(out_path);
  r.err = slurp(err_path);
  return r;
}

}  // namespace binocle::testing
