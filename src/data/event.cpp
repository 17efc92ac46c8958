#include "data/event.hpp"

#include "data/errors.hpp"
#include "util/progress.hpp"

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <sys/stat.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstring>
#ifdef __SSE2__
#include <emmintrin.h>
#endif
#include <fcntl.h>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <ostream>
#include <thread>
#include <unistd.h>
#include <unordered_map>

namespace d2e::data {

std::string_view topic_name(EventKind kind) {
  switch (kind) {
    case EventKind::Keyboard: return "keyboard";
    case EventKind::MouseRaw: return "mouse/raw";
    case EventKind::Screen: return "screen";
  }
  return "?";
}

bool kind_from_topic(std::string_view topic, EventKind& kind) {
  // By length, then a memcmp of constant size (inlined; this runs for every JSONL line).
  switch (topic.size()) {
    case 8:
      if (std::memcmp(topic.data(), "keyboard", 8) == 0) return kind = EventKind::Keyboard, true;
      break;
    case 9:
      if (std::memcmp(topic.data(), "mouse/raw", 9) == 0) return kind = EventKind::MouseRaw, true;
      break;
    case 6:
      if (std::memcmp(topic.data(), "screen", 6) == 0) return kind = EventKind::Screen, true;
      break;
  }
  return false;
}

bool Event::operator==(const Event& o) const {
  if (kind != o.kind || timestamp_ns != o.timestamp_ns) return false;
  switch (kind) {
    case EventKind::Keyboard: return vk == o.vk && action == o.action;
    case EventKind::MouseRaw:
      return dx == o.dx && dy == o.dy && button_flags == o.button_flags && button_data == o.button_data;
    case EventKind::Screen: return uri_index == o.uri_index && pts_ns == o.pts_ns;
  }
  return false;
}

std::string to_string(const Event& e) {
  switch (e.kind) {
    case EventKind::Keyboard:
      return fmt::format("keyboard t={} vk={} {}", e.timestamp_ns, e.vk,
                         e.action == KeyAction::Press ? "press" : "release");
    case EventKind::MouseRaw:
      return fmt::format("mouse/raw t={} dx={} dy={} flags=0x{:03x} data={}", e.timestamp_ns, e.dx, e.dy,
                         e.button_flags, e.button_data);
    case EventKind::Screen: return fmt::format("screen t={} uri#{} pts={}", e.timestamp_ns, e.uri_index, e.pts_ns);
  }
  return "?";
}

std::ostream& operator<<(std::ostream& os, const Event& e) { return os << to_string(e); }

uint32_t Episode::intern_uri(std::string_view uri) {
  for (size_t i = uris.size(); i-- > 0;)
    if (uris[i] == uri) return static_cast<uint32_t>(i);
  uris.emplace_back(uri);
  return static_cast<uint32_t>(uris.size() - 1);
}

namespace {

using nlohmann::json;

const json* field(const json& j, const char* name, const char* alias = nullptr) {
  auto it = j.find(name);
  if (it != j.end()) return &*it;
  if (alias) {
    it = j.find(alias);
    if (it != j.end()) return &*it;
  }
  return nullptr;
}

template <class T>
T get_int(const json& j, const char* name, const char* alias, bool required, T def, const std::string& where) {
  const json* v = field(j, name, alias);
  if (!v) {
    if (required) throw InvalidInputError(fmt::format("{}: missing integer field \"{}\"", where, name));
    return def;
  }
  if (!v->is_number_integer())
    throw InvalidInputError(fmt::format("{}: field \"{}\" must be an integer, got {}", where, name, v->dump()));
  if (v->is_number_unsigned()) {
    auto u = v->get<uint64_t>();
    if (u > static_cast<uint64_t>(std::numeric_limits<T>::max()))
      throw InvalidInputError(fmt::format("{}: field \"{}\" = {} is out of range", where, name, u));
    return static_cast<T>(u);
  }
  auto s = v->get<int64_t>();
  if (s < static_cast<int64_t>(std::numeric_limits<T>::min()) ||
      s > static_cast<int64_t>(std::numeric_limits<T>::max()))
    throw InvalidInputError(fmt::format("{}: field \"{}\" = {} is out of range", where, name, s));
  return static_cast<T>(s);
}

}  // namespace

namespace {

// Fast path for the common line shape: a flat object whose values are integers or plain ASCII
// strings (no escapes), every known key at most once. Returns false for anything else (other
// value types, escapes, non-ASCII text, duplicates, missing or invalid fields, malformed JSON),
// and the line then goes through the general parser, which accepts or rejects it with its
// message; so the fast path changes speed only, never results or errors.
struct FastFields {
  enum Key : unsigned {
    kEpisode,
    kEpisodePath,
    kTopic,
    kTimestampNs,
    kTimestamp,
    kVk,
    kEventType,
    kDx,
    kLastX,
    kDy,
    kLastY,
    kButtonFlags,
    kButtonData,
    kUri,
    kPtsNs,
    kMediaRef,
    kNumKeys
  };
  // Only `seen` and `is_int` are initialized: a value is read only when its bit is set (zeroing the
  // arrays for every line cost a tenth of the parse).
  unsigned seen = 0, is_int = 0;
  const char* str_data[kNumKeys];
  size_t str_size[kNumKeys];
  int64_t num[kNumKeys];
  std::string_view str(unsigned k) const { return {str_data[k], str_size[k]}; }
};

// k equals the literal (whose length the caller has checked): a memcmp of constant size, inlined.
template <size_t N>
inline bool same(std::string_view k, const char (&lit)[N]) {
  return std::memcmp(k.data(), lit, N - 1) == 0;
}

inline const char* skip_ws(const char* p, const char* end) {
  while (p < end && (*p == ' ' || *p == '\t' || *p == '\r' || *p == '\n')) ++p;
  return p;
}

// A plain string starting after its opening quote; false if it has escapes, control or non-ASCII bytes.
inline bool plain_string(const char*& p, const char* end, std::string_view& out) {
  const char* b = p;
#ifdef __SSE2__
  // 16 bytes at a time (never past the line's end): the first quote, backslash, control or non-ASCII
  // byte decides, as in the byte loop below. Scanning strings was most of the parse.
  const __m128i quote = _mm_set1_epi8('"'), backslash = _mm_set1_epi8('\\'), space = _mm_set1_epi8(0x20);
  while (end - p >= 16) {
    const __m128i v = _mm_loadu_si128(reinterpret_cast<const __m128i*>(p));
    // signed bytes: < 0x20 holds both the control bytes and every byte >= 0x80
    const __m128i stop = _mm_or_si128(_mm_or_si128(_mm_cmpeq_epi8(v, quote), _mm_cmpeq_epi8(v, backslash)),
                                      _mm_cmplt_epi8(v, space));
    if (const unsigned m = static_cast<unsigned>(_mm_movemask_epi8(stop))) {
      const char* hit = p + __builtin_ctz(m);
      if (*hit != '"') return false;
      out = {b, static_cast<size_t>(hit - b)};
      p = hit + 1;
      return true;
    }
    p += 16;
  }
#endif
  while (p < end) {
    auto c = static_cast<unsigned char>(*p);
    if (c == '"') {
      out = {b, static_cast<size_t>(p - b)};
      ++p;
      return true;
    }
    if (c == '\\' || c < 0x20 || c >= 0x80) return false;
    ++p;
  }
  return false;
}

// A JSON integer (no fraction or exponent) that fits int64.
inline bool plain_int(const char*& p, const char* end, int64_t& out) {
  bool neg = false;
  if (p < end && *p == '-') neg = true, ++p;
  if (p >= end || *p < '0' || *p > '9') return false;
  if (*p == '0' && p + 1 < end && p[1] >= '0' && p[1] <= '9') return false;  // leading zero: invalid JSON
  uint64_t v = 0;
  const char* b = p;
  while (p < end && *p >= '0' && *p <= '9') {
    if (p - b >= 19) return false;  // may not fit; the general parser decides
    v = v * 10 + static_cast<uint64_t>(*p - '0');
    ++p;
  }
  if (p < end && (*p == '.' || *p == 'e' || *p == 'E')) return false;
  if (v > static_cast<uint64_t>(std::numeric_limits<int64_t>::max())) return false;
  out = neg ? -static_cast<int64_t>(v) : static_cast<int64_t>(v);
  return true;
}

inline int key_index(std::string_view k) {
  switch (k.size()) {
    case 2:
      if (same(k, "vk")) return FastFields::kVk;
      if (same(k, "dx")) return FastFields::kDx;
      if (same(k, "dy")) return FastFields::kDy;
      break;
    case 3:
      if (same(k, "uri")) return FastFields::kUri;
      break;
    case 5:
      if (same(k, "topic")) return FastFields::kTopic;
      break;
    case 6:
      if (same(k, "pts_ns")) return FastFields::kPtsNs;
      if (same(k, "last_x")) return FastFields::kLastX;
      if (same(k, "last_y")) return FastFields::kLastY;
      break;
    case 7:
      if (same(k, "episode")) return FastFields::kEpisode;
      break;
    case 9:
      if (same(k, "timestamp")) return FastFields::kTimestamp;
      if (same(k, "media_ref")) return FastFields::kMediaRef;
      break;
    case 10:
      if (same(k, "event_type")) return FastFields::kEventType;
      break;
    case 11:
      if (same(k, "button_data")) return FastFields::kButtonData;
      break;
    case 12:
      if (same(k, "timestamp_ns")) return FastFields::kTimestampNs;
      if (same(k, "episode_path")) return FastFields::kEpisodePath;
      if (same(k, "button_flags")) return FastFields::kButtonFlags;
      break;
  }
  return -1;
}

bool fast_fields(std::string_view line, FastFields& f) {
  const char* p = line.data();
  const char* end = p + line.size();
  p = skip_ws(p, end);
  if (p >= end || *p != '{') return false;
  p = skip_ws(p + 1, end);
  if (p < end && *p == '}') return false;  // empty object: let the general parser report what is missing
  for (;;) {
    if (p >= end || *p != '"') return false;
    ++p;
    std::string_view key;
    if (!plain_string(p, end, key)) return false;
    p = skip_ws(p, end);
    if (p >= end || *p != ':') return false;
    p = skip_ws(p + 1, end);
    if (p >= end) return false;
    int k = key_index(key);
    if (k >= 0 && (f.seen >> k & 1u)) return false;  // duplicate key
    if (*p == '"') {
      ++p;
      std::string_view v;
      if (!plain_string(p, end, v)) return false;
      if (k >= 0) f.str_data[k] = v.data(), f.str_size[k] = v.size(), f.seen |= 1u << k;
    } else {
      int64_t v;
      if (!plain_int(p, end, v)) return false;
      if (k >= 0) f.num[k] = v, f.seen |= 1u << k, f.is_int |= 1u << k;
    }
    p = skip_ws(p, end);
    if (p >= end) return false;
    if (*p == ',') {
      p = skip_ws(p + 1, end);
      continue;
    }
    if (*p != '}') return false;
    p = skip_ws(p + 1, end);
    return p == end;
  }
}

class JsonlEventParser {
 public:
  explicit JsonlEventParser(const std::string& name) : name_(name) {}

