#include "owa/messages.hpp"

#include "owa/json.hpp"
#include "owa/schemas.hpp"

#include <algorithm>
#include <climits>
#include <cstdint>
#include <cstdio>
#include <cstring>

namespace d2e::owa {

// ---------------------------------------------------------------------------
// Registry

const std::vector<TypeInfo>& message_types() {
  static const std::vector<TypeInfo> types = {
      {MessageType::KeyboardEvent, "desktop/KeyboardEvent", "desktop", "KeyboardEvent", "owa.msgs.desktop.keyboard",
       kKeyboardEventSchema, "keyboard", "A keyboard key press or release"},
      {MessageType::KeyboardState, "desktop/KeyboardState", "desktop", "KeyboardState", "owa.msgs.desktop.keyboard",
       kKeyboardStateSchema, "keyboard/state", "The set of keys currently pressed (polled)"},
      {MessageType::MouseEvent, "desktop/MouseEvent", "desktop", "MouseEvent", "owa.msgs.desktop.mouse",
       kMouseEventSchema, "mouse", "A mouse move, click or scroll"},
      {MessageType::MouseState, "desktop/MouseState", "desktop", "MouseState", "owa.msgs.desktop.mouse",
       kMouseStateSchema, "mouse/state", "Mouse position and pressed buttons (polled)"},
      {MessageType::RawMouseEvent, "desktop/RawMouseEvent", "desktop", "RawMouseEvent", "owa.msgs.desktop.mouse",
       kRawMouseEventSchema, "mouse/raw", "Raw HID mouse input (Windows RAWMOUSE)"},
      {MessageType::PointerBallisticsConfig, "desktop/PointerBallisticsConfig", "desktop", "PointerBallisticsConfig",
       "owa.msgs.desktop.mouse", kPointerBallisticsConfigSchema, "",
       "Pointer acceleration settings (stored as metadata)"},
      {MessageType::WindowInfo, "desktop/WindowInfo", "desktop", "WindowInfo", "owa.msgs.desktop.window",
       kWindowInfoSchema, "window", "The active window: title, rect and handle"},
      {MessageType::ScreenCaptured, "desktop/ScreenCaptured", "desktop", "ScreenCaptured", "owa.msgs.desktop.screen",
       kScreenCapturedSchema, "screen", "A captured screen frame referenced through MediaRef"},
  };
  return types;
}

const TypeInfo& type_info(MessageType type) {
  for (const auto& t : message_types())
    if (t.type == type) return t;
  throw Error("internal: unknown message type");
}

namespace {
struct LegacyName {
  std::string_view legacy;
  MessageType type;
};
constexpr LegacyName kLegacyNames[] = {
    {"owa.env.desktop.msg.KeyboardEvent", MessageType::KeyboardEvent},
    {"owa.env.desktop.msg.KeyboardState", MessageType::KeyboardState},
    {"owa.env.desktop.msg.MouseEvent", MessageType::MouseEvent},
    {"owa.env.desktop.msg.MouseState", MessageType::MouseState},
    {"owa.env.desktop.msg.WindowInfo", MessageType::WindowInfo},
    {"owa.env.gst.msg.ScreenEmitted", MessageType::ScreenCaptured},
    {"owa_env_desktop.msg.KeyboardEvent", MessageType::KeyboardEvent},
    {"owa_env_desktop.msg.KeyboardState", MessageType::KeyboardState},
    {"owa_env_desktop.msg.MouseEvent", MessageType::MouseEvent},
    {"owa_env_desktop.msg.MouseState", MessageType::MouseState},
    {"owa_env_desktop.msg.WindowInfo", MessageType::WindowInfo},
    {"owa_env_gst.msg.ScreenEmitted", MessageType::ScreenCaptured},
};
}  // namespace

const TypeInfo* find_type(std::string_view name) {
  for (const auto& t : message_types())
    if (t.name == name) return &t;
  for (const auto& l : kLegacyNames)
    if (l.legacy == name) return &type_info(l.type);
  return nullptr;
}

bool is_legacy_type_name(std::string_view name) {
  for (const auto& l : kLegacyNames)
    if (l.legacy == name) return true;
  return false;
}

// ---------------------------------------------------------------------------
// Enums

std::string_view to_string(KeyEventType t) { return t == KeyEventType::Press ? "press" : "release"; }
std::string_view to_string(MouseEventType t) {
  switch (t) {
    case MouseEventType::Move: return "move";
    case MouseEventType::Click: return "click";
    case MouseEventType::Scroll: return "scroll";
  }
  return "?";
}
std::string_view to_string(MouseButton b) {
  switch (b) {
    case MouseButton::Unknown: return "unknown";
    case MouseButton::Left: return "left";
    case MouseButton::Middle: return "middle";
    case MouseButton::Right: return "right";
    case MouseButton::X1: return "x1";
    case MouseButton::X2: return "x2";
  }
  return "?";
}
std::optional<KeyEventType> parse_key_event_type(std::string_view s) {
  if (s == "press") return KeyEventType::Press;
  if (s == "release") return KeyEventType::Release;
  return std::nullopt;
}
std::optional<MouseEventType> parse_mouse_event_type(std::string_view s) {
  if (s == "move") return MouseEventType::Move;
  if (s == "click") return MouseEventType::Click;
  if (s == "scroll") return MouseEventType::Scroll;
  return std::nullopt;
}
std::optional<MouseButton> parse_mouse_button(std::string_view s) {
  if (s == "left") return MouseButton::Left;
  if (s == "right") return MouseButton::Right;
  if (s == "middle") return MouseButton::Middle;
  if (s == "unknown") return MouseButton::Unknown;
  if (s == "x1") return MouseButton::X1;
  if (s == "x2") return MouseButton::X2;
  return std::nullopt;
}

// ---------------------------------------------------------------------------
// RawMouseEvent helpers

int64_t RawMouseEvent::dx() const {
  if (us_flags != 0)
    throw ValidationError("RawMouseEvent.dx: only relative movement (us_flags 0) has a delta, us_flags is " +
                          us_flags_string(us_flags));
  return last_x;
}
int64_t RawMouseEvent::dy() const {
  if (us_flags != 0)
    throw ValidationError("RawMouseEvent.dy: only relative movement (us_flags 0) has a delta, us_flags is " +
                          us_flags_string(us_flags));
  return last_y;
}
int RawMouseEvent::wheel_delta() const {
  if (!(button_flags & (raw_mouse::kWheel | raw_mouse::kHWheel))) return 0;
  return static_cast<int16_t>(static_cast<uint16_t>(button_data & 0xFFFF));
}

std::vector<RawButtonAction> raw_button_actions(int64_t f) {
  using namespace raw_mouse;
  std::vector<RawButtonAction> out;
  const struct {
    int64_t bit;
    MouseButton b;
    bool down;
  } map[] = {{kLeftDown, MouseButton::Left, true},     {kLeftUp, MouseButton::Left, false},
             {kRightDown, MouseButton::Right, true},   {kRightUp, MouseButton::Right, false},
             {kMiddleDown, MouseButton::Middle, true}, {kMiddleUp, MouseButton::Middle, false},
             {kButton4Down, MouseButton::X1, true},    {kButton4Up, MouseButton::X1, false},
             {kButton5Down, MouseButton::X2, true},    {kButton5Up, MouseButton::X2, false}};
  for (const auto& m : map)
    if (f & m.bit) out.push_back({m.b, m.down});
  return out;
}

namespace {
// "A|B|0x100": the names of the set low bits, then any higher bits in hex; `none` when f == 0.
std::string flag_names(int64_t f, const char* const* names, int count, const char* none) {
  if (f == 0) return none;
  std::string s;
  for (int i = 0; i < count; ++i)
    if (f & (int64_t{1} << i)) {
      if (!s.empty()) s += '|';
      s += names[i];
    }
  int64_t rest = f & ~((int64_t{1} << count) - 1);
  if (rest) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "0x%llx", static_cast<unsigned long long>(rest));
    if (!s.empty()) s += '|';
    s += buf;
  }
  return s;
}
}  // namespace

