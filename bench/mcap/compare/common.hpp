// The interface between the two halves of mcap_vs_foxglove: d2e_side.cpp (d2e's MCAP library)
// and foxglove_side.cpp (foxglove's header-only C++ library, from the checkout given to CMake
// as FOXGLOVE_MCAP_DIR). Each half is its own translation unit, so the two libraries'
// same-named headers never meet, and foxglove's namespace is renamed in its unit (both are
// `mcap`, or d2e::mcap, with classes of the same name).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace mcap_compare {

struct Channel {
  std::string topic, schema_name, schema_data;  // message encoding json, schema encoding jsonschema
};

struct Workload {
  std::vector<Channel> channels;
  struct Message {
    uint16_t channel;  // index into channels
    uint64_t log_time;
    std::string data;
  };
  std::vector<Message> messages;
  int zstd_level = 1;
  uint64_t chunk_size = 1 << 20;
};

// What a read saw: message count and an order-independent checksum of (channel topic length,
// log time, payload bytes), so that both libraries' reads of both files can be compared.
struct ReadResult {
  uint64_t messages = 0;
  uint64_t checksum = 0;
};

inline uint64_t message_hash(uint64_t log_time, const uint8_t* data, size_t size, size_t topic_size) {
  uint64_t h = 1469598103934665603ull ^ log_time ^ (topic_size << 56);
  for (size_t i = 0; i < size; ++i) h = (h ^ data[i]) * 1099511628211ull;
  return h;
}

namespace d2e_side {
void write(const Workload& w, const std::string& path);
ReadResult read_indexed(const std::string& path, bool verify_crcs);   // Reader, log-time order
ReadResult read_streamed(const std::string& path, bool verify_crcs);  // StreamReader, file order
}  // namespace d2e_side

namespace foxglove_side {
void write(const Workload& w, const std::string& path);
ReadResult read_indexed(const std::string& path);     // McapReader::readMessages, log-time order
ReadResult read_file_order(const std::string& path);  // readMessages, file order (foxglove's reader checks no CRCs)
}  // namespace foxglove_side

}  // namespace mcap_compare