  void line(std::string_view l, size_t lineno) {
    auto first = l.find_first_not_of(" \t\r");
    if (first == std::string_view::npos || l[first] == '#') return;
    if (!fast_line(l)) slow_line(l, lineno);
  }

  std::vector<Episode> finish() { return sorted_episodes(std::move(by_path_)); }

  // The episodes read so far, by path (for merging the parsers of several chunks of one file).
  std::map<std::string, Episode> take_episodes() { return std::move(by_path_); }

  // Episodes sorted by path, each one's events stable-sorted by timestamp.
  static std::vector<Episode> sorted_episodes(std::map<std::string, Episode> by_path) {
    std::vector<Episode> out;
    out.reserve(by_path.size());
    for (auto& [path, ep] : by_path) {
      ep.path = path;
      auto by_ts = [](const Event& a, const Event& b) { return a.timestamp_ns < b.timestamp_ns; };
      if (!std::is_sorted(ep.events.begin(), ep.events.end(), by_ts))
        std::stable_sort(ep.events.begin(), ep.events.end(), by_ts);
      out.push_back(std::move(ep));
    }
    return out;
  }

 private:
  struct EpisodeState {
    Episode* episode = nullptr;
    std::unordered_map<std::string, uint32_t>* uri_ids = nullptr;
    std::string last_uri;
    uint32_t last_uri_index = 0;
    bool has_last_uri = false;
  };

