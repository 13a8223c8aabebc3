#include "binocle/image_size.hpp"

#include "binocle/error.hpp"

namespace binocle {

std::string size_text(cv::Size size) { return std::to_string(size.width) + "x" + std::to_string(size.height); }

void check_size(cv::Size size, cv::Size expected, const std::string& file, const std::string& against,
                const std::string& hint, const std::string& what) {
  if (size == expected) return;
  std::string msg = (what.empty() ? "" : what + " ") + "is " + size_text(size) + " but " + against + " " +
                    size_text(expected);
  if (!hint.empty()) msg += " (" + hint + ")";
  throw_bad_input(file, msg);
}

}  // namespace binocle
