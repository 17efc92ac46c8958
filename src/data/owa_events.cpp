#include "data/owa_events.hpp"

#include "data/errors.hpp"
#include "media/video_reader.hpp"
#include "owa/media_ref.hpp"
#include "owa/reader.hpp"
#include "util/time.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <optional>

namespace d2e::data {

namespace {

using Intervals = std::vector<std::pair<int64_t, int64_t>>;

// Closed activity intervals of a time series: a gap > threshold ends one; a lone event has none.
Intervals activity(const std::vector<int64_t>& ts, int64_t threshold) {
  Intervals out;
  if (ts.empty()) return out;
  int64_t start = ts[0], last = ts[0];
  for (size_t i = 1; i < ts.size(); ++i) {
    if (ts[i] - last > threshold) {
      if (start < last) out.push_back({start, last});
      start = ts[i];
    }
    last = ts[i];
  }
  if (start < last) out.push_back({start, last});
  return out;
}

Intervals intersect(const Intervals& a, const Intervals& b) {
  Intervals out;
  size_t i = 0, j = 0;
  while (i < a.size() && j < b.size()) {
    int64_t s = std::max(a[i].first, b[j].first), e = std::min(a[i].second, b[j].second);
    if (s < e) out.push_back({s, e});
    (a[i].second < b[j].second) ? ++i : ++j;
  }
  return out;
}

Intervals normalize(Intervals v) {
  std::sort(v.begin(), v.end());
  Intervals out;
  for (auto& iv : v) {
    if (!out.empty() && out.back().second >= iv.first) out.back().second = std::max(out.back().second, iv.second);
    else out.push_back(iv);
  }
  return out;
}

int32_t clamp32(int64_t v) {
  return static_cast<int32_t>(
      std::clamp<int64_t>(v, std::numeric_limits<int32_t>::min(), std::numeric_limits<int32_t>::max()));
}

// Sums relative movement into one event per interval_ns; buttons/wheel pass through.
struct MouseAggregator {
  int64_t interval_ns = 0;
  std::vector<Event>* out = nullptr;
  bool has_last = false, pending = false;
  int64_t last = 0, acc_x = 0, acc_y = 0, acc_ts = 0;

  void reset() { has_last = pending = false, acc_x = acc_y = 0; }
  void flush() {
    if (pending && (acc_x != 0 || acc_y != 0)) out->push_back(Event::mouse(acc_ts, clamp32(acc_x), clamp32(acc_y)));
    pending = false, acc_x = acc_y = 0;
  }
  void move(int64_t ts, int64_t dx, int64_t dy) {
    acc_x += dx, acc_y += dy, acc_ts = ts, pending = true;
    if (!has_last || ts - last >= interval_ns) {
      out->push_back(Event::mouse(ts, clamp32(acc_x), clamp32(acc_y)));
      acc_x = acc_y = 0, pending = false, last = ts, has_last = true;
    }
  }
  void button(int64_t ts, int64_t dx, int64_t dy, uint32_t flags, int32_t data) {
    flush();
    out->push_back(Event::mouse(ts, clamp32(dx), clamp32(dy), flags, data));
  }
};

uint32_t button_flags_of(owa::MouseButton b, bool pressed) {
  using owa::MouseButton;
  using namespace owa::raw_mouse;
  int64_t down = 0, up = 0;
  switch (b) {
    case MouseButton::Left: down = kLeftDown, up = kLeftUp; break;
    case MouseButton::Right: down = kRightDown, up = kRightUp; break;
    case MouseButton::Middle: down = kMiddleDown, up = kMiddleUp; break;
    case MouseButton::X1: down = kButton4Down, up = kButton4Up; break;
    case MouseButton::X2: down = kButton5Down, up = kButton5Up; break;
    default: return 0;
  }
  return static_cast<uint32_t>(pressed ? down : up);
}

}  // namespace

int64_t screen_min_gap_ns(double screen_hz) {
  if (!(screen_hz > 0)) return 0;
  return static_cast<int64_t>(std::llround((1.0 - kScreenGapTolerance) * 1e9 / screen_hz));
}

namespace {

struct BadInputSignal {
  BadInput kind;
  std::string reason;
};

class Converter {
 public:
  Converter(const std::string& mcap_path, const Stage1Config& cfg, Stage1Result& res)
      : path_(mcap_path), cfg_(cfg), res_(res), base_dir_(owa::media_base_dir(mcap_path)) {
    agg_.out = &res_.episode.events;
    agg_.interval_ns = cfg.mouse_hz > 0 ? static_cast<int64_t>(1e9 / cfg.mouse_hz) : 0;
    screen_interval_ = screen_min_gap_ns(cfg.screen_hz);
  }