  EpisodeState& episode(std::string_view path) {
    if (has_current_ && current_path_ == path) return current_;
    std::string key(path);
    current_.episode = &by_path_[key];
    current_.uri_ids = &uri_ids_[key];
    current_.has_last_uri = false;
    current_path_ = std::move(key);
    has_current_ = true;
    return current_;
  }

  uint32_t uri_index(EpisodeState& st, std::string_view uri) {
    if (st.has_last_uri && st.last_uri == uri) return st.last_uri_index;
    auto [it, added] = st.uri_ids->emplace(std::string(uri), static_cast<uint32_t>(st.episode->uris.size()));
    if (added) st.episode->uris.push_back(it->first);
    st.last_uri = it->first;
    st.last_uri_index = it->second;
    st.has_last_uri = true;
    return it->second;
  }

  template <class T>
  static bool fits(int64_t v) {
    return v >= static_cast<int64_t>(std::numeric_limits<T>::min()) &&
           (v < 0 || static_cast<uint64_t>(v) <= static_cast<uint64_t>(std::numeric_limits<T>::max()));
  }
  // An integer field (or its alias), required or defaulted; false if the general parser must decide.
  template <class T>
  static bool int_field(const FastFields& f, unsigned k, int alias, bool required, T& out) {
    unsigned use = k;
    if (!(f.seen >> k & 1u)) {
      if (alias >= 0 && (f.seen >> alias & 1u)) {
        use = static_cast<unsigned>(alias);
      } else {
        if (required) return false;
        out = 0;
        return true;
      }
    }
    if (!(f.is_int >> use & 1u) || !fits<T>(f.num[use])) return false;
    out = static_cast<T>(f.num[use]);
    return true;
  }
  static bool str_field(const FastFields& f, unsigned k, int alias, std::string_view& out) {
    unsigned use = k;
    if (!(f.seen >> k & 1u)) {
      if (alias < 0 || !(f.seen >> alias & 1u)) return false;
      use = static_cast<unsigned>(alias);
    }
    if (f.is_int >> use & 1u) return false;
    out = f.str(use);
    return true;
  }

