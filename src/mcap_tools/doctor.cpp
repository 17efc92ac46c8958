#include "mcap_tools/doctor.hpp"

#include "mcap/codec.hpp"
#include "mcap/compression.hpp"
#include "mcap/crc32.hpp"
#include "mcap/errors.hpp"
#include "mcap/reader.hpp"
#include "mcap/stream_reader.hpp"

#include <fmt/format.h>

#include <cstring>
#include <deque>
#include <map>
#include <set>

namespace d2e::mcap_tools {
namespace {

struct ChunkSeen {
  uint64_t offset = 0, length = 0;
  uint64_t start = 0, end = 0;  // from the chunk header
  std::string compression;
  uint64_t compressed = 0, uncompressed = 0;
  // messages inside: channel -> (log_time, offset in chunk)
  std::map<uint16_t, std::vector<std::pair<uint64_t, uint64_t>>> messages;
  std::map<uint16_t, uint64_t> index_offsets;  // MessageIndex records after it
  bool decoded = false;
};

class Doctor {
 public:
  explicit Doctor(const std::string& path) { report_.path = path; }

  DoctorReport run() {
    std::unique_ptr<mcap::Source> src;
    try {
      src = mcap::open_file(report_.path);
    } catch (const mcap::Error& e) {
      problem(0, e.reason());
      return report_;
    }
    scan(*src);
    check_summary(*src);
    return report_;
  }

 private:
  template <typename... A>
  void problem(uint64_t offset, fmt::format_string<A...> f, A&&... a) {
    report_.problems.push_back({offset, fmt::format(f, std::forward<A>(a)...)});
  }
  void problem(uint64_t offset, const std::string& s) { report_.problems.push_back({offset, s}); }

  void define_schema(const mcap::Schema& s, uint64_t at) {
    auto it = schemas_.find(s.id);
    if (s.id == 0) return problem(at, "Schema with id 0 (reserved for 'no schema')");
    if (it != schemas_.end() &&
        (it->second.name != s.name || it->second.encoding != s.encoding || it->second.data != s.data))
      return problem(at, "Schema {} redefined with different content", s.id);
    schemas_[s.id] = s;
  }
  void define_channel(const mcap::Channel& c, uint64_t at) {
    auto it = channels_.find(c.id);
    if (it != channels_.end() &&
        (it->second.topic != c.topic || it->second.schema_id != c.schema_id ||
         it->second.message_encoding != c.message_encoding || it->second.metadata != c.metadata))
      return problem(at, "Channel {} redefined with different content", c.id);
    if (c.schema_id != 0 && !schemas_.count(c.schema_id))
      problem(at, "Channel {} ('{}') refers to schema {}, not defined before it", c.id, c.topic, c.schema_id);
    channels_[c.id] = c;
  }
  void message(const mcap::Message& m, uint64_t at) {
    report_.messages++;
    if (!channels_.count(m.channel_id)) problem(at, "Message on channel {}, not defined before it", m.channel_id);
    counts_[m.channel_id]++;
    if (report_.messages == 1 || m.log_time < start_) start_ = m.log_time;
    if (report_.messages == 1 || m.log_time > end_) end_ = m.log_time;
  }

