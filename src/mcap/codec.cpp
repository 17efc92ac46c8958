#include "mcap/codec.hpp"

#include "mcap/errors.hpp"

#include <algorithm>
#include <cstring>

namespace d2e::mcap {

namespace {
// Length of the well-formed UTF-8 sequence at s[i], or 0.
size_t utf8_sequence(std::string_view s, size_t i) {
  auto at = [&](size_t k) { return static_cast<unsigned char>(s[k]); };
  unsigned char c = at(i);
  if (c < 0x80) return 1;
  size_t n = c >= 0xC2 && c <= 0xDF ? 2 : c >= 0xE0 && c <= 0xEF ? 3 : c >= 0xF0 && c <= 0xF4 ? 4 : 0;
  if (n == 0 || i + n > s.size()) return 0;
  for (size_t k = 1; k < n; ++k)
    if ((at(i + k) & 0xC0) != 0x80) return 0;
  unsigned char d = at(i + 1);
  if (c == 0xE0 && d < 0xA0) return 0;  // overlong
  if (c == 0xED && d > 0x9F) return 0;  // surrogates
  if (c == 0xF0 && d < 0x90) return 0;  // overlong
  if (c == 0xF4 && d > 0x8F) return 0;  // above U+10FFFF
  return n;
}
}  // namespace

bool is_valid_utf8(std::string_view s) {
  for (size_t i = 0; i < s.size();) {
    size_t n = utf8_sequence(s, i);
    if (n == 0) return false;
    i += n;
  }
  return true;
}

std::string printable(std::string_view s) {
  std::string out;
  static const char* hex = "0123456789ABCDEF";
  for (size_t i = 0; i < s.size();) {
    size_t n = utf8_sequence(s, i);
    if (n == 0) {
      unsigned char c = static_cast<unsigned char>(s[i++]);
      out += "\\x";
      out += hex[c >> 4];
      out += hex[c & 15];
    } else {
      out.append(s.substr(i, n));
      i += n;
    }
  }
  return out;
}

namespace {

// Bounds-checked little-endian reader over a record body.
class Cursor {
 public:
  Cursor(ByteView body, const char* record) : b_(body), record_(record) {}

  uint8_t u8() {
    need(1, "uint8");
    return b_[p_++];
  }
  uint16_t u16() {
    need(2, "uint16");
    uint16_t v;
    std::memcpy(&v, b_.data() + p_, 2);
    p_ += 2;
    return v;
  }
  uint32_t u32() {
    need(4, "uint32");
    uint32_t v;
    std::memcpy(&v, b_.data() + p_, 4);
    p_ += 4;
    return v;
  }
  uint64_t u64() {
    need(8, "uint64");
    uint64_t v;
    std::memcpy(&v, b_.data() + p_, 8);
    p_ += 8;
    return v;
  }

  std::string str(const char* field) {
    uint64_t n = u32();
    need(n, field);
    std::string s(reinterpret_cast<const char*>(b_.data() + p_), n);
    p_ += n;
    return s;
  }
  // A string that must be UTF-8 (names, topics, encodings).
  std::string text(const char* field) {
    size_t at = p_;
    std::string s = str(field);
    if (!is_valid_utf8(s)) {
      p_ = at;
      fail(std::string(field) + " is not valid UTF-8: '" + printable(s) + "'");
    }
    return s;
  }
  ByteView bytes32(const char* field) { return view(u32(), field); }
  ByteView bytes64(const char* field) { return view(u64(), field); }
  ByteView view(uint64_t n, const char* field) {
    need(n, field);
    ByteView v = b_.subspan(p_, n);
    p_ += n;
    return v;
  }
  ByteView rest() {
    ByteView v = b_.subspan(p_);
    p_ = b_.size();
    return v;
  }

  // A map or array prefixed with its uint32 byte length: returns a cursor over it.
  Cursor sub(const char* field) {
    uint64_t n = u32();
    need(n, field);
    Cursor c(b_.subspan(p_, n), record_);
    c.base_ = base_ + p_;
    p_ += n;
    return c;
  }
  bool done() const { return p_ >= b_.size(); }
  size_t pos() const { return p_; }

  [[noreturn]] void fail(const std::string& what) const {
    throw Error(std::string(record_) + ": " + what, {}, base_ + p_);
  }

