#include "corpus/profile.hpp"

#include <X11/Xlib.h>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <unistd.h>

namespace fs = std::filesystem;
using nlohmann::json;

namespace d2e::corpus {

namespace {

// An integer JSON value as an int64_t (one above INT64_MAX as INT64_MAX, so range checks reject it and nothing
// wraps); false when it is not an integer.
bool int_value(const json& v, int64_t& out) {
  if (v.is_number_unsigned()) {
    const uint64_t u = v.get<uint64_t>();
    out = u > static_cast<uint64_t>(INT64_MAX) ? INT64_MAX : static_cast<int64_t>(u);
    return true;
  }
  if (!v.is_number_integer()) return false;
  out = v.get<int64_t>();
  return true;
}

// Reads the fields of one JSON object, remembering which were read so that unknown (misspelt)
// fields are reported; every error names the file and the field path.
class Obj {
 public:
  Obj(const json& j, std::string file, std::string path) : j_(j), file_(std::move(file)), path_(std::move(path)) {
    if (!j_.is_object()) fail(path_.empty() ? "the file" : path_, "expected an object");
  }
  [[noreturn]] void fail(const std::string& field, const std::string& what) const {
    throw ProfileError(fmt::format("{}: {}: {}", file_, field.empty() ? "(top level)" : field, what));
  }
  std::string at(const std::string& key) const { return path_.empty() ? key : path_ + "." + key; }
  const json* get(const std::string& key) {
    seen_.insert(key);
    auto it = j_.find(key);
    return it == j_.end() ? nullptr : &*it;
  }
  bool has(const std::string& key) const { return j_.contains(key); }
  const json& need(const std::string& key) {
    const json* v = get(key);
    if (!v) fail(at(key), "missing (required)");
    return *v;
  }
  std::string str(const std::string& key, const std::string& def, bool required = false) {
    const json* v = required ? &need(key) : get(key);
    if (!v) return def;
    if (!v->is_string()) fail(at(key), "expected a string");
    return v->get<std::string>();
  }
  double num(const std::string& key, double def, double lo, double hi) {
    const json* v = get(key);
    if (!v) return def;
    if (!v->is_number()) fail(at(key), "expected a number");
    const double d = v->get<double>();
    if (!(d >= lo && d <= hi)) fail(at(key), fmt::format("{} is outside [{}, {}]", d, lo, hi));
    return d;
  }
  int integer(const std::string& key, int def, int lo, int hi) {
    const json* v = get(key);
    if (!v) return def;
    int64_t d = 0;
    if (!int_value(*v, d)) fail(at(key), "expected an integer");
    if (d < lo || d > hi) fail(at(key), fmt::format("{} is outside [{}, {}]", v->dump(), lo, hi));
    return static_cast<int>(d);
  }
  Range range(const std::string& key, Range def, double lo, double hi) {
    const json* v = get(key);
    if (!v) return def;
    if (!v->is_array() || v->size() != 2 || !(*v)[0].is_number() || !(*v)[1].is_number())
      fail(at(key), "expected [min, max]");
    Range r{(*v)[0].get<double>(), (*v)[1].get<double>()};
    if (r.min > r.max) fail(at(key), fmt::format("min {} > max {}", r.min, r.max));
    if (r.min < lo || r.max > hi) fail(at(key), fmt::format("[{}, {}] is outside [{}, {}]", r.min, r.max, lo, hi));
    return r;
  }
  std::vector<std::string> strings(const std::string& key) {
    std::vector<std::string> out;
    const json* v = get(key);
    if (!v) return out;
    if (!v->is_array()) fail(at(key), "expected an array of strings");
    for (size_t i = 0; i < v->size(); ++i) {
      if (!(*v)[i].is_string()) fail(fmt::format("{}[{}]", at(key), i), "expected a string");
      out.push_back((*v)[i].get<std::string>());
    }
    return out;
  }
  std::map<std::string, std::string> string_map(const std::string& key) {
    std::map<std::string, std::string> out;
    const json* v = get(key);
    if (!v) return out;
    if (!v->is_object()) fail(at(key), "expected an object of strings");
    for (auto it = v->begin(); it != v->end(); ++it) {
      if (!it.value().is_string()) fail(at(key) + "." + it.key(), "expected a string");
      out[it.key()] = it.value().get<std::string>();
    }
    return out;
  }
  std::vector<Obj> objects(const std::string& key) {
    std::vector<Obj> out;
    const json* v = get(key);
    if (!v) return out;
    if (!v->is_array()) fail(at(key), "expected an array of objects");
    for (size_t i = 0; i < v->size(); ++i) out.emplace_back((*v)[i], file_, fmt::format("{}[{}]", at(key), i));
    return out;
  }
  Obj object(const std::string& key) {
    static const json empty = json::object();
    const json* v = get(key);
    return Obj(v ? *v : empty, file_, at(key));
  }
  // Call after reading every field.
  void done() const {
    for (auto it = j_.begin(); it != j_.end(); ++it)
      if (!seen_.count(it.key()) && it.key().rfind("_", 0) != 0)  // "_comment" etc. are allowed
        fail(at(it.key()), "unknown field");
  }
  const std::string& file() const { return file_; }

