#include "owa/reader.hpp"

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <ctime>
#include <regex>

namespace d2e::owa {

// ---------------------------------------------------------------------------
// Version

Version Version::parse(std::string_view text) {
  Version v;
  v.text = std::string(text);
  int cur = -1;
  for (char c : text) {
    if (c >= '0' && c <= '9') {
      cur = (cur < 0 ? 0 : cur * 10) + (c - '0');
    } else if (c == '.') {
      if (cur < 0) break;
      v.parts.push_back(cur);
      cur = -1;
    } else {
      break;
    }
  }
  if (cur >= 0) v.parts.push_back(cur);
  if (v.parts.empty()) v.text = "unknown";
  return v;
}

int Version::compare(const Version& o) const {
  size_t n = std::max(parts.size(), o.parts.size());
  for (size_t i = 0; i < n; ++i) {
    int a = i < parts.size() ? parts[i] : 0;
    int b = i < o.parts.size() ? o.parts[i] : 0;
    if (a != b) return a < b ? -1 : 1;
  }
  return 0;
}

// ---------------------------------------------------------------------------
// McapMessage

std::string McapMessage::context() const {
  std::string s = (reader ? reader->path() : std::string("<mcap>")) + ": channel " + std::to_string(channel_id) + " '" +
                  std::string(topic) + "' (" +
                  (schema_name.empty() ? std::string("no schema") : std::string(schema_name)) + "), log_time " +
                  std::to_string(log_time) + ", chunk/record at file offset " + std::to_string(offset);
  return s;
}

std::optional<AnyMessage> McapMessage::decode() const {
  if (!type) {
    if (reader) reader->warn_unknown_type(schema_name);
    return std::nullopt;
  }
  try {
    return owa::decode(type->type, json);
  } catch (const DecodeError& e) {
    throw DecodeError(context() + ": invalid " + std::string(type->name) + " payload: " + e.what(), e.offset());
  } catch (const ValidationError& e) {
    throw DecodeError(context() + ": invalid " + std::string(type->name) + " payload: " + e.what());
  }
}

void McapMessage::throw_wrong_type(std::string_view wanted) const {
  throw DecodeError(context() + ": expected a " + std::string(wanted) + " message");
}

// ---------------------------------------------------------------------------
// Reader

namespace {
mcap::ReaderOptions mcap_reader_options(const ReaderOptions& o) {
  mcap::ReaderOptions m;
  m.verify_crcs = o.verify_crcs;
  m.recover = o.recover;
  return m;
}
}  // namespace

Reader::Reader(const std::string& path, ReaderOptions options)
    : path_(path),
      options_(std::move(options)),
      mcap_(std::make_unique<mcap::Reader>(path, mcap_reader_options(options_))) {
  const auto& h = mcap_->header();
  if (h.profile != "owa" && !options_.allow_non_owa)
    throw Error(path + ": not an OWAMcap file (MCAP profile is '" + h.profile +
                "', expected 'owa'); use the read-anyway option (--allow-non-owa) to read it as OWA");
  static const std::regex re(R"(mcap-owa-support ([\d\.]+[a-zA-Z0-9\-]*)\s*;\s*mcap ([\d\.]+[a-zA-Z0-9\-]*))");
  std::smatch m;
  if (std::regex_search(h.library, m, re)) {
    file_version_ = Version::parse(m[1].str());
    file_version_.text = m[1].str();
    mcap_version_ = m[2].str();
  }
  if (const auto& st = mcap_->statistics(); st && st->message_count > 0 && st->message_end_time > uint64_t(INT64_MAX))
    throw Error(path + ": the last message's log_time " + std::to_string(st->message_end_time) +
                " is above INT64_MAX (OWA times are int64 nanoseconds)");
  for (const auto& [id, ch] : mcap_->channels()) {
    const TypeInfo* t = nullptr;
    if (ch.message_encoding == "json") {
      const mcap::Schema* s = mcap_->schema(ch.schema_id);
      if (s && s->encoding == "jsonschema") t = find_type(s->name);
    }
    if (channel_types_.size() <= id) channel_types_.resize(size_t{id} + 1, nullptr);
    channel_types_[id] = t;
  }
}

Reader::~Reader() = default;

const std::string& Reader::profile() const { return mcap_->header().profile; }
const std::string& Reader::library() const { return mcap_->header().library; }
bool Reader::has_summary() const { return mcap_->has_summary(); }

std::vector<TopicInfo> Reader::topics() const {
  std::vector<TopicInfo> out;
  const auto& stats = mcap_->statistics();
  for (const auto& [id, ch] : mcap_->channels()) {
    TopicInfo t;
    t.topic = ch.topic;
    t.channel_id = id;
    if (const mcap::Schema* s = mcap_->schema(ch.schema_id)) t.type = s->name;
    if (stats) {
      auto it = stats->channel_message_counts.find(id);
      if (it != stats->channel_message_counts.end()) t.count = it->second;
    }
    out.push_back(std::move(t));
  }
  return out;
}

std::vector<std::string> Reader::topic_names() const {
  std::vector<std::string> out;
  for (const auto& [id, ch] : mcap_->channels()) out.push_back(ch.topic);
  return out;
}

std::vector<std::string> Reader::schema_names() const {
  std::vector<std::string> out;
  for (const auto& [id, s] : mcap_->schemas()) out.push_back(s.name);
  return out;
}

uint64_t Reader::message_count() const {
  const auto& s = mcap_->statistics();
  return s ? s->message_count : 0;
}
uint64_t Reader::start_time() const {
  const auto& s = mcap_->statistics();
  return s && s->message_count ? s->message_start_time : 0;
}
uint64_t Reader::end_time() const {
  const auto& s = mcap_->statistics();
  return s && s->message_count ? s->message_end_time : 0;
}

void Reader::warn_unknown_type(std::string_view name) const {
  if (warned_.count(name)) return;
  warned_.emplace(name);
  std::string msg = path_ + ": message type '" + std::string(name) +
                    "' is not a known OWA message type; its messages are kept as raw JSON";
  if (options_.warn) options_.warn(msg);
  else std::fprintf(stderr, "warning: %s\n", msg.c_str());
}

Reader::Cursor::Cursor(const Reader* r, std::optional<mcap::MessageCursor> c) : reader_(r), cursor_(std::move(c)) {}
Reader::Cursor::Cursor(Cursor&&) noexcept = default;
Reader::Cursor& Reader::Cursor::operator=(Cursor&&) noexcept = default;
Reader::Cursor::~Cursor() = default;

bool Reader::Cursor::next(McapMessage& out) {
  if (!cursor_) return false;
  mcap::MessageView v;
  if (!cursor_->next(v)) return false;
  out.topic = v.channel->topic;
  out.log_time = v.message.log_time;
  out.publish_time = v.message.publish_time;
  out.schema_name = v.schema ? std::string_view(v.schema->name) : std::string_view();
  uint16_t id = v.message.channel_id;
  out.type = id < reader_->channel_types_.size() ? reader_->channel_types_[id] : nullptr;
  out.json = std::string_view(reinterpret_cast<const char*>(v.message.data.data()), v.message.data.size());
  out.channel_id = v.message.channel_id;
  out.offset = v.chunk_offset;
  out.reader = reader_;
  // OWA times are int64 nanoseconds (MediaRef pts, event timestamps): larger log times would
  // turn negative downstream.
  if (out.log_time > static_cast<uint64_t>(INT64_MAX))
    throw DecodeError(out.context() + ": log_time " + std::to_string(out.log_time) +
                      " is above INT64_MAX (OWA times are int64 nanoseconds)");
  return true;
}

Reader::Cursor Reader::messages(const ReadFilter& f) {
  mcap::ReadOptions o;
  o.start_time = f.start_time;
  o.end_time = f.end_time;
  o.order = f.file_order ? mcap::ReadOrder::File
            : f.reverse  ? mcap::ReadOrder::ReverseLogTime
                         : mcap::ReadOrder::LogTime;
  if (!f.topics.empty() || !f.exclude.empty()) {
    std::vector<std::string> wanted = f.topics.empty() ? topic_names() : f.topics;
    for (const auto& t : wanted)
      if (std::find(f.exclude.begin(), f.exclude.end(), t) == f.exclude.end() &&
          std::find(o.topics.begin(), o.topics.end(), t) == o.topics.end())
        o.topics.push_back(t);
    // Only topics that exist: an empty list would mean "all topics" to the MCAP reader.
    std::vector<std::string> existing;
    auto names = topic_names();
    for (const auto& t : o.topics)
      if (std::find(names.begin(), names.end(), t) != names.end()) existing.push_back(t);
    if (existing.empty()) return Cursor(this, std::nullopt);
    o.topics = std::move(existing);
  }
  if (f.start_time >= f.end_time) return Cursor(this, std::nullopt);
  return Cursor(this, mcap_->messages(o));
}

void Reader::for_each(const ReadFilter& filter, const std::function<bool(const McapMessage&)>& f) {
  auto c = messages(filter);
  McapMessage m;
  while (c.next(m))
    if (!f(m)) break;
}

std::vector<mcap::Metadata> Reader::metadata() {
  std::vector<mcap::Metadata> out;
  for (const auto& idx : mcap_->metadata_indexes()) out.push_back(mcap_->read_metadata(idx));
  return out;
}

// ---------------------------------------------------------------------------

std::string format_utc_ms(uint64_t ns) {
  time_t secs = static_cast<time_t>(ns / 1000000000ULL);
  unsigned ms = static_cast<unsigned>((ns / 1000000ULL) % 1000);
  std::tm tm{};
  gmtime_r(&secs, &tm);
  char buf[64];
  std::snprintf(buf, sizeof buf, "%04d-%02d-%02d %02d:%02d:%02d.%03u", tm.tm_year + 1900, tm.tm_mon + 1, tm.tm_mday,
                tm.tm_hour, tm.tm_min, tm.tm_sec, ms);
  return buf;
}

std::string format_seconds(uint64_t ns) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.3fs", static_cast<double>(ns) / 1e9);
  return buf;
}

}  // namespace d2e::owa
