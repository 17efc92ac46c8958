// Streaming reader: every record of an MCAP file in file order. Chunks are
// decompressed (and their CRC checked) and the records inside are yielded in
// place of the chunk, so a caller sees Header, Schema, Channel, Message, ...,
// DataEnd, summary records, Footer.
//
// Recovery mode (StreamOptions::recover): instead of throwing at the first
// damaged or missing byte (a killed writer's file), the reader stops there,
// having yielded every complete record before it, and damage() says where the
// damage starts and what was wrong.
#pragma once

#include "mcap/compression.hpp"
#include "mcap/records.hpp"
#include "mcap/source.hpp"

#include <optional>
#include <vector>

namespace d2e::mcap {

// Defaults of every reader's safety checks (StreamOptions, ReaderOptions and the
// readers built on them take their initial values from here). Initialised from the
// environment: D2E_MCAP_NO_CRC_CHECK=1, D2E_MCAP_MAX_CHUNK_SIZE=BYTES,
// D2E_MCAP_MAX_CHUNK_RATIO=N; programs may change them (owl's --no-crc-check,
// --max-chunk-size, --max-chunk-ratio) before they open any file.
struct ReadDefaults {
  bool verify_crcs = true;                      // chunk CRCs and the summary CRC
  uint64_t max_chunk_size = uint64_t{1} << 30;  // absolute bound on a chunk's decompressed size
  uint64_t max_chunk_ratio = 64;                // bound relative to the file size (0: none)
};
ReadDefaults& read_defaults();

// The largest decompressed size accepted for one chunk of a file of `file_size`
// bytes: max(64 MiB, ratio x file_size), never above max_chunk_size. A small file
// therefore cannot make a reader allocate much more than it holds.
inline constexpr uint64_t kChunkSizeFloor = uint64_t{64} << 20;
uint64_t chunk_size_limit(uint64_t max_chunk_size, uint64_t max_chunk_ratio, uint64_t file_size);

// "chunk CRC mismatch: expected 0x..., found 0x..." (the reason of a damaged chunk's error).
std::string chunk_crc_mismatch(uint32_t expected, uint32_t found);

struct StreamOptions {
  bool expand_chunks = true;                       // false: yield Chunk records themselves
  bool verify_crcs = read_defaults().verify_crcs;  // chunk CRCs (data section CRC: see computed_data_crc)
  bool recover = false;
  size_t read_block = 1 << 20;  // file read granularity
  // Largest uncompressed chunk accepted (see chunk_size_limit; also bounded by a maximum
  // compression ratio), so that a hostile header cannot make the reader allocate without limit.
  uint64_t max_chunk_size = read_defaults().max_chunk_size;
  uint64_t max_chunk_ratio = read_defaults().max_chunk_ratio;
};

struct RecordRef {
  uint8_t opcode = 0;
  ByteView body;        // valid until the next call of next()
  uint64_t offset = 0;  // file offset of the record; for records inside a chunk, of the chunk
  bool in_chunk = false;
  uint64_t offset_in_chunk = 0;  // offset within the decompressed chunk (in_chunk only)
  uint64_t chunk_length = 0;     // whole length of the enclosing Chunk record (in_chunk only)
  Opcode op() const { return static_cast<Opcode>(opcode); }
};

struct Damage {
  uint64_t offset = 0;  // file offset where the damage starts (no complete record from here on)
  std::string reason;
};

class StreamReader {
 public:
  explicit StreamReader(Source& source, StreamOptions options = {});
  // Next record; false at the end (after the Footer and closing magic, or where
  // recovery stopped). Throws mcap::Error naming file and offset, unless recover.
  bool next(RecordRef& record);

  // First damage found (recover mode); damages() lists all of them. In recover
  // mode a record whose framing is intact but whose content is bad (a chunk that
  // does not decompress or fails its CRC) is skipped and reading goes on; a
  // record that runs past the end of the file stops it.
  const std::optional<Damage>& damage() const { return damage_; }
  const std::vector<Damage>& damages() const { return damages_; }
  // Offset just past the last complete top-level record yielded.
  uint64_t good_end() const { return good_end_; }
  bool reached_footer() const { return footer_seen_; }
  // CRC of all bytes from the start of the file to the DataEnd record (valid once DataEnd was read).
  uint32_t computed_data_crc() const { return data_crc_; }

 private:
  bool next_top(RecordRef& record);
  bool fail(uint64_t offset, const std::string& reason);  // stops reading (recover) or throws
  void note_damage(uint64_t offset, const std::string& reason);
  bool expand_chunk(uint64_t offset, ByteView body);  // false: chunk skipped (recover)
  void fill(uint64_t offset, size_t n);               // makes [offset, offset+n) available in window_

  Source& src_;
  StreamOptions opt_;
  uint64_t pos_ = 0, good_end_ = 0, file_size_ = 0;
  bool started_ = false, done_ = false, footer_seen_ = false, data_end_seen_ = false;
  std::optional<Damage> damage_;
  std::vector<Damage> damages_;
  ByteBuffer window_;
  uint64_t window_offset_ = 0;
  // current chunk being expanded
  ByteBuffer chunk_data_;
  size_t chunk_pos_ = 0;
  uint64_t chunk_offset_ = 0, chunk_length_ = 0;
  bool in_chunk_ = false;
  Decompressor decompressor_;
  uint32_t data_crc_ = 0;
  uint64_t crc_pos_ = 0;
};

}  // namespace d2e::mcap