 private:
  const json& j_;
  std::string file_, path_;
  std::set<std::string> seen_;
};

void check_key(const Obj& o, const std::string& field, const std::string& key) {
  if (key.empty() || XStringToKeysym(key.c_str()) == NoSymbol)
    o.fail(field, fmt::format("'{}' is not an X keysym name (e.g. w, Up, space, Return, Control_L)", key));
}

std::string hash_hex(const std::string& text) {
  uint64_t h = 1469598103934665603ull;  // FNV-1a 64
  for (unsigned char c : text) h = (h ^ c) * 1099511628211ull;
  return fmt::format("{:016x}", h);
}

}  // namespace

const char* to_string(MouseMode m) {
  switch (m) {
    case MouseMode::RelativeMotion: return "relative";
    case MouseMode::AbsoluteCursor: return "absolute";
    default: return "none";
  }
}

Profile parse_profile(const std::string& text, const std::string& file) {
  const std::string fname = fs::path(file).filename().string();
  json j;
  try {
    j = json::parse(text);
  } catch (const json::parse_error& e) {
    throw ProfileError(fmt::format("{}: not valid JSON: {}", fname, e.what()));
  }
  Profile p;
  p.file = file;
  p.hash = hash_hex(text);
  Obj o(j, fname, "");
  p.name = o.str("name", "", true);
  if (p.name.empty() || !std::all_of(p.name.begin(), p.name.end(), [](char c) {
        return (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_' || c == '-';
      }))
    o.fail("name", "'" + p.name + "' must be non-empty and use only a-z 0-9 _ -");
  p.kind = o.str("kind", "", true);
  if (p.kind != "mouse_look" && p.kind != "keyboard" && p.kind != "cursor")
    o.fail("kind", "'" + p.kind + "' must be mouse_look, keyboard or cursor");
  p.description = o.str("description", "");
  p.package = o.str("package", "", true);
  if (p.package.empty()) o.fail("package", "must name the Debian package");
  p.command = o.strings("command");
  if (p.command.empty()) o.fail("command", "missing or empty (argv of the game)");
  p.env = o.string_map("env");
  p.files = o.string_map("files");
  for (const auto& [rel, _] : p.files)
    if (rel.empty() || rel[0] == '/' || rel.find("..") != std::string::npos)
      o.fail("files." + rel, "must be a relative path inside the episode's HOME");
  {
    const json* w = o.get("window");
    if (!w) o.fail("window", "missing (required): [width, height]");
    int64_t width = 0, height = 0;
    if (!w->is_array() || w->size() != 2 || !int_value((*w)[0], width) || !int_value((*w)[1], height))
      o.fail("window", "expected [width, height] in pixels");
    if (width < 160 || width > 1920 || height < 120 || height > 1080 || width % 2 || height % 2)
      o.fail("window", fmt::format("{}x{}: need even sizes in 160x120 .. 1920x1080", (*w)[0].dump(), (*w)[1].dump()));
    p.width = static_cast<int>(width), p.height = static_cast<int>(height);
  }
  p.fps = o.num("fps", 20, 5, 60);
  p.max_repeated = o.num("max_repeated", 0.5, 0, 1);

  {
    Obj r = o.object("ready");
    p.ready.window_timeout_s = r.num("window_timeout_s", 30, 1, 600);
    p.ready.change_timeout_s = r.num("change_timeout_s", 30, 0, 600);
    p.ready.settle_s = r.num("settle_s", 1, 0, 120);
    r.done();
  }
  for (auto& s : o.objects("start")) {
    StartStep st;
    st.key = s.str("key", "");
    if (s.has("key")) check_key(s, s.at("key"), st.key);
    if (const json* c = s.get("click")) {
      int64_t x = 0, y = 0;
      if (!c->is_array() || c->size() != 2 || !int_value((*c)[0], x) || !int_value((*c)[1], y))
        s.fail(s.at("click"), "expected [x, y]");
      if (x < 0 || x >= p.width || y < 0 || y >= p.height)
        s.fail(s.at("click"),
               fmt::format("[{}, {}] is outside the {}x{} window", (*c)[0].dump(), (*c)[1].dump(), p.width, p.height));
      st.click = {static_cast<int>(x), static_cast<int>(y)};
    }
    st.wait_s = s.num("wait_s", 0, 0, 60);
    if (!st.key.empty() + !st.click.empty() > 1) s.fail(s.at("key"), "a step is one key or one click");
    if (st.key.empty() && st.click.empty() && st.wait_s == 0)
      s.fail(s.at("wait_s"), "empty step (give key, click or wait_s)");
    s.done();
    p.start.push_back(st);
  }

  {
    Obj a = o.object("actions");
    p.actions.key_rate = a.num("key_rate", 1.5, 0, 20);
    p.actions.max_held = a.integer("max_held", 2, 1, 6);
    for (auto& k : a.objects("keys")) {
      KeySpec ks;
      ks.key = k.str("key", "", true);
      check_key(k, k.at("key"), ks.key);
      ks.weight = k.num("weight", 1, 0, 1e6);
      ks.hold_s = k.range("hold_s", {0.05, 2.0}, 0.01, 30);
      k.done();
      p.actions.keys.push_back(ks);
    }
    for (auto& c : a.objects("chords")) {
      ChordSpec cs;
      cs.keys = c.strings("keys");
      if (cs.keys.size() < 2) c.fail(c.at("keys"), "a chord needs at least two keys");
      for (size_t i = 0; i < cs.keys.size(); ++i) check_key(c, fmt::format("{}[{}]", c.at("keys"), i), cs.keys[i]);
      if (static_cast<int>(cs.keys.size()) > p.actions.max_held)
        c.fail(c.at("keys"), fmt::format("{} keys but actions.max_held is {}", cs.keys.size(), p.actions.max_held));
      cs.weight = c.num("weight", 1, 0, 1e6);
      cs.hold_s = c.range("hold_s", {0.2, 2.0}, 0.01, 30);
      c.done();
      p.actions.chords.push_back(cs);
    }
    a.done();
  }
  {
    Obj m = o.object("mouse");
    const std::string mode = m.str("mode", "none");
    if (mode == "none") p.mouse.mode = MouseMode::Off;
    else if (mode == "relative") p.mouse.mode = MouseMode::RelativeMotion;
    else if (mode == "absolute") p.mouse.mode = MouseMode::AbsoluteCursor;
    else m.fail(m.at("mode"), "'" + mode + "' must be none, relative or absolute");
    p.mouse.speed = m.range("speed", {100, 600}, 1, 20000);
    p.mouse.smoothness = m.range("smoothness", {0.85, 0.95}, 0, 0.999);
    p.mouse.move_fraction = m.num("move_fraction", 0.6, 0, 1);
    p.mouse.flick_rate = m.num("flick_rate", 0.1, 0, 10);
    p.mouse.flick_px = m.range("flick_px", {80, 300}, 1, 5000);
    p.mouse.pitch_range = m.num("pitch_range", 0, 0, 100000);
    p.mouse.click_rate = m.num("click_rate", 0.3, 0, 20);
    p.mouse.wheel_rate = m.num("wheel_rate", 0.05, 0, 10);
    for (auto& b : m.objects("buttons")) {
      ButtonSpec bs;
      bs.button = b.integer("button", 1, 1, 3);
      bs.weight = b.num("weight", 1, 0, 1e6);
      bs.hold_s = b.range("hold_s", {0.05, 0.3}, 0.01, 30);
      bs.drag = b.num("drag", 0, 0, 1);
      b.done();
      p.mouse.buttons.push_back(bs);
    }
    if (const json* r = m.get("region")) {
      if (!r->is_array() || r->size() != 4) m.fail(m.at("region"), "expected [x0, y0, x1, y1]");
      std::vector<int64_t> g;
      for (auto& v : *r) {
        int64_t x = 0;
        if (!int_value(v, x)) m.fail(m.at("region"), "expected integers");
        g.push_back(x);
      }
      if (g[0] < 0 || g[1] < 0 || g[2] > p.width || g[3] > p.height || g[0] >= g[2] || g[1] >= g[3])
        m.fail(m.at("region"),
               fmt::format("{} must be a non-empty rectangle inside the {}x{} window", r->dump(), p.width, p.height));
      for (int64_t x : g) p.mouse.region.push_back(static_cast<int>(x));
    }
    if (p.mouse.click_rate > 0 && p.mouse.buttons.empty() && p.mouse.mode != MouseMode::Off)
      p.mouse.buttons.push_back({});
    m.done();
  }
  if (p.actions.keys.empty() && p.actions.chords.empty() && p.mouse.mode == MouseMode::Off)
    o.fail("actions", "no keys, no chords and mouse.mode none: the player would do nothing");
  if (p.kind == "mouse_look" && p.mouse.mode != MouseMode::RelativeMotion)
    o.fail("mouse.mode", "kind mouse_look needs mouse.mode relative");
  if (p.kind == "cursor" && p.mouse.mode != MouseMode::AbsoluteCursor)
    o.fail("mouse.mode", "kind cursor needs mouse.mode absolute");
  {
    Obj i = o.object("idle");
    p.idle.pause_rate = i.num("pause_rate", 0.1, 0, 10);
    p.idle.pause_s = i.range("pause_s", {0.3, 1.5}, 0, 60);
    p.idle.spell_rate = i.num("spell_rate", 0.02, 0, 1);
    p.idle.spell_s = i.range("spell_s", {5.5, 9.0}, 0, 120);
    i.done();
  }
  {
    Obj e = o.object("on_exit");
    p.on_exit.action = e.str("action", "fail");
    if (p.on_exit.action != "fail" && p.on_exit.action != "restart")
      e.fail(e.at("action"), "'" + p.on_exit.action + "' must be fail or restart");
    p.on_exit.respawn_keys = e.strings("respawn_keys");
    for (size_t k = 0; k < p.on_exit.respawn_keys.size(); ++k)
      check_key(e, fmt::format("{}[{}]", e.at("respawn_keys"), k), p.on_exit.respawn_keys[k]);
    p.on_exit.every_s = e.num("every_s", 0, 0, 3600);
    if (!p.on_exit.respawn_keys.empty() && p.on_exit.every_s <= 0)
      e.fail(e.at("every_s"), "respawn_keys need every_s > 0");
    e.done();
  }
  o.done();
  return p;
}

Profile load_profile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw ProfileError(path + ": cannot read the profile");
  std::stringstream ss;
  ss << in.rdbuf();
  return parse_profile(ss.str(), path);
}

namespace {
std::vector<fs::path> json_files(const std::string& dir) {
  std::vector<fs::path> files;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw ProfileError(dir + ": not a profile directory");
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().extension() == ".json") files.push_back(e.path());
  std::sort(files.begin(), files.end());
  return files;
}
}  // namespace

