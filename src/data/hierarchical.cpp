#include "data/hierarchical.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <charconv>

namespace d2e::data {

namespace {

inline int64_t floor_div(int64_t a, int64_t b) {
  int64_t q = a / b;
  if ((a % b != 0) && ((a < 0) != (b < 0))) --q;
  return q;
}
inline int64_t floor_mod(int64_t a, int64_t b) { return a - floor_div(a, b) * b; }

// Most significant digit first; every digit (the first included) is taken modulo its base.
std::vector<unsigned> to_digits(int64_t value, std::initializer_list<unsigned> bases) {
  std::vector<unsigned> d(bases.size());
  int64_t r = value;
  size_t i = bases.size();
  for (auto it = std::rbegin(bases); it != std::rend(bases); ++it) {
    d[--i] = static_cast<unsigned>(floor_mod(r, *it));
    r = floor_div(r, *it);
  }
  return d;
}

int64_t from_digits(const std::vector<unsigned>& d, std::initializer_list<unsigned> bases, bool is_signed) {
  int64_t v = 0, total = 1;
  size_t i = 0;
  for (unsigned b : bases) {
    v = v * b + d[i++];
    total *= b;
  }
  if (is_signed && v >= total / 2) v -= total;
  return v;
}

int64_t scroll_units(int32_t data) {
  int64_t b = data;
  if (b >= 32768) b -= 65536;
  return floor_div(b, 120);
}

unsigned number_token(std::string_view tok, unsigned base) {
  if (tok.size() < 3 || tok.front() != '<' || tok.back() != '>')
    throw InvalidTokenError(fmt::format("Invalid token format: {}", tok));
  auto digits = tok.substr(1, tok.size() - 2);
  unsigned v = 0;
  auto [p, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), v);
  if (ec != std::errc() || p != digits.data() + digits.size() || v >= base)
    throw InvalidTokenError(fmt::format("Invalid token format: {} (expected <0>..<{}>)", tok, base - 1));
  return v;
}

}  // namespace

std::vector<std::string> HierarchicalEncoder::event_tokens() {
  std::vector<std::string> t = {"<EVENT_START>", "<EVENT_END>", "<KEYBOARD>", "<MOUSE>",
                                "<SCREEN>",      "<press>",     "<release>"};
  for (int i = 0; i < 256; ++i) t.push_back(fmt::format("<{}>", i));
  return t;
}

std::vector<std::string> HierarchicalEncoder::vocabulary_tokens() const {
  auto t = event_tokens();
  image_.append_tokens(t);
  return t;
}

Event HierarchicalEncoder::canonical_event(const Event& e) {
  Event c = e;
  c.timestamp_ns = floor_mod(floor_div(e.timestamp_ns, kTimestampUnitNs), kTimestampUnits) * kTimestampUnitNs;
  if (e.kind == EventKind::MouseRaw) {
    c.dx = std::clamp(e.dx, kMinDelta, kMaxDelta);
    c.dy = std::clamp(e.dy, kMinDelta, kMaxDelta);
    c.button_data = e.button_data != 0 ? static_cast<int32_t>(scroll_units(e.button_data) * 120) : 0;
  }
  return c;
}

std::string HierarchicalEncoder::encode_text(const Event& e, EncodeStats* stats) const {
  std::string s = "<EVENT_START>";
  s += e.kind == EventKind::Keyboard ? "<KEYBOARD>" : e.kind == EventKind::MouseRaw ? "<MOUSE>" : "<SCREEN>";
  for (unsigned d : to_digits(floor_div(e.timestamp_ns, kTimestampUnitNs), {16, 10, 10})) s += fmt::format("<{}>", d);
  switch (e.kind) {
    case EventKind::Keyboard:
      if (e.vk > 255) throw InvalidInputError(fmt::format("cannot encode {}: vk outside 0..255", to_string(e)));
      s += fmt::format("<{}>", e.vk);
      s += e.action == KeyAction::Press ? "<press>" : "<release>";
      break;
    case EventKind::MouseRaw: {
      if (e.button_flags > kMaxButtonFlags)
        throw InvalidInputError(fmt::format("cannot encode {}: button_flags above 0xFFF", to_string(e)));
      int32_t dx = std::clamp(e.dx, kMinDelta, kMaxDelta), dy = std::clamp(e.dy, kMinDelta, kMaxDelta);
      if (stats && (dx != e.dx || dy != e.dy)) {
        ++stats->clamped_events;
        stats->clamped_values += (dx != e.dx) + (dy != e.dy);
      }
      auto ddx = to_digits(dx, {2, 20, 10, 10}), ddy = to_digits(dy, {2, 20, 10, 10});
      for (size_t i = 0; i < 4; ++i) s += fmt::format("<{}><{}>", ddx[i], ddy[i]);
      s += fmt::format("<{}><{}><{}>", (e.button_flags >> 8) & 0xF, (e.button_flags >> 4) & 0xF, e.button_flags & 0xF);
      if (e.button_data != 0) {
        int64_t sc = scroll_units(e.button_data);
        if (sc < kMinScroll || sc > kMaxScroll)
          throw InvalidInputError(
              fmt::format("Mouse scroll value {} is outside valid range [{}, {}]", sc, kMinScroll, kMaxScroll));
        for (unsigned d : to_digits(sc, {2, 10})) s += fmt::format("<{}>", d);
      }
      break;
    }
    case EventKind::Screen: s += image_.placeholder; break;
  }
  return s + "<EVENT_END>";
}

