// Image, disparity, point-cloud and JSON file io. Every writer is atomic: it writes a
// temporary file beside the target and renames it, so a failed run leaves no half file.
#pragma once
#include <filesystem>
#include <functional>
#include <istream>
#include <memory>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

namespace binocle {

using json = nlohmann::json;
namespace fs = std::filesystem;

// Runs `write(tmp_path)` and renames tmp_path onto `path`; removes tmp_path on failure.
// The temporary keeps the target's extension, so OpenCV writers pick the right codec.
void write_atomically(const fs::path& path, const std::function<void(const fs::path& tmp)>& write);
void write_text_atomically(const fs::path& path, const std::string& text);

// Reads an image (8-bit, as cv::imread flags). Throws bad_input naming the file when it is
// missing or cannot be decoded.
cv::Mat read_image(const fs::path& path, int imread_flags = -1 /* cv::IMREAD_UNCHANGED */);
void write_image(const fs::path& path, const cv::Mat& image);

// PFM (Portable Float Map), Middlebury convention: bottom-to-top rows, little endian,
// invalid disparity = +inf. Reads 1-channel ("Pf") and 3-channel ("PF") maps as CV_32F.
cv::Mat read_pfm(const fs::path& path);
void write_pfm(const fs::path& path, const cv::Mat& image);  // CV_32FC1 or CV_32FC3
void write_pfm(std::ostream& out, const cv::Mat& image);
cv::Mat read_pfm(std::istream& in, const std::string& name_for_errors);

// 16-bit PNG disparity, KITTI convention: value = round(d * 256), 0 = invalid.
// Input/output disparity is CV_32F with invalid = non-finite or <= 0.
void write_disparity_png16(const fs::path& path, const cv::Mat& disparity);
cv::Mat read_disparity_png16(const fs::path& path);

// Reads a disparity map by extension: .pfm or .png (16-bit KITTI).
cv::Mat read_disparity(const fs::path& path);

// PLY point cloud (binary little endian), optional per-point colour (CV_8UC3, BGR, same count).
struct PointCloud {
  std::vector<cv::Point3f> points;
  std::vector<cv::Vec3b> colors_bgr;  // empty or one per point
};
void write_ply(const fs::path& path, const PointCloud& cloud, const std::string& comment = "");
PointCloud read_ply(const fs::path& path);

// JSON files. read_json throws bad_input naming the file and the parse position.
json read_json(const fs::path& path);
void write_json(const fs::path& path, const json& value, int indent = 2);

// JSON Lines: one record per line, on a file or on stdin/stdout for "-".
class JsonLinesReader {
 public:
  explicit JsonLinesReader(const std::string& path_or_dash);
  ~JsonLinesReader();
  // Next record; nullopt at end. Blank lines are skipped. Malformed line -> bad_input with
  // its line number.
  std::optional<json> next();
  const std::string& name() const { return name_; }
  int line_number() const { return line_; }

 private:
  std::string name_;
  std::unique_ptr<std::istream> owned_;
  std::istream* in_ = nullptr;
  int line_ = 0;
};

// Writes one compact record per line and flushes, so downstream pipeline stages see each
// frame as soon as it is done. "-" is stdout.
class JsonLinesWriter {
 public:
  explicit JsonLinesWriter(const std::string& path_or_dash);
  ~JsonLinesWriter();
  void write(const json& record);
  // For a file target: renames the temporary onto the target. Without close(), the
  // destructor discards the temporary (a failed run leaves no half file).
  void close();

 private:
  std::unique_ptr<std::ostream> owned_;
  std::ostream* out_ = nullptr;
  fs::path target_, tmp_;
};

// Numeric conversions for JSON.
json to_json(const cv::Mat& m);  // a matrix as nested arrays (rows)
cv::Mat mat_from_json(const json& j, const std::string& what);

}  // namespace binocle