  bool fast_line(std::string_view l) {
    FastFields f;
    if (!fast_fields(l, f)) return false;
    using F = FastFields;
    std::string_view ep, topic;
    if (!str_field(f, F::kEpisode, F::kEpisodePath, ep) || !str_field(f, F::kTopic, -1, topic)) return false;
    EventKind kind;
    if (!kind_from_topic(topic, kind)) return false;
    Event e;
    e.kind = kind;
    if (!int_field<int64_t>(f, F::kTimestampNs, F::kTimestamp, true, e.timestamp_ns)) return false;
    switch (kind) {
      case EventKind::Keyboard: {
        std::string_view t;
        if (!int_field<uint32_t>(f, F::kVk, -1, true, e.vk) || !str_field(f, F::kEventType, -1, t)) return false;
        if (t.size() == 5 && same(t, "press")) e.action = KeyAction::Press;
        else if (t.size() == 7 && same(t, "release")) e.action = KeyAction::Release;
        else return false;
        break;
      }
      case EventKind::MouseRaw:
        if (!int_field<int32_t>(f, F::kDx, F::kLastX, true, e.dx) ||
            !int_field<int32_t>(f, F::kDy, F::kLastY, true, e.dy) ||
            !int_field<uint32_t>(f, F::kButtonFlags, -1, false, e.button_flags) ||
            !int_field<int32_t>(f, F::kButtonData, -1, false, e.button_data))
          return false;
        break;
      case EventKind::Screen: {
        if (f.seen >> F::kMediaRef & 1u)
          return false;  // (a string media_ref is ignored; leave it to the general parser)
        std::string_view uri;
        if (!str_field(f, F::kUri, -1, uri) || !int_field<int64_t>(f, F::kPtsNs, -1, true, e.pts_ns)) return false;
        EpisodeState& st = episode(ep);
        e.uri_index = uri_index(st, uri);
        st.episode->events.push_back(e);
        return true;
      }
    }
    episode(ep).episode->events.push_back(e);
    return true;
  }

