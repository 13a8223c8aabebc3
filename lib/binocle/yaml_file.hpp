// Opening OpenCV FileStorage YAML files (rigs, scenes, depth models) so that no text reaches a
// tool as anything but bad input.
#pragma once
#include <filesystem>
#include <string>
#include <string_view>

#include <opencv2/core/persistence.hpp>

namespace binocle {

// Opens an OpenCV FileStorage YAML/XML file for reading: a missing, empty or directory path, text
// OpenCV's parser refuses (its cv::Exception or std:: exceptions), YAML text failing
// yaml_structure_problem, and a document whose root is not a map are bad_input naming `path` and
// `what` ("a rig YAML").
cv::FileStorage open_yaml_file(const std::filesystem::path& path, const std::string& what);

// The line-level rule checked before OpenCV 4.6's YAML parser sees the text, "" when it holds:
// one document (no line starting "---" or "..." after the first node, nothing but a comment after
// the leading "---") and no line indented less than the first node's. The parser loops forever
// when a second document starts with "-", which the first rule excludes, and ends the first
// document early at a less-indented line, which the second excludes. Blank and comment lines and
// the leading "%YAML" and "---" lines are not counted.
std::string yaml_structure_problem(std::string_view text);

// The same for YAML text already in memory (`name` is the file it came from, for messages).
cv::FileStorage open_yaml_text(const std::string& text, const std::string& name, const std::string& what);

}  // namespace binocle
