#include "binocle/devices.hpp"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <fcntl.h>
#include <poll.h>
#include <termios.h>
#include <unistd.h>

#include <fmt/format.h>

#include "binocle/error.hpp"

namespace binocle {
namespace {

speed_t baud_constant(int baud, const std::string& path) {
  switch (baud) {
    case 9600: return B9600;
    case 19200: return B19200;
    case 38400: return B38400;
    case 57600: return B57600;
    case 115200: return B115200;
    case 230400: return B230400;
    default: throw_device(path, "unsupported baud rate " + std::to_string(baud));
  }
}

}  // namespace

SerialPort::SerialPort(const std::string& path, int baud) : path_(path) {
  const speed_t speed = baud_constant(baud, path);
  fd_ = ::open(path.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (fd_ < 0) throw_device(path, std::string("cannot open serial port: ") + std::strerror(errno));
  if (!::isatty(fd_)) {
    ::close(fd_);
    fd_ = -1;
    throw_device(path, "is not a serial port (not a tty)");
  }
  termios tio{};
  if (::tcgetattr(fd_, &tio) != 0) {
    ::close(fd_);
    fd_ = -1;
    throw_device(path, std::string("cannot read port settings: ") + std::strerror(errno));
  }
  ::cfmakeraw(&tio);
  ::cfsetispeed(&tio, speed);
  ::cfsetospeed(&tio, speed);
  tio.c_cflag |= CLOCAL | CREAD;
  ::tcsetattr(fd_, TCSANOW, &tio);
}

SerialPort::~SerialPort() {
  if (fd_ >= 0) ::close(fd_);
}

void SerialPort::write(const std::vector<uint8_t>& bytes) {
  size_t done = 0;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(200);
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd_, bytes.data() + done, bytes.size() - done);
    if (n > 0) {
      done += size_t(n);
      continue;
    }
    if (n < 0 && errno != EAGAIN && errno != EINTR)
      throw_device(path_, std::string("write failed: ") + std::strerror(errno));
    if (std::chrono::steady_clock::now() > deadline) throw_device(path_, "write timed out (controller not reading)");
    pollfd p{fd_, POLLOUT, 0};
    ::poll(&p, 1, 20);
    if (p.revents & (POLLHUP | POLLERR)) throw_device(path_, "port hung up");
  }
}

double ServoCalibration::pulse_us(double angle_deg) const {
  if (!std::isfinite(angle_deg)) return center_us;
  return std::clamp(center_us + angle_deg * us_per_deg, min_us, max_us);
}

MaestroServos::MaestroServos(std::shared_ptr<ByteStream> port, ServoCalibration cal)
    : port_(std::move(port)), cal_(cal) {}

std::vector<uint8_t> MaestroServos::set_target_bytes(int channel, double pulse_us) {
  if (channel < 0 || channel > 23) throw_device("maestro", "channel " + std::to_string(channel) + " out of range 0..23");
  const int target = int(std::lround(pulse_us * 4.0));  // quarter-microseconds
  return {0x84, uint8_t(channel), uint8_t(target & 0x7F), uint8_t((target >> 7) & 0x7F)};
}

void MaestroServos::set_angle(int channel, double angle_deg) {
  port_->write(set_target_bytes(channel, cal_.pulse_us(angle_deg)));
}

Ssc32Servos::Ssc32Servos(std::shared_ptr<ByteStream> port, ServoCalibration cal, int move_time_ms)
    : port_(std::move(port)), cal_(cal), move_time_ms_(move_time_ms) {}

std::string Ssc32Servos::command(int channel, double pulse_us, int move_time_ms) {
  if (channel < 0 || channel > 31) throw_device("ssc32", "channel " + std::to_string(channel) + " out of range 0..31");
  if (move_time_ms > 0) return fmt::format("#{}P{}T{}\r", channel, std::lround(pulse_us), move_time_ms);
  return fmt::format("#{}P{}\r", channel, std::lround(pulse_us));
}

void Ssc32Servos::set_angle(int channel, double angle_deg) {
  const std::string c = command(channel, cal_.pulse_us(angle_deg), move_time_ms_);
  port_->write(std::vector<uint8_t>(c.begin(), c.end()));
}

MotorDriver::MotorDriver(std::shared_ptr<ByteStream> port) : port_(std::move(port)) {}

std::string MotorDriver::drive_line(double speed, double turn_percent) {
  speed = std::isfinite(speed) ? std::clamp(speed, 0.0, 1.0) : 0.0;
  turn_percent = std::isfinite(turn_percent) ? std::clamp(turn_percent, -100.0, 100.0) : 0.0;
  return fmt::format("DRIVE {:.3f} {:.1f}\n", speed, turn_percent);
}

void MotorDriver::stop() {
  const std::string s = stop_line();
  port_->write(std::vector<uint8_t>(s.begin(), s.end()));
}

void MotorDriver::drive(double speed, double turn_percent) {
  const std::string s = drive_line(speed, turn_percent);
  port_->write(std::vector<uint8_t>(s.begin(), s.end()));
}

std::unique_ptr<ServoController> open_servo_controller(const std::string& spec, ServoCalibration cal) {
  const auto colon = spec.find(':');
  if (colon == std::string::npos) throw_device(spec, "servo controller must be maestro:PATH or ssc32:PATH");
  const std::string kind = spec.substr(0, colon);
  std::string path = spec.substr(colon + 1);
  int baud = 115200;
  if (const auto at = path.find('@'); at != std::string::npos) {
    try {
      baud = std::stoi(path.substr(at + 1));
    } catch (const std::exception&) {
      throw_device(spec, "bad baud rate");
    }
    path = path.substr(0, at);
  }
  auto port = std::make_shared<SerialPort>(path, baud);
  if (kind == "maestro") return std::make_unique<MaestroServos>(port, cal);
  if (kind == "ssc32") return std::make_unique<Ssc32Servos>(port, cal);
  throw_device(spec, "unknown servo protocol '" + kind + "' (maestro, ssc32)");
}

}  // namespace binocle