  void scan(mcap::Source& src) {
    mcap::StreamOptions so;
    so.expand_chunks = false;
    so.verify_crcs = true;
    so.recover = true;
    mcap::StreamReader sr(src, so);
    file_size_ = src.size();
    mcap::RecordRef r;
    mcap::Decompressor dec;
    mcap::ByteBuffer chunk_bytes;
    bool in_summary = false;
    ChunkSeen* last_chunk = nullptr;
    while (sr.next(r)) {
      report_.records++;
      try {
        switch (r.op()) {
          case mcap::Opcode::Header: header_ = mcap::decode_header(r.body); break;
          case mcap::Opcode::Schema:
            if (!in_summary) define_schema(mcap::decode_schema(r.body), r.offset);
            else summary_schemas_.push_back({r.offset, mcap::decode_schema(r.body)});
            break;
          case mcap::Opcode::Channel:
            if (!in_summary) define_channel(mcap::decode_channel(r.body), r.offset);
            else summary_channels_.push_back({r.offset, mcap::decode_channel(r.body)});
            break;
          case mcap::Opcode::Message:
            if (in_summary) problem(r.offset, "Message record in the summary section");
            message(mcap::decode_message(r.body), r.offset);
            last_chunk = nullptr;
            break;
          case mcap::Opcode::Chunk: {
            if (in_summary) problem(r.offset, "Chunk record in the summary section");
            report_.chunks++;
            if (!chunks_.empty()) chunks_.back().messages.clear();  // its MessageIndex records are behind us
            chunks_.push_back({});
            ChunkSeen& c = chunks_.back();
            c.offset = r.offset;
            c.length = 9 + r.body.size();
            last_chunk = &c;
            check_chunk(r, c, dec, chunk_bytes);
            break;
          }
          case mcap::Opcode::MessageIndex: {
            auto mi = mcap::decode_message_index(r.body);
            if (!last_chunk) {
              problem(r.offset, "MessageIndex record not following a chunk");
              break;
            }
            last_chunk->index_offsets[mi.channel_id] = r.offset;
            check_message_index(mi, *last_chunk, r.offset);
            break;
          }
          case mcap::Opcode::Attachment: {
            auto a = mcap::decode_attachment(r.body);
            attachments_[r.offset] = 9 + r.body.size();
            if (a.crc != 0) {
              size_t n = 8 + 8 + 4 + a.name.size() + 4 + a.media_type.size() + 8 + a.data.size();
              uint32_t crc = mcap::crc32(r.body.data(), n);
              if (crc != a.crc)
                problem(r.offset, "Attachment '{}' CRC mismatch: computed {}, record says {}", a.name, crc, a.crc);
            }
            last_chunk = nullptr;
            break;
          }
          case mcap::Opcode::Metadata:
            mcap::decode_metadata(r.body);
            metadata_[r.offset] = 9 + r.body.size();
            last_chunk = nullptr;
            break;
          case mcap::Opcode::DataEnd: {
            auto de = mcap::decode_data_end(r.body);
            if (de.data_section_crc != 0 && de.data_section_crc != sr.computed_data_crc())
              problem(r.offset, "data section CRC mismatch: computed {}, DataEnd says {}", sr.computed_data_crc(),
                      de.data_section_crc);
            in_summary = true;
            summary_begin_ = r.offset + 9 + r.body.size();
            last_chunk = nullptr;
            break;
          }
          case mcap::Opcode::ChunkIndex: chunk_indexes_.push_back({r.offset, mcap::decode_chunk_index(r.body)}); break;
          case mcap::Opcode::AttachmentIndex:
            attachment_indexes_.push_back({r.offset, mcap::decode_attachment_index(r.body)});
            break;
          case mcap::Opcode::MetadataIndex:
            metadata_indexes_.push_back({r.offset, mcap::decode_metadata_index(r.body)});
            break;
          case mcap::Opcode::Statistics:
            if (statistics_) problem(r.offset, "more than one Statistics record");
            statistics_ = mcap::decode_statistics(r.body);
            statistics_at_ = r.offset;
            break;
          case mcap::Opcode::SummaryOffset:
            summary_offsets_.push_back({r.offset, mcap::decode_summary_offset(r.body)});
            break;
          case mcap::Opcode::Footer:
            footer_ = mcap::decode_footer(r.body);
            footer_at_ = r.offset;
            break;
          default: break;  // unknown records are allowed
        }
      } catch (const mcap::Error& e) {
        problem(r.offset, "{} record: {}", mcap::opcode_name(r.opcode), e.reason());
      }
      if ((r.op() == mcap::Opcode::Schema || r.op() == mcap::Opcode::Channel) && !in_summary) last_chunk = nullptr;
    }
    for (auto& d : sr.damages()) problem(d.offset, d.reason);
    if (!in_summary && sr.damages().empty()) problem(sr.good_end(), "no DataEnd record");
  }

