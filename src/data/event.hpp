// Plain desktop events, the input of the tokenizer and the FSL packer.
//
// These are deliberately independent of the OWA message library: a later stage converts
// OWAMcap messages (desktop/KeyboardEvent, desktop/RawMouseEvent, desktop/ScreenCaptured)
// into these structs. Timestamps are int64 nanoseconds (the MCAP log_time of the message).
//
// JSONL event format (written by `owl data events` into DIR/<split>/events.jsonl, see
// data/event_dataset.hpp; also accepted directly by `owl data fsl`): JSON Lines, one event per
// line, grouped into episodes by the "episode" field (any string; usually the path of the
// recording relative to a root directory):
//   {"episode":"a.mcap","topic":"keyboard","timestamp_ns":1700000000000000000,"vk":65,"event_type":"press"}
//   {"episode":"a.mcap","topic":"mouse/raw","timestamp_ns":...,"dx":-3,"dy":12,"button_flags":1,"button_data":0}
//   {"episode":"a.mcap","topic":"screen","timestamp_ns":...,"uri":"a.mkv","pts_ns":50000000}
// Aliases accepted for OWA field names: "timestamp" for "timestamp_ns", "last_x"/"last_y" for
// "dx"/"dy", and "media_ref":{"uri":..,"pts_ns":..} for "uri"/"pts_ns". Missing
// button_flags/button_data default to 0. Blank lines and lines starting with '#' are skipped.
#pragma once

#include <cstdint>
#include <iosfwd>
#include <string>
#include <string_view>
#include <vector>

namespace d2e {
class Progress;
}

namespace d2e::data {

enum class EventKind : uint8_t { Keyboard = 0, MouseRaw = 1, Screen = 2 };
inline constexpr int kEventKinds = 3;

// The topic name of each kind as in OWAMcap ("keyboard", "mouse/raw", "screen").
std::string_view topic_name(EventKind kind);
// Inverse of topic_name; returns false for any other topic.
bool kind_from_topic(std::string_view topic, EventKind& kind);

enum class KeyAction : uint8_t { Press = 0, Release = 1 };

struct Event {
  // 40 bytes: the fields of a kind first by size; vk (keyboard) and uri_index (screen) share their 4 bytes, as no
  // event has both (large datasets hold tens of millions of events).
  int64_t timestamp_ns = 0;
  // screen: the frame at pts_ns in the video Episode::uris[uri_index]
  int64_t pts_ns = 0;
  // mouse/raw (relative movement; RI_MOUSE_* flags; wheel delta, USHORT or signed)
  int32_t dx = 0, dy = 0;
  uint32_t button_flags = 0;
  int32_t button_data = 0;
  union {
    uint32_t vk = 0;     // keyboard
    uint32_t uri_index;  // screen
  };
  EventKind kind = EventKind::Keyboard;
  KeyAction action = KeyAction::Press;  // keyboard

  static Event keyboard(int64_t ts, uint32_t vk, KeyAction action) {
    Event e;
    e.kind = EventKind::Keyboard, e.timestamp_ns = ts, e.vk = vk, e.action = action;
    return e;
  }
  static Event mouse(int64_t ts, int32_t dx, int32_t dy, uint32_t flags = 0, int32_t data = 0) {
    Event e;
    e.kind = EventKind::MouseRaw, e.timestamp_ns = ts, e.dx = dx, e.dy = dy, e.button_flags = flags,
    e.button_data = data;
    return e;
  }
  static Event screen(int64_t ts, uint32_t uri_index, int64_t pts_ns) {
    Event e;
    e.kind = EventKind::Screen, e.timestamp_ns = ts, e.uri_index = uri_index, e.pts_ns = pts_ns;
    return e;
  }
  bool is_action() const { return kind != EventKind::Screen; }
  // Compares only the fields that matter for the event's kind.
  bool operator==(const Event& o) const;
};
static_assert(sizeof(Event) == 40, "Event's layout: see its first comment");

// Human-readable one-line form, for test failures and `owl data inspect`.
std::string to_string(const Event& e);
std::ostream& operator<<(std::ostream& os, const Event& e);

// A frame reference as stored in an FSL dataset.
struct Frame {
  std::string uri;
  int64_t pts_ns = 0;
  bool operator==(const Frame&) const = default;
};

// One episode (one recording): its events in timestamp order and the table of media uris
// that its screen events refer to.
struct Episode {
  std::string path;
  std::vector<Event> events;
  std::vector<std::string> uris;
  uint32_t intern_uri(std::string_view uri);  // index of uri in `uris`, adding it if new
};

// Reads the JSONL event format above. Episodes come back sorted by path, and the
// events of each episode stable-sorted by timestamp, so the result does not depend on how
// the lines were interleaved. Errors name the file and line number.
// `progress`, if given, advances by the bytes read. With threads > 1 a large regular file is read in
// that many chunks at once (split at line starts, merged in file order); the result, and the first
// error, are the same as with one thread.
std::vector<Episode> read_events_jsonl(const std::string& path, d2e::Progress* progress = nullptr,
                                       unsigned threads = 1);
std::vector<Episode> parse_events_jsonl(std::istream& in, const std::string& name, d2e::Progress* progress = nullptr);
// Writes episodes back in the same format (one line per event, episode after episode).
void write_events_jsonl(const std::vector<Episode>& episodes, std::ostream& out);
void write_episode_jsonl(const Episode& episode, std::ostream& out);  // one episode, without copying it

}  // namespace d2e::data
