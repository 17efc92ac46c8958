// The desktop message types of OWAMcap (owa-msgs 0.6.6), their JSON encoding and
// validation.
//
// Encoding (to_json / append_json) is byte-identical to the reference writer's
// `model_dump_json(exclude_none=True)`: keys in field declaration order, fields
// without a value omitted, compact, raw UTF-8, int64 exact.
// Decoding (from_json<T>) accepts what the reference writes, with pydantic's lax
// scalar rules ("65" and 65.0 for an integer), rejects unknown keys (extra="forbid")
// except inside media_ref, and also accepts the legacy forms of older files
// (0.3.x ScreenEmitted path/pts, 0.4.x original_shape/path/pts, 0.5.0 typed
// media_ref, pre-0.5.5 RawMouseEvent dx/dy, pre-0.3.2 pressed_vk_list).
// Every decoded message is validated; validate() throws ValidationError.
#pragma once

#include "owa/errors.hpp"
#include "owa/media_ref.hpp"

#include <array>
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

namespace d2e::owa {

enum class MessageType {
  KeyboardEvent,
  KeyboardState,
  MouseEvent,
  MouseState,
  RawMouseEvent,
  ScreenCaptured,
  WindowInfo,
  PointerBallisticsConfig,
};

struct TypeInfo {
  MessageType type;
  std::string_view name;        // "desktop/KeyboardEvent"
  std::string_view domain;      // "desktop"
  std::string_view class_name;  // "KeyboardEvent"
  std::string_view module;      // Python module of the reference class
  std::string_view schema;      // exact jsonschema data the reference writes
  std::string_view topic;       // topic ocap records it on ("" if none)
  std::string_view summary;     // one line
};

const std::vector<TypeInfo>& message_types();  // in registry order
const TypeInfo& type_info(MessageType type);
// Finds a type by schema name: the current domain name ("desktop/MouseEvent") or a
// legacy module name ("owa.env.desktop.msg.MouseEvent", "owa_env_desktop.MouseEvent",
// "owa.env.gst.msg.ScreenEmitted"). nullptr when unknown.
const TypeInfo* find_type(std::string_view schema_name);
// True for the legacy (module-style) names find_type() accepts.
bool is_legacy_type_name(std::string_view schema_name);

// ---------------------------------------------------------------------------
enum class KeyEventType { Press, Release };
enum class MouseEventType { Move, Click, Scroll };
enum class MouseButton { Unknown, Left, Middle, Right, X1, X2 };

std::string_view to_string(KeyEventType t);
std::string_view to_string(MouseEventType t);
std::string_view to_string(MouseButton b);
std::optional<KeyEventType> parse_key_event_type(std::string_view s);
std::optional<MouseEventType> parse_mouse_event_type(std::string_view s);
std::optional<MouseButton> parse_mouse_button(std::string_view s);

// (width, height)
struct Shape {
  int64_t width = 0, height = 0;
  bool operator==(const Shape&) const = default;
};

struct KeyboardEvent {
  static constexpr MessageType kType = MessageType::KeyboardEvent;
  KeyEventType event_type = KeyEventType::Press;
  int64_t vk = 0;  // Windows virtual-key code, -1..255 (-1: unknown key)
  std::optional<int64_t> timestamp;
  bool operator==(const KeyboardEvent&) const = default;
};

struct KeyboardState {
  static constexpr MessageType kType = MessageType::KeyboardState;
  std::vector<int64_t> buttons;  // a set of VK codes 0..255 (order as stored, duplicates collapsed)
  std::optional<int64_t> timestamp;
  bool operator==(const KeyboardState&) const = default;
};

struct MouseEvent {
  static constexpr MessageType kType = MessageType::MouseEvent;
  MouseEventType event_type = MouseEventType::Move;
  int64_t x = 0, y = 0;
  std::optional<MouseButton> button;
  std::optional<bool> pressed;
  std::optional<int64_t> dx, dy;  // scroll deltas
  std::optional<int64_t> timestamp;
  bool operator==(const MouseEvent&) const = default;
};

struct MouseState {
  static constexpr MessageType kType = MessageType::MouseState;
  int64_t x = 0, y = 0;
  std::vector<MouseButton> buttons;  // a set
  std::optional<int64_t> timestamp;
  bool operator==(const MouseState&) const = default;
};

// RAWMOUSE usFlags and usButtonFlags bits.
namespace raw_mouse {
inline constexpr int64_t kMoveRelative = 0, kMoveAbsolute = 1, kVirtualDesktop = 2, kAttributesChanged = 4,
                         kMoveNoCoalesce = 8;
inline constexpr int64_t kLeftDown = 0x1, kLeftUp = 0x2, kRightDown = 0x4, kRightUp = 0x8, kMiddleDown = 0x10,
                         kMiddleUp = 0x20, kButton4Down = 0x40, kButton4Up = 0x80, kButton5Down = 0x100,
                         kButton5Up = 0x200, kWheel = 0x400, kHWheel = 0x800;
inline constexpr int64_t kMaxButtonFlags = 0xFFF;
}  // namespace raw_mouse

struct RawMouseEvent {
  static constexpr MessageType kType = MessageType::RawMouseEvent;
  int64_t last_x = 0, last_y = 0;
  int64_t us_flags = 0;
  int64_t button_flags = 0;  // <= 0xFFF
  int64_t button_data = 0;   // USHORT: wheel delta as unsigned 16-bit
  std::optional<int64_t> device_handle;
  std::optional<int64_t> timestamp;
  bool operator==(const RawMouseEvent&) const = default;

