#include "mcap/writer.hpp"

#include "mcap/codec.hpp"
#include "mcap/crc32.hpp"
#include "mcap/errors.hpp"

#include <cerrno>
#include <chrono>
#include <cstring>
#include <fcntl.h>
#include <limits>
#include <type_traits>
#include <unistd.h>

namespace d2e::mcap {

// ------------------------------------------------------------------- sinks

FileSink::FileSink(std::string path) : path_(std::move(path)) {
  fd_ = ::open(path_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd_ < 0) throw Error(std::string("cannot create: ") + std::strerror(errno), path_);
}

FileSink::~FileSink() {
  if (fd_ >= 0) ::close(fd_);
}

void FileSink::write(const uint8_t* data, size_t n) {
  if (fd_ < 0) throw Error("write after close", path_);
  while (n > 0) {
    ssize_t w = ::write(fd_, data, n);
    if (w < 0) {
      if (errno == EINTR) continue;
      throw Error(std::string("write failed: ") + std::strerror(errno), path_);
    }
    data += w;
    n -= static_cast<size_t>(w);
  }
}

void FileSink::sync() {
  if (fd_ >= 0 && ::fsync(fd_) != 0 && errno != EINVAL)
    throw Error(std::string("fsync failed: ") + std::strerror(errno), path_);
}

void FileSink::close() {
  if (fd_ < 0) return;
  int fd = fd_;
  fd_ = -1;
  if (::close(fd) != 0) throw Error(std::string("close failed: ") + std::strerror(errno), path_);
}

// ------------------------------------------------------------------ writer

namespace {
constexpr size_t kNoSlot = std::numeric_limits<uint32_t>::max();
using Clock = std::chrono::steady_clock;
}  // namespace

struct Writer::Impl {
  WriterOptions opt;
  std::unique_ptr<Sink> sink;
  bool open = true;

  ByteBuffer out;        // top-level bytes not yet handed to the sink
  uint64_t flushed = 0;  // bytes handed to the sink
  uint32_t data_crc = 0;
  bool data_end_written = false;

  // open chunk
  ByteBuffer chunk;
  uint64_t chunk_start = 0, chunk_end = 0;
  uint64_t chunk_messages = 0;
  std::vector<uint32_t> slot_of_channel = std::vector<uint32_t>(65536, kNoSlot);
  std::vector<MessageIndex> chunk_indexes_by_slot;  // insertion order
  Clock::time_point chunk_opened;
  bool pending_since_set = false;
  Compressor compressor;

  // registry
  std::vector<Schema> schemas;  // insertion order
  std::vector<Channel> channels;
  std::vector<int32_t> schema_pos = std::vector<int32_t>(65536, -1);
  std::vector<int32_t> channel_pos = std::vector<int32_t>(65536, -1);
  std::vector<uint64_t> counts = std::vector<uint64_t>(65536, 0);
  uint16_t next_schema_id = 1, next_channel_id = 1;

  // summary material
  std::vector<ChunkIndex> chunk_indexes;
  std::vector<AttachmentIndex> attachment_indexes;
  std::vector<MetadataIndex> metadata_indexes;
  Statistics stats;
  mutable Statistics stats_view;

  Impl(std::unique_ptr<Sink> s, WriterOptions o)
      : opt(std::move(o)), sink(std::move(s)), compressor(opt.compression, opt.compression_level) {}

  uint64_t position() const { return flushed + out.size(); }

  // Appends a top-level record to `out`, with the configured padding.
  template <typename R>
  uint64_t emit(const R& r) {
    size_t start = out.size();
    append_record(out, r);
    constexpr bool paddable = !std::is_same_v<R, Message> && !std::is_same_v<R, Chunk> && !std::is_same_v<R, DataEnd>;
    if (paddable && !opt.record_padding.empty()) {
      out.insert(out.end(), opt.record_padding.begin(), opt.record_padding.end());
      uint64_t len = out.size() - start - 9;
      std::memcpy(out.data() + start + 1, &len, 8);
    }
    return out.size() - start;
  }

  void hand_to_sink() {
    if (out.empty()) return;
    if (opt.data_section_crc && !data_end_written) data_crc = crc32_update(data_crc, out.data(), out.size());
    sink->write(out.data(), out.size());
    flushed += out.size();
    out.clear();
  }

  void note_pending() {
    if (!pending_since_set && opt.flush_interval_ms > 0) {
      chunk_opened = Clock::now();
      pending_since_set = true;
    }
  }

