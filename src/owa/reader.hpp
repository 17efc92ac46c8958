// OWAMcap reader: checks the profile ("owa"; a clear error otherwise unless
// allow_non_owa), parses the writer version from Header.library, exposes the
// summary (topics, counts, start/end/duration; computed by a scan for
// summary-less, recovered files) and yields messages of chosen topics in a
// [start, end) log-time range as raw JSON with lazy typed decoding.
//
// Decoding: a message decodes to a typed AnyMessage when its channel is "json",
// its schema "jsonschema" and the schema name a known (current or legacy) type.
// An unknown type yields std::nullopt (raw JSON stays available) with one warning
// per type. Invalid JSON or a payload that does not fit its type throws
// DecodeError naming file, channel, log time and file offset.
#pragma once

#include "mcap/errors.hpp"
#include "mcap/reader.hpp"
#include "owa/messages.hpp"

#include <functional>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

namespace d2e::owa {

struct ReaderOptions {
  bool allow_non_owa = false;                            // read files whose profile is not "owa"
  bool recover = false;                                  // read a damaged file up to its damage
  bool verify_crcs = mcap::read_defaults().verify_crcs;  // chunk and summary CRCs (see mcap::ReaderOptions)
  // Where the one-per-type warnings for unknown types go (default: stderr).
  std::function<void(const std::string&)> warn;
};

struct ReadFilter {
  std::vector<std::string> topics;                           // empty: all
  std::vector<std::string> exclude;                          // removed from topics
  uint64_t start_time = 0;                                   // inclusive
  uint64_t end_time = std::numeric_limits<uint64_t>::max();  // exclusive
  bool reverse = false;
  bool file_order = false;

  static ReadFilter only(std::vector<std::string> topics) {
    ReadFilter f;
    f.topics = std::move(topics);
    return f;
  }
  static ReadFilter excluding(std::vector<std::string> topics) {
    ReadFilter f;
    f.exclude = std::move(topics);
    return f;
  }
};

class Reader;

struct McapMessage {
  std::string_view topic;
  uint64_t log_time = 0;
  uint64_t publish_time = 0;
  std::string_view schema_name;    // as stored ("" for schemaless channels)
  const TypeInfo* type = nullptr;  // known type, or null
  std::string_view json;           // raw payload, valid until the cursor moves
  uint16_t channel_id = 0;
  uint64_t offset = 0;  // file offset of the chunk (or record) holding it
  const Reader* reader = nullptr;

  // Typed message, or nullopt for unknown types (after one warning per type).
  std::optional<AnyMessage> decode() const;
  // Typed decode to a known type; throws DecodeError if the message has another type.
  template <class T>
  T as() const {
    auto d = decode();
    if (!d || !std::holds_alternative<T>(*d)) throw_wrong_type(type_info(T::kType).name);
    return std::get<T>(*d);
  }
  // "file.mcap: channel 5 'keyboard' (desktop/KeyboardEvent), log_time 123, chunk at offset 456"
  std::string context() const;

 private:
  [[noreturn]] void throw_wrong_type(std::string_view wanted) const;
};

struct TopicInfo {
  std::string topic;
  std::string type;  // schema name
  uint16_t channel_id = 0;
  uint64_t count = 0;
};

struct Version {
  std::vector<int> parts;  // empty: unknown
  std::string text = "unknown";
  bool known() const { return !parts.empty(); }
  int compare(const Version& other) const;  // numeric, missing parts are 0
  static Version parse(std::string_view text);
};

class Reader {
 public:
  explicit Reader(const std::string& path, ReaderOptions options = {});
  ~Reader();

  const std::string& path() const { return path_; }
  const std::string& profile() const;
  const std::string& library() const;
  bool is_owa() const { return profile() == "owa"; }
  // Writer version from "mcap-owa-support X; mcap Y" (unknown when it does not match).
  const Version& file_version() const { return file_version_; }
  const std::string& mcap_version() const { return mcap_version_; }
  bool has_summary() const;

  std::vector<TopicInfo> topics() const;  // in channel id order
  std::vector<std::string> topic_names() const;
  std::vector<std::string> schema_names() const;
  uint64_t message_count() const;
  uint64_t start_time() const;  // 0 if empty
  uint64_t end_time() const;
  uint64_t duration() const { return end_time() - start_time(); }

  // Messages in log-time order (or reverse / file order).
  class Cursor {
   public:
    bool next(McapMessage& out);
    Cursor(Cursor&&) noexcept;
    Cursor& operator=(Cursor&&) noexcept;
    ~Cursor();

   private:
    friend class Reader;
    Cursor(const Reader* r, std::optional<mcap::MessageCursor> c);
    const Reader* reader_;
    std::optional<mcap::MessageCursor> cursor_;
  };
  Cursor messages(const ReadFilter& filter = {});
  void for_each(const ReadFilter& filter, const std::function<bool(const McapMessage&)>& f);

  std::vector<mcap::Metadata> metadata();

  mcap::Reader& mcap() { return *mcap_; }
  const mcap::Reader& mcap() const { return *mcap_; }

  // Internal: warn once per unknown type name.
  void warn_unknown_type(std::string_view name) const;

 private:
  std::string path_;
  ReaderOptions options_;
  std::unique_ptr<mcap::Reader> mcap_;
  Version file_version_;
  std::string mcap_version_ = "unknown";
  std::vector<const TypeInfo*> channel_types_;  // by channel id
  mutable std::set<std::string, std::less<>> warned_;
  friend class Cursor;
};

// Strings for times: "2025-06-27 09:49:52.294" (UTC, ms) and "3.781s".
std::string format_utc_ms(uint64_t ns);
std::string format_seconds(uint64_t ns);

}  // namespace d2e::owa