std::string button_flags_string(int64_t f) {
  static const char* names[] = {"LEFT_DOWN",     "LEFT_UP",     "RIGHT_DOWN",    "RIGHT_UP",
                                "MIDDLE_DOWN",   "MIDDLE_UP",   "BUTTON_4_DOWN", "BUTTON_4_UP",
                                "BUTTON_5_DOWN", "BUTTON_5_UP", "WHEEL",         "HWHEEL"};
  return flag_names(f, names, 12, "NOP");
}

std::string us_flags_string(int64_t f) {
  static const char* names[] = {"MOUSE_MOVE_ABSOLUTE", "MOUSE_VIRTUAL_DESKTOP", "MOUSE_ATTRIBUTES_CHANGED",
                                "MOUSE_MOVE_NOCOALESCE"};
  return flag_names(f, names, 4, "MOUSE_MOVE_RELATIVE");
}

// ---------------------------------------------------------------------------
// Validation

void validate(const KeyboardEvent& m) {
  if (m.vk < -1 || m.vk > 255)
    throw ValidationError("KeyboardEvent.vk must be a virtual-key code in -1..255, got " + std::to_string(m.vk));
}
void validate(const KeyboardState& m) {
  for (size_t i = 0; i < m.buttons.size(); ++i)
    if (m.buttons[i] < 0 || m.buttons[i] > 255)
      throw ValidationError("KeyboardState.buttons[" + std::to_string(i) +
                            "] must be a virtual-key code in 0..255, got " + std::to_string(m.buttons[i]));
  for (size_t i = 0; i < m.buttons.size(); ++i)
    for (size_t j = i + 1; j < m.buttons.size(); ++j)
      if (m.buttons[i] == m.buttons[j])
        throw ValidationError("KeyboardState.buttons is a set but holds " + std::to_string(m.buttons[i]) + " twice");
}
void validate(const MouseEvent&) {}
void validate(const MouseState& m) {
  for (size_t i = 0; i < m.buttons.size(); ++i)
    for (size_t j = i + 1; j < m.buttons.size(); ++j)
      if (m.buttons[i] == m.buttons[j])
        throw ValidationError("MouseState.buttons is a set but holds '" + std::string(to_string(m.buttons[i])) +
                              "' twice");
}
void validate(const RawMouseEvent& m) {
  if (m.button_flags < 0 || m.button_flags > raw_mouse::kMaxButtonFlags)
    throw ValidationError("RawMouseEvent.button_flags must be in 0..0xFFF, got " + std::to_string(m.button_flags));
}
void validate(const ScreenCaptured& m) {
  if (!m.media_ref)
    throw ValidationError("ScreenCaptured: media_ref must be provided (Cannot serialize without media_ref)");
  auto check_shape = [](const std::optional<Shape>& s, const char* name) {
    if (s && (s->width < 0 || s->height < 0))
      throw ValidationError(std::string("ScreenCaptured.") + name +
                            " must be (width, height) with non-negative values, got (" + std::to_string(s->width) +
                            ", " + std::to_string(s->height) + ")");
  };
  check_shape(m.source_shape, "source_shape");
  check_shape(m.shape, "shape");
}
void validate(const WindowInfo&) {}
void validate(const PointerBallisticsConfig&) {}
void validate(const AnyMessage& m) {
  std::visit([](const auto& v) { validate(v); }, m);
}

