// OWAMcap writer: MCAP with profile "owa", one jsonschema Schema per message type
// (registered lazily on first use, with the reference's exact schema strings),
// one json Channel per topic (a topic carries exactly one type), zstd level 3
// chunks of about 1 MiB (the reference defaults), metadata records, and the MCAP
// flush policy for crash tolerance (flush_interval_ms / sync).
#pragma once

#include "mcap/writer.hpp"
#include "owa/messages.hpp"

#include <map>
#include <memory>
#include <string>
#include <string_view>

namespace d2e::owa {

// Header.library written by d2e. It starts with the reference's form so that the
// Python reader's version regex sees format 0.6.6 (the format d2e writes).
extern const std::string_view kLibraryString;

struct WriterOptions {
  uint64_t chunk_size = 1024 * 1024;
  mcap::Compression compression = mcap::Compression::Zstd;
  int compression_level = 3;
  uint64_t flush_interval_ms = 0;  // close the open chunk once it is this old (0: only by size)
  mcap::SyncPolicy sync = mcap::SyncPolicy::None;
  std::string library{kLibraryString};

  // For live recording: also close a chunk once its first message is 1 s old and
  // hand it to the kernel, so a killed recorder loses at most about a second
  // (the reference loses the whole open chunk). Tools that rewrite files keep the
  // size-only default, which makes their output deterministic.
  static WriterOptions recording() {
    WriterOptions o;
    o.flush_interval_ms = 1000;
    return o;
  }
};

class Writer {
 public:
  Writer(const std::string& path, WriterOptions options = {});
  ~Writer();
  Writer(const Writer&) = delete;
  Writer& operator=(const Writer&) = delete;

  template <class T>
  void write(std::string_view topic, uint64_t log_time, const T& message) {
    scratch_.clear();
    append_json(scratch_, message);
    const TypeInfo& t = type_info(T::kType);
    write_json(topic, t.name, log_time, scratch_, log_time);
  }
  void write(std::string_view topic, uint64_t log_time, const AnyMessage& message);

  // A message given as JSON text. Known types get their reference schema; for other
  // types pass the schema (name, encoding "jsonschema", data) with ensure_schema first,
  // or the schema data is the type name (what the reference does without a schema).
  void write_json(std::string_view topic, std::string_view type_name, uint64_t log_time, std::string_view json,
                  uint64_t publish_time);
  void write_json(std::string_view topic, std::string_view type_name, uint64_t log_time, std::string_view json) {
    write_json(topic, type_name, log_time, json, log_time);
  }

  // Registration ahead of time (e.g. to keep a source file's channel order).
  uint16_t ensure_schema(std::string_view type_name, std::string_view encoding = "jsonschema",
                         std::string_view data = {});
  uint16_t ensure_channel(std::string_view topic, std::string_view type_name,
                          std::string_view message_encoding = "json");

  // A channel whose schema is given as stored in another file (pass-through of
  // unknown types); schema_name empty: a schemaless channel.
  uint16_t ensure_channel_raw(std::string_view topic, std::string_view message_encoding, std::string_view schema_name,
                              std::string_view schema_encoding, std::string_view schema_data);
  // Writes to a channel returned by ensure_channel / ensure_channel_raw.
  void write_to_channel(uint16_t channel_id, uint64_t log_time, uint64_t publish_time, std::string_view json);

  void write_metadata(const std::string& name, const std::map<std::string, std::string>& values);

  void poll() { mcap_->poll(); }
  void flush() { mcap_->flush(); }
  void close();
  uint64_t message_count() const { return count_; }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  std::unique_ptr<mcap::Writer> mcap_;
  std::map<std::string, uint16_t, std::less<>> schemas_;  // type name -> schema id
  struct ChannelEntry {
    uint16_t id;
    std::string type;
  };
  std::map<std::string, ChannelEntry, std::less<>> channels_;  // topic -> channel
  std::string scratch_;
  uint64_t count_ = 0;
};

}  // namespace d2e::owa