  void begin_interval() {
    agg_.reset();
    has_screen_ = false, has_pos_ = false;
  }
  void end_interval() { agg_.flush(); }

  void add(const owa::McapMessage& m) {
    std::string topic(m.topic);
    try {
      if (!m.type) throw BadInputSignal{BadInput::Unsupported, fmt::format("unknown message type '{}'", m.schema_name)};
      std::optional<owa::AnyMessage> msg;
      try {
        msg = owa::decode(m.type->type, m.json);
      } catch (const owa::ValidationError& e) {
        throw BadInputSignal{BadInput::OutOfRange, fmt::format("{} ({})", e.what(), m.context())};
      } catch (const owa::Error& e) {
        throw BadInputSignal{BadInput::Unsupported, fmt::format("invalid payload: {} ({})", e.what(), m.context())};
      }
      int64_t ts = log_time_to_ns(m.log_time);
      if (topic == "screen") {
        auto* s = std::get_if<owa::ScreenCaptured>(&*msg);
        if (!s) throw wrong_type(m, "desktop/ScreenCaptured");
        screen(ts, *s);
      } else if (topic == "keyboard") {
        auto* k = std::get_if<owa::KeyboardEvent>(&*msg);
        if (!k) throw wrong_type(m, "desktop/KeyboardEvent");
        if (k->vk < 0 || k->vk > 255)
          throw BadInputSignal{BadInput::OutOfRange, fmt::format("vk {} outside 0..255", k->vk)};
        res_.episode.events.push_back(
            Event::keyboard(ts, static_cast<uint32_t>(k->vk),
                            k->event_type == owa::KeyEventType::Press ? KeyAction::Press : KeyAction::Release));
      } else if (topic == "mouse/raw") {
        auto* r = std::get_if<owa::RawMouseEvent>(&*msg);
        if (!r) throw wrong_type(m, "desktop/RawMouseEvent");
        if (r->us_flags != 0)
          throw BadInputSignal{BadInput::Unsupported, "raw mouse us_flags " + owa::us_flags_string(r->us_flags) +
                                                          " (only relative movement is supported)"};
        if (r->button_flags == 0) agg_.move(ts, r->last_x, r->last_y);
        else
          agg_.button(ts, r->last_x, r->last_y, static_cast<uint32_t>(r->button_flags),
                      static_cast<int32_t>(r->button_data));
      } else if (topic == "mouse") {
        auto* a = std::get_if<owa::MouseEvent>(&*msg);
        if (!a) throw wrong_type(m, "desktop/MouseEvent");
        absolute(ts, *a);
      } else {
        throw BadInputSignal{BadInput::Unsupported, "topic not supported by Stage 1"};
      }
    } catch (const BadInputSignal& b) {
      bad(topic, m.log_time, b);
    }
  }

 private:
  static BadInputSignal wrong_type(const owa::McapMessage& m, const char* want) {
    return {BadInput::Unsupported, fmt::format("message type '{}', expected {}", m.schema_name, want)};
  }

  void bad(const std::string& topic, uint64_t log_time, const BadInputSignal& b) {
    std::string what = fmt::format("{} @ log_time {}: {}: {}", topic, log_time, bad_input_name(b.kind), b.reason);
    if (cfg_.on_bad == BadEventPolicy::Error)
      throw InvalidInputError(fmt::format("{}: {} (use --on-bad skip to skip and count such messages)", path_, what));
    res_.stats.bad[static_cast<int>(b.kind)]++;
    if (res_.stats.bad_examples.size() < 5) res_.stats.bad_examples.push_back(what);
  }

