#include "convert/vpt.hpp"

#include "convert/errors.hpp"
#include "media/probe.hpp"
#include "media/video_reader.hpp"
#include "owa/file_ops.hpp"
#include "owa/messages.hpp"
#include "owa/writer.hpp"
#include "util/same_file.hpp"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>

namespace fs = std::filesystem;
using nlohmann::json;

namespace d2e::convert {

// ---------------------------------------------------------------------------------------------
// Key names. Minecraft names its keys after GLFW's ("key.keyboard.left.shift"); VPT records the
// names of the keys held in each tick.

namespace {

const std::map<std::string, int, std::less<>>& action_keys() {
  // VPT's action space (KEYBOARD_BUTTON_MAPPING of the VPT repository) with the VKs the OWA
  // converter gives them.
  static const std::map<std::string, int, std::less<>> m = {
      {"key.keyboard.escape", 0x1B},
      {"key.keyboard.s", 'S'},
      {"key.keyboard.q", 'Q'},
      {"key.keyboard.w", 'W'},
      {"key.keyboard.1", '1'},
      {"key.keyboard.2", '2'},
      {"key.keyboard.3", '3'},
      {"key.keyboard.4", '4'},
      {"key.keyboard.5", '5'},
      {"key.keyboard.6", '6'},
      {"key.keyboard.7", '7'},
      {"key.keyboard.8", '8'},
      {"key.keyboard.9", '9'},
      {"key.keyboard.e", 'E'},
      {"key.keyboard.space", 0x20},
      {"key.keyboard.a", 'A'},
      {"key.keyboard.d", 'D'},
      {"key.keyboard.left.shift", 0xA0},
      {"key.keyboard.left.control", 0xA2},
      {"key.keyboard.f", 'F'},
  };
  return m;
}

const std::map<std::string, int, std::less<>>& all_keys() {
  static const std::map<std::string, int, std::less<>> m = [] {
    std::map<std::string, int, std::less<>> k;
    for (char c = 'a'; c <= 'z'; ++c) k[std::string("key.keyboard.") + c] = c - 'a' + 'A';
    for (char c = '0'; c <= '9'; ++c) k[std::string("key.keyboard.") + c] = c;
    for (int i = 1; i <= 24; ++i) k["key.keyboard.f" + std::to_string(i)] = 0x70 + i - 1;
    for (int i = 0; i <= 9; ++i) k["key.keyboard.keypad." + std::to_string(i)] = 0x60 + i;
    const std::pair<const char*, int> named[] = {
        {"space", 0x20},
        {"tab", 0x09},
        {"enter", 0x0D},
        {"escape", 0x1B},
        {"backspace", 0x08},
        {"delete", 0x2E},
        {"insert", 0x2D},
        {"home", 0x24},
        {"end", 0x23},
        {"page.up", 0x21},
        {"page.down", 0x22},
        {"left", 0x25},
        {"up", 0x26},
        {"right", 0x27},
        {"down", 0x28},
        {"caps.lock", 0x14},
        {"num.lock", 0x90},
        {"scroll.lock", 0x91},
        {"print.screen", 0x2C},
        {"pause", 0x13},
        {"menu", 0x5D},
        {"left.shift", 0xA0},
        {"right.shift", 0xA1},
        {"left.control", 0xA2},
        {"right.control", 0xA3},
        {"left.alt", 0xA4},
        {"right.alt", 0xA5},
        {"left.win", 0x5B},
        {"right.win", 0x5C},
        {"semicolon", 0xBA},
        {"equal", 0xBB},
        {"comma", 0xBC},
        {"minus", 0xBD},
        {"period", 0xBE},
        {"slash", 0xBF},
        {"grave.accent", 0xC0},
        {"left.bracket", 0xDB},
        {"backslash", 0xDC},
        {"right.bracket", 0xDD},
        {"apostrophe", 0xDE},
        {"keypad.multiply", 0x6A},
        {"keypad.add", 0x6B},
        {"keypad.subtract", 0x6D},
        {"keypad.decimal", 0x6E},
        {"keypad.divide", 0x6F},
        {"keypad.enter", 0x0D},
    };
    for (auto [name, vk] : named) k[std::string("key.keyboard.") + name] = vk;
    return k;
  }();
  return m;
}

}  // namespace

std::optional<int> vpt_key_vk(std::string_view name, VptKeys keys) {
  const auto& m = keys == VptKeys::Actions ? action_keys() : all_keys();
  auto it = m.find(name);
  if (it == m.end()) return std::nullopt;
  return it->second;
}

std::string VptOptions::options_text() const {
  return fmt::format("keys={};clock={};hotbar_keys={};fix_stuck_attack={};video_ext={}",
                     keys == VptKeys::Actions ? "actions" : "all", clock == VptClock::Ticks ? "ticks" : "milli",
                     hotbar_keys ? 1 : 0, fix_stuck_attack ? 1 : 0, video_ext);
}

// ---------------------------------------------------------------------------------------------
// The action file.

namespace {

std::string where(uint64_t line) { return fmt::format("line {} (tick {})", line, line - 1); }

constexpr size_t kMaxLineBytes = size_t(16) << 20;  // a VPT tick is a few KB

[[noreturn]] void bad_field(const std::string& file, uint64_t line, const std::string& what) {
  throw Error(where(line) + ": " + what, file);
}

const json& member(const json& obj, const char* key, const char* path, const std::string& file, uint64_t line) {
  auto it = obj.find(key);
  if (it == obj.end()) bad_field(file, line, fmt::format("missing field {}", path));
  return *it;
}

double number(const json& v, const char* path, const std::string& file, uint64_t line) {
  if (!v.is_number()) bad_field(file, line, fmt::format("{} is {}, expected a number", path, v.type_name()));
  double d = v.get<double>();
  if (!std::isfinite(d) || std::fabs(d) > 1e9) bad_field(file, line, fmt::format("{} = {} is out of range", path, d));
  return d;
}

std::vector<int> int_list(const json& v, const char* path, const std::string& file, uint64_t line) {
  if (!v.is_array()) bad_field(file, line, fmt::format("{} is {}, expected an array", path, v.type_name()));
  std::vector<int> out;
  for (const auto& e : v) {
    if (!e.is_number_integer())
      bad_field(file, line, fmt::format("{} holds {}, expected integers (button numbers)", path, e.type_name()));
    int64_t b = e.get<int64_t>();
    if (b < 0 || b > 64) bad_field(file, line, fmt::format("{} holds {}, expected a button number 0..64", path, b));
    out.push_back(static_cast<int>(b));
  }
  return out;
}

}  // namespace

VptTick parse_vpt_line(std::string_view text, const std::string& file, uint64_t line) {
  json j;
  try {
    j = json::parse(text.begin(), text.end());
  } catch (const json::parse_error& e) {
    bad_field(file, line, fmt::format("not valid JSON (at byte {} of the line): {}", e.byte, e.what()));
  }
  if (!j.is_object()) bad_field(file, line, fmt::format("a JSON {}, expected an object", j.type_name()));
  VptTick t;
  const json& mouse = member(j, "mouse", "mouse", file, line);
  if (!mouse.is_object()) bad_field(file, line, "mouse is not an object");
  t.dx = number(member(mouse, "dx", "mouse.dx", file, line), "mouse.dx", file, line);
  t.dy = number(member(mouse, "dy", "mouse.dy", file, line), "mouse.dy", file, line);
  t.buttons = int_list(member(mouse, "buttons", "mouse.buttons", file, line), "mouse.buttons", file, line);
  if (auto it = mouse.find("newButtons"); it != mouse.end() && !it->is_null())
    t.new_buttons = int_list(*it, "mouse.newButtons", file, line);
  const json& kb = member(j, "keyboard", "keyboard", file, line);
  if (!kb.is_object()) bad_field(file, line, "keyboard is not an object");
  const json& keys = member(kb, "keys", "keyboard.keys", file, line);
  if (!keys.is_array()) bad_field(file, line, fmt::format("keyboard.keys is {}, expected an array", keys.type_name()));
  for (const auto& k : keys) {
    if (!k.is_string()) bad_field(file, line, fmt::format("keyboard.keys holds {}, expected key names", k.type_name()));
    t.keys.push_back(k.get<std::string>());
  }
  if (auto it = j.find("isGuiOpen"); it != j.end() && !it->is_null()) {
    if (!it->is_boolean()) bad_field(file, line, fmt::format("isGuiOpen is {}, expected true/false", it->type_name()));
    t.gui_open = it->get<bool>();
  }
  if (auto it = j.find("hotbar"); it != j.end() && !it->is_null()) {
    if (!it->is_number_integer() || it->get<int64_t>() < 0 || it->get<int64_t>() > 8)
      bad_field(file, line, fmt::format("hotbar is {}, expected a slot 0..8", it->dump()));
    t.hotbar = static_cast<int>(it->get<int64_t>());
  }
  if (auto it = j.find("milli"); it != j.end() && !it->is_null()) {
    if (!it->is_number_integer() || it->get<int64_t>() < 0 || it->get<int64_t>() > int64_t(9'000'000'000'000))
      bad_field(file, line, fmt::format("milli is {}, expected a UNIX time in milliseconds", it->dump()));
    t.milli = it->get<int64_t>();
  }
  return t;
}

std::vector<std::string> find_vpt_inputs(const std::vector<std::string>& inputs, const std::string& video_ext) {
  std::vector<std::string> expanded;
  for (const auto& in : inputs) {
    fs::path p(in);
    // A video given instead of its action file.
    if (p.extension() == video_ext && fs::is_regular_file(p))
      expanded.push_back(p.replace_extension(".jsonl").string());
    else expanded.push_back(in);
  }
  return find_inputs(expanded, {".jsonl"});
}

std::string vpt_output(const std::string& jsonl, const BatchOptions& batch) {
  return (fs::path(batch.output_dir) / fs::path(jsonl).filename().replace_extension(".mcap")).string();
}

// ---------------------------------------------------------------------------------------------
// Conversion.

namespace {

// Frames of the video: presentation times in order, up to the first read error or gap.
struct Frames {
  std::vector<int64_t> pts;
  int width = 0, height = 0;
  std::string damage;  // empty if the whole video was read
};

Frames video_frames(const std::string& video) {
  Frames f;
  media::VideoReader reader(video);
  f.width = reader.info().width;
  f.height = reader.info().height;
  std::string damage;
  auto packets = media::list_video_packets(video, &damage);
  for (const auto& p : packets)
    if (p.pts_ns != INT64_MIN && p.pts_ns < reader.info().end_ns) f.pts.push_back(p.pts_ns);
  std::sort(f.pts.begin(), f.pts.end());
  f.pts.erase(std::unique(f.pts.begin(), f.pts.end()), f.pts.end());
  if (!damage.empty()) f.damage = video + ": " + damage;
  // A frame missing inside (packets of a cut-short file read out of presentation order): stop before it.
  if (f.pts.size() > 2) {
    std::vector<int64_t> steps;
    for (size_t i = 1; i < f.pts.size(); ++i) steps.push_back(f.pts[i] - f.pts[i - 1]);
    std::vector<int64_t> sorted = steps;
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
    int64_t median = sorted[sorted.size() / 2];
    for (size_t i = 0; i < steps.size(); ++i)
      if (steps[i] * 2 > median * 3) {
        f.damage = fmt::format("{}: frame {} (pts {} ns) is missing{}{}", video, i + 1, f.pts[i] + median,
                               f.damage.empty() ? "" : "; ", f.damage);
        f.pts.resize(i + 1);
        break;
      }
  }
  return f;
}

struct KeyState {
  std::vector<int64_t> held;  // VKs, in press order
  // Releases what is no longer wanted (in press order), then presses what is new (in `want` order).
  template <class Emit>
  void update(const std::vector<int64_t>& want, Emit&& emit) {
    for (auto it = held.begin(); it != held.end();) {
      if (std::find(want.begin(), want.end(), *it) == want.end()) {
        emit(*it, false);
        it = held.erase(it);
      } else {
        ++it;
      }
    }
    for (int64_t k : want)
      if (std::find(held.begin(), held.end(), k) == held.end()) {
        held.push_back(k);
        emit(k, true);
      }
  }
};

int64_t button_flag(int button, bool down) {
  using namespace owa::raw_mouse;
  switch (button) {
    case 0: return down ? kLeftDown : kLeftUp;
    case 1: return down ? kRightDown : kRightUp;
    case 2: return down ? kMiddleDown : kMiddleUp;
  }
  return 0;
}

}  // namespace

EpisodeResult convert_vpt(const std::string& jsonl, const BatchOptions& batch, const VptOptions& o) {
  EpisodeResult r;
  r.input = jsonl;
  r.mcap = vpt_output(jsonl, batch);
  fs::path video_path = fs::path(jsonl).replace_extension(o.video_ext);
  r.video = video_path.string();
  const detail::SourceId source = detail::source_id(jsonl);
  const std::string options = o.options_text();
  if (!fs::is_regular_file(video_path)) {
    r.status = Status::Failed;
    r.error = fmt::format("{}: no video {} next to it", jsonl, video_path.filename().string());
    return r;
  }
  // The output must not be an input under another name (a video saved as NAME.mcap, converted with
  // --video-ext .mcap into its own folder): it would be replaced by the file that references it.
  d2e::ensure_output_distinct(r.mcap, {jsonl, video_path});
  if (!batch.overwrite && detail::up_to_date(r.mcap, "vpt", source, options, r)) return r;

  // 1. the action file, up to the first damaged line (read line by line: memory holds the ticks)
  std::ifstream in(jsonl, std::ios::binary);
  if (!in) throw Error("cannot open the file", jsonl);
  std::vector<VptTick> ticks;
  bool json_damaged = false;
  std::string damage;                                                  // the first bad line's error, once found
  uint64_t n = 0, last_content = 0, damage_line = 0, first_blank = 0;  // 1-based line numbers
  auto blank = [](const std::string& l) { return l.find_first_not_of(" \t\r") == std::string::npos; };
  // One line, at most kMaxLineBytes of it kept (memory stays bounded on a file without newlines).
  auto next_line = [&in](std::string& out, bool& too_long) {
    out.clear();
    too_long = false;
    std::streambuf* sb = in.rdbuf();
    bool any = false;
    for (int c; (c = sb->sbumpc()) != std::char_traits<char>::eof();) {
      any = true;
      if (c == '\n') return true;
      if (out.size() < kMaxLineBytes) out.push_back(static_cast<char>(c));
      else too_long = true;
    }
    return any;
  };
  std::string line;
  for (bool too_long = false; next_line(line, too_long);) {
    ++n;
    if (!blank(line)) last_content = n;
    if (too_long && !json_damaged) {
      json_damaged = true, damage_line = n;
      damage = fmt::format("{}: {}: line longer than {} MiB", jsonl, where(n), kMaxLineBytes >> 20);
    }
    if (json_damaged) continue;  // only counted
    if (blank(line)) {
      if (!first_blank) first_blank = n;
      continue;
    }
    if (first_blank) {  // a blank line inside the file
      json_damaged = true, damage_line = first_blank;
      damage = fmt::format("{}: {}: empty line (one JSON object per tick expected)", jsonl, where(first_blank));
      continue;
    }
    if (!line.empty() && line.back() == '\r') line.pop_back();
    try {
      VptTick t = parse_vpt_line(line, jsonl, n);
      if (o.clock == VptClock::Milli && !t.milli)
        throw Error(where(n) + ": missing field milli (--clock milli)", jsonl);
      ticks.push_back(std::move(t));
    } catch (const Error& e) {
      json_damaged = true, damage_line = n;
      damage = e.what();
    }
  }
  const uint64_t lines_total = last_content;  // trailing blank lines are no ticks
  if (json_damaged)
    r.problems.push_back(fmt::format("{}; ticks {}..{} are not converted", damage, damage_line - 1, lines_total - 1));
  if (ticks.empty()) {
    r.status = Status::Failed;
    r.error = r.problems.empty() ? jsonl + ": no action ticks (empty file)" : r.problems.front();
    return r;
  }

  // 2. the video's frames
  Frames frames;
  try {
    frames = video_frames(r.video);
  } catch (const std::exception& e) {
    r.status = Status::Failed;
    r.error = fmt::format("{}: video unreadable: {}", jsonl, e.what());
    return r;
  }
  if (frames.pts.empty()) {
    r.status = Status::Failed;
    r.error = fmt::format("{}: the video has no frame", r.video);
    return r;
  }
  if (!frames.damage.empty()) r.problems.push_back(frames.damage);
  const size_t T = ticks.size(), F = frames.pts.size();
  // Tick i is written with frame i+1 (the frame that shows its effect): ticks need a frame of their own.
  const size_t n_ticks = std::min(T, F);
  const size_t n_screens = std::min(F, n_ticks + 1);
  if (F < T)
    r.problems.push_back(fmt::format("{}: {}: the video {} has {} frames for {} ticks; ticks {}..{} are not converted",
                                     jsonl, where(F + 1), video_path.filename().string(), F, T, F, T - 1));
  else if (F > T + 1 && !json_damaged)
    r.problems.push_back(fmt::format("{}: frames {}..{} have no action tick ({} has {} ticks) and are not referenced",
                                     r.video, T + 1, F - 1, fs::path(jsonl).filename().string(), lines_total));

  if (batch.strict && !r.problems.empty()) {
    r.status = Status::Failed;
    r.error = r.problems.front() + " (--strict)";
    return r;
  }

  // 3. times: step s carries screen s and the actions of tick s-1
  const size_t steps = std::max(n_screens, n_ticks + 1);
  std::vector<int64_t> step_time(steps);
  for (size_t s = 0; s < steps; ++s) {
    if (o.clock == VptClock::Ticks) {
      step_time[s] = static_cast<int64_t>(s) * kVptTickNs;
    } else {
      int64_t t = s < T ? *ticks[s].milli * 1'000'000 : step_time[s - 1] + kVptTickNs;
      if (s > 0 && t < step_time[s - 1]) {
        r.notes.push_back(fmt::format("{}: {}: milli goes back by {} ms; its time is clamped to the tick before", jsonl,
                                      where(s + 1), (step_time[s - 1] - t) / 1'000'000));
        t = step_time[s - 1];
      }
      step_time[s] = t;
    }
  }

  // 4. writing
  if (auto parent = fs::path(r.mcap).parent_path(); !parent.empty()) fs::create_directories(parent);
  owa::TempFile tmp(detail::temp_path(r.mcap));
  const std::string uri = detail::media_uri(r.mcap, r.video);
  std::map<std::string, uint64_t> unmapped;
  {
    owa::Writer w(tmp.path());
    auto put = [&](std::string_view topic, int64_t t, const auto& msg) {
      w.write(topic, static_cast<uint64_t>(t), msg);
      r.messages[std::string(topic)]++;
    };
    put("window", step_time[0], owa::WindowInfo{"VPT-" + r.mcap, {0, 0, kVptWindowWidth, kVptWindowHeight}, -1});
    KeyState keys;
    std::vector<int> held_buttons;
    bool attack_stuck = false;
    for (size_t s = 0; s < steps; ++s) {
      const int64_t t = step_time[s];
      if (s < n_screens) {
        owa::ScreenCaptured sc;
        sc.utc_ns = t;
        sc.source_shape = owa::Shape{kVptWindowWidth, kVptWindowHeight};
        sc.shape = owa::Shape{frames.width, frames.height};
        sc.media_ref = owa::MediaRef{uri, frames.pts[s]};
        put("screen", t, sc);
      }
      if (s == 0 || s > n_ticks) continue;
      const size_t i = s - 1;
      VptTick& tick = ticks[i];
      if (tick.gui_open) ++r.gui_ticks;
      // keyboard
      std::vector<int64_t> want;
      for (const auto& name : tick.keys) {
        auto vk = vpt_key_vk(name, o.keys);
        if (!vk) {
          unmapped[name]++;
          continue;
        }
        if (std::find(want.begin(), want.end(), *vk) == want.end()) want.push_back(*vk);
      }
      if (o.hotbar_keys && i > 0 && tick.hotbar && ticks[i - 1].hotbar && *tick.hotbar != *ticks[i - 1].hotbar) {
        int64_t digit = '1' + *tick.hotbar;
        if (std::find(want.begin(), want.end(), digit) == want.end()) want.push_back(digit);
      }
      keys.update(want, [&](int64_t vk, bool press) {
        put("keyboard", t, owa::KeyboardEvent{press ? owa::KeyEventType::Press : owa::KeyEventType::Release, vk, t});
      });
      // mouse: movement, then button releases, then presses
      if (o.fix_stuck_attack) {
        if (i == 0) attack_stuck = tick.new_buttons == std::vector<int>{0};
        else if (attack_stuck &&
                 std::find(tick.new_buttons.begin(), tick.new_buttons.end(), 0) != tick.new_buttons.end())
          attack_stuck = false;
        if (attack_stuck)
          tick.buttons.erase(std::remove(tick.buttons.begin(), tick.buttons.end(), 0), tick.buttons.end());
      }
      const int64_t dx = static_cast<int64_t>(std::nearbyint(tick.dx)),
                    dy = static_cast<int64_t>(std::nearbyint(tick.dy));
      if (dx != 0 || dy != 0) put("mouse/raw", t, owa::RawMouseEvent{dx, dy, 0, 0, 0, std::nullopt, t});
      std::vector<int> now;
      for (int b : tick.buttons)
        if (button_flag(b, true) && std::find(now.begin(), now.end(), b) == now.end()) now.push_back(b);
      std::sort(held_buttons.begin(), held_buttons.end());
      for (auto it = held_buttons.begin(); it != held_buttons.end();) {
        if (std::find(now.begin(), now.end(), *it) == now.end()) {
          put("mouse/raw", t, owa::RawMouseEvent{0, 0, 0, button_flag(*it, false), 0, std::nullopt, t});
          it = held_buttons.erase(it);
        } else {
          ++it;
        }
      }
      for (int b : now)
        if (std::find(held_buttons.begin(), held_buttons.end(), b) == held_buttons.end()) {
          held_buttons.push_back(b);
          put("mouse/raw", t, owa::RawMouseEvent{0, 0, 0, button_flag(b, true), 0, std::nullopt, t});
        }
    }
    r.ticks = n_ticks;
    r.frames = n_screens;
    for (const auto& [name, n] : unmapped)
      r.notes.push_back(
          fmt::format("key {} (held in {} ticks) has no mapping{}", name, n,
                      o.keys == VptKeys::Actions ? " in VPT's action space (--keys all maps it if it can)" : ""));
    r.status = r.problems.empty() ? Status::Complete : Status::Partial;
    auto rec = detail::record("vpt", source, options, r, uri, fs::file_size(r.video));
    rec["video_frames"] = std::to_string(F);
    rec["action_lines"] = std::to_string(lines_total);
    w.write_metadata("d2e_convert", rec);
    w.close();
  }
  detail::commit(tmp.path(), r.mcap);
  tmp.release();
  return r;
}

BatchSummary convert_vpt_batch(const std::vector<std::string>& inputs, const BatchOptions& batch,
                               const VptOptions& options, const std::function<void(const EpisodeResult&)>& on_episode) {
  auto files = find_vpt_inputs(inputs, options.video_ext);
  return run_batch(
      "convert vpt", files, [&](const std::string& in) { return vpt_output(in, batch); }, batch,
      [&](const std::string& in) { return convert_vpt(in, batch, options); }, on_episode);
}

}  // namespace d2e::convert