  bool interval_passed() const {
    return pending_since_set && Clock::now() - chunk_opened >= std::chrono::milliseconds(opt.flush_interval_ms);
  }

  void start() {
    out.insert(out.end(), kMagic, kMagic + 8);
    emit(Header{opt.profile, opt.library});
    hand_to_sink();
  }

  uint32_t slot(uint16_t channel_id) {
    uint32_t s = slot_of_channel[channel_id];
    if (s == kNoSlot) {
      s = static_cast<uint32_t>(chunk_indexes_by_slot.size());
      slot_of_channel[channel_id] = s;
      chunk_indexes_by_slot.push_back(MessageIndex{channel_id, {}});
    }
    return s;
  }

  void close_chunk() {
    if (chunk.empty()) return;
    Chunk c;
    c.message_start_time = chunk_messages ? chunk_start : 0;
    c.message_end_time = chunk_messages ? chunk_end : 0;
    c.uncompressed_size = chunk.size();
    c.uncompressed_crc = opt.chunk_crc ? crc32(chunk.data(), chunk.size()) : 0;
    c.compression = std::string(compression_name(opt.compression));
    ByteView records = compressor.compress(chunk);
    c.records = records;
    uint64_t chunk_offset = position();
    uint64_t chunk_length = emit(c);

    ChunkIndex ci;
    ci.message_start_time = c.message_start_time;
    ci.message_end_time = c.message_end_time;
    ci.chunk_start_offset = chunk_offset;
    ci.chunk_length = chunk_length;
    ci.compression = c.compression;
    ci.compressed_size = records.size();
    ci.uncompressed_size = chunk.size();
    if (opt.message_indexes) {
      for (auto& mi : chunk_indexes_by_slot) {
        ci.message_index_offsets[mi.channel_id] = position();
        ci.message_index_length += emit(mi);
      }
    }
    for (auto& mi : chunk_indexes_by_slot) slot_of_channel[mi.channel_id] = kNoSlot;
    chunk_indexes_by_slot.clear();
    if (opt.chunk_indexes) chunk_indexes.push_back(std::move(ci));
    stats.chunk_count++;
    chunk.clear();
    chunk_messages = 0;
    pending_since_set = false;
    hand_to_sink();
    if (opt.sync == SyncPolicy::EveryChunk) sink->sync();
  }

  void flush_top_level_if_due() {
    if (out.size() >= opt.chunk_size || interval_passed()) {
      hand_to_sink();
      pending_since_set = false;
      if (opt.sync == SyncPolicy::EveryChunk) sink->sync();
    }
  }

  void after_chunk_append() {
    if (chunk.size() >= opt.chunk_size || (opt.flush_interval_ms > 0 && interval_passed())) close_chunk();
  }

  void add_schema(const Schema& s) {
    if (s.id == 0) throw Error("schema id 0 is reserved (it means 'no schema')");
    if (schema_pos[s.id] >= 0) {
      const Schema& old = schemas[schema_pos[s.id]];
      if (old.name == s.name && old.encoding == s.encoding && old.data == s.data) return;
      throw Error("schema id " + std::to_string(s.id) + " is already used by schema '" + old.name + "'");
    }
    schema_pos[s.id] = static_cast<int32_t>(schemas.size());
    schemas.push_back(s);
    if (s.id >= next_schema_id) next_schema_id = s.id == 65535 ? 65535 : s.id + 1;
    stats.schema_count++;
    if (opt.chunked) {
      note_pending();
      append_record(chunk, s);
      after_chunk_append();
    } else {
      note_pending();
      emit(s);
      flush_top_level_if_due();
    }
  }

  void add_channel(const Channel& c) {
    if (channel_pos[c.id] >= 0) {
      const Channel& old = channels[channel_pos[c.id]];
      if (old.topic == c.topic && old.message_encoding == c.message_encoding && old.schema_id == c.schema_id &&
          old.metadata == c.metadata)
        return;
      throw Error("channel id " + std::to_string(c.id) + " is already used by topic '" + old.topic + "'");
    }
    if (c.schema_id != 0 && schema_pos[c.schema_id] < 0)
      throw Error("channel '" + c.topic + "' refers to schema id " + std::to_string(c.schema_id) +
                  ", which was not added");
    channel_pos[c.id] = static_cast<int32_t>(channels.size());
    channels.push_back(c);
    if (c.id >= next_channel_id) next_channel_id = c.id == 65535 ? 65535 : c.id + 1;
    stats.channel_count++;
    if (opt.chunked) {
      note_pending();
      if (opt.message_indexes) slot(c.id);
      append_record(chunk, c);
      after_chunk_append();
    } else {
      note_pending();
      emit(c);
      flush_top_level_if_due();
    }
  }

