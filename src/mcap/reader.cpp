#include "mcap/reader.hpp"

#include "mcap/codec.hpp"
#include "mcap/compression.hpp"
#include "mcap/crc32.hpp"
#include "mcap/errors.hpp"

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <queue>

namespace d2e::mcap {

namespace {
constexpr uint64_t kFooterRecordSize = 1 + 8 + 20;
constexpr uint64_t kRegionLimit = 1 << 20;  // top-level message runs are read in pieces of about this size
}  // namespace

SummaryCrcCheck check_summary_crc(Source& source) {
  SummaryCrcCheck c;
  const uint64_t size = source.size();
  if (size < 8 + kFooterRecordSize + 8) return c;
  uint8_t tail[kFooterRecordSize + 8];
  const uint64_t footer_at = size - sizeof tail;
  source.read(footer_at, sizeof tail, tail);
  uint64_t flen;
  std::memcpy(&flen, tail + 1, 8);
  if (tail[0] != static_cast<uint8_t>(Opcode::Footer) || flen != 20 ||
      std::memcmp(tail + kFooterRecordSize, kMagic, 8) != 0)
    return c;
  Footer f = decode_footer(ByteView(tail + 9, 20));
  if (f.summary_start == 0 || f.summary_crc == 0 || f.summary_start < 8 || f.summary_start > footer_at) return c;
  c.checked = true;
  c.summary_start = f.summary_start;
  c.expected = f.summary_crc;
  // From the summary's first byte through the Footer's summary_offset_start field.
  uint64_t n = footer_at - f.summary_start + 1 + 8 + 8 + 8;
  ByteBuffer buf(static_cast<size_t>(std::min<uint64_t>(n, 1 << 20)));
  uint32_t crc = 0;
  for (uint64_t done = 0; done < n;) {
    size_t k = static_cast<size_t>(std::min<uint64_t>(buf.size(), n - done));
    source.read(f.summary_start + done, k, buf.data());
    crc = crc32_update(crc, buf.data(), k);
    done += k;
  }
  c.found = crc;
  c.ok = crc == f.summary_crc;
  return c;
}

Reader::Reader(const std::string& path, ReaderOptions options) : Reader(open_file(path), options) {}

Reader::Reader(std::unique_ptr<Source> source, ReaderOptions options) : source_(std::move(source)), options_(options) {
  open();
}

Reader::~Reader() = default;

Error Reader::error(const std::string& what, uint64_t offset) const { return Error(what, source_->name(), offset); }

void Reader::note_damage(const Damage& d) {
  if (!damage_) damage_ = d;
  damages_.push_back(d);
}

const Schema* Reader::schema(uint16_t id) const {
  auto it = schemas_.find(id);
  return it == schemas_.end() ? nullptr : &it->second;
}

const Channel* Reader::channel(uint16_t id) const {
  auto it = channels_.find(id);
  return it == channels_.end() ? nullptr : &it->second;
}

void Reader::open() {
  const uint64_t size = source_->size();
  if (size < 8) throw error("not an MCAP file: only " + std::to_string(size) + " bytes", 0);
  uint8_t head[8 + 9];
  source_->read(0, std::min<uint64_t>(size, sizeof head), head);
  if (std::memcmp(head, kMagic, 8) != 0) throw error("not an MCAP file: magic bytes missing", 0);
  if (size < 17) {
    if (!options_.recover) throw error("file ends inside the Header record (truncated)", 8);
    note_damage(Damage{8, "file ends inside the Header record"});
    return;
  }
  if (head[8] != static_cast<uint8_t>(Opcode::Header))
    throw error("expected a Header record after the magic, found " + opcode_name(head[8]), 8);
  uint64_t hlen;
  std::memcpy(&hlen, head + 9, 8);
  if (hlen > size - 17) {
    if (!options_.recover) throw error("Header record runs past the end of the file", 8);
    note_damage(Damage{8, "Header record runs past the end of the file"});
    return;
  }
  {
    ByteBuffer body(hlen);
    source_->read(17, hlen, body.data());
    try {
      header_ = decode_header(body);
    } catch (const Error& e) {
      throw error(e.reason(), 17 + e.offset());
    }
  }

  // Footer and closing magic.
  if (size >= 17 + hlen + kFooterRecordSize + 8) {
    uint8_t tail[kFooterRecordSize + 8];
    uint64_t at = size - sizeof tail;
    source_->read(at, sizeof tail, tail);
    uint64_t flen;
    std::memcpy(&flen, tail + 1, 8);
    if (tail[0] == static_cast<uint8_t>(Opcode::Footer) && flen == 20 &&
        std::memcmp(tail + kFooterRecordSize, kMagic, 8) == 0) {
      footer_ = decode_footer(ByteView(tail + 9, 20));
    }
  }

  bool summary_ok = false;
  if (footer_ && footer_->summary_start != 0) {
    try {
      summary_ok = read_summary();
    } catch (const Error&) {
      if (!options_.recover) throw;
      summary_ok = false;
    }
  }
  has_summary_ = summary_ok;

  bool need_scan = !summary_ok;
  if (summary_ok) {
    uint64_t expected_channels = statistics_ ? statistics_->channel_count : 0;
    bool has_messages = !statistics_ || statistics_->message_count > 0;
    if (has_messages && chunk_indexes_.empty()) need_scan = true;               // unchunked, or no chunk index
    if (has_messages && channels_.empty()) need_scan = true;                    // channels only inside chunks
    if (statistics_ && channels_.size() < expected_channels) need_scan = true;  // some channels missing
    for (auto& [id, ch] : channels_)
      if (ch.schema_id != 0 && !schemas_.count(ch.schema_id)) need_scan = true;  // schemas only inside chunks
  }
  if (!footer_ && !options_.recover) {
    throw error(
        "no Footer at the end of the file: it is truncated or still being written "
        "(read it in recover mode, or repair it with `owl mcap recover`)",
        size);
  }
  if (need_scan) {
    scan();
    return;
  }
  // Blocks from the chunk indexes, in file order.
  std::vector<ChunkIndex> sorted = chunk_indexes_;
  std::sort(sorted.begin(), sorted.end(),
            [](const ChunkIndex& a, const ChunkIndex& b) { return a.chunk_start_offset < b.chunk_start_offset; });
  for (auto& ci : sorted) {
    if (ci.chunk_start_offset > size || ci.chunk_length > size - ci.chunk_start_offset) {
      if (options_.recover) {  // a damaged summary: index the data section itself
        has_summary_ = false;
        scan();
        return;
      }
      throw error("ChunkIndex points past the end of the file (chunk at " + std::to_string(ci.chunk_start_offset) +
                      ", length " + std::to_string(ci.chunk_length) + ")",
                  ci.chunk_start_offset);
    }
    Block b;
    b.offset = ci.chunk_start_offset;
    b.length = ci.chunk_length;
    b.start_time = ci.message_start_time;
    b.end_time = ci.message_end_time;
    b.is_chunk = true;
    b.compression = ci.compression;
    b.uncompressed_size = ci.uncompressed_size;
    for (auto& [id, off] : ci.message_index_offsets) b.channels.push_back(id);
    blocks_.push_back(std::move(b));
  }
}

bool Reader::read_summary() {
  const uint64_t size = source_->size();
  const uint64_t footer_at = size - 8 - kFooterRecordSize;
  uint64_t start = footer_->summary_start;
  if (start < 8 || start > footer_at)
    throw error("Footer's summary_start " + std::to_string(start) + " is outside the file", footer_at);
  ByteBuffer summary(footer_at - start + 25);
  source_->read(start, summary.size(), summary.data());
  if (options_.verify_crcs && footer_->summary_crc != 0) {
    uint32_t crc = crc32(summary.data(), summary.size());
    if (crc != footer_->summary_crc) {
      char buf[200];
      std::snprintf(buf, sizeof buf,
                    "summary CRC mismatch: expected 0x%08x (Footer), found 0x%08x: the summary is damaged (rebuild "
                    "it with `owl mcap recover`, or read without checks with --no-crc-check)",
                    footer_->summary_crc, crc);
      throw error(buf, start);
    }
  }
  size_t p = 0, end = footer_at - start;
  while (p < end) {
    if (end - p < 9) throw error("summary section ends inside a record header", start + p);
    uint8_t op = summary[p];
    uint64_t len;
    std::memcpy(&len, summary.data() + p + 1, 8);
    if (len > end - p - 9) throw error("summary record " + opcode_name(op) + " runs past the Footer", start + p);
    ByteView body(summary.data() + p + 9, len);
    try {
      switch (static_cast<Opcode>(op)) {
        case Opcode::Schema: {
          Schema s = decode_schema(body);
          uint16_t id = s.id;
          schemas_.insert_or_assign(id, std::move(s));
          break;
        }
        case Opcode::Channel: {
          Channel c = decode_channel(body);
          uint16_t id = c.id;
          channels_.insert_or_assign(id, std::move(c));
          break;
        }
        case Opcode::Statistics: statistics_ = decode_statistics(body); break;
        case Opcode::ChunkIndex: chunk_indexes_.push_back(decode_chunk_index(body)); break;
        case Opcode::AttachmentIndex: attachment_indexes_.push_back(decode_attachment_index(body)); break;
        case Opcode::MetadataIndex: metadata_indexes_.push_back(decode_metadata_index(body)); break;
        case Opcode::SummaryOffset: summary_offsets_.push_back(decode_summary_offset(body)); break;
        default: break;  // unknown or unexpected records in the summary are skipped
      }
    } catch (const Error& e) {
      throw error(e.reason(), start + p + 9 + (e.offset() == Error::kNoOffset ? 0 : e.offset()));
    }
    p += 9 + len;
  }
  return true;
}

void Reader::scan() {
  scanned_ = true;
  schemas_.clear();
  channels_.clear();
  chunk_indexes_.clear();
  attachment_indexes_.clear();
  metadata_indexes_.clear();
  summary_offsets_.clear();
  blocks_.clear();
  Statistics st;
  std::map<uint16_t, uint64_t> counts;

  StreamOptions so;
  so.verify_crcs = options_.verify_crcs;
  so.recover = options_.recover;
  so.max_chunk_size = options_.max_chunk_size;
  so.max_chunk_ratio = options_.max_chunk_ratio;
  StreamReader sr(*source_, so);
  RecordRef r;
  Block* region = nullptr;  // open run of top-level messages
  uint64_t current_chunk = ~uint64_t{0};
  std::vector<bool> chunk_channels(65536, false);
  auto close_chunk_block = [&] {
    if (current_chunk == ~uint64_t{0}) return;
    Block& b = blocks_.back();
    for (uint32_t id = 0; id < 65536; ++id)
      if (chunk_channels[id]) {
        b.channels.push_back(static_cast<uint16_t>(id));
        chunk_channels[id] = false;
      }
    current_chunk = ~uint64_t{0};
  };
  bool in_summary = false;
  while (true) {
    bool more;
    try {
      more = sr.next(r);
    } catch (const Error&) {
      throw;
    }
    if (!more) break;
    if (r.in_chunk && r.offset != current_chunk) {
      close_chunk_block();
      region = nullptr;
      current_chunk = r.offset;
      Block b;
      b.offset = r.offset;
      b.length = r.chunk_length;
      b.is_chunk = true;
      b.start_time = ~uint64_t{0};
      b.end_time = 0;
      blocks_.push_back(std::move(b));
      st.chunk_count++;
    } else if (!r.in_chunk) {
      close_chunk_block();
    }
    try {
      switch (r.op()) {
        case Opcode::Schema: {
          if (in_summary) break;
          Schema s = decode_schema(r.body);
          if (s.id != 0 && !schemas_.count(s.id)) st.schema_count++;
          if (s.id != 0) schemas_.insert_or_assign(s.id, std::move(s));
          break;
        }
        case Opcode::Channel: {
          if (in_summary) break;
          Channel c = decode_channel(r.body);
          if (!channels_.count(c.id)) st.channel_count++;
          channels_.insert_or_assign(c.id, std::move(c));
          break;
        }
        case Opcode::Message: {
          Message m = decode_message(r.body);
          if (st.message_count == 0 || m.log_time < st.message_start_time) st.message_start_time = m.log_time;
          if (st.message_count == 0 || m.log_time > st.message_end_time) st.message_end_time = m.log_time;
          st.message_count++;
          counts[m.channel_id]++;
          Block* b;
          if (r.in_chunk) {
            b = &blocks_.back();
            chunk_channels[m.channel_id] = true;
          } else {
            uint64_t rec_end = r.offset + 9 + r.body.size();
            if (!region || region->length > kRegionLimit) {
              Block nb;
              nb.offset = r.offset;
              nb.is_chunk = false;
              nb.start_time = ~uint64_t{0};
              nb.end_time = 0;
              blocks_.push_back(std::move(nb));
              region = &blocks_.back();
            }
            region->length = rec_end - region->offset;
            b = region;
            if (std::find(b->channels.begin(), b->channels.end(), m.channel_id) == b->channels.end())
              b->channels.push_back(m.channel_id);
          }
          b->start_time = std::min(b->start_time, m.log_time);
          b->end_time = std::max(b->end_time, m.log_time);
          break;
        }
        case Opcode::Attachment: {
          Attachment a = decode_attachment(r.body);
          st.attachment_count++;
          attachment_indexes_.push_back(AttachmentIndex{r.offset, 9 + r.body.size(), a.log_time, a.create_time,
                                                        a.data.size(), a.name, a.media_type});
          region = nullptr;
          break;
        }
        case Opcode::Metadata: {
          Metadata m = decode_metadata(r.body);
          st.metadata_count++;
          metadata_indexes_.push_back(MetadataIndex{r.offset, 9 + r.body.size(), m.name});
          region = nullptr;
          break;
        }
        case Opcode::DataEnd:
          in_summary = true;
          region = nullptr;
          break;
        case Opcode::Footer: footer_ = decode_footer(r.body); break;
        default: break;
      }
    } catch (const Error& e) {
      uint64_t at = r.in_chunk ? r.offset : r.offset + 9 + (e.offset() == Error::kNoOffset ? 0 : e.offset());
      if (!options_.recover) throw error(e.reason(), at);
      note_damage(Damage{r.offset, e.reason()});
      break;
    }
  }
  close_chunk_block();
  for (const auto& d : sr.damages()) note_damage(d);
  for (auto& b : blocks_)
    if (b.start_time == ~uint64_t{0}) b.start_time = b.end_time = 0;
  st.channel_message_counts = std::move(counts);
  statistics_ = st;
  // Chunk indexes describing what was found (no message index offsets).
  for (auto& b : blocks_) {
    if (!b.is_chunk) continue;
    ChunkIndex ci;
    ci.chunk_start_offset = b.offset;
    ci.chunk_length = b.length;
    ci.message_start_time = b.start_time;
    ci.message_end_time = b.end_time;
    // The chunk header's sizes and compression (a small read; the chunk was decodable).
    uint8_t prefix[9 + 8 * 3 + 4 + 4 + 64];
    size_t n = static_cast<size_t>(std::min<uint64_t>(sizeof prefix, b.length));
    source_->read(b.offset, n, prefix);
    try {
      ChunkHeader h = decode_chunk_header(ByteView(prefix + 9, n - 9), b.length - 9);
      ci.compression = b.compression = h.compression;
      ci.compressed_size = h.records_size;
      ci.uncompressed_size = b.uncompressed_size = h.uncompressed_size;
    } catch (const Error&) {
      // compression names longer than the prefix: leave the sizes unknown
    }
    chunk_indexes_.push_back(ci);
  }
}

Attachment Reader::read_attachment(const AttachmentIndex& index, ByteBuffer& storage) {
  const uint64_t size = source_->size();
  if (index.offset > size || index.length > size - index.offset || index.length < 9)
    throw error("AttachmentIndex '" + index.name + "' points outside the file", index.offset);
  storage.resize(index.length);
  source_->read(index.offset, index.length, storage.data());
  if (storage[0] != static_cast<uint8_t>(Opcode::Attachment))
    throw error("AttachmentIndex '" + index.name + "' does not point at an Attachment record", index.offset);
  try {
    Attachment a = decode_attachment(ByteView(storage).subspan(9));
    if (options_.verify_crcs && a.crc != 0) {
      size_t crc_len = 8 + 8 + 4 + a.name.size() + 4 + a.media_type.size() + 8 + a.data.size();
      uint32_t crc = crc32(storage.data() + 9, crc_len);
      if (crc != a.crc) throw Error("Attachment '" + a.name + "' CRC mismatch", {}, 0);
    }
    return a;
  } catch (const Error& e) {
    throw error(e.reason(), index.offset);
  }
}

Metadata Reader::read_metadata(const MetadataIndex& index) {
  const uint64_t size = source_->size();
  if (index.offset > size || index.length > size - index.offset || index.length < 9)
    throw error("MetadataIndex '" + index.name + "' points outside the file", index.offset);
  ByteBuffer buf(index.length);
  source_->read(index.offset, index.length, buf.data());
  if (buf[0] != static_cast<uint8_t>(Opcode::Metadata))
    throw error("MetadataIndex '" + index.name + "' does not point at a Metadata record", index.offset);
  try {
    return decode_metadata(ByteView(buf).subspan(9));
  } catch (const Error& e) {
    throw error(e.reason(), index.offset);
  }
}

// ------------------------------------------------------------------ cursor

struct MessageCursor::Impl {
  struct Entry {
    uint64_t log_time;
    uint32_t offset;  // of the Message record body within the block's bytes
    uint32_t length;
  };
  struct Loaded {
    size_t block;  // index into reader.blocks_ (file order)
    ByteBuffer raw, data;
    ByteView bytes;  // records
    std::vector<Entry> entries;
    size_t next = 0;
  };