// ---------------------------------------------------------------------------
// Encoding

namespace {
using json::append_bool;
using json::append_int;
using json::append_key;
using json::append_string;

inline void opt_int(std::string& out, std::string_view key, const std::optional<int64_t>& v) {
  if (!v) return;
  out += ',';
  append_key(out, key);
  append_int(out, *v);
}
inline void shape_json(std::string& out, const Shape& s) {
  out += '[';
  append_int(out, s.width);
  out += ',';
  append_int(out, s.height);
  out += ']';
}
}  // namespace

void append_json(std::string& out, const KeyboardEvent& m) {
  validate(m);
  out += m.event_type == KeyEventType::Press ? R"({"event_type":"press","vk":)" : R"({"event_type":"release","vk":)";
  append_int(out, m.vk);
  opt_int(out, "timestamp", m.timestamp);
  out += '}';
}

void append_json(std::string& out, const KeyboardState& m) {
  validate(m);
  out += R"({"buttons":[)";
  for (size_t i = 0; i < m.buttons.size(); ++i) {
    if (i) out += ',';
    append_int(out, m.buttons[i]);
  }
  out += ']';
  opt_int(out, "timestamp", m.timestamp);
  out += '}';
}

void append_json(std::string& out, const MouseEvent& m) {
  validate(m);
  out += R"({"event_type":")";
  out += to_string(m.event_type);
  out += R"(","x":)";
  append_int(out, m.x);
  out += R"(,"y":)";
  append_int(out, m.y);
  if (m.button) {
    out += R"(,"button":")";
    out += to_string(*m.button);
    out += '"';
  }
  if (m.pressed) {
    out += R"(,"pressed":)";
    append_bool(out, *m.pressed);
  }
  opt_int(out, "dx", m.dx);
  opt_int(out, "dy", m.dy);
  opt_int(out, "timestamp", m.timestamp);
  out += '}';
}

void append_json(std::string& out, const MouseState& m) {
  validate(m);
  out += R"({"x":)";
  append_int(out, m.x);
  out += R"(,"y":)";
  append_int(out, m.y);
  out += R"(,"buttons":[)";
  for (size_t i = 0; i < m.buttons.size(); ++i) {
    if (i) out += ',';
    out += '"';
    out += to_string(m.buttons[i]);
    out += '"';
  }
  out += ']';
  opt_int(out, "timestamp", m.timestamp);
  out += '}';
}

void append_json(std::string& out, const RawMouseEvent& m) {
  validate(m);
  out += R"({"last_x":)";
  append_int(out, m.last_x);
  out += R"(,"last_y":)";
  append_int(out, m.last_y);
  out += R"(,"us_flags":)";
  append_int(out, m.us_flags);
  out += R"(,"button_flags":)";
  append_int(out, m.button_flags);
  out += R"(,"button_data":)";
  append_int(out, m.button_data);
  opt_int(out, "device_handle", m.device_handle);
  opt_int(out, "timestamp", m.timestamp);
  out += '}';
}

void append_json(std::string& out, const MediaRef& m) {
  out += R"({"uri":)";
  append_string(out, m.uri);
  opt_int(out, "pts_ns", m.pts_ns);
  out += '}';
}

void append_json(std::string& out, const ScreenCaptured& m) {
  validate(m);
  out += '{';
  bool first = true;
  auto sep = [&] {
    if (!first) out += ',';
    first = false;
  };
  if (m.utc_ns) {
    sep();
    append_key(out, "utc_ns");
    append_int(out, *m.utc_ns);
  }
  if (m.source_shape) {
    sep();
    append_key(out, "source_shape");
    shape_json(out, *m.source_shape);
  }
  if (m.shape) {
    sep();
    append_key(out, "shape");
    shape_json(out, *m.shape);
  }
  sep();
  append_key(out, "media_ref");
  append_json(out, *m.media_ref);
  out += '}';
}

void append_json(std::string& out, const WindowInfo& m) {
  validate(m);
  out += R"({"title":)";
  append_string(out, m.title);
  out += R"(,"rect":[)";
  for (int i = 0; i < 4; ++i) {
    if (i) out += ',';
    append_int(out, m.rect[i]);
  }
  out += R"(],"hWnd":)";
  append_int(out, m.hWnd);
  out += '}';
}

void append_json(std::string& out, const PointerBallisticsConfig& m) {
  validate(m);
  out += R"({"mouse_threshold1":)";
  append_int(out, m.mouse_threshold1);
  out += R"(,"mouse_threshold2":)";
  append_int(out, m.mouse_threshold2);
  out += R"(,"mouse_speed":)";
  append_int(out, m.mouse_speed);
  out += R"(,"mouse_sensitivity":)";
  append_int(out, m.mouse_sensitivity);
  out += R"(,"smooth_mouse_x_curve":)";
  append_string(out, m.smooth_mouse_x_curve);
  out += R"(,"smooth_mouse_y_curve":)";
  append_string(out, m.smooth_mouse_y_curve);
  out += '}';
}

