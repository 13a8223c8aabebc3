// nlohmann::json serializers of OpenCV value types used in options files (--dump-config, --config).
#pragma once
#include <opencv2/core.hpp>

#include "binocle/io.hpp"

namespace nlohmann {
template <>
struct adl_serializer<cv::Size> {  // [width, height]
  static void to_json(json& j, const cv::Size& s) { j = json::array({s.width, s.height}); }
  static void from_json(const json& j, cv::Size& s) {
    if (!j.is_array() || j.size() != 2) throw json::type_error::create(302, "expected [width, height]", &j);
    s = cv::Size(j[0].get<int>(), j[1].get<int>());
  }
};
}  // namespace nlohmann