  uint64_t file_size_ = 0;

  void check_chunk(const mcap::RecordRef& r, ChunkSeen& c, mcap::Decompressor& dec, mcap::ByteBuffer& buf) {
    mcap::ChunkHeader h = mcap::decode_chunk_header(r.body, r.body.size());
    c.start = h.message_start_time;
    c.end = h.message_end_time;
    c.compression = h.compression;
    c.compressed = h.records_size;
    c.uncompressed = h.uncompressed_size;
    if (h.uncompressed_size > mcap::max_plausible_uncompressed(h.compression, h.records_size))
      return problem(r.offset, "Chunk claims an implausible uncompressed size {}", h.uncompressed_size);
    const auto& lim = mcap::read_defaults();
    const uint64_t limit = mcap::chunk_size_limit(lim.max_chunk_size, lim.max_chunk_ratio, file_size_);
    if (h.uncompressed_size > limit)
      return problem(r.offset,
                     "Chunk declares {} decompressed bytes, more than the {} accepted for a {}-byte file (a "
                     "decompression bomb or a damaged header; not decompressed)",
                     h.uncompressed_size, limit, file_size_);
    try {
      dec.decompress(h.compression, r.body.subspan(h.records_offset, h.records_size), h.uncompressed_size, buf);
    } catch (const mcap::Error& e) {
      return problem(r.offset, "Chunk does not decompress: {}", e.reason());
    }
    if (h.uncompressed_crc != 0) {
      uint32_t crc = mcap::crc32(buf.data(), buf.size());
      if (crc != h.uncompressed_crc)
        problem(r.offset, "Chunk CRC mismatch: computed {}, chunk header says {}", crc, h.uncompressed_crc);
    }
    c.decoded = true;
    size_t p = 0;
    uint64_t n = 0, lo = 0, hi = 0;
    while (p < buf.size()) {
      if (buf.size() - p < 9) {
        problem(r.offset, "Chunk ends inside a record header at chunk byte {}", p);
        break;
      }
      uint8_t op = buf[p];
      uint64_t len;
      std::memcpy(&len, buf.data() + p + 1, 8);
      if (len > buf.size() - p - 9) {
        problem(r.offset, "record at chunk byte {} runs past the end of the chunk", p);
        break;
      }
      mcap::ByteView body(buf.data() + p + 9, len);
      try {
        switch (static_cast<mcap::Opcode>(op)) {
          case mcap::Opcode::Schema: define_schema(mcap::decode_schema(body), r.offset); break;
          case mcap::Opcode::Channel: define_channel(mcap::decode_channel(body), r.offset); break;
          case mcap::Opcode::Message: {
            auto m = mcap::decode_message(body);
            message(m, r.offset);
            c.messages[m.channel_id].push_back({m.log_time, p});
            if (n == 0 || m.log_time < lo) lo = m.log_time;
            if (n == 0 || m.log_time > hi) hi = m.log_time;
            n++;
            break;
          }
          case mcap::Opcode::Header:
          case mcap::Opcode::Footer:
          case mcap::Opcode::Chunk:
          case mcap::Opcode::DataEnd: problem(r.offset, "{} record inside a chunk", mcap::opcode_name(op)); break;
          default: break;
        }
      } catch (const mcap::Error& e) {
        problem(r.offset, "{} record at chunk byte {}: {}", mcap::opcode_name(op), p, e.reason());
      }
      p += 9 + len;
    }
    if (n > 0 && (lo != h.message_start_time || hi != h.message_end_time))
      problem(r.offset, "Chunk header says messages span [{}, {}], they span [{}, {}]", h.message_start_time,
              h.message_end_time, lo, hi);
  }

