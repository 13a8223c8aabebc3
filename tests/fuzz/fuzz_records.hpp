// Shared plumbing of the record harnesses (fuzz_records_*): the bytes are a JSON Lines file the
// tool's record loop reads, and the paths records name resolve to a few small files written once a
// process into a fixed directory, so the seeds (tools' own records with their paths rewritten) reach
// past "no such file". A path the fuzzer invents is bad input like any missing file.
#pragma once
#include <cstddef>
#include <cstdint>
#include <string>

#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include "binocle/error.hpp"
#include "binocle/io.hpp"
#include "binocle/rig.hpp"
#include "fuzz_input.hpp"

namespace binocle::fuzz {

// Fixed, not $TMPDIR: the seeds name these paths.
inline const char* const kFixtureDir = "/tmp/binocle-fuzz-records";

// l.png / r.png: a 48x32 stereo pair with one bright laser line (disparity 4 px) over texture;
// rig.yaml: a rectified stereo rig of that size with a laser plane and a mount; mono.yaml: its
// left camera only; d.pfm: the pair's disparity (4 px, the top rows invalid).
inline void write_record_fixture() {
  const fs::path dir = kFixtureDir;
  fs::create_directories(dir);
  const cv::Size size(48, 32);
  cv::Mat l(size, CV_8UC3), r;
  cv::RNG rng(7);
  rng.fill(l, cv::RNG::UNIFORM, 20, 60);
  cv::line(l, {0, 20}, {47, 16}, cv::Scalar(40, 40, 250), 2);
  const cv::Mat shift = (cv::Mat_<double>(2, 3) << 1, 0, -4, 0, 1, 0);
  cv::warpAffine(l, r, shift, size, cv::INTER_NEAREST, cv::BORDER_REPLICATE);
  write_image(dir / "l.png", l);
  write_image(dir / "r.png", r);
  Rig rig;
  rig.image_size = size;
  rig.left.K = cv::Matx33d(40, 0, 24, 0, 40, 16, 0, 0, 1);
  rig.left.D = cv::Mat::zeros(1, 5, CV_64F);
  rig.right = rig.left;
  rig.T = {-60, 0, 0};
  rig.update_essential();
  rig.compute_rectification(0);
  rig.laser_planes = (cv::Mat_<double>(1, 4) << 0, 0.6, 0.8, 300);
  rig.mount_height_mm = 250;
  rig.mount_pitch_deg = 10;
  save_rig(dir / "rig.yaml", rig);
  Rig mono = rig;
  mono.right.reset();
  mono.R1 = mono.R2 = mono.P1 = mono.P2 = mono.Q = cv::Mat();
  save_rig(dir / "mono.yaml", mono);
  cv::Mat d(size, CV_32F, cv::Scalar(4.0f));
  d.rowRange(0, 4).setTo(0);
  write_pfm(dir / "d.pfm", d);
}

// The records file of this input (one per process, rewritten for every input); the fixture first.
inline std::string records_file(const uint8_t* data, size_t size) {
  static const bool fixture = (spdlog::set_level(spdlog::level::off), write_record_fixture(), true);
  (void)fixture;
  return input_file(data, size, "-records.jsonl");
}

// Runs `f`; binocle::Error is the documented answer to bad input, anything else escapes (a finding).
template <class F>
void bad_input_ok(F&& f) {
  try {
    f();
  } catch (const binocle::Error&) {
  }
}

}  // namespace binocle::fuzz
