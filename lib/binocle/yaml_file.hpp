// Opening OpenCV FileStorage YAML files (rigs, scenes, depth models) so that no text reaches a
// tool as anything but bad input.
#pragma once
#include <filesystem>
#include <string>

#include <opencv2/core/persistence.hpp>

namespace binocle {

// Opens an OpenCV FileStorage YAML/XML file for reading: a missing, empty or directory path, text
// OpenCV's parser refuses (its cv::Exception or std:: exceptions) and a document whose root is not
// a map are bad_input naming `path` and `what` ("a rig YAML").
cv::FileStorage open_yaml_file(const std::filesystem::path& path, const std::string& what);

// The same for YAML text already in memory (`name` is the file it came from, for messages).
cv::FileStorage open_yaml_text(const std::string& text, const std::string& name, const std::string& what);

}  // namespace binocle
