// Simulator speed: one 640x480 stereo frame of corridor_door (two lasers, 3x3 samples, truth maps
// and stripes included) beside OpenCV doing the per-pixel part of the same job it can do:
// undistorting every sample position into a ray (cv::undistortPoints) and remapping the pair.
#include <benchmark/benchmark.h>

#include <fstream>
#include <iterator>
#include <string>

#include <opencv2/calib3d.hpp>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>

#include "binocle/rig.hpp"
#include "binocle/synth.hpp"
#include "testing.hpp"

namespace {

const binocle::fs::path kScene = binocle::testing::source_dir() / "data" / "scenes" / "corridor_door.yaml";

void BM_SynthRenderCorridorDoorStereo(benchmark::State& state) {
  cv::setNumThreads(2);
  const auto sim = binocle::synth::Simulator::from_file(kScene, 1);
  int i = 0;
  for (auto _ : state) {
    auto f = sim.render(sim.default_state(i++ % sim.frame_count()));
    benchmark::DoNotOptimize(f.left.data);
  }
}
BENCHMARK(BM_SynthRenderCorridorDoorStereo)->Unit(benchmark::kMillisecond)->UseRealTime();

// The same frame with every appearance and sensor effect on (glossy walls, vignetting,
// depth-dependent defocus, motion blur, gamma, JPEG): the cost of the effects against the run above.
void BM_SynthRenderCorridorDoorEveryEffect(benchmark::State& state) {
  cv::setNumThreads(2);
  std::ifstream in(kScene);
  std::string text((std::istreambuf_iterator<char>(in)), {});
  auto replace = [&](const std::string& from, const std::string& to) { text.replace(text.find(from), from.size(), to); };
  replace("exposure: 1.0 }", "exposure: 1.0, vignetting: 0.3, defocus_px: 1.5, focus_mm: 1500.0, motion_blur_px: 3.0, "
                             "motion_blur_deg: 30.0, gamma: 2.2, jpeg_quality: 80 }");
  replace("scale_mm: 120.0, octaves: 5,", "scale_mm: 120.0, octaves: 5, specular: 0.4, shininess: 30.0,");
  const binocle::testing::TempDir tmp;
  std::ofstream(tmp / "scene.yaml") << text;
  const auto sim = binocle::synth::Simulator::from_file(tmp / "scene.yaml", 1);
  int i = 0;
  for (auto _ : state) {
    auto f = sim.render(sim.default_state(i++ % sim.frame_count()));
    benchmark::DoNotOptimize(f.left.data);
  }
}
BENCHMARK(BM_SynthRenderCorridorDoorEveryEffect)->Unit(benchmark::kMillisecond)->UseRealTime();

// Building the simulator = parsing + the per-sample ray tables of both cameras (our Newton solve).
void BM_SynthBuildRayTables(benchmark::State& state) {
  cv::setNumThreads(2);
  for (auto _ : state) {
    auto sim = binocle::synth::Simulator::from_file(kScene, 1);
    benchmark::DoNotOptimize(&sim);
  }
}
BENCHMARK(BM_SynthBuildRayTables)->Unit(benchmark::kMillisecond)->UseRealTime();

// Peer: cv::undistortPoints of the same 2 x 640x480x9 sample positions.
void BM_PeerCvUndistortPointsSamples(benchmark::State& state) {
  cv::setNumThreads(2);
  const auto sim = binocle::synth::Simulator::from_file(kScene, 1);
  const auto& rig = sim.rig();
  std::vector<cv::Point2f> pts;
  for (int y = 0; y < rig.image_size.height * 3; ++y)
    for (int x = 0; x < rig.image_size.width * 3; ++x) pts.emplace_back((x + 0.5f) / 3 - 0.5f, (y + 0.5f) / 3 - 0.5f);
  std::vector<cv::Point2f> out;
  for (auto _ : state) {
    cv::undistortPoints(pts, out, cv::Mat(rig.left.K), rig.left.D);
    cv::undistortPoints(pts, out, cv::Mat(rig.right->K), rig.right->D);
    benchmark::DoNotOptimize(out.data());
  }
}
BENCHMARK(BM_PeerCvUndistortPointsSamples)->Unit(benchmark::kMillisecond)->UseRealTime();

// Peer: rectifying one stereo pair with cv::remap (a per-pixel pass over both images).
void BM_PeerCvRemapPair(benchmark::State& state) {
  cv::setNumThreads(2);
  const auto sim = binocle::synth::Simulator::from_file(kScene, 1);
  const auto f = sim.render(sim.default_state(0));
  const auto maps = binocle::make_rectify_maps(sim.rig());
  cv::Mat l, r;
  for (auto _ : state) {
    binocle::rectify_pair(maps, f.left, f.right, l, r);
    benchmark::DoNotOptimize(l.data);
  }
}
BENCHMARK(BM_PeerCvRemapPair)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
