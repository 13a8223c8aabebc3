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
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

namespace binocle {

using json = nlohmann::json;
namespace fs = std::filesystem;

// Runs `write(tmp_path)` and renames tmp_path onto `path`; removes tmp_path on failure.
// The temporary keeps the target's extension, so OpenCV writers pick the right codec.
// A symlink is followed (the rename lands on its target, the link stays); a target that exists
// and is not a regular file (device, FIFO, socket, /dev/stdout) is written in place, never
// renamed over. An unwritable directory is bad input naming it.
void write_atomically(const fs::path& path, const std::function<void(const fs::path& tmp)>& write);
void write_text_atomically(const fs::path& path, const std::string& text);

// Outputs that appear together or not at all. While a batch lives on this thread, write_atomically
// writes each file to its temporary but leaves the rename to commit(), which renames them all in
// the order written; a batch destroyed before commit() (an error, an interrupt) removes its
// temporaries and the directories its writes created. A batch opened inside another joins it
// (the outer one commits). Device and FIFO targets are written at once, as without a batch.
class OutputBatch {
 public:
  OutputBatch();
  ~OutputBatch();
  OutputBatch(const OutputBatch&) = delete;
  OutputBatch& operator=(const OutputBatch&) = delete;
  void commit();

  struct State;

 private:
  std::unique_ptr<State> state_;  // null when joined to an outer batch
};
// A whole file as text; throws bad_input naming it when missing or unreadable.
std::string read_text_file(const fs::path& path);

// Reads an image (8-bit, as cv::imread flags). Throws bad_input naming the file when it is
// missing or cannot be decoded.
// Usage error (exit 2) naming `option` when OpenCV has no writer for `path`'s extension; checked
// before a tool writes anything, so a bad name does not leave the other outputs behind. An empty
// path passes.
void check_image_output(const std::string& path, const std::string& option);

cv::Mat read_image(const fs::path& path, int imread_flags = -1 /* cv::IMREAD_UNCHANGED */);
void write_image(const fs::path& path, const cv::Mat& image);
// The image in grey: 3 channels are taken as BGR, 4 as BGRA (OpenCV's weights); any other image is
// returned as it is (shared, depth unchanged).
cv::Mat to_grey(const cv::Mat& image);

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

// Input limits, checked before anything is allocated (docs/formats.md "Limits").
inline constexpr int kMaxJsonDepth = 256;              // nesting of arrays/objects in one JSON value
inline constexpr int kMaxImageSide = 32768;            // px, PFM headers and rig image sizes
inline constexpr long long kMaxImagePixels = 1LL << 27;  // px per image (134 M)

// Throws bad_input naming `file` unless 0 < width, height <= kMaxImageSide and width * height <=
// kMaxImagePixels.
void check_image_size(long long width, long long height, const std::string& file, const std::string& what);

// True when `text` is well-formed UTF-8 (no overlong forms, surrogates or code points past
// U+10FFFF): every string that reaches a JSON output must be, or nlohmann's dump throws.
bool is_valid_utf8(std::string_view text);

// Parses one JSON value. Nesting deeper than kMaxJsonDepth, malformed text and numbers out of
// range are bad_input "<where>: ..." (an overflow names its field); never a crash.
json parse_json(std::string_view text, const std::string& where);

// JSON files ("-" = stdin). read_json throws bad_input naming the file and the parse position.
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
  int fd_ = -1;
  bool owns_fd_ = false, eof_ = false;
  std::string buffer_;
  size_t start_ = 0;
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
  // destructor discards the temporary (a failed run leaves no half file). After SIGINT/SIGTERM
  // close() discards it too and throws Error(ExitCode::interrupted), unless keep_when_interrupted()
  // was called (a live log that ends at the interrupt is complete).
  void close();
  void keep_when_interrupted() { keep_when_interrupted_ = true; }

 private:
  std::unique_ptr<std::ostream> owned_;
  std::ostream* out_ = nullptr;
  fs::path target_, tmp_;
  bool to_stdout_ = false, in_place_ = false, keep_when_interrupted_ = false;
};

// `dir / (name + suffix)` for an output named by a record (its frame): `name` must be a plain
// file name (no '/', '\\', control bytes, not "." or ".."), else bad_input naming `what`.
// The writer creates `dir` when it writes (so bad input leaves no empty directory).
fs::path file_in_dir(const std::string& dir, const std::string& name, const std::string& suffix,
                     const std::string& what);

// Writes `text` to stdout and flushes. A closed pipe (EPIPE) throws Error(ExitCode::broken_pipe),
// any other failure (e.g. a full disk) bad_input "<stdout>: write failed: ...".
void write_stdout(const std::string& text);
// Flushes stdout and throws as write_stdout does when anything written to it failed.
void check_stdout();

// Numeric conversions for JSON.
json to_json(const cv::Mat& m);  // a matrix as nested arrays (rows)
cv::Mat mat_from_json(const json& j, const std::string& what);

}  // namespace binocle