  bool is_relative() const { return us_flags == 0; }
  // Movement delta; throws ValidationError unless the movement is relative (us_flags == 0).
  int64_t dx() const;
  int64_t dy() const;
  // Wheel delta as a signed value (120 per notch; negative = towards the user / left);
  // 0 unless WHEEL or HWHEEL is set.
  int wheel_delta() const;
  int vertical_wheel() const { return (button_flags & raw_mouse::kWheel) ? wheel_delta() : 0; }
  int horizontal_wheel() const { return (button_flags & raw_mouse::kHWheel) ? wheel_delta() : 0; }
};

// A button transition decoded from RawMouseEvent::button_flags.
struct RawButtonAction {
  MouseButton button;
  bool pressed;
  bool operator==(const RawButtonAction&) const = default;
};
std::vector<RawButtonAction> raw_button_actions(int64_t button_flags);
// "LEFT_DOWN|WHEEL", "NOP" for 0; unknown bits as hex.
std::string button_flags_string(int64_t button_flags);
std::string us_flags_string(int64_t us_flags);

struct ScreenCaptured {
  static constexpr MessageType kType = MessageType::ScreenCaptured;
  std::optional<int64_t> utc_ns;
  std::optional<Shape> source_shape;
  std::optional<Shape> shape;
  std::optional<MediaRef> media_ref;  // required to serialize
  bool operator==(const ScreenCaptured&) const = default;
};

struct WindowInfo {
  static constexpr MessageType kType = MessageType::WindowInfo;
  std::string title;
  std::array<int64_t, 4> rect{};  // left, top, right, bottom
  int64_t hWnd = 0;
  bool operator==(const WindowInfo&) const = default;
  int64_t width() const { return rect[2] - rect[0]; }
  int64_t height() const { return rect[3] - rect[1]; }
};

struct PointerBallisticsConfig {
  static constexpr MessageType kType = MessageType::PointerBallisticsConfig;
  static constexpr std::string_view kDefaultXCurve =
      "0000000000000000156e000000000000004001000000000029dc0300000000000000280000000000";
  static constexpr std::string_view kDefaultYCurve =
      "0000000000000000fd11010000000000002404000000000000fc12000000000000c0bb0100000000";
  int64_t mouse_threshold1 = 6;
  int64_t mouse_threshold2 = 10;
  int64_t mouse_speed = 1;
  int64_t mouse_sensitivity = 10;
  std::string smooth_mouse_x_curve{kDefaultXCurve};
  std::string smooth_mouse_y_curve{kDefaultYCurve};
  bool operator==(const PointerBallisticsConfig&) const = default;