void append_json(std::string& out, const AnyMessage& m) {
  std::visit([&](const auto& v) { append_json(out, v); }, m);
}

// ---------------------------------------------------------------------------
// Decoding

namespace {
using json::Cursor;

[[noreturn]] void unknown_key(Cursor& c, std::string_view type, std::string_view key) {
  c.fail(std::string(type) + ": unknown field '" + std::string(key) + "' (extra fields are not allowed)");
}
[[noreturn]] void missing(Cursor& c, std::string_view type, std::string_view key) {
  c.fail(std::string(type) + ": missing required field '" + std::string(key) + "'");
}

std::optional<int64_t> opt_int64(Cursor& c) {
  if (c.is_null()) return std::nullopt;
  return c.int64();
}

int64_t req_int64(Cursor& c, std::string_view type, std::string_view key) {
  if (c.is_null()) c.fail(std::string(type) + "." + std::string(key) + ": expected an integer, got null");
  return c.int64();
}

std::string_view req_string(Cursor& c, std::string_view type, std::string_view key) {
  if (c.peek() != '"') c.fail(std::string(type) + "." + std::string(key) + ": expected a string");
  return c.string();
}

std::optional<Shape> opt_shape(Cursor& c, std::string_view type, std::string_view key) {
  if (c.is_null()) return std::nullopt;
  size_t at = c.pos();
  if (c.peek() != '[') c.fail(std::string(type) + "." + std::string(key) + ": expected [width, height]");
  c.begin_array();
  int64_t v[2];
  int n = 0;
  while (c.next_element()) {
    if (n >= 2)
      c.fail_at(at, std::string(type) + "." + std::string(key) + ": expected exactly 2 integers (width, height)");
    v[n++] = c.int64();
  }
  if (n != 2)
    c.fail_at(at, std::string(type) + "." + std::string(key) + ": expected exactly 2 integers (width, height)");
  return Shape{v[0], v[1]};
}

template <class T>
T finish(Cursor& c, T m) {
  c.end();
  validate(m);
  return m;
}

MediaRef parse_media_ref(Cursor& c) {
  // Unknown keys are ignored (MediaRef has extra="ignore"); the legacy 0.5.0 form
  // {"type": embedded|external_image|external_video, "path", "pts_ns", "format", "data"} is converted.
  size_t at = c.pos();
  c.begin_object();
  MediaRef r;
  bool has_uri = false;
  std::string type, path, format, data;
  bool has_path = false, has_data = false;
  std::string_view k;
  while (c.next_key(k)) {
    if (k == "uri") {
      if (c.peek() != '"') c.fail("MediaRef.uri: expected a string");
      r.uri = c.string_copy();
      has_uri = true;
    } else if (k == "pts_ns") {
      r.pts_ns = opt_int64(c);
    } else if (k == "type") {
      if (c.is_null()) continue;
      type = c.string_copy();
    } else if (k == "path") {
      if (c.is_null()) continue;
      path = c.string_copy();
      has_path = true;
    } else if (k == "format") {
      if (c.is_null()) continue;
      format = c.string_copy();
    } else if (k == "data") {
      if (c.is_null()) continue;
      data = c.string_copy();
      has_data = true;
    } else {
      c.skip_value();
    }
  }
  if (!has_uri) {
    if (type == "embedded" && has_data) {
      r.uri = "data:image/" + (format.empty() ? std::string("png") : format) + ";base64," + data;
      r.pts_ns.reset();
    } else if (type == "external_image" && has_path) {
      r.uri = path;
      r.pts_ns.reset();
    } else if (type == "external_video" && has_path) {
      r.uri = path;
    } else {
      c.fail_at(at, "MediaRef: missing required field 'uri'");
    }
  }
  return r;
}

// Fast path for the canonical encoding (what the reference and d2e write: no
// whitespace, keys in declaration order, plain integers). Any deviation returns
// false and the general parser handles the payload, so errors and lax forms
// behave exactly the same either way.
class Canonical {
 public:
  explicit Canonical(std::string_view s) : p_(s.data()), e_(s.data() + s.size()) {}
  template <size_t N>
  bool lit(const char (&s)[N]) {
    constexpr size_t n = N - 1;
    if (static_cast<size_t>(e_ - p_) < n || std::memcmp(p_, s, n) != 0) return false;
    p_ += n;
    return true;
  }
  bool peek(char c) const { return p_ < e_ && *p_ == c; }
  bool int64(int64_t& out) {
    const char* q = p_;
    bool neg = q < e_ && *q == '-';
    q += neg;
    const char* d = q;
    uint64_t v = 0;
    while (q < e_ && static_cast<unsigned>(*q - '0') < 10 && q - d < 19) v = v * 10 + static_cast<unsigned>(*q++ - '0');
    size_t nd = static_cast<size_t>(q - d);
    if (nd == 0 || (nd > 1 && *d == '0')) return false;
    if (q < e_ && (static_cast<unsigned>(*q - '0') < 10 || *q == '.' || *q == 'e' || *q == 'E')) return false;
    if (nd == 19 && v > static_cast<uint64_t>(INT64_MAX) + (neg ? 1 : 0)) return false;
    if (nd == 19 && v < 1000000000000000000ULL) return false;  // wrapped
    out = neg ? static_cast<int64_t>(0 - v) : static_cast<int64_t>(v);
    p_ = q;
    return true;
  }
  bool done() const { return p_ == e_; }

