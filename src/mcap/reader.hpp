// Indexed reader. Opens a file through its summary (schemas, channels,
// statistics, chunk/attachment/metadata indexes) and reads the messages of
// chosen topics in a log-time range, in log-time order, reverse log-time order
// or file order. Chunks are read lazily: only those that overlap the range and
// hold a wanted channel are read, and only a few are in memory at a time (as
// many as overlap in time).
//
// A file without a summary, or whose summary has no chunk indexes, is indexed
// by one linear scan when it is opened (schemas, channels, chunk positions and
// computed statistics); reading then works the same way.
#pragma once

#include "mcap/errors.hpp"
#include "mcap/records.hpp"
#include "mcap/source.hpp"
#include "mcap/stream_reader.hpp"

#include <functional>
#include <limits>
#include <memory>
#include <optional>
#include <vector>

namespace d2e::mcap {

enum class ReadOrder { File, LogTime, ReverseLogTime };

struct ReadOptions {
  std::vector<std::string> topics;                           // empty: all topics
  uint64_t start_time = 0;                                   // inclusive
  uint64_t end_time = std::numeric_limits<uint64_t>::max();  // exclusive
  ReadOrder order = ReadOrder::LogTime;
};

struct ReaderOptions {
  // Check chunk CRCs while reading messages, and the summary CRC when the file is opened
  // (a mismatch is an error naming file, offset, expected and found CRC; in recover mode a
  // damaged chunk is skipped and listed in damages()). On by default; off only when asked.
  bool verify_crcs = read_defaults().verify_crcs;
  bool recover = false;  // index a damaged file up to its damage instead of failing
  // Largest decompressed chunk accepted: chunk_size_limit(max_chunk_size, max_chunk_ratio, file size).
  uint64_t max_chunk_size = read_defaults().max_chunk_size;
  uint64_t max_chunk_ratio = read_defaults().max_chunk_ratio;
};

struct MessageView {
  const Channel* channel = nullptr;
  const Schema* schema = nullptr;  // null for schemaless channels
  Message message;                 // data valid until the next call of next()
  uint64_t chunk_offset = 0;       // file offset of the chunk (or record) holding it
};

// The summary CRC of a file, checked without parsing the summary (for tools that
// rewrite a file from its summary: a damaged summary must not pass into a new file).
struct SummaryCrcCheck {
  bool checked = false;  // false: no Footer, no summary, or the Footer records no CRC (0)
  bool ok = true;
  uint64_t summary_start = 0;
  uint32_t expected = 0, found = 0;  // Footer's CRC, CRC of the bytes
};
SummaryCrcCheck check_summary_crc(Source& source);

class Reader;

class MessageCursor {
 public:
  MessageCursor(MessageCursor&&) noexcept;
  MessageCursor& operator=(MessageCursor&&) noexcept;
  ~MessageCursor();
  bool next(MessageView& out);

 private:
  friend class Reader;
  struct Impl;
  explicit MessageCursor(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

class Reader {
 public:
  explicit Reader(const std::string& path, ReaderOptions options = {});
  explicit Reader(std::unique_ptr<Source> source, ReaderOptions options = {});
  ~Reader();
  Reader(const Reader&) = delete;
  Reader& operator=(const Reader&) = delete;

  const Header& header() const { return header_; }
  const std::optional<Footer>& footer() const { return footer_; }
  bool has_summary() const { return has_summary_; }
  bool scanned() const { return scanned_; }                        // true when indexed by a linear scan
  const std::optional<Damage>& damage() const { return damage_; }  // recover mode only
  // Recover mode: every damage found, including chunks skipped while reading messages
  // (CRC mismatch, undecodable data); grows as messages are read.
  const std::vector<Damage>& damages() const { return damages_; }

  const std::map<uint16_t, Schema>& schemas() const { return schemas_; }
  const std::map<uint16_t, Channel>& channels() const { return channels_; }
  // From the summary; computed by the scan when the file has none.
  const std::optional<Statistics>& statistics() const { return statistics_; }
  const std::vector<ChunkIndex>& chunk_indexes() const { return chunk_indexes_; }
  const std::vector<AttachmentIndex>& attachment_indexes() const { return attachment_indexes_; }
  const std::vector<MetadataIndex>& metadata_indexes() const { return metadata_indexes_; }
  const std::vector<SummaryOffset>& summary_offsets() const { return summary_offsets_; }

  const Schema* schema(uint16_t id) const;
  const Channel* channel(uint16_t id) const;

  MessageCursor messages(const ReadOptions& options = {});
  // Calls f for each message; stops early when f returns false.
  void for_each_message(const ReadOptions& options, const std::function<bool(const MessageView&)>& f);

  // Reads an indexed attachment or metadata record. `storage` holds the attachment's bytes.
  Attachment read_attachment(const AttachmentIndex& index, ByteBuffer& storage);
  Metadata read_metadata(const MetadataIndex& index);

  Source& source() { return *source_; }
  const std::string& path() const { return source_->name(); }

  // A contiguous piece of the data section that holds messages: a chunk, or a
  // run of top-level messages (unchunked files).
  struct Block {
    uint64_t offset = 0, length = 0;  // whole record(s), file offsets
    uint64_t start_time = 0, end_time = 0;
    bool is_chunk = true;
    std::string compression;
    uint64_t uncompressed_size = 0;
    std::vector<uint16_t> channels;  // empty: unknown
  };
  const std::vector<Block>& blocks() const { return blocks_; }

 private:
  void open();
  bool read_summary();
  void scan();
  Error error(const std::string& what, uint64_t offset) const;

  std::unique_ptr<Source> source_;
  ReaderOptions options_;
  Header header_;
  std::optional<Footer> footer_;
  bool has_summary_ = false, scanned_ = false;
  std::optional<Damage> damage_;
  std::vector<Damage> damages_;
  void note_damage(const Damage& d);
  std::map<uint16_t, Schema> schemas_;
  std::map<uint16_t, Channel> channels_;
  std::optional<Statistics> statistics_;
  std::vector<ChunkIndex> chunk_indexes_;
  std::vector<AttachmentIndex> attachment_indexes_;
  std::vector<MetadataIndex> metadata_indexes_;
  std::vector<SummaryOffset> summary_offsets_;
  std::vector<Block> blocks_;
  friend struct MessageCursor::Impl;
};

}  // namespace d2e::mcap
