// `owl mcap recover`: rewrites a damaged or summary-less MCAP file (a killed
// writer's, say) into a valid one holding every recoverable record.
#pragma once

#include "mcap/stream_reader.hpp"
#include "mcap/writer.hpp"

#include <string>
#include <vector>

namespace d2e::mcap_tools {

struct RecoverReport {
  uint64_t messages = 0, schemas = 0, channels = 0, attachments = 0, metadata = 0;
  std::vector<mcap::Damage> damages;         // what could not be read (empty: the input was intact)
  uint64_t input_bytes = 0, good_bytes = 0;  // good_bytes: input bytes up to the last complete record
};

// Reads `in` in recovery mode and writes `out` (through `out`.tmp, verified by
// reading it back, then renamed). Profile and library are kept; `options`
// chooses chunking and compression of the output.
RecoverReport recover_file(const std::string& in, const std::string& out, mcap::WriterOptions options = {});

}  // namespace d2e::mcap_tools
