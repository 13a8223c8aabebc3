// binocle-import's cost, and where it goes: a 30-pair 640x480 BGR recording (corridor_door frames,
// written by tests/support/bag_writer) read by the sequential MCAP walk alone (the counting pass
// topics() makes before the import), by the reader with CDR decoding, and imported whole; the
// peer is OpenCV writing the same 60 images as PNG (what any importer must do at least).
#include <benchmark/benchmark.h>

#include <fstream>
#include <iterator>

#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>

#include "bag_writer.hpp"
#include "binocle/bag.hpp"
#include "binocle/bag_import.hpp"
#include "binocle/synth.hpp"
#include "testing.hpp"

namespace {

using namespace binocle;
constexpr int kPairs = 30;

struct Fixture {
  testing::TempDir dir;
  cv::Mat left, right;
  fs::path db3, mcap_none, mcap_zstd, mcap_lz4;
  Fixture() {
    synth::SimOptions o;
    o.supersample = 1;
    const auto sim = synth::Simulator::from_file(testing::source_dir() / "data/scenes/corridor_door.yaml", o);
    const auto f = sim.render(sim.default_state(0));
    left = f.left;
    right = f.right;
    testing::BagSpec spec;
    for (int i = 0; i < kPairs; ++i)
      for (int side = 0; side < 2; ++side) {
        const cv::Mat& img = side ? right : left;
        testing::SpecMessage m;
        m.topic = side ? "/right" : "/left";
        m.kind = "Image";
        m.encoding = img.channels() == 3 ? "bgr8" : "mono8";
        m.height = uint32_t(img.rows);
        m.width = uint32_t(img.cols);
        m.step = uint32_t(img.cols * img.elemSize());
        m.data.assign(img.data, img.data + img.total() * img.elemSize());
        m.sec = 100 + i;
        m.log_ns = int64_t(m.sec) * 1000000000 + side;
        spec.messages.push_back(std::move(m));
      }
    db3 = dir / "b.db3";
    testing::write_db3(db3, spec);
    testing::McapOptions mo;
    mo.chunk_bytes = 4 << 20;
    mcap_none = dir / "none.mcap";
    testing::write_mcap(mcap_none, spec, mo);
    mo.compression = testing::McapCompression::zstd;
    mcap_zstd = dir / "zstd.mcap";
    testing::write_mcap(mcap_zstd, spec, mo);
    mo.compression = testing::McapCompression::lz4;
    mcap_lz4 = dir / "lz4.mcap";
    testing::write_mcap(mcap_lz4, spec, mo);
  }
  const fs::path& bag(int64_t k) const { return k == 0 ? db3 : k == 1 ? mcap_none : k == 2 ? mcap_zstd : mcap_lz4; }
};

const Fixture& fixture() {
  static const Fixture f;
  return f;
}

const char* kNames[] = {"db3", "mcap_none", "mcap_zstd", "mcap_lz4"};

// The counting pass: every record walked, chunks decompressed, nothing decoded (MCAP only).
void BM_ImportMcapWalk(benchmark::State& state) {
  const fs::path p = fixture().bag(state.range(0));
  std::ifstream in(p, std::ios::binary);
  const std::vector<char> bytes((std::istreambuf_iterator<char>(in)), {});
  for (auto _ : state) {
    size_t n = 0;
    read_mcap_bytes(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size(), "b", [&](const McapMessageView&) { ++n; });
    benchmark::DoNotOptimize(n);
  }
  state.SetLabel(kNames[state.range(0)]);
}
BENCHMARK(BM_ImportMcapWalk)->DenseRange(1, 3)->Unit(benchmark::kMillisecond)->UseRealTime();

// The reader: open, topics() and read() with CDR decoding of every image.
void BM_ImportRead(benchmark::State& state) {
  const fs::path p = fixture().bag(state.range(0));
  for (auto _ : state) {
    auto bag = open_bag(p);
    size_t n = bag->topics().size();
    bag->read({}, [&](const BagMessage& m) { n += std::get<ros::Image>(m.msg).data.size(); });
    benchmark::DoNotOptimize(n);
  }
  state.SetLabel(kNames[state.range(0)]);
}
BENCHMARK(BM_ImportRead)->DenseRange(0, 3)->Unit(benchmark::kMillisecond)->UseRealTime();

// The whole import into a dataset directory (PNG encoding included).
void BM_ImportWhole(benchmark::State& state) {
  cv::setNumThreads(1);
  const fs::path p = fixture().bag(state.range(0));
  testing::TempDir out;
  int i = 0;
  for (auto _ : state) {
    auto bag = open_bag(p);
    bag_import::ImportOptions o;
    o.left_topic = "/left";
    o.right_topic = "/right";
    const auto s = bag_import::import_bag(*bag, p, out / std::to_string(i++), o);
    benchmark::DoNotOptimize(s.pairs);
  }
  state.SetLabel(kNames[state.range(0)]);
}
BENCHMARK(BM_ImportWhole)->DenseRange(0, 3)->Unit(benchmark::kMillisecond)->UseRealTime();

// Peer: OpenCV writing the same 60 images as PNG (default compression).
void BM_ImportPeerPngWrite(benchmark::State& state) {
  cv::setNumThreads(1);
  const auto& f = fixture();
  testing::TempDir out;
  for (auto _ : state)
    for (int i = 0; i < kPairs; ++i) {
      cv::imwrite((out / ("l" + std::to_string(i) + ".png")).string(), f.left);
      cv::imwrite((out / ("r" + std::to_string(i) + ".png")).string(), f.right);
    }
}
BENCHMARK(BM_ImportPeerPngWrite)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
