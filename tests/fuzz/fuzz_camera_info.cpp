// libFuzzer harness: ROS camera_info YAML in (binocle-calibrate import-ros). The input is a left and
// a right file separated by a NUL byte (one file: the same for both); each is parsed and the pair
// turned into a rig. Bad input must be binocle::Error; anything else (a crash, another exception,
// a sanitizer report) is a finding.
#include <cstddef>
#include <cstdint>
#include <string>

#include "binocle/camera_info.hpp"
#include "binocle/error.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  const size_t nul = text.find('\0');
  const std::string left = text.substr(0, nul), right = nul == std::string::npos ? left : text.substr(nul + 1);
  try {
    const binocle::Rig rig = binocle::rig_from_ros_camera_info(binocle::parse_ros_camera_info(left, "left"),
                                                               binocle::parse_ros_camera_info(right, "right"));
    (void)rig.baseline_mm();
  } catch (const binocle::Error&) {
  }
  return 0;
}