Event HierarchicalEncoder::decode_text(std::string_view text, const Event* frame) const {
  while (!text.empty() && std::isspace(static_cast<unsigned char>(text.front()))) text.remove_prefix(1);
  while (!text.empty() && std::isspace(static_cast<unsigned char>(text.back()))) text.remove_suffix(1);
  constexpr std::string_view kStart = "<EVENT_START>", kEnd = "<EVENT_END>";
  if (text.size() < kStart.size() + kEnd.size() || text.substr(0, kStart.size()) != kStart ||
      text.substr(text.size() - kEnd.size()) != kEnd)
    throw InvalidTokenError("Missing EVENT_START or EVENT_END tokens");
  std::string_view body = text.substr(kStart.size(), text.size() - kStart.size() - kEnd.size());
  // Collapse an expanded image block back to the placeholder.
  std::string collapsed;
  if (!image_.prefix.empty()) {
    size_t a = body.find(image_.prefix);
    size_t b = a == std::string_view::npos ? a : body.find(image_.suffix, a + image_.prefix.size());
    if (b != std::string_view::npos) {
      collapsed = std::string(body.substr(0, a)) + image_.placeholder +
                  std::string(body.substr(b + image_.suffix.size()));
      body = collapsed;
    }
  }
  std::vector<std::string_view> t;
  for (size_t i = 0; (i = body.find('<', i)) != std::string_view::npos;) {
    size_t j = body.find('>', i + 1);
    if (j == std::string_view::npos) break;
    t.push_back(body.substr(i, j - i + 1));
    i = j + 1;
  }
  if (t.size() < 4) throw InvalidTokenError("Token sequence too short");
  Event e;
  std::vector<unsigned> ts = {number_token(t[1], 16), number_token(t[2], 10), number_token(t[3], 10)};
  e.timestamp_ns = from_digits(ts, {16, 10, 10}, false) * kTimestampUnitNs;
  auto data = std::span<const std::string_view>(t).subspan(4);
  if (t[0] == "<KEYBOARD>") {
    e.kind = EventKind::Keyboard;
    if (data.size() != 2) throw InvalidTokenError(fmt::format("Expected 2 keyboard tokens, got {}", data.size()));
    e.vk = number_token(data[0], 256);
    if (data[1] == "<press>") e.action = KeyAction::Press;
    else if (data[1] == "<release>") e.action = KeyAction::Release;
    else throw UnsupportedTokenError(fmt::format("Unsupported event type {}", data[1]));
  } else if (t[0] == "<MOUSE>") {
    e.kind = EventKind::MouseRaw;
    if (data.size() != 11 && data.size() != 13)
      throw InvalidTokenError(fmt::format("Expected 11 to 13 mouse tokens, got {}", data.size()));
    static constexpr unsigned kBases[4] = {2, 20, 10, 10};
    std::vector<unsigned> dx(4), dy(4);
    for (size_t i = 0; i < 4; ++i) {
      dx[i] = number_token(data[2 * i], kBases[i]);
      dy[i] = number_token(data[2 * i + 1], kBases[i]);
    }
    e.dx = static_cast<int32_t>(from_digits(dx, {2, 20, 10, 10}, true));
    e.dy = static_cast<int32_t>(from_digits(dy, {2, 20, 10, 10}, true));
    e.button_flags = number_token(data[8], 16) << 8 | number_token(data[9], 16) << 4 | number_token(data[10], 16);
    if (data.size() == 13) {
      std::vector<unsigned> sd = {number_token(data[11], 2), number_token(data[12], 10)};
      e.button_data = static_cast<int32_t>(from_digits(sd, {2, 10}, true) * 120);
    }
  } else if (t[0] == "<SCREEN>") {
    e.kind = EventKind::Screen;
    if (data.size() != 1 || data[0] != image_.placeholder)
      throw InvalidTokenError(fmt::format("Expected exactly one {} in a screen event", image_.placeholder));
    if (frame) e.uri_index = frame->uri_index, e.pts_ns = frame->pts_ns;
  } else {
    throw UnsupportedTokenError(fmt::format("Unknown event type {}", t[0]));
  }
  return e;
}

}  // namespace d2e::data
