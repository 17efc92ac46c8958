// `owl mcap info`: what an MCAP file holds, from its summary (or a scan when it has none).
#pragma once

#include "mcap/reader.hpp"

#include <optional>
#include <string>
#include <vector>

namespace d2e::mcap_tools {

struct ChannelInfo {
  uint16_t id = 0;
  std::string topic, message_encoding, schema_name, schema_encoding;
  uint64_t messages = 0;
};

struct CompressionInfo {
  std::string name;  // "zstd", "lz4", "none"
  uint64_t chunks = 0, compressed_bytes = 0, uncompressed_bytes = 0;
};

struct FileInfo {
  std::string path;
  uint64_t file_size = 0;
  mcap::Header header;
  bool has_summary = false;  // false: indexed by a linear scan
  std::optional<mcap::Damage> damage;
  uint64_t message_count = 0, start_time = 0, end_time = 0;
  uint32_t schema_count = 0;
  uint64_t chunk_count = 0;
  std::vector<ChannelInfo> channels;  // by id
  std::vector<CompressionInfo> compression;
  std::vector<mcap::AttachmentIndex> attachments;
  std::vector<mcap::MetadataIndex> metadata;

  uint64_t duration_ns() const { return end_time - start_time; }
};

// recover: describe a damaged file up to its damage instead of failing.
FileInfo inspect_file(const std::string& path, bool recover = false);
FileInfo inspect(mcap::Reader& reader);

// The text `owl mcap info` prints for one file (the layout of the `mcap info` CLI).
std::string format_info(const FileInfo& info);

// "1.234567891s", "2m3.5s" style helpers shared by the commands.
std::string format_duration_ns(uint64_t ns);
std::string format_bytes(uint64_t bytes);  // 1024-based: "12.3 KiB"
std::string format_utc_ns(uint64_t ns);    // "2025-06-27T09:49:52.129876000Z"

}  // namespace d2e::mcap_tools