  void slow_line(std::string_view l, size_t lineno) {
    std::string where = fmt::format("{}:{}", name_, lineno);
    json j;
    try {
      j = json::parse(l);
    } catch (const json::parse_error& e) {
      throw InvalidInputError(fmt::format("{}: not valid JSON ({})", where, e.what()));
    }
    if (!j.is_object()) throw InvalidInputError(where + ": expected a JSON object per line");
    const json* ep = field(j, "episode", "episode_path");
    const json* topic = field(j, "topic");
    if (!ep || !ep->is_string()) throw InvalidInputError(where + ": missing string field \"episode\"");
    if (!topic || !topic->is_string()) throw InvalidInputError(where + ": missing string field \"topic\"");
    EventKind kind;
    if (!kind_from_topic(topic->get<std::string>(), kind))
      throw InvalidInputError(
          fmt::format("{}: unsupported topic {} (expected keyboard, mouse/raw or screen)", where, topic->dump()));
    const std::string& ep_path = ep->get_ref<const std::string&>();
    Event e;
    e.kind = kind;
    e.timestamp_ns = get_int<int64_t>(j, "timestamp_ns", "timestamp", true, 0, where);
    switch (kind) {
      case EventKind::Keyboard: {
        e.vk = get_int<uint32_t>(j, "vk", nullptr, true, 0, where);
        const json* t = field(j, "event_type");
        if (!t || !t->is_string() || (*t != "press" && *t != "release"))
          throw InvalidInputError(where + ": keyboard field \"event_type\" must be \"press\" or \"release\"");
        e.action = *t == "press" ? KeyAction::Press : KeyAction::Release;
        break;
      }
      case EventKind::MouseRaw:
        e.dx = get_int<int32_t>(j, "dx", "last_x", true, 0, where);
        e.dy = get_int<int32_t>(j, "dy", "last_y", true, 0, where);
        e.button_flags = get_int<uint32_t>(j, "button_flags", nullptr, false, 0, where);
        e.button_data = get_int<int32_t>(j, "button_data", nullptr, false, 0, where);
        break;
      case EventKind::Screen: {
        const json* src = &j;
        if (const json* m = field(j, "media_ref"); m && m->is_object()) src = m;
        const json* uri = field(*src, "uri");
        if (!uri || !uri->is_string()) throw InvalidInputError(where + ": screen event needs a string \"uri\"");
        e.pts_ns = get_int<int64_t>(*src, "pts_ns", nullptr, true, 0, where);
        EpisodeState& st = episode(ep_path);
        e.uri_index = uri_index(st, uri->get_ref<const std::string&>());
        st.episode->events.push_back(e);
        return;
      }
    }
    episode(ep_path).episode->events.push_back(e);
  }

