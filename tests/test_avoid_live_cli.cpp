// binocle-avoid live end to end: bad sources and ports (exit 5), SIGTERM -> STOP on the motor port.
#include <gtest/gtest.h>

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <stdlib.h>
#include <sys/wait.h>
#include <termios.h>
#include <unistd.h>

#include <chrono>
#include <fstream>
#include <thread>

#include "testing.hpp"

using binocle::testing::run_tool;
namespace fs = std::filesystem;

namespace {
const std::string kScene = (binocle::testing::source_dir() / "data/scenes/avoid_stop.yaml").string();

struct Pty {
  int master = -1;
  std::string path;
  Pty() {
    master = ::posix_openpt(O_RDWR | O_NOCTTY);
    ::grantpt(master);
    ::unlockpt(master);
    path = ::ptsname(master);
    const int s = ::open(path.c_str(), O_RDWR | O_NOCTTY);
    termios tio{};
    ::tcgetattr(s, &tio);
    ::cfmakeraw(&tio);
    ::tcsetattr(s, TCSANOW, &tio);
    ::close(s);
  }
  ~Pty() { ::close(master); }
  std::string drain(int timeout_ms) {
    std::string out;
    for (;;) {
      pollfd p{master, POLLIN, 0};
      if (::poll(&p, 1, timeout_ms) <= 0) break;
      char buf[512];
      const ssize_t n = ::read(master, buf, sizeof buf);
      if (n <= 0) break;
      out.append(buf, size_t(n));
      timeout_ms = 50;
    }
    return out;
  }
};
}  // namespace

