#include <gtest/gtest.h>

#include <fcntl.h>
#include <poll.h>
#include <stdlib.h>
#include <termios.h>
#include <unistd.h>

#include <fstream>

#include "binocle/devices.hpp"
#include "binocle/error.hpp"
#include "binocle/actuators.hpp"
#include "binocle/live_pipeline.hpp"
#include "testing.hpp"

using namespace binocle;

namespace {

// A pseudo-terminal pair: the slave path plays the controller's port, the master reads the bytes.
class Pty {
 public:
  Pty() {
    master_ = ::posix_openpt(O_RDWR | O_NOCTTY);
    EXPECT_GE(master_, 0);
    ::grantpt(master_);
    ::unlockpt(master_);
    slave_path_ = ::ptsname(master_);
    termios tio{};
    const int s = ::open(slave_path_.c_str(), O_RDWR | O_NOCTTY);
    ::tcgetattr(s, &tio);
    ::cfmakeraw(&tio);
    ::tcsetattr(s, TCSANOW, &tio);
    ::close(s);
  }
  ~Pty() { close_master(); }
  void close_master() {
    if (master_ >= 0) ::close(master_);
    master_ = -1;
  }
  const std::string& path() const { return slave_path_; }
  std::vector<uint8_t> read_available(int timeout_ms = 200) {
    std::vector<uint8_t> out;
    for (;;) {
      pollfd p{master_, POLLIN, 0};
      if (::poll(&p, 1, timeout_ms) <= 0) break;
      uint8_t buf[256];
      const ssize_t n = ::read(master_, buf, sizeof buf);
      if (n <= 0) break;
      out.insert(out.end(), buf, buf + n);
      timeout_ms = 20;
    }
    return out;
  }

 private:
  int master_ = -1;
  std::string slave_path_;
};

}  // namespace

TEST(Servo, CalibrationMapsAnglesToPulsesAndClamps) {
  ServoCalibration cal;
  EXPECT_DOUBLE_EQ(cal.pulse_us(0), 1500);
  EXPECT_DOUBLE_EQ(cal.pulse_us(45), 1950);
  EXPECT_DOUBLE_EQ(cal.pulse_us(-90), 600);
  EXPECT_DOUBLE_EQ(cal.pulse_us(500), 2500);
  EXPECT_DOUBLE_EQ(cal.pulse_us(std::nan("")), 1500);
}

TEST(Servo, MaestroCompactProtocolBytes) {
  // Pololu's documented example: channel 2 to 1500 µs = 6000 quarter-µs -> 0x84 0x02 0x70 0x2E.
  EXPECT_EQ(MaestroServos::set_target_bytes(2, 1500.0), (std::vector<uint8_t>{0x84, 0x02, 0x70, 0x2E}));
  EXPECT_EQ(MaestroServos::set_target_bytes(0, 2000.0), (std::vector<uint8_t>{0x84, 0x00, 0x40, 0x3E}));
  EXPECT_THROW(MaestroServos::set_target_bytes(24, 1500.0), Error);
}

TEST(Servo, Ssc32TextProtocol) {
  EXPECT_EQ(Ssc32Servos::command(5, 1600.4, 0), "#5P1600\r");
  EXPECT_EQ(Ssc32Servos::command(0, 2500, 750), "#0P2500T750\r");
}

TEST(Servo, ExactBytesReachAMaestroOnAPty) {
  Pty pty;
  auto servos = open_servo_controller("maestro:" + pty.path() + "@115200");
  servos->set_angle(1, 10.0);  // 1600 µs = 6400 q-µs = 0x1900 -> 0x00, 0x32
  EXPECT_EQ(pty.read_available(), (std::vector<uint8_t>{0x84, 0x01, 0x00, 0x32}));
}