  const std::string& name_;
  std::map<std::string, Episode> by_path_;
  std::map<std::string, std::unordered_map<std::string, uint32_t>> uri_ids_;  // per episode: uri -> index
  EpisodeState current_;
  std::string current_path_;
  bool has_current_ = false;
};

// Feeds `parser` the lines of what `read` delivers (read(buf, n) returns bytes read, 0 at the
// end), in blocks of a few MiB, numbering them from first_line + 1; on_bytes(n) is called with the
// bytes consumed so far after each block. Returns the number of lines.
template <class Read, class OnBytes>
size_t parse_lines(JsonlEventParser& parser, Read&& read, OnBytes&& on_bytes, size_t first_line = 0) {
  constexpr size_t kBlock = 4 << 20;
  std::vector<char> buf(kBlock);
  size_t have = 0, lineno = first_line;
  uint64_t bytes = 0;
  for (;;) {
    if (have == buf.size()) buf.resize(buf.size() * 2);  // a line longer than the buffer
    size_t got = read(buf.data() + have, buf.size() - have);
    bool eof = got == 0;
    have += got;
    size_t pos = 0;
    for (;;) {
      const char* nl = static_cast<const char*>(std::memchr(buf.data() + pos, '\n', have - pos));
      if (!nl) break;
      size_t len = static_cast<size_t>(nl - (buf.data() + pos));
      parser.line({buf.data() + pos, len}, ++lineno);
      pos += len + 1;
      bytes += len + 1;
    }
    if (eof) {
      if (pos < have) {
        parser.line({buf.data() + pos, have - pos}, ++lineno);
        bytes += have - pos;
      }
      on_bytes(bytes);
      break;
    }
    on_bytes(bytes);
    std::memmove(buf.data(), buf.data() + pos, have - pos);
    have -= pos;
  }
  return lineno - first_line;
}

// Reads up to n bytes at offset off of fd, stopping at `end` (EINTR retried).
size_t pread_some(int fd, const std::string& path, char* p, size_t n, uint64_t off, uint64_t end) {
  if (off >= end) return 0;
  n = static_cast<size_t>(std::min<uint64_t>(n, end - off));
  for (;;) {
    ssize_t r = ::pread(fd, p, n, static_cast<off_t>(off));
    if (r >= 0) return static_cast<size_t>(r);
    if (errno != EINTR) throw InvalidInputError(fmt::format("{}: read error ({})", path, std::strerror(errno)));
  }
}

// The offset just after the first newline at or after `from` (size if there is none).
uint64_t next_line_start(int fd, const std::string& path, uint64_t from, uint64_t size) {
  char buf[1 << 16];
  while (from < size) {
    size_t got = pread_some(fd, path, buf, sizeof buf, from, size);
    if (got == 0) return size;
    if (const void* nl = std::memchr(buf, '\n', got))
      return from + static_cast<uint64_t>(static_cast<const char*>(nl) - buf) + 1;
    from += got;
  }
  return size;
}

// The events of several parsers of consecutive chunks of one file, as one parser of the whole file
// would have read them: per episode, chunk after chunk (file order), uris in order of first use.
std::vector<Episode> merge_chunks(std::vector<JsonlEventParser>& parsers) {
  std::map<std::string, Episode> merged;
  for (auto& parser : parsers) {
    for (auto& [path, ep] : parser.take_episodes()) {
      auto [it, added] = merged.try_emplace(path);
      Episode& dst = it->second;
      if (added) {
        dst = std::move(ep);
        continue;
      }
      std::vector<uint32_t> remap(ep.uris.size());
      for (size_t i = 0; i < ep.uris.size(); ++i) remap[i] = dst.intern_uri(ep.uris[i]);
      for (auto& e : ep.events)
        if (e.kind == EventKind::Screen) e.uri_index = remap[e.uri_index];
      dst.events.insert(dst.events.end(), ep.events.begin(), ep.events.end());
    }
  }
  return JsonlEventParser::sorted_episodes(std::move(merged));
}

}  // namespace

std::vector<Episode> parse_events_jsonl(std::istream& in, const std::string& name, d2e::Progress* progress) {
  JsonlEventParser parser(name);
  parse_lines(
      parser,
      [&](char* p, size_t n) -> size_t {
        in.read(p, static_cast<std::streamsize>(n));
        return static_cast<size_t>(in.gcount());
      },
      [&](uint64_t bytes) {
        if (progress) progress->update(bytes);
      });
  if (in.bad()) throw InvalidInputError(name + ": read error");
  return parser.finish();
}

std::vector<Episode> read_events_jsonl(const std::string& path, d2e::Progress* progress, unsigned threads) {
  int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw InvalidInputError(path + ": cannot open for reading");
  struct Closer {
    int fd;
    ~Closer() { ::close(fd); }
  } closer{fd};
  struct stat st {};
  if (::fstat(fd, &st) == 0 && S_ISDIR(st.st_mode))
    throw InvalidInputError(path + ": cannot open for reading (a directory)");
  if (progress && S_ISREG(st.st_mode)) progress->set_total(static_cast<uint64_t>(st.st_size));
#ifdef POSIX_FADV_SEQUENTIAL
  ::posix_fadvise(fd, 0, 0, POSIX_FADV_SEQUENTIAL);
#endif
  // A regular file of more than a few blocks is read in `threads` chunks that start at line starts,
  // one parser each, merged in file order: the result is the one of a single parser.
  constexpr uint64_t kMinChunk = 8 << 20;
  const uint64_t size = S_ISREG(st.st_mode) ? static_cast<uint64_t>(st.st_size) : 0;
  unsigned chunks = static_cast<unsigned>(std::clamp<uint64_t>(size / kMinChunk, 1, std::max(1u, threads)));
  auto report = [&](uint64_t bytes) {
    if (progress) progress->update(bytes);
  };
  if (chunks == 1) {  // also pipes and other streams, read to their end
    JsonlEventParser parser(path);
    parse_lines(
        parser,
        [&](char* p, size_t n) -> size_t {
          for (;;) {
            ssize_t r = ::read(fd, p, n);
            if (r >= 0) return static_cast<size_t>(r);
            if (errno != EINTR) throw InvalidInputError(fmt::format("{}: read error ({})", path, std::strerror(errno)));
          }
        },
        report);
    return parser.finish();
  }
  std::vector<uint64_t> start(chunks + 1, size);
  start[0] = 0;
  for (unsigned c = 1; c < chunks; ++c)
    start[c] = std::max(start[c - 1], next_line_start(fd, path, size * c / chunks - 1, size));
  // Feeds `parser` chunk c's lines, numbered from first_line + 1.
  auto parse_chunk_into = [&](JsonlEventParser& parser, unsigned c, size_t first_line, auto&& on_bytes) {
    uint64_t off = start[c];
    return parse_lines(
        parser,
        [&](char* p, size_t n) -> size_t {
          size_t got = pread_some(fd, path, p, n, off, start[c + 1]);
          off += got;
          return got;
        },
        on_bytes, first_line);
  };
  std::vector<JsonlEventParser> parsers;
  parsers.reserve(chunks);
  for (unsigned c = 0; c < chunks; ++c) parsers.emplace_back(path);
  std::vector<size_t> lines(chunks, 0);
  std::vector<std::exception_ptr> errors(chunks);
  std::atomic<uint64_t> done{0};
  auto parse_chunk = [&](unsigned c) {
    try {
      uint64_t reported = 0;
      lines[c] = parse_chunk_into(parsers[c], c, 0, [&](uint64_t bytes) {
        uint64_t all = done.fetch_add(bytes - reported) + (bytes - reported);
        reported = bytes;
        if (c == 0) report(all);  // Progress is not thread-safe: chunk 0 draws
      });
    } catch (...) {
      errors[c] = std::current_exception();
    }
  };
  std::vector<std::thread> pool;
  for (unsigned c = 1; c < chunks; ++c) pool.emplace_back(parse_chunk, c);
  parse_chunk(0);
  for (auto& t : pool) t.join();
  report(done.load());
  for (unsigned c = 0; c < chunks; ++c) {
    if (!errors[c]) continue;
    // The first bad chunk: the chunks before it were read whole, so its line numbers are known now;
    // read it again alone for the error a single parser gives (name:line: what).
    size_t first_line = 0;
    for (unsigned k = 0; k < c; ++k) first_line += lines[k];
    JsonlEventParser again(path);
    parse_chunk_into(again, c, first_line, [](uint64_t) {});
    std::rethrow_exception(errors[c]);  // (not reached for a parse error: the line above throws it)
  }
  return merge_chunks(parsers);
}

namespace {

// Formats events into one buffer, handed to the stream in large blocks.
class JsonlEventWriter {
 public:
  explicit JsonlEventWriter(std::ostream& out) : out_(out) { buf_.reserve(1 << 20); }
  ~JsonlEventWriter() { flush(); }
  void episode(const Episode& ep) {
    std::string epj = json(ep.path).dump();
    uris_.clear();
    for (const auto& u : ep.uris) uris_.push_back(json(u).dump());
    std::string head = "{\"episode\":" + epj + ",\"topic\":\"";
    for (const auto& e : ep.events) {
      // Hand-assembled (fmt::format_to per line costs more than the rest of the conversion).
      put(head);
      switch (e.kind) {
        case EventKind::Keyboard:
          put("keyboard\",\"timestamp_ns\":");
          num(e.timestamp_ns);
          put(",\"vk\":");
          num(e.vk);
          put(e.action == KeyAction::Press ? ",\"event_type\":\"press\"}\n" : ",\"event_type\":\"release\"}\n");
          break;
        case EventKind::MouseRaw:
          put("mouse/raw\",\"timestamp_ns\":");
          num(e.timestamp_ns);
          put(",\"dx\":");
          num(e.dx);
          put(",\"dy\":");
          num(e.dy);
          put(",\"button_flags\":");
          num(e.button_flags);
          put(",\"button_data\":");
          num(e.button_data);
          put("}\n");
          break;
        case EventKind::Screen:
          put("screen\",\"timestamp_ns\":");
          num(e.timestamp_ns);
          put(",\"uri\":");
          put(uris_.at(e.uri_index));
          put(",\"pts_ns\":");
          num(e.pts_ns);
          put("}\n");
          break;
      }
      if (buf_.size() >= (1 << 20)) flush();
    }
  }
  void flush() {
    out_.write(buf_.data(), static_cast<std::streamsize>(buf_.size()));
    buf_.clear();
  }

 private:
  void put(std::string_view s) { buf_.append(s.data(), s.data() + s.size()); }
  template <class T>
  void num(T v) {
    fmt::format_int f(v);
    buf_.append(f.data(), f.data() + f.size());
  }
  std::ostream& out_;
  fmt::memory_buffer buf_;
  std::vector<std::string> uris_;
};

}  // namespace

void write_events_jsonl(const std::vector<Episode>& episodes, std::ostream& out) {
  JsonlEventWriter w(out);
  for (const auto& ep : episodes) w.episode(ep);
}

void write_episode_jsonl(const Episode& episode, std::ostream& out) {
  JsonlEventWriter w(out);
  w.episode(episode);
}

}  // namespace d2e::data