  void screen(int64_t ts, const owa::ScreenCaptured& s) {
    if (!s.media_ref) throw BadInputSignal{BadInput::Unsupported, "screen message without media_ref"};
    const owa::MediaRef& ref = *s.media_ref;
    if (!ref.is_video()) throw BadInputSignal{BadInput::Unsupported, "media_ref is a still image, not a video frame"};
    if (ref.is_embedded() || ref.is_cloud())
      throw BadInputSignal{BadInput::Unsupported, "media_ref uri is not a local file: " + ref.uri};
    if (cfg_.check_media) check_media(ref);
    if (has_screen_ && screen_interval_ > 0 && ts - last_screen_ < screen_interval_) return;  // dropped
    has_screen_ = true, last_screen_ = ts;
    uint32_t idx = res_.episode.intern_uri(ref.uri);
    res_.episode.events.push_back(Event::screen(ts, idx, *ref.pts_ns));
  }

  struct MediaInfo {
    std::string error;
    int64_t begin = 0, end = 0;
  };
  void check_media(const owa::MediaRef& ref) {
    auto it = media_.find(ref.uri);
    if (it == media_.end()) {
      MediaInfo info;
      std::string path = ref.resolved(base_dir_).local_path();
      if (!std::filesystem::exists(path)) {
        info.error = "video not found: " + path;
      } else {
        try {
          d2e::media::VideoReader r(path);
          info.begin = r.info().begin_ns, info.end = r.info().end_ns;
        } catch (const std::exception& e) {
          info.error = std::string("video unreadable: ") + e.what();
        }
      }
      it = media_.emplace(ref.uri, std::move(info)).first;
    }
    const MediaInfo& mi = it->second;
    if (!mi.error.empty()) throw BadInputSignal{BadInput::MissingMedia, mi.error};
    int64_t pts = *ref.pts_ns;
    if (pts < mi.begin || pts >= mi.end)
      throw BadInputSignal{BadInput::OutOfRange, fmt::format("frame pts_ns {} outside the video's [{}, {}) ({})", pts,
                                                             mi.begin, mi.end, ref.uri)};
  }

  void absolute(int64_t ts, const owa::MouseEvent& a) {
    auto moved_to = [&](int64_t x, int64_t y) {
      if (has_pos_ && (x != px_ || y != py_)) agg_.move(ts, x - px_, y - py_);
      px_ = x, py_ = y, has_pos_ = true;
    };
    switch (a.event_type) {
      case owa::MouseEventType::Move: moved_to(a.x, a.y); break;
      case owa::MouseEventType::Click: {
        uint32_t flags = button_flags_of(a.button.value_or(owa::MouseButton::Unknown), a.pressed.value_or(false));
        if (!flags) throw BadInputSignal{BadInput::Unsupported, "mouse click without a known button"};
        moved_to(a.x, a.y);
        agg_.button(ts, 0, 0, flags, 0);
        break;
      }
      case owa::MouseEventType::Scroll: {
        moved_to(a.x, a.y);
        int64_t dy = a.dy.value_or(0), dx = a.dx.value_or(0);
        if (dy)
          agg_.button(ts, 0, 0, static_cast<uint32_t>(owa::raw_mouse::kWheel),
                      static_cast<int32_t>((dy * 120) & 0xFFFF));
        if (dx)
          agg_.button(ts, 0, 0, static_cast<uint32_t>(owa::raw_mouse::kHWheel),
                      static_cast<int32_t>((dx * 120) & 0xFFFF));
        break;
      }
    }
  }