  // The metadata record ocap writes (name "pointer_ballistics_config"):
  // PascalCase keys, every value a string.
  static constexpr std::string_view kMetadataName = "pointer_ballistics_config";
  std::map<std::string, std::string> to_metadata() const;
  // Accepts PascalCase or snake_case keys; legacy (pre-0.5.6) curves stored as
  // base64 or "None" are converted to hex (defaults when unreadable).
  static PointerBallisticsConfig from_metadata(const std::map<std::string, std::string>& metadata);
  // True if a curve value is in the legacy form (null-like, base64, or not hex).
  static bool is_legacy_curve(std::string_view value);
};

// Metadata record "keyboard_repeat_timing" (raw SPI_GETKEYBOARDDELAY / SPI_GETKEYBOARDSPEED).
struct KeyboardRepeatTiming {
  static constexpr std::string_view kMetadataName = "keyboard_repeat_timing";
  int keyboard_delay = 1;   // 0..3
  int keyboard_speed = 31;  // 0..31
  double delay_seconds() const { return 0.25 + 0.25 * keyboard_delay; }
  double repeat_interval_seconds() const { return 2.5 + keyboard_speed * 27.5 / 31; }  // reciprocal of the rate
  std::map<std::string, std::string> to_metadata() const;
  static KeyboardRepeatTiming from_metadata(const std::map<std::string, std::string>& metadata);
};

using AnyMessage = std::variant<KeyboardEvent, KeyboardState, MouseEvent, MouseState, RawMouseEvent, ScreenCaptured,
                                WindowInfo, PointerBallisticsConfig>;

// ---------------------------------------------------------------------------
// Encoding. Throws ValidationError for invalid values (and for a ScreenCaptured
// without media_ref: "Cannot serialize without media_ref").
void append_json(std::string& out, const KeyboardEvent& m);
void append_json(std::string& out, const KeyboardState& m);
void append_json(std::string& out, const MouseEvent& m);
void append_json(std::string& out, const MouseState& m);
void append_json(std::string& out, const RawMouseEvent& m);
void append_json(std::string& out, const ScreenCaptured& m);
void append_json(std::string& out, const WindowInfo& m);
void append_json(std::string& out, const PointerBallisticsConfig& m);
void append_json(std::string& out, const MediaRef& m);  // as inside ScreenCaptured (pts_ns omitted if none)
void append_json(std::string& out, const AnyMessage& m);

template <class T>
std::string to_json(const T& m) {
  std::string s;
  append_json(s, m);
  return s;
}

// Decoding: parse + validate. Throws DecodeError (bad JSON, wrong types, unknown
// keys; with the byte offset) or ValidationError.
template <class T>
T from_json(std::string_view json);
template <>
KeyboardEvent from_json<KeyboardEvent>(std::string_view json);
template <>
KeyboardState from_json<KeyboardState>(std::string_view json);
template <>
MouseEvent from_json<MouseEvent>(std::string_view json);
template <>
MouseState from_json<MouseState>(std::string_view json);
template <>
RawMouseEvent from_json<RawMouseEvent>(std::string_view json);
template <>
ScreenCaptured from_json<ScreenCaptured>(std::string_view json);
template <>
WindowInfo from_json<WindowInfo>(std::string_view json);
template <>
PointerBallisticsConfig from_json<PointerBallisticsConfig>(std::string_view json);
template <>
MediaRef from_json<MediaRef>(std::string_view json);

AnyMessage decode(MessageType type, std::string_view json);
MessageType type_of(const AnyMessage& m);

void validate(const KeyboardEvent& m);
void validate(const KeyboardState& m);
void validate(const MouseEvent& m);
void validate(const MouseState& m);
void validate(const RawMouseEvent& m);
void validate(const ScreenCaptured& m);
void validate(const WindowInfo& m);
void validate(const PointerBallisticsConfig& m);
void validate(const AnyMessage& m);

template <class T>
struct MessageTraits {
  static const TypeInfo& info() { return type_info(T::kType); }
};

}  // namespace d2e::owa