  Reader& reader;
  ReadOptions opt;
  std::vector<bool> wanted;  // by channel id
  bool all_channels = true;
  std::vector<size_t> order;  // candidate blocks in loading order
  size_t next_block = 0;
  std::vector<std::unique_ptr<Loaded>> heap;   // loaded blocks with messages left
  std::unique_ptr<Loaded> current;             // file order: the block being read
  std::unique_ptr<Loaded> best;                // log-time orders: the block to read next
  std::unique_ptr<Loaded> retired;             // keeps the last yielded message's bytes alive
  std::vector<std::unique_ptr<Loaded>> spare;  // finished blocks whose buffers are reused (no page faults)
  std::vector<const Channel*> channel_by_id;
  std::vector<const Schema*> schema_by_channel;
  Decompressor decompressor;

  Impl(Reader& r, const ReadOptions& o) : reader(r), opt(o) {
    channel_by_id.assign(65536, nullptr);
    schema_by_channel.assign(65536, nullptr);
    for (auto& [id, ch] : reader.channels_) {
      channel_by_id[id] = &ch;
      schema_by_channel[id] = ch.schema_id ? reader.schema(ch.schema_id) : nullptr;
    }
    if (!opt.topics.empty()) {
      all_channels = false;
      wanted.assign(65536, false);
      for (auto& [id, ch] : reader.channels_)
        if (std::find(opt.topics.begin(), opt.topics.end(), ch.topic) != opt.topics.end()) wanted[id] = true;
    }
    for (size_t i = 0; i < reader.blocks_.size(); ++i) {
      const auto& b = reader.blocks_[i];
      if (opt.start_time >= opt.end_time) break;
      if (b.end_time < opt.start_time || b.start_time >= opt.end_time) continue;
      if (!all_channels && !b.channels.empty() &&
          std::none_of(b.channels.begin(), b.channels.end(), [&](uint16_t id) { return wanted[id]; }))
        continue;
      order.push_back(i);
    }
    auto& blocks = reader.blocks_;
    if (opt.order == ReadOrder::LogTime)
      std::stable_sort(order.begin(), order.end(),
                       [&](size_t a, size_t b) { return blocks[a].start_time < blocks[b].start_time; });
    else if (opt.order == ReadOrder::ReverseLogTime)
      std::stable_sort(order.begin(), order.end(),
                       [&](size_t a, size_t b) { return blocks[a].end_time > blocks[b].end_time; });
  }

