#include "binocle/camera_controls.hpp"

#include <cmath>
#include <cstdio>
#include <vector>

#include <opencv2/videoio.hpp>

#include "binocle/error.hpp"

namespace binocle {
namespace {

// V4L2's manual modes as the V4L2 backend passes them through: V4L2_EXPOSURE_MANUAL = 1,
// V4L2_CID_AUTO_WHITE_BALANCE off = 0.
constexpr double kManualExposure = 1;
constexpr double kManualWhiteBalance = 0;

std::string fourcc_text(double v) {
  const auto c = static_cast<uint32_t>(v);
  std::string s;
  for (int i = 0; i < 4; ++i) {
    const char ch = char((c >> (8 * i)) & 0xFF);
    s += (ch >= 32 && ch < 127) ? ch : '?';
  }
  return s;
}

double fourcc_value(const std::string& s) { return cv::VideoWriter::fourcc(s[0], s[1], s[2], s[3]); }

std::string number(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
}

struct Control {
  const char* name;
  int property;
  double tolerance;  // absolute; < 0: relative (fps)
};
const Control kControls[] = {
    {"width", cv::CAP_PROP_FRAME_WIDTH, 0},      {"height", cv::CAP_PROP_FRAME_HEIGHT, 0},
    {"fps", cv::CAP_PROP_FPS, -0.01},            {"fourcc", cv::CAP_PROP_FOURCC, 0},
    {"auto_exposure", cv::CAP_PROP_AUTO_EXPOSURE, 0}, {"exposure", cv::CAP_PROP_EXPOSURE, 0.5},
    {"gain", cv::CAP_PROP_GAIN, 0.5},            {"auto_white_balance", cv::CAP_PROP_AUTO_WB, 0},
    {"white_balance_k", cv::CAP_PROP_WB_TEMPERATURE, 0.5},
};

}  // namespace

bool CameraSettings::any() const {
  return size.area() > 0 || fps > 0 || !fourcc.empty() || exposure >= 0 || gain >= 0 || white_balance_k >= 0;
}

bool CameraSettings::validate(std::string* why) const {
  auto fail = [&](const char* w) {
    if (why) *why = w;
    return false;
  };
  if (size.width < 0 || size.height < 0 || (size.area() == 0 && (size.width || size.height)))
    return fail("camera size: width and height must both be > 0");
  if (!(fps >= 0) || !std::isfinite(fps)) return fail("camera fps: must be > 0 (0 = leave the device's)");
  if (!fourcc.empty() && fourcc.size() != 4) return fail("camera fourcc: must be 4 characters (e.g. MJPG)");
  if (!std::isfinite(exposure) || !std::isfinite(gain) || !std::isfinite(white_balance_k))
    return fail("camera exposure/gain/white balance: must be finite");
  return true;
}

json CameraSettings::to_json() const {
  json j = json::object();
  if (size.area() > 0) j["width"] = size.width, j["height"] = size.height;
  if (fps > 0) j["fps"] = fps;
  if (!fourcc.empty()) j["fourcc"] = fourcc;
  if (exposure >= 0) j["auto_exposure"] = kManualExposure, j["exposure"] = exposure;
  if (gain >= 0) j["gain"] = gain;
  if (white_balance_k >= 0) j["auto_white_balance"] = kManualWhiteBalance, j["white_balance_k"] = white_balance_k;
  return j;
}

json apply_camera_settings(ControlDevice& device, const CameraSettings& s) {
  std::string why;
  if (!s.validate(&why)) throw Error(ExitCode::usage, why);
  // Asked values in the order they are set: format and size before the rate (a new format resets
  // it on many drivers), automatic modes off before their manual values.
  std::vector<std::pair<const Control*, double>> asked;
  auto want = [&](const char* name, double v) {
    for (const auto& c : kControls)
      if (std::string(c.name) == name) asked.push_back({&c, v});
  };
  if (!s.fourcc.empty()) want("fourcc", fourcc_value(s.fourcc));
  if (s.size.area() > 0) want("width", s.size.width), want("height", s.size.height);
  if (s.fps > 0) want("fps", s.fps);
  if (s.exposure >= 0) want("auto_exposure", kManualExposure), want("exposure", s.exposure);
  if (s.gain >= 0) want("gain", s.gain);
  if (s.white_balance_k >= 0) want("auto_white_balance", kManualWhiteBalance), want("white_balance_k", s.white_balance_k);
  for (const auto& [c, v] : asked) {
    const std::string shown = c->property == cv::CAP_PROP_FOURCC ? fourcc_text(v) : number(v);
    if (!device.set(c->property, v))
      throw_device(device.name(), std::string(c->name) + ": the device refused " + shown);
  }
  json back = json::object();
  for (const auto& c : kControls) {
    const double v = device.get(c.property);
    back[c.name] = c.property == cv::CAP_PROP_FOURCC ? json(fourcc_text(v)) : json(v);
  }
  for (const auto& [c, v] : asked) {
    const double got = device.get(c->property);
    const double tol = c->tolerance < 0 ? -c->tolerance * std::abs(v) : c->tolerance;
    if (std::abs(got - v) <= tol) continue;
    const bool f = c->property == cv::CAP_PROP_FOURCC;
    throw_device(device.name(), std::string(c->name) + ": the device ignored it (asked " +
                                    (f ? fourcc_text(v) : number(v)) + ", reads back " +
                                    (f ? fourcc_text(got) : number(got)) + ")");
  }
  return json{{"requested", s.to_json()}, {"read_back", back}};
}

cv::Size parse_frame_size(const std::string& text, const std::string& what) {
  int w = 0, h = 0;
  char tail = 0;
  if (std::sscanf(text.c_str(), "%dx%d%c", &w, &h, &tail) != 2 || w <= 0 || h <= 0)
    throw Error(ExitCode::usage, what + " '" + text + "': expected WIDTHxHEIGHT in px (e.g. 2560x720)");
  return {w, h};
}

}  // namespace binocle
