#include "owa/tools.hpp"

#include "owa/file_ops.hpp"
#include "owa/messages.hpp"
#include "owa/reader.hpp"
#include "owa/vk.hpp"

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <filesystem>
#include <map>
#include <set>

namespace d2e::owa {

namespace fs = std::filesystem;

namespace {
bool is_screen(const McapMessage& m) { return m.type && m.type->type == MessageType::ScreenCaptured; }
bool is_window(const McapMessage& m) { return m.type && m.type->type == MessageType::WindowInfo; }

std::string lower(std::string s) {
  for (auto& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

// Rewrites `path` through a verified temp file; `edit` and `expected` must agree.
std::string safe_rewrite(const std::string& path, const RewriteCommon& options, const MessageEditor& edit,
                         const ExpectedJson& expected, const std::function<bool(const McapMessage&)>& keep) {
  if (options.backup && fs::exists(backup_path_for(path)))
    throw Error("backup " + backup_path_for(path) +
                " already exists; remove it or pass --no-backup (nothing was changed)");
  TempFile tmp(temp_path_for(path));
  rewrite_mcap(path, tmp.path(), edit, true, options.progress);
  verify_rewrite(path, tmp.path(), expected, keep);
  fs::permissions(tmp.path(), fs::status(path).permissions());
  std::string backup = replace_file(path, tmp.path(), options.backup);
  tmp.release();
  return backup;
}
}  // namespace

// ---------------------------------------------------------------------------

RenameUriResult rename_uri(const std::string& path, const std::string& uri, const RewriteCommon& options) {
  require_intact_summary(path, "rewrite it");
  RenameUriResult res;
  auto transform = [&](const McapMessage& m, std::string& out) -> bool {
    ScreenCaptured s = m.as<ScreenCaptured>();
    if (s.media_ref->uri == uri) return false;
    s.media_ref->uri = uri;
    out = to_json(s);
    return true;
  };
  {
    Reader r(path);
    std::string tmp;
    r.for_each({}, [&](const McapMessage& m) {
      if (!is_screen(m)) return true;
      ++res.screen_messages;
      if (transform(m, tmp)) ++res.updated;
      return true;
    });
  }
  if (options.dry_run || res.updated == 0) return res;
  auto edit = [&](const McapMessage& m, MessageEdit& e) {
    if (is_screen(m)) e.changed = transform(m, e.json);
  };
  auto expected = [&](const McapMessage& m) {
    std::string out;
    if (is_screen(m) && transform(m, out)) return out;
    return std::string(m.json);
  };
  res.backup_path = safe_rewrite(path, options, edit, expected, {});
  res.written = true;
  return res;
}

// ---------------------------------------------------------------------------

SanitizeResult sanitize(const std::string& path, const SanitizeOptions& options) {
  if (options.auto_detect == !options.keep_window.empty())
    throw Error("sanitize: give exactly one of a window title to keep or auto-detection");
  require_intact_summary(path, "rewrite it");
  SanitizeResult res;
  std::string wanted = options.keep_window;
  if (options.auto_detect) {
    // Most frequent non-empty title; ties go to the title seen first.
    std::map<std::string, uint64_t> freq;
    std::vector<std::string> order;
    Reader r(path);
    r.for_each({}, [&](const McapMessage& m) {
      if (is_window(m)) {
        auto w = m.as<WindowInfo>();
        if (!w.title.empty() && freq[w.title]++ == 0) order.push_back(w.title);
      }
      return true;
    });
    if (freq.empty()) throw Error(path + ": no window messages with a title; cannot auto-detect the window");
    uint64_t best = 0;
    for (const auto& t : order)
      if (freq[t] > best) {
        best = freq[t];
        wanted = t;
      }
  }
  res.window = wanted;
  std::string wanted_lower = lower(wanted);
  auto matches = [&](const std::string& title) {
    return options.exact ? title == wanted : lower(title).find(wanted_lower) != std::string::npos;
  };
  // The state machine, shared by the counting pass, the rewrite and the verification.
  struct State {
    bool keep = false;
  };
  auto step = [&](State& st, const McapMessage& m) {
    if (is_window(m)) st.keep = matches(m.as<WindowInfo>().title);
    return st.keep;
  };
  {
    Reader r(path);
    State st;
    r.for_each({}, [&](const McapMessage& m) {
      ++res.total;
      if (!step(st, m)) ++res.removed;
      return true;
    });
  }
  if (res.total && res.ratio() > options.max_removal_ratio) {
    char buf[256];
    std::snprintf(buf, sizeof buf,
                  "Safety check failed: sanitizing would remove %llu of %llu messages (%.1f%%), more than the allowed "
                  "%.1f%% (raise --max-removal-ratio to allow it); nothing was changed",
                  static_cast<unsigned long long>(res.removed), static_cast<unsigned long long>(res.total),
                  100.0 * res.ratio(), 100.0 * options.max_removal_ratio);
    throw Error(path + ": " + buf);
  }
  if (options.dry_run || res.removed == 0) return res;
  State write_state, verify_state;
  auto edit = [&](const McapMessage& m, MessageEdit& e) { e.keep = step(write_state, m); };
  auto keep = [&](const McapMessage& m) { return step(verify_state, m); };
  auto expected = [](const McapMessage& m) { return std::string(m.json); };
  res.backup_path = safe_rewrite(path, options, edit, expected, keep);
  res.written = true;
  return res;
}

// ---------------------------------------------------------------------------

std::string srt_time(int64_t ns) {
  if (ns < 0) ns = 0;
  int64_t ms = ns / 1000000;
  char buf[32];
  std::snprintf(buf, sizeof buf, "%02lld:%02lld:%02lld,%03lld", static_cast<long long>(ms / 3600000),
                static_cast<long long>(ms / 60000 % 60), static_cast<long long>(ms / 1000 % 60),
                static_cast<long long>(ms % 1000));
  return buf;
}

std::string ass_time(int64_t ns) {
  if (ns < 0) ns = 0;
  int64_t cs = ns / 10000000;
  char buf[32];
  std::snprintf(buf, sizeof buf, "%lld:%02lld:%02lld.%02lld", static_cast<long long>(cs / 360000),
                static_cast<long long>(cs / 6000 % 60), static_cast<long long>(cs / 100 % 60),
                static_cast<long long>(cs % 100));
  return buf;
}

namespace {
constexpr int64_t kMinDuration = 500000000;  // 0.5 s

struct Span {
  int64_t start, end;  // ns relative to the video start
  std::string label;   // "[keyboard] press T" / "[mouse] left click"
  std::string key;     // for ASS: "T" or "[LEFT]"
};

struct CursorPoint {
  int64_t t;
  int x, y;
};
}  // namespace

SubtitleResult make_subtitles(const std::string& mcap_path, const SubtitleOptions& o) {
  SubtitleResult res;
  Reader r(mcap_path);
  // Time origin: first screen message's log_time minus its pts_ns (video PTS 0).
  std::vector<std::string> screen_topics;
  for (const auto& t : r.topics())
    if (const TypeInfo* ti = find_type(t.type); ti && ti->type == MessageType::ScreenCaptured)
      screen_topics.push_back(t.topic);
  bool found = false;
  if (!screen_topics.empty()) {
    r.for_each(ReadFilter::only(screen_topics), [&](const McapMessage& m) {
      auto s = m.as<ScreenCaptured>();
      int64_t pts = s.media_ref->pts_ns.value_or(0);
      res.start_time = m.log_time >= static_cast<uint64_t>(std::max<int64_t>(pts, 0)) ? m.log_time - pts : 0;
      found = true;
      return false;
    });
  }
  if (!found) throw Error(mcap_path + ": No screen messages found.");
  std::vector<Span> spans;
  std::map<int64_t, int64_t> key_down;         // vk -> press time
  std::map<std::string, int64_t> button_down;  // button -> press time
  std::vector<CursorPoint> cursor;
  int cx = o.width / 2, cy = o.height / 2;
  auto rel = [&](uint64_t t) { return static_cast<int64_t>(t - res.start_time); };
  auto close_button = [&](const std::string& b, int64_t t) {
    auto it = button_down.find(b);
    if (it == button_down.end()) return;
    std::string key(1, '[');
    for (char c : b) key += static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
    key += ']';
    std::string label("[mouse] ");
    label += b;
    label += " click";
    spans.push_back({it->second, std::max(t, it->second + kMinDuration), label, key});
    ++res.clicks;
    button_down.erase(it);
  };
  ReadFilter f;
  f.start_time = res.start_time;
  r.for_each(f, [&](const McapMessage& m) {
    if (!m.type) return true;
    int64_t t = rel(m.log_time);
    switch (m.type->type) {
      case MessageType::KeyboardEvent: {
        auto k = m.as<KeyboardEvent>();
        if (k.event_type == KeyEventType::Press) {
          if (!key_down.count(k.vk)) key_down[k.vk] = t;
        } else if (auto it = key_down.find(k.vk); it != key_down.end()) {
          std::string label = vk_label(k.vk);
          spans.push_back({it->second, std::max(t, it->second + kMinDuration), "[keyboard] press " + label, label});
          ++res.key_presses;
          key_down.erase(it);
        }
        break;
      }
      case MessageType::RawMouseEvent: {
        auto e = m.as<RawMouseEvent>();
        const struct {
          int64_t bit;
          const char* b;
          bool down;
        } map[] = {{raw_mouse::kLeftDown, "left", true},     {raw_mouse::kLeftUp, "left", false},
                   {raw_mouse::kRightDown, "right", true},   {raw_mouse::kRightUp, "right", false},
                   {raw_mouse::kMiddleDown, "middle", true}, {raw_mouse::kMiddleUp, "middle", false}};
        for (const auto& mm : map)
          if (e.button_flags & mm.bit) {
            if (mm.down) {
              if (!button_down.count(mm.b)) button_down[mm.b] = t;
            } else {
              close_button(mm.b, t);
            }
            break;  // the first matching flag per message
          }
        if (e.is_relative() && (e.last_x || e.last_y)) {
          cx = static_cast<int>(std::clamp<int64_t>(cx + e.last_x, 0, o.width - 1));
          cy = static_cast<int>(std::clamp<int64_t>(cy + e.last_y, 0, o.height - 1));
          cursor.push_back({t, cx, cy});
        }
        break;
      }
      case MessageType::MouseEvent: {
        auto e = m.as<MouseEvent>();
        cx = static_cast<int>(e.x);
        cy = static_cast<int>(e.y);
        cursor.push_back({t, cx, cy});
        if (e.event_type == MouseEventType::Click && e.button && e.pressed) {
          std::string b(to_string(*e.button));
          if (*e.pressed) {
            if (!button_down.count(b)) button_down[b] = t;
          } else {
            close_button(b, t);
          }
        }
        break;
      }
      default: break;
    }
    return true;
  });
  for (const auto& [vk, t] : key_down) {
    std::string label = vk_label(vk);
    spans.push_back({t, t + kMinDuration, "[keyboard] press " + label, label});
    ++res.key_presses;
  }
  std::vector<std::string> open_buttons;
  for (const auto& [b, t] : button_down) open_buttons.push_back(b);
  for (const auto& b : open_buttons) close_button(b, button_down.at(b) + kMinDuration);
  std::stable_sort(spans.begin(), spans.end(), [](const Span& a, const Span& b) { return a.start < b.start; });

  std::string& out = res.text;
  if (o.format == SubtitleFormat::Srt) {
    for (size_t i = 0; i < spans.size(); ++i) {
      if (i) out += '\n';
      out += std::to_string(i + 1) + "\n" + srt_time(spans[i].start) + " --> " + srt_time(spans[i].end) + "\n" +
             spans[i].label + "\n";
    }
    return res;
  }
  // ASS
  char buf[512];
  out += "[Script Info]\nTitle: OWA Keyboard/Mouse Overlay\nScriptType: v4.00+\n";
  std::snprintf(buf, sizeof buf, "PlayResX: %d\nPlayResY: %d\nWrapStyle: 0\nScaledBorderAndShadow: yes\n\n", o.width,
                o.height);
  out += buf;
  out +=
      "[V4+ Styles]\n"
      "Format: Name, Fontname, Fontsize, PrimaryColour, SecondaryColour, OutlineColour, BackColour, Bold, Italic, "
      "Underline, StrikeOut, ScaleX, ScaleY, Spacing, Angle, BorderStyle, Outline, Shadow, Alignment, MarginL, "
      "MarginR, MarginV, Encoding\n"
      "Style: KeyPressed,Arial,36,&H00FFFFFF,&H000000FF,&H00000000,&H80000000,1,0,0,0,100,100,0,0,3,2,0,1,20,20,20,1\n"
      "Style: Cursor,Arial,28,&H0000FFFF,&H000000FF,&H00000000,&H00000000,1,0,0,0,100,100,0,0,1,2,0,5,0,0,0,1\n\n";
  out += "[Events]\nFormat: Layer, Start, End, Style, Name, MarginL, MarginR, MarginV, Effect, Text\n";
  // Timeline of starts and ends; at equal times ends come before starts.
  struct Ev {
    int64_t t;
    bool start;
    size_t span;
  };
  std::vector<Ev> evs;
  for (size_t i = 0; i < spans.size(); ++i) {
    evs.push_back({spans[i].start, true, i});
    evs.push_back({spans[i].end, false, i});
  }
  std::sort(evs.begin(), evs.end(), [](const Ev& a, const Ev& b) {
    if (a.t != b.t) return a.t < b.t;
    return !a.start && b.start;
  });
  std::multiset<std::string> active;
  for (size_t i = 0; i < evs.size();) {
    int64_t t = evs[i].t;
    while (i < evs.size() && evs[i].t == t) {
      const Span& s = spans[evs[i].span];
      if (evs[i].start) active.insert(s.key);
      else if (auto it = active.find(s.key); it != active.end()) active.erase(it);
      ++i;
    }
    if (i < evs.size() && !active.empty()) {
      std::set<std::string> keys(active.begin(), active.end());
      std::string text;
      for (const auto& k : keys) text += (text.empty() ? "" : " + ") + k;
      std::snprintf(buf, sizeof buf, "Dialogue: 0,%s,%s,KeyPressed,,0,0,0,,{\\pos(20,%d)}", ass_time(t).c_str(),
                    ass_time(evs[i].t).c_str(), o.height - 50);
      out += buf;
      out += text + "\n";
    }
  }
  // Cursor, sampled at most every 100 ms.
  const int64_t kStep = 100000000;
  std::vector<CursorPoint> samples;
  for (const auto& p : cursor)
    if (samples.empty() || p.t - samples.back().t >= kStep) samples.push_back(p);
  if (!cursor.empty() && (samples.empty() || samples.back().t != cursor.back().t)) samples.push_back(cursor.back());
  for (size_t i = 0; i + 1 < samples.size(); ++i) {
    const auto& a = samples[i];
    const auto& b = samples[i + 1];
    std::snprintf(buf, sizeof buf, "Dialogue: 1,%s,%s,Cursor,,0,0,0,,{\\move(%d,%d,%d,%d)}\xE2\x97\x8F\n",
                  ass_time(a.t).c_str(), ass_time(b.t).c_str(), a.x, a.y, b.x, b.y);
    out += buf;
    ++res.cursor_moves;
  }
  return res;
}

}  // namespace d2e::owa
