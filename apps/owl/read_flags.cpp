// Not a subcommand: the reader safety flags (see read_flags.hpp).
#include "read_flags.hpp"

#include "mcap/stream_reader.hpp"

#include <set>

namespace d2e {}  // namespace d2e
using namespace d2e;

namespace owl {

void add_read_flags(CLI::App& app, const std::string& group, const std::string& name) {
  // Commands that only read may skip CRC checks; rewrites and repairs never do.
  static const std::set<std::string> read_only = {"mcap cat",      "mcap info",         "messages list",
                                                  "messages show", "messages validate", "data events"};
  static const std::set<std::string> reading = {"mcap doctor",   "mcap recover", "mcap migrate", "mcap rename-uri",
                                                "mcap sanitize", "mcap trim",    "mcap subtitle"};
  const std::string key = group + " " + name;
  const bool ro = read_only.count(key) > 0;
  if (!ro && !reading.count(key)) return;
  if (ro)
    app.add_flag_callback(
        "--no-crc-check", [] { mcap::read_defaults().verify_crcs = false; },
        "do not verify chunk and summary CRCs (by default a damaged chunk is an error)");
  app.add_option_function<uint64_t>(
         "--max-chunk-size", [](const uint64_t& v) { mcap::read_defaults().max_chunk_size = v; },
         "largest decompressed chunk accepted, in bytes (default 1 GiB; env D2E_MCAP_MAX_CHUNK_SIZE)")
      ->check(CLI::PositiveNumber);
  app.add_option_function<uint64_t>(
      "--max-chunk-ratio", [](const uint64_t& v) { mcap::read_defaults().max_chunk_ratio = v; },
      "largest decompressed chunk accepted, as a multiple of the file size (at least 64 MiB are always accepted; "
      "default 64, 0 = no relative bound; env D2E_MCAP_MAX_CHUNK_RATIO)");
}

}  // namespace owl