TEST(AvoidLiveCli, UnknownSourceMissingDeviceAndNonTtyPortExit5) {
  binocle::testing::TempDir tmp;
  auto r = run_tool("binocle-avoid", {"live", "--left", "bogus:xyz", "--right", "bogus:abc", "--rig", "x.yaml"});
  EXPECT_EQ(r.exit_code, 5) << r.err;
  r = run_tool("binocle-avoid", {"live", "--left", "sim:" + (tmp / "none.yaml").string()});
  EXPECT_EQ(r.exit_code, 5) << r.err;
  { std::ofstream(tmp / "plain") << ""; }
  r = run_tool("binocle-avoid", {"live", "--left", "sim:" + kScene, "--motor", (tmp / "plain").string(), "--max-frames", "1"});
  EXPECT_EQ(r.exit_code, 5) << r.err;
  EXPECT_NE(r.err.find("not a tty"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;  // one line
  EXPECT_TRUE(r.out.empty());
}

// --jamb-nearer refits the lasers' jambs: without --lasers it is a usage error, before any frame.
TEST(AvoidLiveCli, JambNearerNeedsLasers) {
  const auto r = run_tool("binocle-avoid", {"live", "--left", "sim:" + kScene, "--jamb-nearer", "--max-frames", "1"});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("--jamb-nearer needs --lasers"), std::string::npos) << r.err;
  EXPECT_TRUE(r.out.empty()) << r.out;
}

TEST(AvoidLiveCli, SimulatedRunDrivesOnlyStopForACloseObstacleAndEndsWithStop) {
  Pty motor;
  auto r = run_tool("binocle-avoid", {"live", "--left", "sim:" + kScene, "--motor", motor.path, "--max-frames", "2",
                                      "--max-disp", "256"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string bytes = motor.drain(500);
  EXPECT_EQ(bytes.find("DRIVE"), std::string::npos) << bytes;  // obstacle at 350 mm: never drive
  ASSERT_GE(bytes.size(), 5u);
  EXPECT_EQ(bytes.substr(bytes.size() - 5), "STOP\n");
  EXPECT_NE(r.out.find("\"format\":\"binocle.live_summary/1\""), std::string::npos);
}

TEST(AvoidLiveCli, SigtermSendsStopBeforeExit) {
  Pty motor;
  const std::string exe = (binocle::testing::bin_dir() / "binocle-avoid").string();
  const pid_t pid = ::fork();
  if (pid == 0) {
    const int devnull = ::open("/dev/null", O_WRONLY);
    ::dup2(devnull, 1);
    ::dup2(devnull, 2);
    ::execl(exe.c_str(), exe.c_str(), "live", "--left", ("sim:" + kScene).c_str(), "--motor", motor.path.c_str(),
            "--max-seconds", "120", static_cast<char*>(nullptr));
    ::_exit(127);
  }
  // Wait for the first command on the port (the initial STOP), then a little more, then SIGTERM.
  std::string seen;
  const auto first_deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (seen.empty() && std::chrono::steady_clock::now() < first_deadline) {
    seen = motor.drain(100);  // POLLHUP until the child opens the port: poll again
    if (seen.empty()) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ASSERT_FALSE(seen.empty()) << "no motor command within 30 s";
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  ::kill(pid, SIGTERM);
  int status = 0;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  pid_t done = 0;
  while ((done = ::waitpid(pid, &status, WNOHANG)) == 0 && std::chrono::steady_clock::now() < deadline) {
    seen += motor.drain(50);
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  if (done == 0) ::kill(pid, SIGKILL), ::waitpid(pid, &status, 0);
  ASSERT_NE(done, 0) << "did not exit after SIGTERM";
  seen += motor.drain(200);
  EXPECT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 130);
  ASSERT_GE(seen.size(), 5u);
  EXPECT_EQ(seen.substr(seen.size() - 5), "STOP\n") << seen;
}

namespace {
// The per-frame decision records of a live run's stdout (not the safety events or the summary).
std::vector<nlohmann::json> decision_records(const std::string& out) {
  std::vector<nlohmann::json> d;
  for (const auto& r : binocle::testing::parse_records(out))
    if (r.contains("frame_index")) d.push_back(r);
  return d;
}
}  // namespace

// --record saves a dataset directory; --replay of it gives the same decisions, frame by frame.
TEST(AvoidLiveCli, RecordedRunReplaysToTheSameDecisions) {
  binocle::testing::TempDir tmp;
  const std::string scene =
      "sim:" + (binocle::testing::source_dir() / "data/scenes/avoid_right_obstacle.yaml").string();
  const fs::path rec = tmp / "run1";
  auto live = run_tool("binocle-avoid", {"live", "--left", scene, "--max-frames", "4", "--max-disp", "256",
                                         "--record", rec.string()});
  ASSERT_EQ(live.exit_code, 0) << live.err;
  ASSERT_TRUE(fs::exists(rec / "rig.yaml"));
  EXPECT_FALSE(fs::exists(tmp / "run1.partial"));
  for (const char* sub : {"left", "right"})
    for (const char* f : {"000000.png", "000003.png"}) EXPECT_TRUE(fs::exists(rec / sub / f)) << sub << "/" << f;
  const auto frames = binocle::testing::parse_records(binocle::testing::read_text(rec / "frames.jsonl"));
  ASSERT_EQ(frames.size(), 4u);
  EXPECT_EQ(frames[0]["frame"], "000000");
  EXPECT_TRUE(frames[3]["t"].get<double>() > 0);
  const auto events = binocle::testing::parse_records(binocle::testing::read_text(rec / "events.jsonl"));
  ASSERT_FALSE(events.empty());
  EXPECT_EQ(events.back()["event"], "ended");

  auto replay = run_tool("binocle-avoid", {"live", "--replay", rec.string(), "--max-disp", "256"});
  ASSERT_EQ(replay.exit_code, 0) << replay.err;
  const auto a = decision_records(live.out), b = decision_records(replay.out);
  ASSERT_EQ(a.size(), 4u);
  ASSERT_EQ(b.size(), a.size());
  for (size_t i = 0; i < a.size(); ++i) {
    for (const char* k : {"action", "turn_percent", "speed", "reason", "obstacles", "valid_fraction"})
      EXPECT_EQ(a[i][k], b[i][k]) << "frame " << i << " field " << k;
    EXPECT_EQ(a[i]["action"], frames[i]["decision"]["action"]);
  }
  // The robot moved (closed loop): a replay is of the recorded images, not of the scene.
  EXPECT_EQ(a[0]["action"], "left");

  // Never over an existing recording; --replay excludes --left.
  auto again = run_tool("binocle-avoid", {"live", "--left", scene, "--max-frames", "1", "--record", rec.string()});
  EXPECT_EQ(again.exit_code, 3) << again.err;
  EXPECT_NE(again.err.find("run1"), std::string::npos) << again.err;
  auto both = run_tool("binocle-avoid", {"live", "--left", scene, "--replay", rec.string()});
  EXPECT_EQ(both.exit_code, 2) << both.err;
  auto missing = run_tool("binocle-avoid", {"live", "--replay", (tmp / "nope").string()});
  EXPECT_EQ(missing.exit_code, 3) << missing.err;
}

// --lasers on the corridor approach: the scanner halts the robot (with this seed on the left jamb's
// edge, 1.5 m ahead, in the first frame) and rasters; its angles are in every decision and in the
// recording.
TEST(AvoidLiveCli, LasersPatrolThenHaltAndRecordServoAngles) {
  binocle::testing::TempDir tmp;
  const std::string scene =
      "sim:" + (binocle::testing::source_dir() / "data/scenes/corridor_door_approach.yaml").string();
  const fs::path rec = tmp / "scan";
  auto live = run_tool("binocle-avoid", {"live", "--left", scene, "--lasers", "--supersample", "1", "--max-frames",
                                         "6", "--max-disp", "256", "--record", rec.string()});
  ASSERT_EQ(live.exit_code, 0) << live.err;
  std::vector<nlohmann::json> d;
  for (const auto& r : binocle::testing::parse_records(live.out))
    if (r.contains("frame_index")) d.push_back(r);
  ASSERT_EQ(d.size(), 6u);
  // Patrol (driving) until a depth edge, then halt (standing) and the focused raster.
  std::string seq;
  for (const auto& r : d) seq.append(r["scan"]["mode"].get<std::string>()).append(" ");
  size_t i = 0;
  for (; i < d.size() && d[i]["scan"]["mode"] == "patrol"; ++i) EXPECT_EQ(d[i]["action"], "forward") << seq;
  ASSERT_LT(i + 3, d.size()) << seq;
  for (int k = 0; k < 2; ++k, ++i) {
    EXPECT_EQ(d[i]["scan"]["mode"], "halt") << seq;
    EXPECT_EQ(d[i]["action"], "stop");
    EXPECT_EQ(d[i]["reason"], "scan: halt");
    EXPECT_TRUE(d[i]["scan"].contains("roi_mm"));
  }
  for (; i < d.size(); ++i) {
    EXPECT_EQ(d[i]["scan"]["mode"], "focused") << seq;
    EXPECT_EQ(d[i]["action"], "stop");
    if (d[i - 1]["scan"]["mode"] == "focused") {  // the raster steps by --scan-step-deg (0.5)
      EXPECT_NEAR(d[i]["scan"]["pan_deg"].get<double>() - d[i - 1]["scan"]["pan_deg"].get<double>(), 0.5, 1e-9);
    }
  }
  for (const auto& r : d) {
    ASSERT_EQ(r["servo_deg"].size(), 2u) << r.dump();  // the scene's two servo lasers
    // Per fan: the horizontal one (roll 0) and the vertical one (roll 90).
    EXPECT_EQ(r["servo_deg"][0][0], r["scan"]["horizontal_pan_deg"]);
    EXPECT_EQ(r["servo_deg"][0][1], r["scan"]["horizontal_tilt_deg"]);
    EXPECT_EQ(r["servo_deg"][1][0], r["scan"]["pan_deg"]);
    EXPECT_EQ(r["servo_deg"][1][1], r["scan"]["tilt_deg"]);
  }
  const auto frames = binocle::testing::parse_records(binocle::testing::read_text(rec / "frames.jsonl"));
  ASSERT_EQ(frames.size(), 6u);
  EXPECT_EQ(frames[0]["servo_deg"], d[0]["servo_deg"]);

  // Without a scene, the lasers' mounts must be given.
  auto replay = run_tool("binocle-avoid", {"live", "--replay", rec.string(), "--lasers"});
  EXPECT_EQ(replay.exit_code, 2) << replay.err;
  EXPECT_NE(replay.err.find("--laser-mount"), std::string::npos) << replay.err;
}

// --dump-config with non-default flags, fed back with --config, drives the same closed-loop run as
// the flags did: the same decisions frame by frame (the fields the record/replay test compares;
// latencies and stamps are wall time); a flag beside --config wins; an unknown key is bad input.
TEST(AvoidLiveCli, DumpedConfigReplaysToTheSameDecisions) {
  binocle::testing::TempDir tmp;
  const std::string scene =
      "sim:" + (binocle::testing::source_dir() / "data/scenes/avoid_right_obstacle.yaml").string();
  const std::vector<std::string> flags = {"live", "--left", scene, "--max-frames", "3", "--max-disp", "256",
                                          "--near", "350", "--seed", "4", "--dry-run"};
  auto dump_args = flags;
  dump_args.push_back("--dump-config");
  const auto dump = run_tool("binocle-avoid", dump_args);
  ASSERT_EQ(dump.exit_code, 0) << dump.err;
  const nlohmann::json cfg = nlohmann::json::parse(dump.out);
  EXPECT_EQ(cfg["maneuver"]["near_mm"], 350.0);
  EXPECT_EQ(cfg["max_disp"], 256);
  EXPECT_EQ(cfg["left"], scene);
  const fs::path cfg_file = tmp / "live.json";
  std::ofstream(cfg_file) << dump.out;

  const auto a = run_tool("binocle-avoid", flags);
  const auto b = run_tool("binocle-avoid", {"live", "--config", cfg_file.string()});
  ASSERT_EQ(a.exit_code, 0) << a.err;
  ASSERT_EQ(b.exit_code, 0) << b.err;
  const auto da = decision_records(a.out), db = decision_records(b.out);
  ASSERT_EQ(da.size(), 3u);
  ASSERT_EQ(db.size(), da.size());
  for (size_t i = 0; i < da.size(); ++i)
    for (const char* k : {"action", "turn_percent", "speed", "reason", "obstacles", "valid_fraction"})
      EXPECT_EQ(da[i][k], db[i][k]) << "frame " << i << " field " << k;

  const auto wins = run_tool("binocle-avoid", {"live", "--config", cfg_file.string(), "--near", "300", "--max-frames",
                                               "1", "--dump-config"});
  ASSERT_EQ(wins.exit_code, 0) << wins.err;
  EXPECT_EQ(nlohmann::json::parse(wins.out)["maneuver"]["near_mm"], 300.0);
  EXPECT_EQ(nlohmann::json::parse(wins.out)["max_frames"], 1);
  EXPECT_EQ(nlohmann::json::parse(wins.out)["seed"], 4);
  std::ofstream(cfg_file) << R"({"maneuver": {"near": 1}})";
  const auto bad = run_tool("binocle-avoid", {"live", "--config", cfg_file.string()});
  EXPECT_EQ(bad.exit_code, 3);
  EXPECT_NE(bad.err.find(cfg_file.string() + ": unknown key 'maneuver.near'"), std::string::npos) << bad.err;
}
