// MCAP writer.
//
// Layout: magic, Header, data section (Schema, Channel, Message records in
// chunks or at top level; Attachment and Metadata records at top level), DataEnd,
// summary (repeated schemas and channels, Statistics, ChunkIndex,
// AttachmentIndex, MetadataIndex), SummaryOffset records, Footer, magic.
// Every part is optional through WriterOptions.
//
// Crash tolerance: the open chunk (and any buffered top-level records) is written
// out when it reaches chunk_size bytes, when flush_interval_ms has passed since
// its first record, or on flush(). Each finished chunk goes to the kernel with
// write(2) at once, so a killed process loses at most the open chunk; with
// sync = SyncPolicy::EveryChunk it is also fsync'ed (survives power loss).
// A file left without summary is read by Reader (linear scan) and repaired by
// `owl mcap recover`.
#pragma once

#include "mcap/compression.hpp"
#include "mcap/records.hpp"

#include <cstdint>
#include <memory>
#include <string>

namespace d2e::mcap {

enum class SyncPolicy { None, EveryChunk, OnClose };

struct WriterOptions {
  std::string profile;
  std::string library = "d2e-mcap";

  bool chunked = true;
  uint64_t chunk_size = 1024 * 1024;  // uncompressed bytes that close a chunk
  Compression compression = Compression::Zstd;
  int compression_level = 1;  // zstd level; lz4: 0 = default, >0 = high-compression level

  bool chunk_crc = true;
  bool data_section_crc = true;
  bool summary_crc = true;
  bool attachment_crc = true;

  bool message_indexes = true;
  bool chunk_indexes = true;
  bool statistics = true;
  bool repeat_schemas = true;
  bool repeat_channels = true;
  bool attachment_indexes = true;
  bool metadata_indexes = true;
  bool summary_offsets = true;

  // Flush policy: close the open chunk once its first record is this old (0: never by time).
  uint64_t flush_interval_ms = 0;
  SyncPolicy sync = SyncPolicy::None;

  // For conformance testing only: bytes appended after the known fields of
  // top-level records (readers must skip such extra bytes). As in the
  // conformance suite, Message, Chunk, DataEnd and Footer records are not padded.
  ByteBuffer record_padding;
};

// Where written bytes go.
class Sink {
 public:
  virtual ~Sink() = default;
  virtual void write(const uint8_t* data, size_t n) = 0;  // throws mcap::Error
  virtual void sync() {}
  virtual void close() {}
};

class FileSink final : public Sink {
 public:
  explicit FileSink(std::string path);  // creates or truncates
  ~FileSink() override;
  void write(const uint8_t* data, size_t n) override;
  void sync() override;
  void close() override;
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  int fd_ = -1;
};

class BufferSink final : public Sink {
 public:
  void write(const uint8_t* data, size_t n) override { bytes.insert(bytes.end(), data, data + n); }
  ByteBuffer bytes;
};

class Writer {
 public:
  Writer(const std::string& path, WriterOptions options);
  Writer(std::unique_ptr<Sink> sink, WriterOptions options);
  ~Writer();  // closes if still open; errors are swallowed there, so call close()
  Writer(const Writer&) = delete;
  Writer& operator=(const Writer&) = delete;

  // Register a schema/channel with the next free id; returns the id.
  uint16_t add_schema(std::string name, std::string encoding, ByteBuffer data);
  uint16_t add_channel(std::string topic, std::string message_encoding, uint16_t schema_id, StringMap metadata = {});
  // Register with an explicit id (nonzero for schemas). Writing the same id again
  // with identical content is a no-op; different content is an error.
  void add_schema(const Schema& schema);
  void add_channel(const Channel& channel);

  // The channel must have been added.
  void write(const Message& message);
  void write(uint16_t channel_id, uint64_t log_time, ByteView data, uint32_t sequence = 0) {
    write(Message{channel_id, sequence, log_time, log_time, data});
  }
  void write_attachment(const Attachment& attachment);
  void write_metadata(const Metadata& metadata);

  // Close the open chunk if its flush interval has passed (call from an idle loop).
  void poll();
  // Close the open chunk and hand everything to the kernel (and fsync if sync != None).
  void flush();
  // Write DataEnd, summary and footer; the file is complete afterwards.
  void close();
  bool is_open() const;

  const Statistics& statistics() const;
  uint64_t bytes_written() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace d2e::mcap
