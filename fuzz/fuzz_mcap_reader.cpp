// libFuzzer target: every MCAP reader on arbitrary bytes (see mcap_reader_harness.hpp).
#include "mcap_reader_harness.hpp"

using namespace d2e;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  mcap_fuzz::run(data, size);
  return 0;
}