  void write(const Message& m) {
    if (channel_pos[m.channel_id] < 0)
      throw Error("message on channel id " + std::to_string(m.channel_id) + ", which was not added");
    if (stats.message_count == 0 || m.log_time < stats.message_start_time) stats.message_start_time = m.log_time;
    if (stats.message_count == 0 || m.log_time > stats.message_end_time) stats.message_end_time = m.log_time;
    stats.message_count++;
    counts[m.channel_id]++;
    if (opt.chunked) {
      if (chunk_messages == 0 || m.log_time < chunk_start) chunk_start = m.log_time;
      if (chunk_messages == 0 || m.log_time > chunk_end) chunk_end = m.log_time;
      chunk_messages++;
      note_pending();
      if (opt.message_indexes) chunk_indexes_by_slot[slot(m.channel_id)].records.push_back({m.log_time, chunk.size()});
      append_record(chunk, m);
      after_chunk_append();
    } else {
      note_pending();
      emit(m);
      flush_top_level_if_due();
    }
  }

  void finish() {
    close_chunk();
    hand_to_sink();  // the data section CRC covers every byte before DataEnd
    DataEnd de{opt.data_section_crc ? data_crc : 0};
    data_end_written = true;
    emit(de);

    uint64_t summary_start = position();
    auto group = [&](auto&& write_group) {
      uint64_t start = position();
      write_group();
      return std::pair<uint64_t, uint64_t>{start, position() - start};
    };
    auto g_schema = group([&] {
      if (opt.repeat_schemas)
        for (auto& s : schemas) emit(s);
    });
    auto g_channel = group([&] {
      if (opt.repeat_channels)
        for (auto& c : channels) emit(c);
    });
    auto g_stats = group([&] {
      if (opt.statistics) emit(statistics());
    });
    auto g_meta = group([&] {
      if (opt.metadata_indexes)
        for (auto& m : metadata_indexes) emit(m);
    });
    auto g_att = group([&] {
      if (opt.attachment_indexes)
        for (auto& a : attachment_indexes) emit(a);
    });
    auto g_chunk = group([&] {
      if (opt.chunk_indexes)
        for (auto& c : chunk_indexes) emit(c);
    });
    bool has_summary = position() != summary_start;
    uint64_t summary_offset_start = 0;
    if (opt.summary_offsets) {
      summary_offset_start = position();
      auto offset = [&](Opcode op, std::pair<uint64_t, uint64_t> g) {
        if (g.second) emit(SummaryOffset{static_cast<uint8_t>(op), g.first, g.second});
      };
      offset(Opcode::Schema, g_schema);
      offset(Opcode::Channel, g_channel);
      offset(Opcode::Statistics, g_stats);
      offset(Opcode::MetadataIndex, g_meta);
      offset(Opcode::AttachmentIndex, g_att);
      offset(Opcode::ChunkIndex, g_chunk);
      if (position() == summary_offset_start) summary_offset_start = 0;
    }
    Footer f;
    f.summary_start = has_summary ? summary_start : 0;
    f.summary_offset_start = summary_offset_start;
    size_t footer_at = out.size();
    append_record(out, f);  // never padded
    if (opt.summary_crc) {
      // CRC of the summary section and the footer up to its crc field.
      uint64_t summary_in_out = summary_start - flushed;
      uint32_t crc = crc32(out.data() + summary_in_out, footer_at + 1 + 8 + 8 + 8 - summary_in_out);
      std::memcpy(out.data() + footer_at + 9 + 16, &crc, 4);
    }
    out.insert(out.end(), kMagic, kMagic + 8);
    hand_to_sink();
    if (opt.sync != SyncPolicy::None) sink->sync();
    sink->close();
    open = false;
  }

