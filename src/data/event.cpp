#include "data/event.hpp"

#include "data/errors.hpp"
#include "util/progress.hpp"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <ostream>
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
  if (topic == "keyboard") return kind = EventKind::Keyboard, true;
  if (topic == "mouse/raw") return kind = EventKind::MouseRaw, true;
  if (topic == "screen") return kind = EventKind::Screen, true;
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
    case EventKind::Screen:
      return fmt::format("screen t={} uri#{} pts={}", e.timestamp_ns, e.uri_index, e.pts_ns);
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
  if (s < static_cast<int64_t>(std::numeric_limits<T>::min()) || s > static_cast<int64_t>(std::numeric_limits<T>::max()))
    throw InvalidInputError(fmt::format("{}: field \"{}\" = {} is out of range", where, name, s));
  return static_cast<T>(s);
}

}  // namespace

std::vector<Episode> parse_events_jsonl(std::istream& in, const std::string& name, d2e::Progress* progress) {
  std::map<std::string, Episode> by_path;
  std::map<std::string, std::unordered_map<std::string, uint32_t>> uri_ids;  // per episode: uri -> index
  std::string line;
  size_t lineno = 0;
  uint64_t bytes = 0;
  while (std::getline(in, line)) {
    ++lineno;
    bytes += line.size() + 1;
    if (progress && (lineno & 0xFFF) == 0) progress->update(bytes);
    auto first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    std::string where = fmt::format("{}:{}", name, lineno);
    json j;
    try {
      j = json::parse(line);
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
      throw InvalidInputError(fmt::format("{}: unsupported topic {} (expected keyboard, mouse/raw or screen)", where,
                                          topic->dump()));
    auto& episode = by_path[ep->get<std::string>()];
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
        auto& ids = uri_ids[ep->get<std::string>()];
        auto [it, added] = ids.emplace(uri->get<std::string>(), static_cast<uint32_t>(episode.uris.size()));
        if (added) episode.uris.push_back(it->first);
        e.uri_index = it->second;
        break;
      }
    }
    episode.events.push_back(e);
  }
  if (in.bad()) throw InvalidInputError(name + ": read error");
  if (progress) progress->update(bytes);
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

std::vector<Episode> read_events_jsonl(const std::string& path, d2e::Progress* progress) {
  std::ifstream in(path);
  if (!in) throw InvalidInputError(path + ": cannot open for reading");
  if (progress) {
    std::error_code ec;
    auto size = std::filesystem::file_size(path, ec);
    if (!ec) progress->set_total(size);
  }
  return parse_events_jsonl(in, path, progress);
}

void write_events_jsonl(const std::vector<Episode>& episodes, std::ostream& out) {
  for (const auto& ep : episodes) {
    std::string epj = json(ep.path).dump();
    for (const auto& e : ep.events) {
      switch (e.kind) {
        case EventKind::Keyboard:
          out << fmt::format("{{\"episode\":{},\"topic\":\"keyboard\",\"timestamp_ns\":{},\"vk\":{},\"event_type\":\"{}\"}}\n",
                             epj, e.timestamp_ns, e.vk, e.action == KeyAction::Press ? "press" : "release");
          break;
        case EventKind::MouseRaw:
          out << fmt::format(
              "{{\"episode\":{},\"topic\":\"mouse/raw\",\"timestamp_ns\":{},\"dx\":{},\"dy\":{},\"button_flags\":{},"
              "\"button_data\":{}}}\n",
              epj, e.timestamp_ns, e.dx, e.dy, e.button_flags, e.button_data);
          break;
        case EventKind::Screen:
          out << fmt::format("{{\"episode\":{},\"topic\":\"screen\",\"timestamp_ns\":{},\"uri\":{},\"pts_ns\":{}}}\n", epj,
                             e.timestamp_ns, json(ep.uris.at(e.uri_index)).dump(), e.pts_ns);
          break;
      }
    }
  }
}

}  // namespace d2e::data