  std::unique_ptr<Loaded> load(size_t bi) {
    const auto& b = reader.blocks_[bi];
    std::unique_ptr<Loaded> L;
    if (!spare.empty()) {
      L = std::move(spare.back());
      spare.pop_back();
      L->entries.clear();
      L->next = 0;
    } else {
      L = std::make_unique<Loaded>();
    }
    L->block = bi;
    Source& src = *reader.source_;
    L->raw.resize(b.length);
    src.read(b.offset, b.length, L->raw.data());
    if (b.is_chunk) {
      try {
        if (b.length < 9 || L->raw[0] != static_cast<uint8_t>(Opcode::Chunk))
          throw reader.error("chunk index does not point at a Chunk record", b.offset);
        uint64_t len;
        std::memcpy(&len, L->raw.data() + 1, 8);
        if (len > b.length - 9) throw reader.error("Chunk record is longer than its index says", b.offset);
        ByteView body(L->raw.data() + 9, len);
        ChunkHeader h;
        try {
          h = decode_chunk_header(body, body.size());
        } catch (const Error& e) {
          throw reader.error(e.reason(), b.offset + 9 + e.offset());
        }
        const uint64_t limit = chunk_size_limit(reader.options_.max_chunk_size, reader.options_.max_chunk_ratio,
                                                src.size());
        if (h.uncompressed_size > limit)
          throw reader.error("Chunk declares " + std::to_string(h.uncompressed_size) +
                                 " decompressed bytes, more than the " + std::to_string(limit) + " accepted for a " +
                                 std::to_string(src.size()) +
                                 "-byte file (a decompression bomb or a damaged header; raise the bound with "
                                 "--max-chunk-size / --max-chunk-ratio or D2E_MCAP_MAX_CHUNK_SIZE / "
                                 "D2E_MCAP_MAX_CHUNK_RATIO)",
                             b.offset);
        if (h.uncompressed_size > max_plausible_uncompressed(h.compression, h.records_size))
          throw reader.error("Chunk claims an implausible uncompressed size " + std::to_string(h.uncompressed_size),
                             b.offset);
        ByteView comp = body.subspan(h.records_offset, h.records_size);
        if (h.compression.empty()) {
          if (h.uncompressed_size != comp.size())
            throw reader.error("uncompressed chunk size does not match its header", b.offset);
          L->bytes = comp;
        } else {
          try {
            decompressor.decompress(h.compression, comp, h.uncompressed_size, L->data);
          } catch (const Error& e) {
            throw reader.error("Chunk: " + e.reason(), b.offset);
          }
          L->bytes = L->data;
        }
        if (reader.options_.verify_crcs && h.uncompressed_crc != 0) {
          uint32_t crc = crc32(L->bytes.data(), L->bytes.size());
          if (crc != h.uncompressed_crc) throw reader.error(chunk_crc_mismatch(h.uncompressed_crc, crc), b.offset);
        }
      } catch (const Error& e) {
        // Recover mode: a chunk whose framing is intact but whose content is damaged is
        // skipped and reported; reading goes on with the next one.
        if (!reader.options_.recover) throw;
        reader.note_damage(Damage{b.offset, e.reason()});
        L->bytes = {};
        return L;
      }
    } else {
      L->bytes = L->raw;
    }
    // Index the messages wanted.
    const uint8_t* p = L->bytes.data();
    size_t n = L->bytes.size(), pos = 0;
    uint64_t base = b.is_chunk ? b.offset : b.offset;
    while (pos < n) {
      if (n - pos < 9) throw reader.error("record header cut off inside a chunk or message run", base);
      uint8_t op = p[pos];
      uint64_t len;
      std::memcpy(&len, p + pos + 1, 8);
      if (len > n - pos - 9) throw reader.error("record runs past the end of its chunk", base);
      if (op == static_cast<uint8_t>(Opcode::Message)) {
        if (len < 22) throw reader.error("Message record shorter than its fixed fields", base);
        uint16_t ch;
        uint64_t t;
        std::memcpy(&ch, p + pos + 9, 2);
        std::memcpy(&t, p + pos + 9 + 6, 8);
        if ((all_channels || wanted[ch]) && t >= opt.start_time && t < opt.end_time) {
          if (len > UINT32_MAX || pos + 9 > UINT32_MAX)
            throw reader.error("Message record too large for the indexed reader", base);
          L->entries.push_back(Entry{t, static_cast<uint32_t>(pos + 9), static_cast<uint32_t>(len)});
        }
      }
      pos += 9 + len;
    }
    auto by_time = [](const Entry& a, const Entry& c) { return a.log_time < c.log_time; };
    if (opt.order == ReadOrder::LogTime) {
      if (!std::is_sorted(L->entries.begin(), L->entries.end(), by_time))
        std::stable_sort(L->entries.begin(), L->entries.end(), by_time);
    } else if (opt.order == ReadOrder::ReverseLogTime) {
      std::reverse(L->entries.begin(), L->entries.end());
      auto rev = [](const Entry& a, const Entry& c) { return a.log_time > c.log_time; };
      if (!std::is_sorted(L->entries.begin(), L->entries.end(), rev))
        std::stable_sort(L->entries.begin(), L->entries.end(), rev);
    }
    return L;
  }