std::vector<Profile> load_profiles(const std::string& dir) {
  std::vector<Profile> out;
  std::set<std::string> names;
  for (const auto& f : json_files(dir)) {
    out.push_back(load_profile(f.string()));
    if (!names.insert(out.back().name).second)
      throw ProfileError(f.filename().string() + ": name: '" + out.back().name + "' is used by another profile");
  }
  return out;
}

std::vector<std::string> validate_profiles(const std::string& dir) {
  std::vector<std::string> problems;
  std::set<std::string> names;
  for (const auto& f : json_files(dir)) {
    try {
      auto p = load_profile(f.string());
      if (!names.insert(p.name).second)
        problems.push_back(f.filename().string() + ": name: '" + p.name + "' is used by another profile");
    } catch (const ProfileError& e) {
      problems.push_back(e.what());
    }
  }
  return problems;
}

std::string default_profile_dir() {
  if (const char* e = std::getenv("D2E_CORPUS_PROFILES"); e && *e) return e;
#ifdef D2E_SOURCE_PROFILES
  if (fs::is_directory(D2E_SOURCE_PROFILES)) return D2E_SOURCE_PROFILES;
#endif
  return "corpus/profiles";
}

Profile find_profile(const std::string& name_or_path, const std::string& dir) {
  if (name_or_path.size() > 5 && name_or_path.substr(name_or_path.size() - 5) == ".json")
    return load_profile(name_or_path);
  const fs::path p = fs::path(dir) / (name_or_path + ".json");
  if (fs::exists(p)) return load_profile(p.string());
  for (auto& prof : load_profiles(dir))
    if (prof.name == name_or_path) return prof;
  std::string names;
  for (const auto& f : json_files(dir)) names += (names.empty() ? "" : ", ") + f.stem().string();
  throw ProfileError("no profile '" + name_or_path + "' in " + dir + " (have: " + names + ")");
}

std::string expand(const std::string& s, const std::map<std::string, std::string>& vars) {
  std::string out;
  for (size_t i = 0; i < s.size();) {
    if (s[i] == '{') {
      const size_t e = s.find('}', i);
      if (e != std::string::npos) {
        auto it = vars.find(s.substr(i + 1, e - i - 1));
        if (it != vars.end()) {
          out += it->second;
          i = e + 1;
          continue;
        }
      }
    }
    out += s[i++];
  }
  return out;
}

std::string find_program(const std::string& name) {
  if (name.find('/') != std::string::npos) return access(name.c_str(), X_OK) == 0 ? name : "";
  std::string path = std::getenv("PATH") ? std::getenv("PATH") : "/usr/bin:/bin";
  path += ":/usr/games";
  std::stringstream ss(path);
  for (std::string d; std::getline(ss, d, ':');) {
    if (d.empty()) continue;
    const std::string c = d + "/" + name;
    if (access(c.c_str(), X_OK) == 0) return c;
  }
  return "";
}

}  // namespace d2e::corpus