TEST(Servo, ExactTextReachesAnSsc32OnAPty) {
  Pty pty;
  auto servos = open_servo_controller("ssc32:" + pty.path());
  servos->set_angle(3, -20.0);
  const auto bytes = pty.read_available();
  EXPECT_EQ(std::string(bytes.begin(), bytes.end()), "#3P1300\r");
}

TEST(Motor, LineProtocol) {
  EXPECT_EQ(MotorDriver::stop_line(), "STOP\n");
  EXPECT_EQ(MotorDriver::drive_line(0.5, -25), "DRIVE 0.500 -25.0\n");
  EXPECT_EQ(MotorDriver::drive_line(3, 400), "DRIVE 1.000 100.0\n");
  EXPECT_EQ(MotorDriver::drive_line(std::nan(""), 0), "DRIVE 0.000 0.0\n");
  Pty pty;
  MotorDriver motor(std::make_shared<SerialPort>(pty.path(), 115200));
  motor.stop();
  const auto bytes = pty.read_available();
  EXPECT_EQ(std::string(bytes.begin(), bytes.end()), "STOP\n");
}

TEST(SerialPortErrors, NotATtyMissingAndVanished) {
  binocle::testing::TempDir tmp;
  { std::ofstream(tmp / "plain") << "x"; }
  try {
    SerialPort p((tmp / "plain").string(), 115200);
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ExitCode::device);
    EXPECT_NE(std::string(e.what()).find("not a tty"), std::string::npos) << e.what();
  }
  EXPECT_THROW(SerialPort("/dev/does-not-exist", 115200), Error);
  EXPECT_THROW(open_servo_controller("bogus:/dev/null"), Error);

  // A controller that vanishes: the master side closes; writes must fail (no hang).
  Pty pty;
  SerialPort port(pty.path(), 115200);
  pty.close_master();
  bool failed = false;
  for (int i = 0; i < 100 && !failed; ++i) {
    try {
      port.write(std::vector<uint8_t>(64, 0x55));
    } catch (const Error& e) {
      failed = e.code() == ExitCode::device;
    }
  }
  EXPECT_TRUE(failed);
}

TEST(SerialActuators, AimsReachAMaestroOnAPtyWithTheChannelMap) {
  // Default map: laser k pans on channel 2k and tilts on 2k+1.
  {
    Pty pty;
    SerialActuators act(nullptr, open_servo_controller("maestro:" + pty.path()), {});
    act.aim_lasers({{10.0, -20.0}, {0.0, 4.5}});
    // 10 deg = 1600 us = 6400 q-us (0x1900); -20 deg = 1300 us = 5200 (0x1450); 0 = 6000 (0x1770);
    // 4.5 deg = 1545 us = 6180 (0x1824).
    EXPECT_EQ(pty.read_available(), (std::vector<uint8_t>{0x84, 0x00, 0x00, 0x32, 0x84, 0x01, 0x50, 0x28,  //
                                                           0x84, 0x02, 0x70, 0x2E, 0x84, 0x03, 0x24, 0x30}));
    act.park_lasers();  // every channel aimed so far back to 0 deg
    EXPECT_EQ(pty.read_available(), (std::vector<uint8_t>{0x84, 0x00, 0x70, 0x2E, 0x84, 0x01, 0x70, 0x2E,  //
                                                           0x84, 0x02, 0x70, 0x2E, 0x84, 0x03, 0x70, 0x2E}));
  }
  // Given channels: pairs (pan, tilt) per laser; a laser without a pair is not driven.
  {
    Pty pty;
    SerialActuators act(nullptr, open_servo_controller("maestro:" + pty.path()), {5, 9});
    act.aim_lasers({{-10.0, 10.0}, {30.0, 30.0}});
    // -10 deg = 1400 us = 5600 (0x15E0); 10 deg = 0x1900.
    EXPECT_EQ(pty.read_available(), (std::vector<uint8_t>{0x84, 0x05, 0x60, 0x2B, 0x84, 0x09, 0x00, 0x32}));
  }
}
