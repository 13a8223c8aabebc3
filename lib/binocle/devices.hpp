// Hardware behind small interfaces: serial ports, servo controllers (Pololu Maestro compact
// protocol, Lynxmotion SSC-32 text protocol) and a motor driver line protocol
// (docs/formats.md#devices). Everything fails with binocle::Error(ExitCode::device, ...).
#pragma once
#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace binocle {

// A byte sink; the serial port in production, a buffer in tests.
class ByteStream {
 public:
  virtual ~ByteStream() = default;
  virtual void write(const std::vector<uint8_t>& bytes) = 0;  // throws device error on failure
  virtual std::string name() const = 0;
};

// A POSIX serial port (raw 8N1). Refuses anything that is not a tty (exit 5).
class SerialPort : public ByteStream {
 public:
  SerialPort(const std::string& path, int baud);
  ~SerialPort() override;
  SerialPort(const SerialPort&) = delete;
  SerialPort& operator=(const SerialPort&) = delete;
  void write(const std::vector<uint8_t>& bytes) override;
  std::string name() const override { return path_; }

 private:
  std::string path_;
  int fd_ = -1;
};

// Servo angle (deg) -> pulse width (µs): center_us + angle_deg * us_per_deg, clamped.
struct ServoCalibration {
  double center_us = 1500.0;  // pulse at 0 deg
  double us_per_deg = 10.0;   // ±90 deg -> 600..2400 µs
  double min_us = 500.0;
  double max_us = 2500.0;
  double pulse_us(double angle_deg) const;
};

class ServoController {
 public:
  virtual ~ServoController() = default;
  virtual void set_angle(int channel, double angle_deg) = 0;
  virtual std::string protocol() const = 0;
};

// Pololu Maestro compact protocol, Set Target: 0x84, channel, target & 0x7F, (target >> 7) & 0x7F,
// target in quarter-microseconds.
class MaestroServos : public ServoController {
 public:
  MaestroServos(std::shared_ptr<ByteStream> port, ServoCalibration cal = {});
  void set_angle(int channel, double angle_deg) override;
  std::string protocol() const override { return "maestro"; }
  static std::vector<uint8_t> set_target_bytes(int channel, double pulse_us);

 private:
  std::shared_ptr<ByteStream> port_;
  ServoCalibration cal_;
};

// Lynxmotion SSC-32: "#<ch>P<pulse µs>T<move time ms>\r".
class Ssc32Servos : public ServoController {
 public:
  Ssc32Servos(std::shared_ptr<ByteStream> port, ServoCalibration cal = {}, int move_time_ms = 0);
  void set_angle(int channel, double angle_deg) override;
  std::string protocol() const override { return "ssc32"; }
  static std::string command(int channel, double pulse_us, int move_time_ms);

 private:
  std::shared_ptr<ByteStream> port_;
  ServoCalibration cal_;
  int move_time_ms_;
};

// Motor line protocol (one ASCII line per command, '\n' terminated):
//   "STOP"                       stop both wheels now
//   "DRIVE <speed> <turn>"       speed 0..1 of maximum, turn -100..100 % (negative = left)
class MotorDriver {
 public:
  explicit MotorDriver(std::shared_ptr<ByteStream> port);
  void stop();
  void drive(double speed, double turn_percent);
  static std::string stop_line() { return "STOP\n"; }
  static std::string drive_line(double speed, double turn_percent);

 private:
  std::shared_ptr<ByteStream> port_;
};

// Parses "maestro:/dev/ttyACM0[@115200]" / "ssc32:/dev/ttyUSB0[@115200]".
std::unique_ptr<ServoController> open_servo_controller(const std::string& spec, ServoCalibration cal = {});

}  // namespace binocle