  const std::string& path_;
  const Stage1Config& cfg_;
  Stage1Result& res_;
  std::string base_dir_;
  MouseAggregator agg_;
  int64_t screen_interval_ = 0, last_screen_ = 0;
  bool has_screen_ = false, has_pos_ = false;
  int64_t px_ = 0, py_ = 0;
  std::map<std::string, MediaInfo> media_;
};

}  // namespace

const std::vector<std::string>& stage1_supported_topics() {
  static const std::vector<std::string> t = {"screen", "keyboard", "mouse/raw"};
  return t;
}

const char* bad_input_name(BadInput b) {
  switch (b) {
    case BadInput::Unsupported: return "unsupported";
    case BadInput::OutOfRange: return "out_of_range";
    case BadInput::MissingMedia: return "missing_media";
  }
  return "?";
}

Stage1Result convert_recording(const std::string& mcap_path, const std::string& episode_path, const Stage1Config& cfg) {
  for (const auto& t : cfg.topics)
    if (std::find(stage1_supported_topics().begin(), stage1_supported_topics().end(), t) ==
        stage1_supported_topics().end())
      throw InvalidInputError(
          fmt::format("topic '{}' is not supported by Stage 1 (supported: screen, keyboard, mouse/raw)", t));
  const std::string mouse_topic = cfg.mouse_from_absolute ? "mouse" : "mouse/raw";

  Stage1Result res;
  res.episode.path = episode_path;
  owa::ReaderOptions ropt;
  ropt.warn = [](const std::string&) {};  // unknown types are counted as bad input instead
  owa::Reader reader(mcap_path, ropt);

  // Topics actually converted.
  std::vector<std::string> read_topics;
  for (const auto& t : cfg.topics) read_topics.push_back(t == "mouse/raw" ? mouse_topic : t);

  // 1. intervals
  Intervals ivs;
  if (reader.message_count() > 0) {
    int64_t first = log_time_to_ns(reader.start_time()), last = log_time_to_ns(reader.end_time());
    if (cfg.intervals == IntervalMode::All) {
      ivs.push_back({first, last});
    } else if (cfg.intervals == IntervalMode::Given) {
      for (auto [s, e] : cfg.given) {
        int64_t a = first + std::llround(s * 1e9), b = first + std::llround(e * 1e9);
        if (a <= b) ivs.push_back({a, b});
      }
      ivs = normalize(ivs);
    } else {
      std::vector<int64_t> screen_ts, input_ts;
      auto cur = reader.messages(owa::ReadFilter::only({"screen", "keyboard", mouse_topic}));
      for (owa::McapMessage m; cur.next(m);)
        (m.topic == "screen" ? screen_ts : input_ts).push_back(log_time_to_ns(m.log_time));
      if (!screen_ts.empty()) {
        Intervals boundary = {{screen_ts.front(), screen_ts.back()}};
        ivs = intersect(intersect(activity(screen_ts, std::llround(cfg.screen_gap_s * 1e9)),
                                  activity(input_ts, std::llround(cfg.input_gap_s * 1e9))),
                        boundary);
      }
    }
  }
  res.stats.intervals = ivs;
  for (auto& iv : ivs) res.stats.kept_ns += iv.second - iv.first;

  // 2. conversion, one pass over the whole file
  for (const auto& t : reader.topics())
    if (std::find(read_topics.begin(), read_topics.end(), t.topic) == read_topics.end() && t.count)
      res.stats.ignored_topics[t.topic] += t.count;
  Converter conv(mcap_path, cfg, res);
  size_t k = 0;
  bool open = false;
  // Message counts per topic, kept in a small list (a map lookup per message costs more).
  std::vector<std::pair<std::string, uint64_t>> per_topic;
  auto count_topic = [&](std::string_view t) {
    for (auto& [name, n] : per_topic)
      if (name == t) return void(++n);
    per_topic.emplace_back(std::string(t), 1);
  };
  if (!ivs.empty()) {
    // An upper bound (capped: the count comes from the file); capacity that is not used is never touched.
    res.episode.events.reserve(std::min<uint64_t>(reader.message_count(), uint64_t{1} << 24));
    auto cur = reader.messages(owa::ReadFilter::only(read_topics));
    for (owa::McapMessage m; cur.next(m);) {
      int64_t ts = log_time_to_ns(m.log_time);
      while (k < ivs.size() && ts > ivs[k].second) {
        if (open) conv.end_interval(), open = false;
        ++k;
      }
      if (k == ivs.size()) break;
      if (ts < ivs[k].first) continue;
      if (!open) conv.begin_interval(), open = true;
      count_topic(m.topic);
      conv.add(m);
    }
    if (open) conv.end_interval();
  }
  for (auto& [name, n] : per_topic) res.stats.messages[name] += n;
  auto& ev = res.episode.events;
  auto by_time = [](const Event& a, const Event& b) { return a.timestamp_ns < b.timestamp_ns; };
  if (!std::is_sorted(ev.begin(), ev.end(), by_time)) std::stable_sort(ev.begin(), ev.end(), by_time);
  for (const auto& e : ev) res.stats.events[static_cast<int>(e.kind)]++;
  return res;
}

}  // namespace d2e::data