  // Heap order: the block whose next entry comes first is at the front.
  bool later(const Loaded& a, const Loaded& b) const {
    const Entry& x = a.entries[a.next];
    const Entry& y = b.entries[b.next];
    if (opt.order == ReadOrder::LogTime) {
      if (x.log_time != y.log_time) return x.log_time > y.log_time;
      return a.block > b.block;
    }
    if (x.log_time != y.log_time) return x.log_time < y.log_time;
    return a.block < b.block;
  }
  void push(std::unique_ptr<Loaded> L) {
    heap.push_back(std::move(L));
    std::push_heap(heap.begin(), heap.end(), [this](auto& a, auto& b) { return later(*a, *b); });
  }
  std::unique_ptr<Loaded> pop() {
    std::pop_heap(heap.begin(), heap.end(), [this](auto& a, auto& b) { return later(*a, *b); });
    auto L = std::move(heap.back());
    heap.pop_back();
    return L;
  }

  void recycle(std::unique_ptr<Loaded> L) {
    if (L && spare.size() < 4) spare.push_back(std::move(L));
  }

  // The loaded block whose next message comes first, or null.
  const Loaded* earliest() const {
    if (!best) return heap.empty() ? nullptr : heap.front().get();
    if (!heap.empty() && later(*best, *heap.front())) return heap.front().get();
    return best.get();
  }

