#include "binocle/yaml_file.hpp"

#include <algorithm>
#include <exception>

#include <opencv2/core.hpp>

#include "binocle/error.hpp"

namespace binocle {

namespace fs = std::filesystem;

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
  if (!fs::exists(path)) throw_bad_input(file, "no such file");
  if (fs::is_directory(path)) throw_bad_input(file, "is a directory, expected " + what);
  if (fs::is_regular_file(path) && fs::file_size(path) == 0) throw_bad_input(file, "empty file (expected " + what + ")");
  return open_checked(file, what, [&](cv::FileStorage& s) { return s.open(file, cv::FileStorage::READ); });
}

cv::FileStorage open_yaml_text(const std::string& text, const std::string& name, const std::string& what) {
  return open_checked(name, what, [&](cv::FileStorage& s) {
    return s.open(text, cv::FileStorage::READ | cv::FileStorage::MEMORY | cv::FileStorage::FORMAT_YAML);
  });
}

}  // namespace binocle