 private:
  void need(uint64_t n, const char* what) const {
    if (n > b_.size() - p_)
      fail(std::string("truncated ") + what + ": needs " + std::to_string(n) + " bytes, " +
           std::to_string(b_.size() - p_) + " left in the record");
  }
  ByteView b_;
  size_t p_ = 0;
  size_t base_ = 0;
  const char* record_;
};

StringMap string_map(Cursor& c, const char* field) {
  Cursor m = c.sub(field);
  StringMap out;
  while (!m.done()) {
    std::string k = m.str("map key");
    std::string v = m.str("map value");
    out.insert_or_assign(std::move(k), std::move(v));
  }
  return out;
}

template <typename K>
std::map<K, uint64_t> id_u64_map(Cursor& c, const char* field) {
  Cursor m = c.sub(field);
  std::map<K, uint64_t> out;
  while (!m.done()) {
    K k = sizeof(K) == 2 ? m.u16() : m.u32();
    out[k] = m.u64();
  }
  return out;
}

// ------------------------------------------------------------------ writing

inline void put(ByteBuffer& o, const void* p, size_t n) {
  auto b = static_cast<const uint8_t*>(p);
  o.insert(o.end(), b, b + n);
}
inline void u8(ByteBuffer& o, uint8_t v) { o.push_back(v); }
inline void u16(ByteBuffer& o, uint16_t v) { put(o, &v, 2); }
inline void u32(ByteBuffer& o, uint32_t v) { put(o, &v, 4); }
inline void u64(ByteBuffer& o, uint64_t v) { put(o, &v, 8); }
inline void str(ByteBuffer& o, std::string_view s) {
  u32(o, static_cast<uint32_t>(s.size()));
  put(o, s.data(), s.size());
}
inline void bytes32(ByteBuffer& o, ByteView b) {
  u32(o, static_cast<uint32_t>(b.size()));
  put(o, b.data(), b.size());
}

// Opens a record: opcode and a length placeholder; returns where the body starts.
inline size_t open_record(ByteBuffer& o, Opcode op) {
  o.push_back(static_cast<uint8_t>(op));
  u64(o, 0);
  return o.size();
}
inline void close_record(ByteBuffer& o, size_t body_start) {
  uint64_t len = o.size() - body_start;
  std::memcpy(o.data() + body_start - 8, &len, 8);
}
// Writes a uint32 byte-length prefix placeholder; returns its position.
inline size_t open_len32(ByteBuffer& o) {
  u32(o, 0);
  return o.size();
}
inline void close_len32(ByteBuffer& o, size_t start) {
  uint32_t len = static_cast<uint32_t>(o.size() - start);
  std::memcpy(o.data() + start - 4, &len, 4);
}
void string_map(ByteBuffer& o, const StringMap& m) {
  size_t s = open_len32(o);
  for (auto& [k, v] : m) {
    str(o, k);
    str(o, v);
  }
  close_len32(o, s);
}

}  // namespace

// ------------------------------------------------------------------ decoding

Header decode_header(ByteView body) {
  Cursor c(body, "Header");
  Header r;
  r.profile = c.str("profile");
  r.library = c.str("library");
  return r;
}

Footer decode_footer(ByteView body) {
  Cursor c(body, "Footer");
  Footer r;
  r.summary_start = c.u64();
  r.summary_offset_start = c.u64();
  r.summary_crc = c.u32();
  return r;
}

Schema decode_schema(ByteView body) {
  Cursor c(body, "Schema");
  Schema r;
  r.id = c.u16();
  r.name = c.text("name");
  r.encoding = c.text("encoding");
  ByteView d = c.bytes32("data");
  r.data.assign(d.begin(), d.end());
  return r;
}

Channel decode_channel(ByteView body) {
  Cursor c(body, "Channel");
  Channel r;
  r.id = c.u16();
  r.schema_id = c.u16();
  r.topic = c.text("topic");
  r.message_encoding = c.text("message_encoding");
  r.metadata = string_map(c, "metadata");
  return r;
}

Message decode_message(ByteView body) {
  if (body.size() < 22)
    Cursor(body, "Message").fail("record is " + std::to_string(body.size()) + " bytes, needs at least 22");
  Message r;
  std::memcpy(&r.channel_id, body.data(), 2);
  std::memcpy(&r.sequence, body.data() + 2, 4);
  std::memcpy(&r.log_time, body.data() + 6, 8);
  std::memcpy(&r.publish_time, body.data() + 14, 8);
  r.data = body.subspan(22);
  return r;
}

ChunkHeader decode_chunk_header(ByteView prefix, uint64_t body_length) {
  Cursor c(prefix, "Chunk");
  ChunkHeader h;
  h.message_start_time = c.u64();
  h.message_end_time = c.u64();
  h.uncompressed_size = c.u64();
  h.uncompressed_crc = c.u32();
  h.compression = c.str("compression");
  h.records_size = c.u64();
  h.records_offset = c.pos();
  if (h.records_size > body_length - h.records_offset)
    c.fail("records length " + std::to_string(h.records_size) + " exceeds the " +
           std::to_string(body_length - h.records_offset) + " bytes left in the record");
  return h;
}

Chunk decode_chunk(ByteView body) {
  Cursor c(body, "Chunk");
  Chunk r;
  r.message_start_time = c.u64();
  r.message_end_time = c.u64();
  r.uncompressed_size = c.u64();
  r.uncompressed_crc = c.u32();
  r.compression = c.str("compression");
  r.records = c.bytes64("records");
  return r;
}

MessageIndex decode_message_index(ByteView body) {
  Cursor c(body, "MessageIndex");
  MessageIndex r;
  r.channel_id = c.u16();
  Cursor a = c.sub("records");
  if (a.done()) return r;
  r.records.reserve(std::min<size_t>(body.size() / 16, 1 << 20));
  while (!a.done()) {
    MessageIndexEntry e;
    e.log_time = a.u64();
    e.offset = a.u64();
    r.records.push_back(e);
  }
  return r;
}

ChunkIndex decode_chunk_index(ByteView body) {
  Cursor c(body, "ChunkIndex");
  ChunkIndex r;
  r.message_start_time = c.u64();
  r.message_end_time = c.u64();
  r.chunk_start_offset = c.u64();
  r.chunk_length = c.u64();
  r.message_index_offsets = id_u64_map<uint16_t>(c, "message_index_offsets");
  r.message_index_length = c.u64();
  r.compression = c.str("compression");
  r.compressed_size = c.u64();
  r.uncompressed_size = c.u64();
  return r;
}

Attachment decode_attachment(ByteView body) {
  Cursor c(body, "Attachment");
  Attachment r;
  r.log_time = c.u64();
  r.create_time = c.u64();
  r.name = c.str("name");
  r.media_type = c.str("media_type");
  r.data = c.bytes64("data");
  r.crc = c.u32();
  return r;
}

AttachmentIndex decode_attachment_index(ByteView body) {
  Cursor c(body, "AttachmentIndex");
  AttachmentIndex r;
  r.offset = c.u64();
  r.length = c.u64();
  r.log_time = c.u64();
  r.create_time = c.u64();
  r.data_size = c.u64();
  r.name = c.str("name");
  r.media_type = c.str("media_type");
  return r;
}

Statistics decode_statistics(ByteView body) {
  Cursor c(body, "Statistics");
  Statistics r;
  r.message_count = c.u64();
  r.schema_count = c.u16();
  r.channel_count = c.u32();
  r.attachment_count = c.u32();
  r.metadata_count = c.u32();
  r.chunk_count = c.u32();
  r.message_start_time = c.u64();
  r.message_end_time = c.u64();
  r.channel_message_counts = id_u64_map<uint16_t>(c, "channel_message_counts");
  return r;
}

Metadata decode_metadata(ByteView body) {
  Cursor c(body, "Metadata");
  Metadata r;
  r.name = c.str("name");
  r.metadata = string_map(c, "metadata");
  return r;
}

MetadataIndex decode_metadata_index(ByteView body) {
  Cursor c(body, "MetadataIndex");
  MetadataIndex r;
  r.offset = c.u64();
  r.length = c.u64();
  r.name = c.str("name");
  return r;
}

SummaryOffset decode_summary_offset(ByteView body) {
  Cursor c(body, "SummaryOffset");
  SummaryOffset r;
  r.group_opcode = c.u8();
  r.group_start = c.u64();
  r.group_length = c.u64();
  return r;
}

DataEnd decode_data_end(ByteView body) {
  Cursor c(body, "DataEnd");
  DataEnd r;
  r.data_section_crc = c.u32();
  return r;
}

// ------------------------------------------------------------------ encoding

void append_record(ByteBuffer& o, const Header& r) {
  size_t s = open_record(o, Opcode::Header);
  str(o, r.profile);
  str(o, r.library);
  close_record(o, s);
}

void append_record(ByteBuffer& o, const Footer& r) {
  size_t s = open_record(o, Opcode::Footer);
  u64(o, r.summary_start);
  u64(o, r.summary_offset_start);
  u32(o, r.summary_crc);
  close_record(o, s);
}

void append_record(ByteBuffer& o, const Schema& r) {
  size_t s = open_record(o, Opcode::Schema);
  u16(o, r.id);
  str(o, r.name);
  str(o, r.encoding);
  bytes32(o, r.data);
  close_record(o, s);
}

void append_record(ByteBuffer& o, const Channel& r) {
  size_t s = open_record(o, Opcode::Channel);
  u16(o, r.id);
  u16(o, r.schema_id);
  str(o, r.topic);
  str(o, r.message_encoding);
  string_map(o, r.metadata);
  close_record(o, s);
}

void append_record(ByteBuffer& o, const Message& r) {
  // Hot path: one resize and fixed-offset stores.
  size_t at = o.size();
  uint64_t len = 22 + r.data.size();
  o.resize(at + 9 + len);
  uint8_t* p = o.data() + at;
  p[0] = static_cast<uint8_t>(Opcode::Message);
  std::memcpy(p + 1, &len, 8);
  std::memcpy(p + 9, &r.channel_id, 2);
  std::memcpy(p + 11, &r.sequence, 4);
  std::memcpy(p + 15, &r.log_time, 8);
  std::memcpy(p + 23, &r.publish_time, 8);
  if (!r.data.empty()) std::memcpy(p + 31, r.data.data(), r.data.size());
}

void append_record(ByteBuffer& o, const Chunk& r) {
  size_t s = open_record(o, Opcode::Chunk);
  u64(o, r.message_start_time);
  u64(o, r.message_end_time);
  u64(o, r.uncompressed_size);
  u32(o, r.uncompressed_crc);
  str(o, r.compression);
  u64(o, r.records.size());
  put(o, r.records.data(), r.records.size());
  close_record(o, s);
}

void append_record(ByteBuffer& o, const MessageIndex& r) {
  size_t s = open_record(o, Opcode::MessageIndex);
  u16(o, r.channel_id);
  u32(o, static_cast<uint32_t>(r.records.size() * 16));
  size_t at = o.size();
  o.resize(at + r.records.size() * 16);
  uint8_t* p = o.data() + at;
  for (auto& e : r.records) {
    std::memcpy(p, &e.log_time, 8);
    std::memcpy(p + 8, &e.offset, 8);
    p += 16;
  }
  close_record(o, s);
}

void append_record(ByteBuffer& o, const ChunkIndex& r) {
  size_t s = open_record(o, Opcode::ChunkIndex);
  u64(o, r.message_start_time);
  u64(o, r.message_end_time);
  u64(o, r.chunk_start_offset);
  u64(o, r.chunk_length);
  u32(o, static_cast<uint32_t>(r.message_index_offsets.size() * 10));
  for (auto& [id, off] : r.message_index_offsets) {
    u16(o, id);
    u64(o, off);
  }
  u64(o, r.message_index_length);
  str(o, r.compression);
  u64(o, r.compressed_size);
  u64(o, r.uncompressed_size);
  close_record(o, s);
}

void append_record(ByteBuffer& o, const Attachment& r) {
  size_t s = open_record(o, Opcode::Attachment);
  u64(o, r.log_time);
  u64(o, r.create_time);
  str(o, r.name);
  str(o, r.media_type);
  u64(o, r.data.size());
  put(o, r.data.data(), r.data.size());
  u32(o, r.crc);
  close_record(o, s);
}

void append_record(ByteBuffer& o, const AttachmentIndex& r) {
  size_t s = open_record(o, Opcode::AttachmentIndex);
  u64(o, r.offset);
  u64(o, r.length);
  u64(o, r.log_time);
  u64(o, r.create_time);
  u64(o, r.data_size);
  str(o, r.name);
  str(o, r.media_type);
  close_record(o, s);
}

void append_record(ByteBuffer& o, const Statistics& r) {
  size_t s = open_record(o, Opcode::Statistics);
  u64(o, r.message_count);
  u16(o, r.schema_count);
  u32(o, r.channel_count);
  u32(o, r.attachment_count);
  u32(o, r.metadata_count);
  u32(o, r.chunk_count);
  u64(o, r.message_start_time);
  u64(o, r.message_end_time);
  u32(o, static_cast<uint32_t>(r.channel_message_counts.size() * 10));
  for (auto& [id, n] : r.channel_message_counts) {
    u16(o, id);
    u64(o, n);
  }
  close_record(o, s);
}

void append_record(ByteBuffer& o, const Metadata& r) {
  size_t s = open_record(o, Opcode::Metadata);
  str(o, r.name);
  string_map(o, r.metadata);
  close_record(o, s);
}

void append_record(ByteBuffer& o, const MetadataIndex& r) {
  size_t s = open_record(o, Opcode::MetadataIndex);
  u64(o, r.offset);
  u64(o, r.length);
  str(o, r.name);
  close_record(o, s);
}

void append_record(ByteBuffer& o, const SummaryOffset& r) {
  size_t s = open_record(o, Opcode::SummaryOffset);
  u8(o, r.group_opcode);
  u64(o, r.group_start);
  u64(o, r.group_length);
  close_record(o, s);
}

void append_record(ByteBuffer& o, const DataEnd& r) {
  size_t s = open_record(o, Opcode::DataEnd);
  u32(o, r.data_section_crc);
  close_record(o, s);
}

}  // namespace d2e::mcap