 private:
  const char* p_;
  const char* e_;
};

bool fast_keyboard_event(std::string_view s, KeyboardEvent& m) {
  Canonical c(s);
  if (c.lit(R"({"event_type":"press","vk":)")) m.event_type = KeyEventType::Press;
  else if (c.lit(R"({"event_type":"release","vk":)")) m.event_type = KeyEventType::Release;
  else return false;
  if (!c.int64(m.vk)) return false;
  if (c.lit(R"(,"timestamp":)")) {
    int64_t t;
    if (!c.int64(t)) return false;
    m.timestamp = t;
  }
  return c.lit("}") && c.done() && m.vk >= -1 && m.vk <= 255;
}

bool fast_mouse_event(std::string_view s, MouseEvent& m) {
  Canonical c(s);
  char kind = s.size() > 15 ? s[15] : '\0';  // the first letter of the event type
  if (kind == 'm' && c.lit(R"({"event_type":"move","x":)")) m.event_type = MouseEventType::Move;
  else if (kind == 'c' && c.lit(R"({"event_type":"click","x":)")) m.event_type = MouseEventType::Click;
  else if (kind == 's' && c.lit(R"({"event_type":"scroll","x":)")) m.event_type = MouseEventType::Scroll;
  else return false;
  if (!c.int64(m.x) || !c.lit(R"(,"y":)") || !c.int64(m.y)) return false;
  if (c.lit(R"(,"button":")")) {
    if (c.lit(R"(left")")) m.button = MouseButton::Left;
    else if (c.lit(R"(right")")) m.button = MouseButton::Right;
    else if (c.lit(R"(middle")")) m.button = MouseButton::Middle;
    else if (c.lit(R"(unknown")")) m.button = MouseButton::Unknown;
    else if (c.lit(R"(x1")")) m.button = MouseButton::X1;
    else if (c.lit(R"(x2")")) m.button = MouseButton::X2;
    else return false;
  }
  if (c.lit(R"(,"pressed":true)")) m.pressed = true;
  else if (c.lit(R"(,"pressed":false)")) m.pressed = false;
  int64_t v;
  if (c.lit(R"(,"dx":)")) {
    if (!c.int64(v)) return false;
    m.dx = v;
  }
  if (c.lit(R"(,"dy":)")) {
    if (!c.int64(v)) return false;
    m.dy = v;
  }
  if (c.lit(R"(,"timestamp":)")) {
    if (!c.int64(v)) return false;
    m.timestamp = v;
  }
  return c.lit("}") && c.done();
}

bool fast_raw_mouse_event(std::string_view s, RawMouseEvent& m) {
  Canonical c(s);
  if (!c.lit(R"({"last_x":)") || !c.int64(m.last_x) || !c.lit(R"(,"last_y":)") || !c.int64(m.last_y) ||
      !c.lit(R"(,"us_flags":)") || !c.int64(m.us_flags) || !c.lit(R"(,"button_flags":)") || !c.int64(m.button_flags) ||
      !c.lit(R"(,"button_data":)") || !c.int64(m.button_data))
    return false;
  int64_t v;
  if (c.lit(R"(,"device_handle":)")) {
    if (!c.int64(v)) return false;
    m.device_handle = v;
  }
  if (c.lit(R"(,"timestamp":)")) {
    if (!c.int64(v)) return false;
    m.timestamp = v;
  }
  return c.lit("}") && c.done() && m.button_flags >= 0 && m.button_flags <= raw_mouse::kMaxButtonFlags;
}
}  // namespace

template <>
KeyboardEvent from_json<KeyboardEvent>(std::string_view text) {
  if (KeyboardEvent fast; fast_keyboard_event(text, fast)) return fast;
  Cursor c(text);
  KeyboardEvent m;
  bool has_type = false, has_vk = false;
  c.begin_object();
  std::string_view k;
  while (c.next_key(k)) {
    if (k == "event_type") {
      size_t at = c.pos();
      auto s = req_string(c, "KeyboardEvent", k);
      auto t = parse_key_event_type(s);
      if (!t) c.fail_at(at, "KeyboardEvent.event_type: expected 'press' or 'release', got '" + std::string(s) + "'");
      m.event_type = *t;
      has_type = true;
    } else if (k == "vk") {
      m.vk = req_int64(c, "KeyboardEvent", k);
      has_vk = true;
    } else if (k == "timestamp") {
      m.timestamp = opt_int64(c);
    } else {
      unknown_key(c, "KeyboardEvent", k);
    }
  }
  if (!has_type) missing(c, "KeyboardEvent", "event_type");
  if (!has_vk) missing(c, "KeyboardEvent", "vk");
  return finish(c, m);
}

template <>
KeyboardState from_json<KeyboardState>(std::string_view text) {
  Cursor c(text);
  KeyboardState m;
  bool has_buttons = false;
  c.begin_object();
  std::string_view k;
  while (c.next_key(k)) {
    if (k == "buttons" || k == "pressed_vk_list") {  // pressed_vk_list: files before 0.3.2
      if (c.peek() != '[') c.fail("KeyboardState.buttons: expected an array of integers");
      m.buttons.clear();
      c.begin_array();
      while (c.next_element()) {
        size_t at = c.pos();
        int64_t v = c.int64();
        if (v < 0 || v > 255)
          c.fail_at(at, "KeyboardState.buttons: each virtual-key code must be in 0..255, got " + std::to_string(v));
        if (std::find(m.buttons.begin(), m.buttons.end(), v) == m.buttons.end()) m.buttons.push_back(v);
      }
      has_buttons = true;
    } else if (k == "timestamp") {
      m.timestamp = opt_int64(c);
    } else {
      unknown_key(c, "KeyboardState", k);
    }
  }
  if (!has_buttons) missing(c, "KeyboardState", "buttons");
  return finish(c, m);
}

template <>
MouseEvent from_json<MouseEvent>(std::string_view text) {
  if (MouseEvent fast; fast_mouse_event(text, fast)) return fast;
  Cursor c(text);
  MouseEvent m;
  bool has_type = false, has_x = false, has_y = false;
  c.begin_object();
  std::string_view k;
  while (c.next_key(k)) {
    if (k == "event_type") {
      size_t at = c.pos();
      auto s = req_string(c, "MouseEvent", k);
      auto t = parse_mouse_event_type(s);
      if (!t)
        c.fail_at(at, "MouseEvent.event_type: expected 'move', 'click' or 'scroll', got '" + std::string(s) + "'");
      m.event_type = *t;
      has_type = true;
    } else if (k == "x") {
      m.x = req_int64(c, "MouseEvent", k);
      has_x = true;
    } else if (k == "y") {
      m.y = req_int64(c, "MouseEvent", k);
      has_y = true;
    } else if (k == "button") {
      if (c.is_null()) {
        m.button.reset();
        continue;
      }
      size_t at = c.pos();
      auto s = req_string(c, "MouseEvent", k);
      auto b = parse_mouse_button(s);
      if (!b)
        c.fail_at(at, "MouseEvent.button: expected one of unknown, left, middle, right, x1, x2, got '" +
                          std::string(s) + "'");
      m.button = *b;
    } else if (k == "pressed") {
      if (c.is_null()) m.pressed.reset();
      else m.pressed = c.boolean();
    } else if (k == "dx") {
      m.dx = opt_int64(c);
    } else if (k == "dy") {
      m.dy = opt_int64(c);
    } else if (k == "timestamp") {
      m.timestamp = opt_int64(c);
    } else {
      unknown_key(c, "MouseEvent", k);
    }
  }
  if (!has_type) missing(c, "MouseEvent", "event_type");
  if (!has_x) missing(c, "MouseEvent", "x");
  if (!has_y) missing(c, "MouseEvent", "y");
  return finish(c, m);
}

template <>
MouseState from_json<MouseState>(std::string_view text) {
  Cursor c(text);
  MouseState m;
  bool has_x = false, has_y = false, has_buttons = false;
  c.begin_object();
  std::string_view k;
  while (c.next_key(k)) {
    if (k == "x") {
      m.x = req_int64(c, "MouseState", k);
      has_x = true;
    } else if (k == "y") {
      m.y = req_int64(c, "MouseState", k);
      has_y = true;
    } else if (k == "buttons") {
      if (c.peek() != '[') c.fail("MouseState.buttons: expected an array of button names");
      m.buttons.clear();
      c.begin_array();
      while (c.next_element()) {
        size_t at = c.pos();
        auto s = req_string(c, "MouseState", "buttons");
        auto b = parse_mouse_button(s);
        if (!b)
          c.fail_at(at, "MouseState.buttons: expected one of unknown, left, middle, right, x1, x2, got '" +
                            std::string(s) + "'");
        if (std::find(m.buttons.begin(), m.buttons.end(), *b) == m.buttons.end()) m.buttons.push_back(*b);
      }
      has_buttons = true;
    } else if (k == "timestamp") {
      m.timestamp = opt_int64(c);
    } else {
      unknown_key(c, "MouseState", k);
    }
  }
  if (!has_x) missing(c, "MouseState", "x");
  if (!has_y) missing(c, "MouseState", "y");
  if (!has_buttons) missing(c, "MouseState", "buttons");
  return finish(c, m);
}

template <>
RawMouseEvent from_json<RawMouseEvent>(std::string_view text) {
  if (RawMouseEvent fast; fast_raw_mouse_event(text, fast)) return fast;
  Cursor c(text);
  RawMouseEvent m;
  bool has_x = false, has_y = false, has_button_data = false;
  std::optional<int64_t> legacy_dx, legacy_dy;
  c.begin_object();
  std::string_view k;
  while (c.next_key(k)) {
    if (k == "last_x") {
      m.last_x = req_int64(c, "RawMouseEvent", k);
      has_x = true;
    } else if (k == "last_y") {
      m.last_y = req_int64(c, "RawMouseEvent", k);
      has_y = true;
    } else if (k == "us_flags") {
      m.us_flags = req_int64(c, "RawMouseEvent", k);
    } else if (k == "button_flags") {
      m.button_flags = req_int64(c, "RawMouseEvent", k);
    } else if (k == "button_data") {
      m.button_data = req_int64(c, "RawMouseEvent", k);
      has_button_data = true;
    } else if (k == "device_handle") {
      m.device_handle = opt_int64(c);
    } else if (k == "timestamp") {
      m.timestamp = opt_int64(c);
    } else if (k == "dx") {  // before 0.5.5
      legacy_dx = req_int64(c, "RawMouseEvent", k);
    } else if (k == "dy") {
      legacy_dy = req_int64(c, "RawMouseEvent", k);
    } else {
      unknown_key(c, "RawMouseEvent", k);
    }
  }
  if (!has_x && !has_y && legacy_dx && legacy_dy) {
    // Pre-0.5.5 form: the old recorder stored the button flags in button_data.
    m.last_x = *legacy_dx;
    m.last_y = *legacy_dy;
    m.us_flags = 0;
    if (has_button_data) {
      m.button_flags = m.button_data;
      m.button_data = 0;
    }
    has_x = has_y = true;
  } else if (legacy_dx || legacy_dy) {
    unknown_key(c, "RawMouseEvent", legacy_dx ? "dx" : "dy");
  }
  if (!has_x) missing(c, "RawMouseEvent", "last_x");
  if (!has_y) missing(c, "RawMouseEvent", "last_y");
  c.end();
  if (m.button_flags < 0 || m.button_flags > raw_mouse::kMaxButtonFlags)
    throw DecodeError("RawMouseEvent.button_flags must be in 0..0xFFF, got " + std::to_string(m.button_flags));
  return m;
}

template <>
MediaRef from_json<MediaRef>(std::string_view text) {
  Cursor c(text);
  MediaRef r = parse_media_ref(c);
  c.end();
  return r;
}

template <>
ScreenCaptured from_json<ScreenCaptured>(std::string_view text) {
  Cursor c(text);
  ScreenCaptured m;
  std::optional<std::string> legacy_path;
  std::optional<int64_t> legacy_pts;
  c.begin_object();
  std::string_view k;
  while (c.next_key(k)) {
    if (k == "utc_ns") {
      m.utc_ns = opt_int64(c);
    } else if (k == "source_shape" || k == "original_shape") {  // original_shape: 0.4.x
      m.source_shape = opt_shape(c, "ScreenCaptured", k);
    } else if (k == "shape") {
      m.shape = opt_shape(c, "ScreenCaptured", k);
    } else if (k == "media_ref") {
      if (c.is_null()) m.media_ref.reset();
      else m.media_ref = parse_media_ref(c);
    } else if (k == "path") {  // 0.3.x ScreenEmitted and 0.4.x ScreenCaptured
      if (c.is_null()) continue;
      legacy_path = std::string(req_string(c, "ScreenCaptured", k));
    } else if (k == "pts") {
      legacy_pts = opt_int64(c);
    } else {
      unknown_key(c, "ScreenCaptured", k);
    }
  }
  c.end();
  if (!m.media_ref && legacy_path) m.media_ref = MediaRef{*legacy_path, legacy_pts};
  if (!m.media_ref)
    throw DecodeError("ScreenCaptured: media_ref is missing (Either frame_arr or media_ref must be provided)");
  validate(m);
  return m;
}

template <>
WindowInfo from_json<WindowInfo>(std::string_view text) {
  Cursor c(text);
  WindowInfo m;
  bool has_title = false, has_rect = false, has_hwnd = false;
  c.begin_object();
  std::string_view k;
  while (c.next_key(k)) {
    if (k == "title") {
      m.title = std::string(req_string(c, "WindowInfo", k));
      has_title = true;
    } else if (k == "rect") {
      size_t at = c.pos();
      if (c.peek() != '[') c.fail("WindowInfo.rect: expected [left, top, right, bottom]");
      c.begin_array();
      int n = 0;
      while (c.next_element()) {
        if (n >= 4) c.fail_at(at, "WindowInfo.rect: expected exactly 4 integers (left, top, right, bottom)");
        m.rect[n++] = c.int64();
      }
      if (n != 4)
        c.fail_at(at,
                  "WindowInfo.rect: expected exactly 4 integers (left, top, right, bottom), got " + std::to_string(n));
      has_rect = true;
    } else if (k == "hWnd") {
      m.hWnd = req_int64(c, "WindowInfo", k);
      has_hwnd = true;
    } else {
      unknown_key(c, "WindowInfo", k);
    }
  }
  if (!has_title) missing(c, "WindowInfo", "title");
  if (!has_rect) missing(c, "WindowInfo", "rect");
  if (!has_hwnd) missing(c, "WindowInfo", "hWnd");
  return finish(c, m);
}

template <>
PointerBallisticsConfig from_json<PointerBallisticsConfig>(std::string_view text) {
  Cursor c(text);
  PointerBallisticsConfig m;
  c.begin_object();
  std::string_view k;
  while (c.next_key(k)) {
    if (k == "mouse_threshold1" || k == "MouseThreshold1")
      m.mouse_threshold1 = req_int64(c, "PointerBallisticsConfig", k);
    else if (k == "mouse_threshold2" || k == "MouseThreshold2")
      m.mouse_threshold2 = req_int64(c, "PointerBallisticsConfig", k);
    else if (k == "mouse_speed" || k == "MouseSpeed") m.mouse_speed = req_int64(c, "PointerBallisticsConfig", k);
    else if (k == "mouse_sensitivity" || k == "MouseSensitivity")
      m.mouse_sensitivity = req_int64(c, "PointerBallisticsConfig", k);
    else if (k == "smooth_mouse_x_curve" || k == "SmoothMouseXCurve")
      m.smooth_mouse_x_curve = std::string(req_string(c, "PointerBallisticsConfig", k));
    else if (k == "smooth_mouse_y_curve" || k == "SmoothMouseYCurve")
      m.smooth_mouse_y_curve = std::string(req_string(c, "PointerBallisticsConfig", k));
    else unknown_key(c, "PointerBallisticsConfig", k);
  }
  return finish(c, m);
}

AnyMessage decode(MessageType type, std::string_view json) {
  switch (type) {
    case MessageType::KeyboardEvent: return from_json<KeyboardEvent>(json);
    case MessageType::KeyboardState: return from_json<KeyboardState>(json);
    case MessageType::MouseEvent: return from_json<MouseEvent>(json);
    case MessageType::MouseState: return from_json<MouseState>(json);
    case MessageType::RawMouseEvent: return from_json<RawMouseEvent>(json);
    case MessageType::ScreenCaptured: return from_json<ScreenCaptured>(json);
    case MessageType::WindowInfo: return from_json<WindowInfo>(json);
    case MessageType::PointerBallisticsConfig: return from_json<PointerBallisticsConfig>(json);
  }
  throw Error("internal: unknown message type");
}

MessageType type_of(const AnyMessage& m) {
  return std::visit([](const auto& v) { return std::decay_t<decltype(v)>::kType; }, m);
}

// ---------------------------------------------------------------------------
// Metadata helpers

namespace {
int64_t parse_metadata_int(const std::map<std::string, std::string>& md, const std::string& name,
                           const std::string& snake, int64_t def, std::string_view record) {
  auto it = md.find(name);
  if (it == md.end()) it = md.find(snake);
  if (it == md.end()) return def;
  try {
    json::Cursor c(it->second);
    if (c.peek() == '"' || it->second.empty()) throw DecodeError("not an integer");
    int64_t v = c.int64();
    c.end();
    return v;
  } catch (const DecodeError&) {
    throw ValidationError("metadata '" + std::string(record) + "': " + name + " must be an integer, got '" +
                          it->second + "'");
  }
}

bool is_hex(std::string_view s) {
  if (s.empty()) return false;
  for (char ch : s)
    if (!((ch >= '0' && ch <= '9') || (ch >= 'a' && ch <= 'f') || (ch >= 'A' && ch <= 'F'))) return false;
  return true;
}

std::string curve_to_hex(const std::string& v, std::string_view def) {
  if (!PointerBallisticsConfig::is_legacy_curve(v)) return v;
  if (v.empty() || v == "None" || v == "null") return std::string(def);
  try {
    auto bytes = base64_decode(v);
    static const char hex[] = "0123456789abcdef";
    std::string out;
    for (uint8_t b : bytes) {
      out += hex[b >> 4];
      out += hex[b & 15];
    }
    return out.empty() ? std::string(def) : out;
  } catch (const DecodeError&) {
    return std::string(def);
  }
}
}  // namespace

bool PointerBallisticsConfig::is_legacy_curve(std::string_view v) {
  if (v.empty() || v == "None" || v == "null") return true;
  if (v.find_first_of("+/=") != std::string_view::npos) return true;
  return !is_hex(v);
}

std::map<std::string, std::string> PointerBallisticsConfig::to_metadata() const {
  return {
      {"MouseThreshold1", std::to_string(mouse_threshold1)}, {"MouseThreshold2", std::to_string(mouse_threshold2)},
      {"MouseSpeed", std::to_string(mouse_speed)},           {"MouseSensitivity", std::to_string(mouse_sensitivity)},
      {"SmoothMouseXCurve", smooth_mouse_x_curve},           {"SmoothMouseYCurve", smooth_mouse_y_curve}};
}

PointerBallisticsConfig PointerBallisticsConfig::from_metadata(const std::map<std::string, std::string>& md) {
  PointerBallisticsConfig c;
  c.mouse_threshold1 = parse_metadata_int(md, "MouseThreshold1", "mouse_threshold1", 6, kMetadataName);
  c.mouse_threshold2 = parse_metadata_int(md, "MouseThreshold2", "mouse_threshold2", 10, kMetadataName);
  c.mouse_speed = parse_metadata_int(md, "MouseSpeed", "mouse_speed", 1, kMetadataName);
  c.mouse_sensitivity = parse_metadata_int(md, "MouseSensitivity", "mouse_sensitivity", 10, kMetadataName);
  auto curve = [&](const char* pascal, const char* snake, std::string_view def) {
    auto it = md.find(pascal);
    if (it == md.end()) it = md.find(snake);
    return curve_to_hex(it == md.end() ? std::string() : it->second, def);
  };
  c.smooth_mouse_x_curve = curve("SmoothMouseXCurve", "smooth_mouse_x_curve", kDefaultXCurve);
  c.smooth_mouse_y_curve = curve("SmoothMouseYCurve", "smooth_mouse_y_curve", kDefaultYCurve);
  return c;
}

std::map<std::string, std::string> KeyboardRepeatTiming::to_metadata() const {
  return {{"keyboard_delay", std::to_string(keyboard_delay)}, {"keyboard_speed", std::to_string(keyboard_speed)}};
}

KeyboardRepeatTiming KeyboardRepeatTiming::from_metadata(const std::map<std::string, std::string>& md) {
  KeyboardRepeatTiming t;
  t.keyboard_delay = static_cast<int>(parse_metadata_int(md, "keyboard_delay", "keyboard_delay", 1, kMetadataName));
  t.keyboard_speed = static_cast<int>(parse_metadata_int(md, "keyboard_speed", "keyboard_speed", 31, kMetadataName));
  if (t.keyboard_delay < 0 || t.keyboard_delay > 3)
    throw ValidationError("metadata 'keyboard_repeat_timing': keyboard_delay must be in 0..3, got " +
                          std::to_string(t.keyboard_delay));
  if (t.keyboard_speed < 0 || t.keyboard_speed > 31)
    throw ValidationError("metadata 'keyboard_repeat_timing': keyboard_speed must be in 0..31, got " +
                          std::to_string(t.keyboard_speed));
  return t;
}

}  // namespace d2e::owa
