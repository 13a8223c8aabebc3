#include "binocle/sim_robot.hpp"

#include <chrono>
#include <cmath>
#include <mutex>
#include <optional>

#include "binocle/error.hpp"
#include "binocle/synth.hpp"
#include "binocle/synth_scene.hpp"

namespace binocle {

struct SimulatedRobot::Impl : public Actuators {
  synth::Simulator sim;
  double max_speed, max_turn;
  std::mutex m;
  cv::Affine3d pose;
  int64_t index = 0;
  double speed = 0, turn = 0;
  std::optional<synth::RenderedFrame> pending;  // right image of the last render
  json last_record;
  double render_ms = 0;
  std::vector<synth::LaserSpec> lasers;
  std::optional<std::vector<LaserAim>> aims;  // nullopt: the scene's script

  static synth::SimOptions sim_options(uint64_t seed, int supersample) {
    synth::SimOptions o;
    o.seed = seed;
    o.supersample = supersample;
    return o;
  }
  Impl(const fs::path& scene, uint64_t seed, double ms, double mt, int supersample)
      : sim(synth::Simulator::from_file(scene, sim_options(seed, supersample))), max_speed(ms), max_turn(mt) {
    // The scene's start pose; from then on the commanded motion moves the rig.
    const synth::Scene s = synth::parse_scene(scene);
    pose = cv::Affine3d(synth::camera_axes_in_world(s.pose.ypr_deg), s.pose.position);
    lasers = s.lasers;
  }
  void aim_lasers(const std::vector<LaserAim>& a) override {
    std::lock_guard l(m);
    aims = a;
  }
  void stop() override {
    std::lock_guard l(m);
    speed = 0, turn = 0;
  }
  void drive(double s, double t) override {
    std::lock_guard l(m);
    speed = s, turn = t;
  }
  void park_lasers() override {
    std::lock_guard l(m);
    aims = std::vector<LaserAim>(lasers.size());
  }

  StampedImage render_left() {
    std::lock_guard l(m);
    synth::FrameState st = sim.default_state(int(index % std::max(1, sim.frame_count())));
    // Closed loop through the servos: the commanded angles steer the scene's servo lasers
    // (aims are given per steerable laser, in scene order; fixed lasers ignore them).
    if (aims) {
      size_t k = 0;
      for (size_t i = 0; i < st.lasers.size() && i < lasers.size(); ++i) {
        if (lasers[i].fixed) continue;
        if (k < aims->size()) st.lasers[i].pan_deg = (*aims)[k].pan_deg, st.lasers[i].tilt_deg = (*aims)[k].tilt_deg;
        ++k;
      }
    }
    // Closed loop: integrate the commanded motion over one frame interval (unicycle on the floor).
    const double dt = 1.0 / std::max(1.0, sim.fps());
    const double yaw = turn / 100.0 * max_turn * M_PI / 180 * dt;
    const cv::Vec3d forward = pose.rotation() * cv::Vec3d(0, 0, 1);
    cv::Vec3d step(forward[0], 0, forward[2]);
    if (cv::norm(step) > 0) step *= speed * max_speed * dt / cv::norm(step);
    const cv::Matx33d R_yaw(std::cos(yaw), 0, std::sin(yaw), 0, 1, 0, -std::sin(yaw), 0, std::cos(yaw));
    pose = cv::Affine3d(R_yaw * pose.rotation(), pose.translation() + step);
    st.rig_pose_world = pose;
    st.index = int(index);
    st.t_s = double(index) * dt;
    const auto t0 = Clock::now();
    pending = sim.render(st);
    last_record = pending->record;
    render_ms += std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
    StampedImage s{pending->left, Clock::now(), index++};
    return s;
  }
  std::optional<StampedImage> take_right() {
    std::lock_guard l(m);
    if (!pending) return std::nullopt;
    StampedImage s{pending->right, Clock::now(), index - 1};
    pending.reset();
    return s;
  }
};

namespace {
class SimEye : public CameraSource {
 public:
  SimEye(std::shared_ptr<SimulatedRobot::Impl> impl, bool left) : impl_(std::move(impl)), left_(left) {}
  std::optional<StampedImage> read() override {
    if (left_) return impl_->render_left();
    return impl_->take_right();
  }
  std::string name() const override { return left_ ? "sim:left" : "sim:right"; }
  bool is_live() const override { return false; }  // lockstep: left renders, right takes its image

 private:
  std::shared_ptr<SimulatedRobot::Impl> impl_;
  bool left_;
};
}  // namespace

SimulatedRobot::SimulatedRobot(const fs::path& scene, uint64_t seed, double max_speed_mm_s, double max_turn_deg_s,
                               int supersample)
    : impl_(std::make_shared<Impl>(scene, seed, max_speed_mm_s, max_turn_deg_s, supersample)) {
  if (!impl_->sim.rig().is_stereo()) throw_bad_input(scene.string(), "live needs a stereo scene");
}
SimulatedRobot::~SimulatedRobot() = default;
const Rig& SimulatedRobot::rig() const { return impl_->sim.rig(); }
std::unique_ptr<CameraSource> SimulatedRobot::left_source() { return std::make_unique<SimEye>(impl_, true); }
std::unique_ptr<CameraSource> SimulatedRobot::right_source() { return std::make_unique<SimEye>(impl_, false); }
Actuators& SimulatedRobot::actuators() { return *impl_; }
cv::Affine3d SimulatedRobot::pose() const {
  std::lock_guard l(impl_->m);
  return impl_->pose;
}
double SimulatedRobot::render_ms_total() const { return impl_->render_ms; }
double SimulatedRobot::frame_interval_s() const { return 1.0 / std::max(1.0, impl_->sim.fps()); }
std::vector<LaserMount> SimulatedRobot::laser_mounts() const {
  std::vector<LaserMount> out;
  for (const auto& l : impl_->lasers)
    if (!l.fixed) out.push_back({l.origin, l.roll_deg});
  return out;
}
std::vector<cv::Vec4d> SimulatedRobot::laser_planes() const {
  std::lock_guard l(impl_->m);
  // Steerable lasers only, in the order of laser_mounts() (the aims' order).
  std::vector<cv::Vec4d> out;
  if (!impl_->last_record.contains("lasers")) return out;
  for (const auto& L : impl_->last_record["lasers"]) {
    if (L.value("fixed", false)) continue;
    const auto& p = L["plane"];
    out.emplace_back(p[0].get<double>(), p[1].get<double>(), p[2].get<double>(), p[3].get<double>());
  }
  return out;
}
json SimulatedRobot::last_record() const {
  std::lock_guard l(impl_->m);
  return impl_->last_record;
}

}  // namespace binocle
