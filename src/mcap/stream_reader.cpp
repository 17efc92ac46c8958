#include "mcap/stream_reader.hpp"

#include "mcap/codec.hpp"
#include "mcap/crc32.hpp"
#include "mcap/errors.hpp"

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

namespace d2e::mcap {

namespace {
uint64_t env_u64(const char* name, uint64_t fallback) {
  const char* v = std::getenv(name);
  if (!v || !*v) return fallback;
  char* end = nullptr;
  unsigned long long n = std::strtoull(v, &end, 10);
  if (*end != 0 || v[0] == '-') return fallback;  // ignored: not a number
  return n;
}
ReadDefaults from_environment() {
  ReadDefaults d;
  const char* crc = std::getenv("D2E_MCAP_NO_CRC_CHECK");
  if (crc && *crc && std::string(crc) != "0") d.verify_crcs = false;
  d.max_chunk_size = env_u64("D2E_MCAP_MAX_CHUNK_SIZE", d.max_chunk_size);
  d.max_chunk_ratio = env_u64("D2E_MCAP_MAX_CHUNK_RATIO", d.max_chunk_ratio);
  return d;
}
}  // namespace

std::string chunk_crc_mismatch(uint32_t expected, uint32_t found) {
  char buf[160];
  std::snprintf(buf, sizeof buf,
                "chunk CRC mismatch: expected 0x%08x (chunk header), found 0x%08x (decompressed records): the chunk "
                "is damaged",
                expected, found);
  return buf;
}

ReadDefaults& read_defaults() {
  static ReadDefaults d = from_environment();
  return d;
}

uint64_t chunk_size_limit(uint64_t max_chunk_size, uint64_t max_chunk_ratio, uint64_t file_size) {
  if (max_chunk_ratio == 0) return max_chunk_size;
  uint64_t rel = file_size > UINT64_MAX / max_chunk_ratio ? UINT64_MAX : file_size * max_chunk_ratio;
  return std::min(max_chunk_size, std::max(kChunkSizeFloor, rel));
}

StreamReader::StreamReader(Source& source, StreamOptions options) : src_(source), opt_(options) {
  file_size_ = src_.size();
}

void StreamReader::note_damage(uint64_t offset, const std::string& reason) {
  Damage d{offset, reason};
  if (!damage_) damage_ = d;
  damages_.push_back(std::move(d));
}

bool StreamReader::fail(uint64_t offset, const std::string& reason) {
  if (!opt_.recover) throw Error(reason, src_.name(), offset);
  note_damage(offset, reason);
  done_ = true;
  return false;
}

void StreamReader::fill(uint64_t offset, size_t n) {
  if (offset >= window_offset_ && offset - window_offset_ + n <= window_.size()) return;
  // Keep nothing: records are consumed in order.
  size_t want = std::max(n, opt_.read_block);
  want = static_cast<size_t>(std::min<uint64_t>(want, file_size_ - offset));
  window_.resize(want);
  window_offset_ = offset;
  src_.read(offset, want, window_.data());
}

bool StreamReader::next(RecordRef& record) {
  while (true) {
    if (in_chunk_) {
      if (chunk_pos_ < chunk_data_.size()) {
        size_t left = chunk_data_.size() - chunk_pos_;
        if (left < 9) {
          std::string why = "chunk ends inside a record header at chunk byte " + std::to_string(chunk_pos_);
          if (!opt_.recover) throw Error(why, src_.name(), chunk_offset_);
          note_damage(chunk_offset_, why);
          in_chunk_ = false;
          continue;
        }
        uint8_t op = chunk_data_[chunk_pos_];
        uint64_t len;
        std::memcpy(&len, chunk_data_.data() + chunk_pos_ + 1, 8);
        if (len > left - 9) {
          std::string why = "record " + opcode_name(op) + " at chunk byte " + std::to_string(chunk_pos_) +
                            " has length " + std::to_string(len) + " but only " + std::to_string(left - 9) +
                            " bytes remain in the chunk";
          if (!opt_.recover) throw Error(why, src_.name(), chunk_offset_);
          note_damage(chunk_offset_, why);
          in_chunk_ = false;
          continue;
        }
        record.opcode = op;
        record.body = ByteView(chunk_data_.data() + chunk_pos_ + 9, len);
        record.offset = chunk_offset_;
        record.in_chunk = true;
        record.offset_in_chunk = chunk_pos_;
        record.chunk_length = chunk_length_;
        chunk_pos_ += 9 + len;
        return true;
      }
      in_chunk_ = false;
    }
    if (done_) return false;
    if (!next_top(record)) return false;
    if (record.opcode == static_cast<uint8_t>(Opcode::Chunk) && opt_.expand_chunks) {
      expand_chunk(record.offset, record.body);  // false: damaged chunk skipped (recover mode)
      continue;                                  // yield its records
    }
    return true;
  }
}

bool StreamReader::expand_chunk(uint64_t offset, ByteView body) {
  auto bad = [&](const std::string& why) {
    if (!opt_.recover) throw Error(why, src_.name(), offset);
    note_damage(offset, why);
    return false;
  };
  ChunkHeader h;
  try {
    h = decode_chunk_header(body, body.size());
  } catch (const Error& e) {
    return bad(e.reason());
  }
  const uint64_t limit = chunk_size_limit(opt_.max_chunk_size, opt_.max_chunk_ratio, file_size_);
  if (h.uncompressed_size > limit)
    return bad("Chunk declares " + std::to_string(h.uncompressed_size) + " decompressed bytes, more than the " +
               std::to_string(limit) + " accepted for a " + std::to_string(file_size_) +
               "-byte file (a decompression bomb or a damaged header; raise the bound with --max-chunk-size / "
               "--max-chunk-ratio or D2E_MCAP_MAX_CHUNK_SIZE / D2E_MCAP_MAX_CHUNK_RATIO)");
  if (h.uncompressed_size > max_plausible_uncompressed(h.compression, h.records_size))
    return bad("Chunk claims " + std::to_string(h.uncompressed_size) + " uncompressed bytes from " +
               std::to_string(h.records_size) + " compressed bytes, more than this reader accepts");
  try {
    decompressor_.decompress(h.compression, body.subspan(h.records_offset, h.records_size), h.uncompressed_size,
                             chunk_data_);
  } catch (const Error& e) {
    return bad("Chunk: " + e.reason());
  }
  if (opt_.verify_crcs && h.uncompressed_crc != 0) {
    uint32_t crc = crc32(chunk_data_.data(), chunk_data_.size());
    if (crc != h.uncompressed_crc) return bad(chunk_crc_mismatch(h.uncompressed_crc, crc));
  }
  chunk_pos_ = 0;
  chunk_offset_ = offset;
  chunk_length_ = 9 + body.size();
  in_chunk_ = true;
  return true;
}

bool StreamReader::next_top(RecordRef& record) {
  if (!started_) {
    started_ = true;
    if (file_size_ < 8)
      return fail(0, "not an MCAP file: " + std::to_string(file_size_) + " bytes, too short for the magic");
    fill(0, 8);
    if (std::memcmp(window_.data(), kMagic, 8) != 0) return fail(0, "not an MCAP file: magic bytes missing");
    pos_ = good_end_ = 8;
    if (opt_.verify_crcs) {
      data_crc_ = crc32_update(0, window_.data(), 8);
      crc_pos_ = 8;
    }
  }
  if (footer_seen_) {
    done_ = true;
    return false;
  }
  if (file_size_ - pos_ < 9) {
    if (pos_ == file_size_) return fail(pos_, "file ends without a Footer (writer did not finish: truncated file)");
    return fail(pos_, "file ends inside a record header (" + std::to_string(file_size_ - pos_) + " stray bytes)");
  }
  fill(pos_, 9);
  const uint8_t* p = window_.data() + (pos_ - window_offset_);
  uint8_t op = p[0];
  uint64_t len;
  std::memcpy(&len, p + 1, 8);
  if (len > file_size_ - pos_ - 9)
    return fail(pos_, "record " + opcode_name(op) + " has length " + std::to_string(len) + " but only " +
                          std::to_string(file_size_ - pos_ - 9) + " bytes remain in the file");
  if (op == static_cast<uint8_t>(Opcode::Header) && pos_ != 8) return fail(pos_, "unexpected second Header record");
  if (pos_ == 8 && op != static_cast<uint8_t>(Opcode::Header))
    return fail(pos_, "expected a Header record after the magic, found " + opcode_name(op));
  fill(pos_, 9 + len);
  p = window_.data() + (pos_ - window_offset_);
  record.opcode = op;
  record.body = ByteView(p + 9, len);
  record.offset = pos_;
  record.in_chunk = false;
  record.offset_in_chunk = 0;
  record.chunk_length = 0;
  uint64_t rec_start = pos_;
  if (opt_.verify_crcs && !data_end_seen_) {
    if (op == static_cast<uint8_t>(Opcode::DataEnd)) {
      data_end_seen_ = true;
    } else if (crc_pos_ == rec_start) {
      data_crc_ = crc32_update(data_crc_, p, 9 + len);
      crc_pos_ = rec_start + 9 + len;
    }
  }
  if (op == static_cast<uint8_t>(Opcode::DataEnd)) data_end_seen_ = true;
  pos_ += 9 + len;
  good_end_ = pos_;
  if (op == static_cast<uint8_t>(Opcode::Footer)) {
    footer_seen_ = true;
    if (file_size_ - pos_ < 8) return fail(pos_, "closing magic missing after the Footer");
    fill(pos_, 8);
    if (std::memcmp(window_.data() + (pos_ - window_offset_), kMagic, 8) != 0)
      return fail(pos_, "closing magic bytes after the Footer are wrong");
    // re-point the body: fill() may have moved the window
    fill(rec_start, 9 + len);
    record.body = ByteView(window_.data() + (rec_start - window_offset_) + 9, len);
  }
  return true;
}

}  // namespace d2e::mcap
