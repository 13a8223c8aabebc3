#include "binocle/yaml_file.hpp"

#include <algorithm>
#include <exception>
#include <string_view>

#include <opencv2/core.hpp>

#include "binocle/error.hpp"
#include "binocle/input_path.hpp"
#include "binocle/io.hpp"

namespace binocle {

namespace fs = std::filesystem;

namespace {

// OpenCV's parser takes any line starting "---" or "..." as a document's start or end, whatever
// follows on the line.
bool is_document_marker(std::string_view content) { return content.rfind("---", 0) == 0 || content.rfind("...", 0) == 0; }

bool blank_or_comment(std::string_view rest) {
  const size_t first = rest.find_first_not_of(" \t");
  return first == std::string_view::npos || rest[first] == '#';
}

// OpenCV also reads gzipped storage by path; its text is not checked here (XML and JSON text is
// recognised by check_yaml_structure itself).
bool is_gzip_name(const fs::path& path) { return path.extension() == ".gz"; }

void check_yaml_structure(std::string_view text, const std::string& name) {
  const size_t first = text.find_first_not_of(" \t\r\n");
  if (first != std::string_view::npos && (text[first] == '<' || text[first] == '{')) return;  // XML, JSON
  const std::string problem = yaml_structure_problem(text);
  if (!problem.empty()) throw_bad_input(name, problem);
}

}  // namespace

std::string yaml_structure_problem(std::string_view text) {
  size_t root_indent = std::string_view::npos, root_line = 0;
  size_t line_no = 0;
  for (size_t at = 0; at < text.size();) {
    ++line_no;
    size_t end = text.find('\n', at);
    if (end == std::string_view::npos) end = text.size();
    std::string_view line = text.substr(at, end - at);
    at = end + 1;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    const size_t indent = line.find_first_not_of(' ');
    if (indent == std::string_view::npos || line[indent] == '#') continue;  // blank or comment
    const std::string_view content = line.substr(indent);
    if (root_indent == std::string_view::npos) {  // before the document's first node
      if (indent == 0 && content[0] == '%') continue;
      if (is_document_marker(content)) {  // OpenCV skips the indentation of a marker line too
        if (indent == 0 && content[0] == '-' && blank_or_comment(content.substr(3))) continue;
        if (indent > 0) return "line " + std::to_string(line_no) + ": an indented '" + std::string(content.substr(0, 3)) + "'";
        if (content[0] == '.') return "line " + std::to_string(line_no) + ": '...' before the document's first node";
        return "line " + std::to_string(line_no) + ": text after '---' (start the document on the next line)";
      }
      root_indent = indent;
      root_line = line_no;
      continue;
    }
    const std::string where = "line " + std::to_string(line_no) + ": ";
    if (is_document_marker(content))
      return where + "a second YAML document ('" + std::string(content.substr(0, 3)) + "'); one document per file";
    if (indent < root_indent)
      return where + "indented less than the document's first line (line " + std::to_string(root_line) + ")";
  }
  return {};
}

namespace {

// Opens with `open`; any parser failure, or a root that is not a map, is bad input naming `file`.
template <class Open>
cv::FileStorage open_checked(const std::string& file, const std::string& what, Open open) {
  cv::FileStorage storage;
  std::string problem;
  try {
    if (!open(storage)) problem = "cannot open as YAML/XML";
    else if (!storage.root().isMap()) problem = "the document is not a map of keys (expected " + what + ")";
  } catch (const cv::Exception& e) {
    problem = "malformed YAML: " + e.err;
  } catch (const std::exception& e) {  // OpenCV's parser also throws std::length_error and the like
    problem = std::string("malformed YAML (") + e.what() + ")";
  }
  if (!problem.empty()) {
    std::replace(problem.begin(), problem.end(), '\n', ' ');
    throw_bad_input(file, problem);
  }
  return storage;
}

}  // namespace

cv::FileStorage open_yaml_file(const fs::path& path, const std::string& what) {
  const std::string file = path.string();
  const PathKind kind = input_path_kind(path);
  if (kind == PathKind::missing) throw_bad_input(file, "no such file");
  if (kind == PathKind::directory) throw_bad_input(file, "is a directory, expected " + what);
  if (fs::is_regular_file(path) && fs::file_size(path) == 0) throw_bad_input(file, "empty file (expected " + what + ")");
  if (!is_gzip_name(path)) check_yaml_structure(read_text_file(path), file);
  return open_checked(file, what, [&](cv::FileStorage& s) { return s.open(file, cv::FileStorage::READ); });
}

cv::FileStorage open_yaml_text(const std::string& text, const std::string& name, const std::string& what) {
  check_yaml_structure(text, name);
  return open_checked(name, what, [&](cv::FileStorage& s) {
    return s.open(text, cv::FileStorage::READ | cv::FileStorage::MEMORY | cv::FileStorage::FORMAT_YAML);
  });
}

}  // namespace binocle