  void check_message_index(const mcap::MessageIndex& mi, const ChunkSeen& c, uint64_t at) {
    if (!c.decoded) return;
    auto it = c.messages.find(mi.channel_id);
    std::vector<std::pair<uint64_t, uint64_t>> want = it == c.messages.end() ? decltype(want){} : it->second;
    std::vector<std::pair<uint64_t, uint64_t>> got;
    for (auto& e : mi.records) got.push_back({e.log_time, e.offset});
    std::sort(want.begin(), want.end());
    std::sort(got.begin(), got.end());
    if (want != got)
      problem(at, "MessageIndex for channel {} lists {} messages that do not match the {} in the chunk at {}",
              mi.channel_id, got.size(), want.size(), c.offset);
  }

  void check_summary(mcap::Source& src) {
    if (!footer_) return;  // already reported by the scan
    const uint64_t size = src.size();
    const auto& f = *footer_;
    if (f.summary_start != 0) {
      if (f.summary_start != summary_begin_)
        problem(footer_at_, "Footer's summary_start is {}, the summary starts at {}", f.summary_start, summary_begin_);
      if (f.summary_crc != 0 && f.summary_start < footer_at_) {
        mcap::ByteBuffer b(footer_at_ + 25 - f.summary_start);
        src.read(f.summary_start, b.size(), b.data());
        uint32_t crc = mcap::crc32(b.data(), b.size());
        if (crc != f.summary_crc)
          problem(footer_at_, "summary CRC mismatch: computed {}, Footer says {}", crc, f.summary_crc);
      }
    } else if (footer_at_ != summary_begin_) {
      problem(footer_at_, "Footer says there is no summary, but records follow DataEnd");
    }
    if (f.summary_offset_start != 0 && f.summary_offset_start >= size)
      problem(footer_at_, "Footer's summary_offset_start {} is past the end of the file", f.summary_offset_start);

    for (auto& [at, s] : summary_schemas_) {
      auto it = schemas_.find(s.id);
      if (it == schemas_.end() || it->second.name != s.name || it->second.data != s.data ||
          it->second.encoding != s.encoding)
        problem(at, "summary Schema {} does not match a schema in the data section", s.id);
    }
    for (auto& [at, c] : summary_channels_) {
      auto it = channels_.find(c.id);
      if (it == channels_.end() || it->second.topic != c.topic || it->second.schema_id != c.schema_id ||
          it->second.message_encoding != c.message_encoding || it->second.metadata != c.metadata)
        problem(at, "summary Channel {} does not match a channel in the data section", c.id);
    }

    // Chunk indexes against the chunks.
    std::map<uint64_t, const ChunkSeen*> by_offset;
    for (auto& c : chunks_) by_offset[c.offset] = &c;
    std::set<uint64_t> indexed;
    for (auto& [at, ci] : chunk_indexes_) {
      auto it = by_offset.find(ci.chunk_start_offset);
      if (it == by_offset.end()) {
        problem(at, "ChunkIndex points at offset {}, where no Chunk starts", ci.chunk_start_offset);
        continue;
      }
      const ChunkSeen& c = *it->second;
      indexed.insert(c.offset);
      if (ci.chunk_length != c.length)
        problem(at, "ChunkIndex length {} != chunk length {}", ci.chunk_length, c.length);
      if (ci.message_start_time != c.start || ci.message_end_time != c.end)
        problem(at, "ChunkIndex time range [{}, {}] != chunk's [{}, {}]", ci.message_start_time, ci.message_end_time,
                c.start, c.end);
      if (ci.compression != c.compression || ci.compressed_size != c.compressed ||
          ci.uncompressed_size != c.uncompressed)
        problem(at, "ChunkIndex compression/sizes do not match the chunk at {}", c.offset);
      if (ci.message_index_offsets != c.index_offsets)
        problem(at, "ChunkIndex message_index_offsets do not match the MessageIndex records after the chunk at {}",
                c.offset);
    }
    if (!chunk_indexes_.empty())
      for (auto& c : chunks_)
        if (!indexed.count(c.offset)) problem(c.offset, "Chunk has no ChunkIndex in the summary");

    for (auto& [at, ai] : attachment_indexes_) {
      auto it = attachments_.find(ai.offset);
      if (it == attachments_.end())
        problem(at, "AttachmentIndex '{}' points at {}, where no Attachment starts", ai.name, ai.offset);
      else if (it->second != ai.length)
        problem(at, "AttachmentIndex '{}' length {} != record length {}", ai.name, ai.length, it->second);
    }
    for (auto& [at, mi] : metadata_indexes_) {
      auto it = metadata_.find(mi.offset);
      if (it == metadata_.end())
        problem(at, "MetadataIndex '{}' points at {}, where no Metadata starts", mi.name, mi.offset);
      else if (it->second != mi.length)
        problem(at, "MetadataIndex '{}' length {} != record length {}", mi.name, mi.length, it->second);
    }

    if (statistics_) {
      const auto& s = *statistics_;
      auto at = statistics_at_;
      if (s.message_count != report_.messages)
        problem(at, "Statistics message_count {} != {} messages in the file", s.message_count, report_.messages);
      if (s.chunk_count != report_.chunks)
        problem(at, "Statistics chunk_count {} != {} chunks", s.chunk_count, report_.chunks);
      if (s.schema_count != schemas_.size())
        problem(at, "Statistics schema_count {} != {} schemas", s.schema_count, schemas_.size());
      if (s.channel_count != channels_.size())
        problem(at, "Statistics channel_count {} != {} channels", s.channel_count, channels_.size());
      if (s.attachment_count != attachments_.size())
        problem(at, "Statistics attachment_count {} != {} attachments", s.attachment_count, attachments_.size());
      if (s.metadata_count != metadata_.size())
        problem(at, "Statistics metadata_count {} != {} metadata records", s.metadata_count, metadata_.size());
      if (report_.messages && (s.message_start_time != start_ || s.message_end_time != end_))
        problem(at, "Statistics time range [{}, {}] != messages' [{}, {}]", s.message_start_time, s.message_end_time,
                start_, end_);
      if (!s.channel_message_counts.empty() && s.channel_message_counts != counts_)
        problem(at, "Statistics channel_message_counts do not match the messages per channel");
    }

    for (auto& [at, so] : summary_offsets_) {
      if (so.group_start > size || so.group_length > size - so.group_start) {
        problem(at, "SummaryOffset group for opcode {} lies outside the file", so.group_opcode);
        continue;
      }
      if (so.group_length >= 9) {
        uint8_t op;
        src.read(so.group_start, 1, &op);
        if (op != so.group_opcode)
          problem(at, "SummaryOffset says a {} group starts at {}, found a {} record",
                  mcap::opcode_name(so.group_opcode), so.group_start, mcap::opcode_name(op));
      }
    }
  }

