#include "mcap_tools/info.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <ctime>
#include <map>

namespace d2e::mcap_tools {

FileInfo inspect_file(const std::string& path, bool recover) {
  mcap::ReaderOptions opt;
  opt.recover = recover;
  mcap::Reader reader(path, opt);
  return inspect(reader);
}

FileInfo inspect(mcap::Reader& reader) {
  FileInfo info;
  info.path = reader.path();
  info.file_size = reader.source().size();
  info.header = reader.header();
  info.has_summary = reader.has_summary() && !reader.scanned();
  info.damage = reader.damage();
  const auto& stats = reader.statistics();
  std::map<uint16_t, uint64_t> counts;
  if (stats) {
    info.message_count = stats->message_count;
    info.start_time = stats->message_start_time;
    info.end_time = stats->message_end_time;
    info.schema_count = stats->schema_count;
    info.chunk_count = stats->chunk_count;
    counts = stats->channel_message_counts;
  } else {
    info.schema_count = static_cast<uint32_t>(reader.schemas().size());
    info.chunk_count = reader.chunk_indexes().size();
  }
  if (!stats || (counts.empty() && info.message_count > 0)) {
    // No per-channel counts in the file: count them.
    counts.clear();
    uint64_t n = 0, start = ~uint64_t{0}, end = 0;
    reader.for_each_message({{}, 0, ~uint64_t{0}, mcap::ReadOrder::File}, [&](const mcap::MessageView& m) {
      counts[m.message.channel_id]++;
      n++;
      start = std::min(start, m.message.log_time);
      end = std::max(end, m.message.log_time);
      return true;
    });
    info.message_count = n;
    info.start_time = n ? start : 0;
    info.end_time = n ? end : 0;
  }
  for (auto& [id, ch] : reader.channels()) {
    ChannelInfo c;
    c.id = id;
    c.topic = ch.topic;
    c.message_encoding = ch.message_encoding;
    if (const mcap::Schema* s = reader.schema(ch.schema_id)) {
      c.schema_name = s->name;
      c.schema_encoding = s->encoding;
    }
    auto it = counts.find(id);
    c.messages = it == counts.end() ? 0 : it->second;
    info.channels.push_back(std::move(c));
  }
  std::map<std::string, CompressionInfo> comp;
  for (auto& ci : reader.chunk_indexes()) {
    std::string name = ci.compression.empty() ? "none" : ci.compression;
    auto& c = comp[name];
    c.name = name;
    c.chunks++;
    c.compressed_bytes += ci.compressed_size;
    c.uncompressed_bytes += ci.uncompressed_size;
  }
  for (auto& [name, c] : comp) info.compression.push_back(c);
  if (info.chunk_count == 0) info.chunk_count = reader.chunk_indexes().size();
  info.attachments = reader.attachment_indexes();
  info.metadata = reader.metadata_indexes();
  return info;
}

std::string format_duration_ns(uint64_t ns) {
  double s = static_cast<double>(ns) / 1e9;
  if (s < 60) return fmt::format("{:.3f}s", s);
  uint64_t total = ns / 1000000000ull;
  uint64_t h = total / 3600, m = (total % 3600) / 60;
  double rest = s - static_cast<double>(h * 3600 + m * 60);
  if (h == 0) return fmt::format("{}m{:.1f}s", m, rest);
  return fmt::format("{}h{}m{:.1f}s", h, m, rest);
}

std::string format_bytes(uint64_t b) {
  const char* units[] = {"B", "KiB", "MiB", "GiB", "TiB"};
  double v = static_cast<double>(b);
  int u = 0;
  while (v >= 1024 && u < 4) {
    v /= 1024;
    u++;
  }
  if (u == 0) return fmt::format("{} B", b);
  return fmt::format("{:.2f} {}", v, units[u]);
}

std::string format_utc_ns(uint64_t ns) {
  std::time_t secs = static_cast<std::time_t>(ns / 1000000000ull);
  std::tm tm{};
  gmtime_r(&secs, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%S", &tm);
  return fmt::format("{}.{:09d}Z", buf, ns % 1000000000ull);
}

std::string format_info(const FileInfo& info) {
  std::string o;
  auto line = [&](const std::string& s) { o += s + "\n"; };
  line(fmt::format("file:        {} ({})", info.path, format_bytes(info.file_size)));
  line(fmt::format("library:     {}", info.header.library));
  line(fmt::format("profile:     {}", info.header.profile));
  line(fmt::format("messages:    {}", info.message_count));
  double secs = static_cast<double>(info.duration_ns()) / 1e9;
  line(fmt::format("duration:    {}", info.message_count ? format_duration_ns(info.duration_ns()) : "0s"));
  if (info.message_count) {
    line(fmt::format("start:       {} ({}.{:09d})", format_utc_ns(info.start_time), info.start_time / 1000000000ull,
                     info.start_time % 1000000000ull));
    line(fmt::format("end:         {} ({}.{:09d})", format_utc_ns(info.end_time), info.end_time / 1000000000ull,
                     info.end_time % 1000000000ull));
  }
  line(fmt::format("chunks:      {}", info.chunk_count));
  if (!info.compression.empty()) {
    line("compression:");
    for (auto& c : info.compression) {
      double ratio = c.uncompressed_bytes ? 100.0 * (1.0 - static_cast<double>(c.compressed_bytes) /
                                                               static_cast<double>(c.uncompressed_bytes))
                                          : 0.0;
      double factor = c.compressed_bytes ? static_cast<double>(c.uncompressed_bytes) / c.compressed_bytes : 0.0;
      std::string rate = secs > 0
                             ? fmt::format(" [{}/sec]", format_bytes(static_cast<uint64_t>(c.compressed_bytes / secs)))
                             : "";
      line(fmt::format("\t{}: [{}/{} chunks] [{}/{} ({:.2f}% smaller, ratio {:.2f})]{}", c.name, c.chunks,
                       info.chunk_count, format_bytes(c.uncompressed_bytes), format_bytes(c.compressed_bytes), ratio,
                       factor, rate));
    }
  }
  line("channels:");
  size_t topic_w = 0;
  for (auto& c : info.channels) topic_w = std::max(topic_w, c.topic.size());
  for (auto& c : info.channels) {
    std::string hz = secs > 0 ? fmt::format("({:.2f} Hz)", c.messages / secs) : "";
    std::string schema = c.schema_name.empty() ? "<no schema>"
                                               : fmt::format("{} [{}]", c.schema_name, c.schema_encoding);
    line(fmt::format("\t({}) {:<{}} {:>8} msgs {:<14}: {} {{{}}}", c.id, c.topic, topic_w, c.messages, hz, schema,
                     c.message_encoding));
  }
  line(fmt::format("channels:    {}", info.channels.size()));
  line(fmt::format("schemas:     {}", info.schema_count));
  line(fmt::format("attachments: {}", info.attachments.size()));
  for (auto& a : info.attachments)
    line(
        fmt::format("\t{} ({}, {}) at {}", a.name, a.media_type, format_bytes(a.data_size), format_utc_ns(a.log_time)));
  line(fmt::format("metadata:    {}", info.metadata.size()));
  for (auto& m : info.metadata) line(fmt::format("\t{}", m.name));
  if (!info.has_summary) line("summary:     none (indexed by a linear scan; `owl mcap recover` writes one)");
  if (info.damage) line(fmt::format("damage:      at byte {}: {}", info.damage->offset, info.damage->reason));
  return o;
}

}  // namespace d2e::mcap_tools