  bool fill_view(Loaded& L, MessageView& out) {
    const Entry& e = L.entries[L.next++];
    ByteView body = L.bytes.subspan(e.offset, e.length);
    out.message = decode_message(body);
    out.chunk_offset = reader.blocks_[L.block].offset;
    out.channel = channel_by_id[out.message.channel_id];
    if (!out.channel)
      throw reader.error(
          "message refers to channel id " + std::to_string(out.message.channel_id) + ", which the file never defines",
          out.chunk_offset);
    out.schema = schema_by_channel[out.message.channel_id];
    return true;
  }

  bool next(MessageView& out) {
    recycle(std::move(retired));
    if (opt.order == ReadOrder::File) {
      while (true) {
        if (current && current->next < current->entries.size()) return fill_view(*current, out);
        if (next_block >= order.size()) return false;
        recycle(std::move(current));
        current = load(order[next_block++]);
      }
    }
    // `best` is the loaded block whose next message comes first; the others wait in
    // the heap. Keeping the best one outside the heap makes the usual case (blocks
    // that do not overlap in time) free of heap operations.
    const bool fwd = opt.order == ReadOrder::LogTime;
    while (next_block < order.size()) {
      const auto& b = reader.blocks_[order[next_block]];
      if (const Loaded* first = earliest()) {
        uint64_t t = first->entries[first->next].log_time;
        if (fwd ? b.start_time > t : b.end_time < t) break;
      }
      auto L = load(order[next_block++]);
      if (!L->entries.empty()) push(std::move(L));
      else recycle(std::move(L));
    }
    if (!best) {
      if (heap.empty()) return false;
      best = pop();
    } else if (!heap.empty() && later(*best, *heap.front())) {
      auto next = pop();
      push(std::move(best));
      best = std::move(next);
    }
    fill_view(*best, out);
    if (best->next >= best->entries.size()) retired = std::move(best);
    return true;
  }
};

MessageCursor::MessageCursor(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
MessageCursor::MessageCursor(MessageCursor&&) noexcept = default;
MessageCursor& MessageCursor::operator=(MessageCursor&&) noexcept = default;
MessageCursor::~MessageCursor() = default;
bool MessageCursor::next(MessageView& out) { return impl_->next(out); }

MessageCursor Reader::messages(const ReadOptions& options) {
  return MessageCursor(std::make_unique<MessageCursor::Impl>(*this, options));
}

void Reader::for_each_message(const ReadOptions& options, const std::function<bool(const MessageView&)>& f) {
  auto cursor = messages(options);
  MessageView v;
  while (cursor.next(v))
    if (!f(v)) break;
}

}  // namespace d2e::mcap
