#include "binocle/live_pipeline.hpp"

#include <opencv2/imgproc.hpp>

#include "binocle/error.hpp"
#include "binocle/synth.hpp"
#include "binocle/synth_scene.hpp"

namespace binocle {

bool LivePipelineOptions::validate(std::string* why) const {
  std::string w;
  if (!disparity.validate(&w)) {
    if (why) *why = "disparity: " + w;
    return false;
  }
  if (!obstacles.validate(&w)) {
    if (why) *why = "obstacles: " + w;
    return false;
  }
  if (!maneuver.validate(&w)) {
    if (why) *why = "maneuver: " + w;
    return false;
  }
  return true;
}

LivePipeline::LivePipeline(const Rig& rig, LivePipelineOptions options)
    : rig_(rig), options_(std::move(options)), planner_(options_.maneuver) {
  std::string why;
  if (!options_.validate(&why)) throw Error(ExitCode::usage, why);
  if (!rig_.is_stereo() || !rig_.has_rectification())
    throw_bad_input("", "live needs a stereo rig with rectification (R1, R2, P1, P2, Q)");
  if (options_.rectify) maps_ = make_rectify_maps(rig_);
}

json LivePipeline::process(const StereoPair& pair, int64_t frame) {
  const auto t0 = Clock::now();
  if (pair.left.image.size() != rig_.image_size || pair.right.image.size() != rig_.image_size)
    throw_bad_input("", cv::format("frame is %dx%d but the rig says %dx%d", pair.left.image.cols,
                                   pair.left.image.rows, rig_.image_size.width, rig_.image_size.height));
  cv::Mat lg, rg, l, r;
  auto grey = [](const cv::Mat& in, cv::Mat& out) {
    if (in.channels() == 3) cv::cvtColor(in, out, cv::COLOR_BGR2GRAY);
    else out = in;
  };
  grey(pair.left.image, lg);
  grey(pair.right.image, rg);
  if (maps_) rectify_pair(*maps_, lg, rg, l, r);
  else l = lg, r = rg;
  const DisparityResult disp = compute_disparity(l, r, options_.disparity);
  const obstacles::Result obs = obstacles::detect(disp.disparity, rig_, options_.obstacles);
  json rec = obs.to_json();
  rec["frame"] = std::to_string(frame);
  rec["image_width"] = rig_.image_size.width;
  const ObstacleFrame of = parse_obstacle_frame(rec, "live frame " + std::to_string(frame));
  const ManeuverDecision d = planner_.decide(of);
  json out = d.to_json(std::to_string(frame));
  out["obstacles"] = rec["obstacles"].size();
  out["valid_fraction"] = disp.valid_fraction;
  out["process_ms"] = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  return out;
}

SerialActuators::SerialActuators(std::unique_ptr<MotorDriver> motors, std::unique_ptr<ServoController> servos,
                                 std::vector<int> laser_channels)
    : motors_(std::move(motors)), servos_(std::move(servos)), channels_(std::move(laser_channels)) {}

void SerialActuators::stop() {
  if (!motors_) return;
  try {
    motors_->stop();
  } catch (const std::exception&) {
    // Nothing more can be done from here; the caller has logged the event.
  }
}

void SerialActuators::drive(double speed, double turn_percent) {
  if (motors_) motors_->drive(speed, turn_percent);
}

void SerialActuators::park_lasers() {
  if (!servos_) return;
  for (int c : channels_) {
    try {
      servos_->set_angle(c, 0.0);
    } catch (const std::exception&) {
    }
  }
}

// ---------- the simulator as cameras and robot ----------

struct SimulatedRobot::Impl : public Actuators {
  synth::Simulator sim;
  double max_speed, max_turn;
  std::mutex m;
  cv::Affine3d pose;
  int64_t index = 0;
  double speed = 0, turn = 0;
  std::optional<synth::RenderedFrame> pending;  // right image of the last render
  double render_ms = 0;

  Impl(const fs::path& scene, uint64_t seed, double ms, double mt)
      : sim(synth::Simulator::from_file(scene, seed)), max_speed(ms), max_turn(mt) {
    // The scene's start pose; from then on the commanded motion moves the rig.
    const synth::Scene s = synth::parse_scene(scene);
    pose = cv::Affine3d(synth::camera_axes_in_world(s.pose.ypr_deg), s.pose.position);
  }
  void stop() override {
    std::lock_guard l(m);
    speed = 0, turn = 0;
  }
  void drive(double s, double t) override {
    std::lock_guard l(m);
    speed = s, turn = t;
  }
  void park_lasers() override {}

  StampedImage render_left() {
    std::lock_guard l(m);
    synth::FrameState st = sim.default_state(int(index % std::max(1, sim.frame_count())));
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

SimulatedRobot::SimulatedRobot(const fs::path& scene, uint64_t seed, double max_speed_mm_s, double max_turn_deg_s)
    : impl_(std::make_shared<Impl>(scene, seed, max_speed_mm_s, max_turn_deg_s)) {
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

}  // namespace binocle