  DoctorReport report_;
  std::optional<mcap::Header> header_;
  std::map<uint16_t, mcap::Schema> schemas_;
  std::map<uint16_t, mcap::Channel> channels_;
  std::map<uint16_t, uint64_t> counts_;
  uint64_t start_ = 0, end_ = 0;
  std::deque<ChunkSeen> chunks_;                         // stable addresses: last_chunk points into it
  std::map<uint64_t, uint64_t> attachments_, metadata_;  // offset -> length
  std::vector<std::pair<uint64_t, mcap::Schema>> summary_schemas_;
  std::vector<std::pair<uint64_t, mcap::Channel>> summary_channels_;
  std::vector<std::pair<uint64_t, mcap::ChunkIndex>> chunk_indexes_;
  std::vector<std::pair<uint64_t, mcap::AttachmentIndex>> attachment_indexes_;
  std::vector<std::pair<uint64_t, mcap::MetadataIndex>> metadata_indexes_;
  std::vector<std::pair<uint64_t, mcap::SummaryOffset>> summary_offsets_;
  std::optional<mcap::Statistics> statistics_;
  uint64_t statistics_at_ = 0;
  std::optional<mcap::Footer> footer_;
  uint64_t footer_at_ = 0, summary_begin_ = 0;
};

}  // namespace

DoctorReport doctor(const std::string& path) { return Doctor(path).run(); }

}  // namespace d2e::mcap_tools
