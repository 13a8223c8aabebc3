// The one form of every image-size mismatch message (docs/formats.md "Inputs").
#pragma once

#include <string>

#include <opencv2/core.hpp>

namespace binocle {

// "WxH".
std::string size_text(cv::Size size);

// Throws bad_input "<file>: [<what> ]is WxH but <against> WxH[ (<hint>)]" unless size == expected
// (no "<file>: " when file is empty); e.g. check_size(img.size(), rig.image_size, "l.png", "the rig
// says") -> "l.png: is 320x240 but the rig says 640x480".
void check_size(cv::Size size, cv::Size expected, const std::string& file, const std::string& against,
                const std::string& hint = "", const std::string& what = "");

}  // namespace binocle
