// libFuzzer harness: the sequential MCAP reader (records, chunks with none/zstd/lz4 compression)
// and the CDR decoding of every sensor_msgs message it yields. Bad input must be binocle::Error;
// anything else (a crash, another exception, a sanitizer report) is a finding.
#include <cstddef>
#include <cstdint>

#include "binocle/bag.hpp"
#include "binocle/error.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    binocle::read_mcap_bytes(data, size, "fuzz", [](const binocle::McapMessageView& m) {
      try {
        (void)binocle::ros::decode_cdr(binocle::ros::kind_of(*m.schema_name), m.data, m.size, "fuzz");
      } catch (const binocle::Error&) {
      }
    });
  } catch (const binocle::Error&) {
  }
  return 0;
}
