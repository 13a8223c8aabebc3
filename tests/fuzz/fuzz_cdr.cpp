// libFuzzer harness: CDR decoding of sensor_msgs Image, CompressedImage and CameraInfo (the first
// byte picks the type, the rest is the serialized message). Bad input must be binocle::Error.
#include <cstddef>
#include <cstdint>

#include "binocle/error.hpp"
#include "binocle/ros_msgs.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  static const char* types[] = {"sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage", "sensor_msgs/msg/CameraInfo"};
  try {
    (void)binocle::ros::decode_cdr(binocle::ros::kind_of(types[data[0] % 3]), data + 1, size - 1, "fuzz");
  } catch (const binocle::Error&) {
  }
  return 0;
}