  const Statistics& statistics() const {
    stats_view = stats;
    stats_view.channel_message_counts.clear();
    for (auto& c : channels)
      if (counts[c.id]) stats_view.channel_message_counts[c.id] = counts[c.id];
    stats_view.attachment_count = stats.attachment_count;
    stats_view.metadata_count = stats.metadata_count;
    return stats_view;
  }
};

Writer::Writer(const std::string& path, WriterOptions options)
    : Writer(std::make_unique<FileSink>(path), std::move(options)) {}

Writer::Writer(std::unique_ptr<Sink> sink, WriterOptions options)
    : impl_(std::make_unique<Impl>(std::move(sink), std::move(options))) {
  if (impl_->opt.chunk_size == 0) impl_->opt.chunk_size = 1;
  impl_->start();
}

Writer::~Writer() {
  if (impl_ && impl_->open) {
    try {
      impl_->finish();
    } catch (...) {
    }
  }
}

uint16_t Writer::add_schema(std::string name, std::string encoding, ByteBuffer data) {
  for (auto& s : impl_->schemas)
    if (s.name == name && s.encoding == encoding && s.data == data) return s.id;
  if (impl_->schemas.size() >= 65535) throw Error("too many schemas (65535)");
  while (impl_->schema_pos[impl_->next_schema_id] >= 0) impl_->next_schema_id++;
  Schema s{impl_->next_schema_id, std::move(name), std::move(encoding), std::move(data)};
  impl_->add_schema(s);
  return s.id;
}

uint16_t Writer::add_channel(std::string topic, std::string message_encoding, uint16_t schema_id, StringMap metadata) {
  if (impl_->channels.size() >= 65535) throw Error("too many channels (65535)");
  while (impl_->channel_pos[impl_->next_channel_id] >= 0) impl_->next_channel_id++;
  Channel c{impl_->next_channel_id, schema_id, std::move(topic), std::move(message_encoding), std::move(metadata)};
  impl_->add_channel(c);
  return c.id;
}

void Writer::add_schema(const Schema& schema) { impl_->add_schema(schema); }
void Writer::add_channel(const Channel& channel) { impl_->add_channel(channel); }

void Writer::write(const Message& message) {
  if (!impl_->open) throw Error("write to a closed MCAP writer");
  impl_->write(message);
}

void Writer::write_attachment(const Attachment& a) {
  if (!impl_->open) throw Error("write to a closed MCAP writer");
  Attachment rec = a;
  auto& out = impl_->out;
  uint64_t offset = impl_->position();
  size_t start = out.size();
  rec.crc = 0;
  uint64_t length = impl_->emit(rec);
  if (impl_->opt.attachment_crc) {
    // CRC over the body up to the crc field: [start+9, crc position)
    size_t crc_at = start + 9 + 8 + 8 + 4 + rec.name.size() + 4 + rec.media_type.size() + 8 + rec.data.size();
    uint32_t crc = crc32(out.data() + start + 9, crc_at - (start + 9));
    std::memcpy(out.data() + crc_at, &crc, 4);
  }
  impl_->stats.attachment_count++;
  if (impl_->opt.attachment_indexes)
    impl_->attachment_indexes.push_back(
        AttachmentIndex{offset, length, a.log_time, a.create_time, a.data.size(), a.name, a.media_type});
  impl_->hand_to_sink();
}

void Writer::write_metadata(const Metadata& m) {
  if (!impl_->open) throw Error("write to a closed MCAP writer");
  uint64_t offset = impl_->position();
  uint64_t length = impl_->emit(m);
  impl_->stats.metadata_count++;
  if (impl_->opt.metadata_indexes) impl_->metadata_indexes.push_back(MetadataIndex{offset, length, m.name});
  impl_->hand_to_sink();
}

void Writer::poll() {
  if (!impl_->open || !impl_->interval_passed()) return;
  if (impl_->opt.chunked) impl_->close_chunk();
  else impl_->flush_top_level_if_due();
}

void Writer::flush() {
  if (!impl_->open) return;
  impl_->close_chunk();
  impl_->hand_to_sink();
  impl_->pending_since_set = false;
  if (impl_->opt.sync != SyncPolicy::None) impl_->sink->sync();
}

void Writer::close() {
  if (!impl_->open) return;
  try {
    impl_->finish();
  } catch (...) {
    impl_->open = false;  // a failed close leaves the writer closed, not half-open
    throw;
  }
}

bool Writer::is_open() const { return impl_->open; }
const Statistics& Writer::statistics() const { return impl_->statistics(); }
uint64_t Writer::bytes_written() const { return impl_->position(); }

}  // namespace d2e::mcap
