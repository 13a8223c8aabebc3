// The camera controls that matter for measurement (docs/formats.md#binocle-avoid-live): frame size,
// frame rate, pixel format, fixed exposure, gain and white balance. Set on a device through
// cv::VideoCapture's properties (V4L2 backend: raw V4L2 control values), read back, and refused
// with one line naming the device and the control when the device rejects or ignores one.
#pragma once
#include <string>

#include <opencv2/core.hpp>

#include "binocle/io.hpp"

namespace binocle {

// What is asked of a device; every field is optional (unset: the device's current value stays).
struct CameraSettings {
  cv::Size size{0, 0};          // px, the device's frame (side by side: both eyes); 0x0 = leave
  double fps = 0;               // frames/s; 0 = leave
  std::string fourcc;           // pixel format, 4 characters (MJPG, YUYV); "" = leave
  double exposure = -1;         // V4L2 exposure_time_absolute, units of 100 µs; sets manual exposure; < 0 = leave
  double gain = -1;             // device units; < 0 = leave
  double white_balance_k = -1;  // K; sets manual white balance; < 0 = leave
  bool any() const;
  bool validate(std::string* why) const;
  json to_json() const;         // the requested controls only
};

// A device's controls by cv::CAP_PROP_* id: cv::VideoCapture in production, a fake in tests.
class ControlDevice {
 public:
  virtual ~ControlDevice() = default;
  virtual bool set(int property, double value) = 0;  // false: the device refused it
  virtual double get(int property) const = 0;        // the device's current value (read back)
  virtual std::string name() const = 0;
};

// Sets every requested control (size, fps, format, then exposure, gain and white balance with their
// automatic modes off), then reads every one back after the last set (a later set may undo an
// earlier one). Throws a device error (exit 5) "<device>: <control>: ..." when the device refuses a
// control or reads back another value than asked (size and format exactly, fps within 1 %, the others
// within 0.5 of the device's integer units). Returns {"requested": {...}, "read_back": {...}}
// (read_back holds every control, also those left alone: what the recording ran with).
json apply_camera_settings(ControlDevice& device, const CameraSettings& settings);

// "WxH" -> size; throws a usage error naming `what` otherwise.
cv::Size parse_frame_size(const std::string& text, const std::string& what);

}  // namespace binocle
