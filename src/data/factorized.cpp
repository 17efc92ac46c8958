#include "data/factorized.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cstdlib>

namespace d2e::data {

namespace {

inline int64_t floor_div(int64_t a, int64_t b) {
  int64_t q = a / b;
  if ((a % b != 0) && ((a < 0) != (b < 0))) --q;
  return q;
}
inline int64_t floor_mod(int64_t a, int64_t b) { return a - floor_div(a, b) * b; }

inline int32_t clamp_delta(int32_t v) { return std::clamp(v, -kMaxMouseDelta, kMaxMouseDelta); }

// button_data -> scroll units: USHORT to signed, then floor division by 120 (reference).
inline int64_t scroll_units(int32_t button_data) {
  int64_t b = button_data;
  if (b >= 32768) b -= 65536;
  return floor_div(b, 120);
}

inline unsigned timestamp_units(int64_t ts) {
  return static_cast<unsigned>(floor_mod(floor_div(ts, kTimestampUnitNs), kTimestampUnits));
}

// All tokens are "<...>": split a string into them (text outside brackets is ignored, as the
// reference's re.findall(r"<[^>]*>") does).
void find_tokens(std::string_view s, std::vector<std::string_view>& out) {
  size_t i = 0;
  while ((i = s.find('<', i)) != std::string_view::npos) {
    size_t j = s.find('>', i + 1);
    if (j == std::string_view::npos) break;
    out.push_back(s.substr(i, j - i + 1));
    i = j + 1;
  }
}

// "<PREFIXnnn>" -> nnn (decimal, no sign); false if the token is not of that form.
bool parse_numbered(std::string_view tok, std::string_view prefix, unsigned& value) {
  if (tok.size() < prefix.size() + 3 || tok.front() != '<' || tok.back() != '>') return false;
  if (tok.substr(1, prefix.size()) != prefix) return false;
  auto digits = tok.substr(1 + prefix.size(), tok.size() - 2 - prefix.size());
  if (digits.empty() || digits.size() > 9) return false;
  for (char c : digits)
    if (c < '0' || c > '9') return false;
  std::from_chars(digits.data(), digits.data() + digits.size(), value);
  return true;
}

unsigned digit_of(std::string_view tok, unsigned base, const char* what) {
  unsigned d = 0;
  if (!parse_numbered(tok, "", d) || d >= base)
    throw InvalidTokenError(fmt::format("Invalid {} digit token {} (expected <0>..<{}>)", what, tok, base - 1));
  return d;
}

int sign_of(std::string_view tok, const char* what) {
  if (tok == "<SIGN_PLUS>") return 1;
  if (tok == "<SIGN_MINUS>") return -1;
  throw InvalidTokenError(fmt::format("Invalid {} sign token {} (expected <SIGN_PLUS> or <SIGN_MINUS>)", what, tok));
}

}  // namespace

const char* describe(EncodeProblem p) {
  switch (p) {
    case EncodeProblem::None: return "ok";
    case EncodeProblem::VkOutOfRange: return "vk outside 0..255";
    case EncodeProblem::ButtonFlagsOutOfRange: return "button_flags above 0xFFF";
    case EncodeProblem::ScrollOutOfRange: return "scroll outside -9..9 wheel units";
  }
  return "?";
}

int64_t wrap_timestamp(int64_t ts) { return static_cast<int64_t>(timestamp_units(ts)) * kTimestampUnitNs; }

Event canonical_event(const Event& e) {
  Event c = e;
  c.timestamp_ns = wrap_timestamp(e.timestamp_ns);
  if (e.kind == EventKind::MouseRaw) {
    c.dx = clamp_delta(e.dx);
    c.dy = clamp_delta(e.dy);
    c.button_data = e.button_data != 0 ? static_cast<int32_t>(scroll_units(e.button_data) * 120) : 0;
  }
  return c;
}

FactorizedEncoder::FactorizedEncoder(ImageTokenConfig image) : image_(std::move(image)) {
  if (image_.length < 0) throw Error("image token length must be >= 0");
  if (image_.token.empty()) throw Error("image token must not be empty");
  screen_tokens_ = 6 + static_cast<uint32_t>(image_.length) + (image_.prefix.empty() ? 0 : 1) +
                   (image_.suffix.empty() ? 0 : 1);
}

std::vector<std::string> FactorizedEncoder::event_tokens() {
  std::vector<std::string> t = {"<EVENT_START>", "<EVENT_END>", "<KEYBOARD>",  "<MOUSE>",     "<SCREEN>",
                                "<press>",       "<release>",   "<SIGN_PLUS>", "<SIGN_MINUS>"};
  for (int i = 0; i < 10; ++i) t.push_back(fmt::format("<{}>", i));
  for (int i = 0; i <= static_cast<int>(kMaxVk); ++i) t.push_back(fmt::format("<VK_{}>", i));
  for (int i = 0; i < 16; ++i) t.push_back(fmt::format("<MB_{}>", i));
  return t;
}

std::vector<std::string> FactorizedEncoder::vocabulary_tokens() const {
  auto t = event_tokens();
  image_.append_tokens(t);
  return t;
}

EncodeProblem FactorizedEncoder::check(const Event& e) {
  switch (e.kind) {
    case EventKind::Keyboard: return e.vk > kMaxVk ? EncodeProblem::VkOutOfRange : EncodeProblem::None;
    case EventKind::MouseRaw:
      if (e.button_flags > kMaxButtonFlags) return EncodeProblem::ButtonFlagsOutOfRange;
      if (e.button_data != 0) {
        int64_t s = scroll_units(e.button_data);
        if (s < -kMaxScroll || s > kMaxScroll) return EncodeProblem::ScrollOutOfRange;
      }
      return EncodeProblem::None;
    case EventKind::Screen: return EncodeProblem::None;
  }
  return EncodeProblem::None;
}

static void throw_problem(const Event& e, EncodeProblem p) {
  throw InvalidInputError(fmt::format("cannot encode {}: {}", to_string(e), describe(p)));
}

std::string FactorizedEncoder::encode_text(const Event& e, EncodeStats* stats) const {
  if (auto p = check(e); p != EncodeProblem::None) throw_problem(e, p);
  std::string s = "<EVENT_START>";
  const char* type = e.kind == EventKind::Keyboard   ? "<KEYBOARD>"
                     : e.kind == EventKind::MouseRaw ? "<MOUSE>"
                                                     : "<SCREEN>";
  s += type;
  unsigned u = timestamp_units(e.timestamp_ns);
  s += fmt::format("<{}><{}><{}>", u / 100, u / 10 % 10, u % 10);
  switch (e.kind) {
    case EventKind::Keyboard:
      s += fmt::format("<VK_{}>", e.vk);
      s += e.action == KeyAction::Press ? "<press>" : "<release>";
      break;
    case EventKind::MouseRaw: {
      int32_t dx = clamp_delta(e.dx), dy = clamp_delta(e.dy);
      if (stats && (dx != e.dx || dy != e.dy)) {
        ++stats->clamped_events;
        stats->clamped_values += (dx != e.dx) + (dy != e.dy);
      }
      for (int32_t v : {dx, dy}) {
        unsigned a = static_cast<unsigned>(std::abs(v));
        s += v >= 0 ? "<SIGN_PLUS>" : "<SIGN_MINUS>";
        s += fmt::format("<{}><{}><{}><{}>", a / 1000 % 2, a / 100 % 10, a / 10 % 10, a % 10);
      }
      s += fmt::format("<MB_{}><MB_{}><MB_{}>", (e.button_flags >> 8) & 0xF, (e.button_flags >> 4) & 0xF,
                       e.button_flags & 0xF);
      if (e.button_data != 0) {
        int64_t sc = scroll_units(e.button_data);
        s += sc >= 0 ? "<SIGN_PLUS>" : "<SIGN_MINUS>";
        s += fmt::format("<{}>", std::abs(sc));
      }
      break;
    }
    case EventKind::Screen: s += image_.placeholder; break;
  }
  s += "<EVENT_END>";
  return s;
}

std::string FactorizedEncoder::expand_images(std::string_view text) const {
  std::string block = image_.prefix;
  block.reserve(block.size() + image_.token.size() * image_.length + image_.suffix.size());
  for (int i = 0; i < image_.length; ++i) block += image_.token;
  block += image_.suffix;
  std::string out;
  size_t pos = 0;
  while (true) {
    size_t k = text.find(image_.placeholder, pos);
    if (k == std::string_view::npos) break;
    out.append(text.substr(pos, k - pos));
    out += block;
    pos = k + image_.placeholder.size();
  }
  out.append(text.substr(pos));
  return out;
}

Event FactorizedEncoder::decode_text(std::string_view text, const Event* frame) const {
  // Trim surrounding whitespace, then require the markers at both ends.
  while (!text.empty() && std::isspace(static_cast<unsigned char>(text.front()))) text.remove_prefix(1);
  while (!text.empty() && std::isspace(static_cast<unsigned char>(text.back()))) text.remove_suffix(1);
  constexpr std::string_view kStart = "<EVENT_START>", kEnd = "<EVENT_END>";
  if (text.size() < kStart.size() + kEnd.size() || text.substr(0, kStart.size()) != kStart ||
      text.substr(text.size() - kEnd.size()) != kEnd)
    throw InvalidTokenError("Missing EVENT_START or EVENT_END tokens");
  std::vector<std::string_view> toks;
  find_tokens(text.substr(kStart.size(), text.size() - kStart.size() - kEnd.size()), toks);
  // Collapse an image block (prefix, any number of image tokens, suffix) to the placeholder.
  std::vector<std::string_view> inner;
  inner.reserve(toks.size());
  for (size_t i = 0; i < toks.size(); ++i) {
    if (!image_.prefix.empty() && toks[i] == image_.prefix) {
      size_t j = i + 1;
      while (j < toks.size() && toks[j] == image_.token) ++j;
      if (image_.suffix.empty() || (j < toks.size() && toks[j] == image_.suffix)) {
        inner.push_back(image_.placeholder);
        i = image_.suffix.empty() ? j - 1 : j;
        continue;
      }
    }
    inner.push_back(toks[i]);
  }
  return decode_inner(inner, frame);
}

Event FactorizedEncoder::decode_inner(std::span<const std::string_view> t, const Event* frame) const {
  if (t.size() < 4)
    throw InvalidTokenError(fmt::format("Token sequence too short ({} tokens after EVENT_START)", t.size()));
  int64_t units = 0;
  for (int i = 1; i <= 3; ++i) units = units * 10 + digit_of(t[i], 10, "timestamp");
  Event e;
  e.timestamp_ns = units * kTimestampUnitNs;
  auto data = t.subspan(4);
  if (t[0] == "<KEYBOARD>") {
    e.kind = EventKind::Keyboard;
    if (data.size() != 2)
      throw InvalidTokenError(fmt::format("Expected 2 keyboard tokens after the timestamp, got {}", data.size()));
    unsigned vk = 0;
    if (!parse_numbered(data[0], "VK_", vk))
      throw InvalidTokenError(fmt::format("Invalid VK token format: {}", data[0]));
    if (vk > kMaxVk) throw InvalidTokenError(fmt::format("VK token {} outside <VK_0>..<VK_255>", data[0]));
    e.vk = vk;
    if (data[1] == "<press>") e.action = KeyAction::Press;
    else if (data[1] == "<release>") e.action = KeyAction::Release;
    else
      throw UnsupportedTokenError(
          fmt::format("Unsupported keyboard event type {} (expected <press> or <release>)", data[1]));
  } else if (t[0] == "<MOUSE>") {
    e.kind = EventKind::MouseRaw;
    if (data.size() != 13 && data.size() != 15)
      throw InvalidTokenError(fmt::format("Expected 13 to 15 mouse tokens after the timestamp, got {}", data.size()));
    int32_t v[2];
    for (int a = 0; a < 2; ++a) {
      int sign = sign_of(data[a * 5], "mouse delta");
      unsigned m = digit_of(data[a * 5 + 1], 2, "mouse delta");
      for (int k = 2; k <= 4; ++k) m = m * 10 + digit_of(data[a * 5 + k], 10, "mouse delta");
      v[a] = sign * static_cast<int32_t>(m);
    }
    e.dx = v[0], e.dy = v[1];
    uint32_t flags = 0;
    for (int k = 10; k < 13; ++k) {
      unsigned nib = 0;
      if (!parse_numbered(data[k], "MB_", nib) || nib > 15)
        throw InvalidTokenError(fmt::format("Invalid mouse button token {} (expected <MB_0>..<MB_15>)", data[k]));
      flags = flags << 4 | nib;
    }
    e.button_flags = flags;
    if (data.size() == 15) {
      int sign = sign_of(data[13], "scroll");
      e.button_data = sign * static_cast<int32_t>(digit_of(data[14], 10, "scroll")) * 120;
    }
  } else if (t[0] == "<SCREEN>") {
    e.kind = EventKind::Screen;
    if (data.size() != 1 || data[0] != image_.placeholder)
      throw InvalidTokenError(
          fmt::format("Expected exactly one {} (or image block) in a screen event", image_.placeholder));
    if (frame) e.uri_index = frame->uri_index, e.pts_ns = frame->pts_ns;
  } else {
    throw UnsupportedTokenError(fmt::format("Unknown event type {}", t[0]));
  }
  return e;
}

// ---------------------------------------------------------------------------------------------

FactorizedIds::FactorizedIds(const FactorizedEncoder& encoder, const Vocabulary& vocab) : enc_(encoder), vocab_(vocab) {
  start_ = vocab_.id("<EVENT_START>");
  end_ = vocab_.id("<EVENT_END>");
  kbd_ = vocab_.id("<KEYBOARD>");
  mouse_ = vocab_.id("<MOUSE>");
  screen_ = vocab_.id("<SCREEN>");
  press_ = vocab_.id("<press>");
  release_ = vocab_.id("<release>");
  plus_ = vocab_.id("<SIGN_PLUS>");
  minus_ = vocab_.id("<SIGN_MINUS>");
  for (int i = 0; i < 10; ++i) digit_[i] = vocab_.id(fmt::format("<{}>", i));
  for (int i = 0; i < 16; ++i) mb_[i] = vocab_.id(fmt::format("<MB_{}>", i));
  for (int i = 0; i < 256; ++i) vk_[i] = vocab_.id(fmt::format("<VK_{}>", i));
  const auto& img = enc_.image();
  if (!img.prefix.empty()) img_prefix_ = vocab_.id(img.prefix);
  img_ctx_ = vocab_.id(img.token);
  if (!img.suffix.empty()) img_suffix_ = vocab_.id(img.suffix);
}

int32_t* FactorizedIds::encode(const Event& e, int32_t* o, EncodeStats* stats) const {
  unsigned u = timestamp_units(e.timestamp_ns);
  o[0] = start_;
  o[2] = digit_[u / 100];
  o[3] = digit_[u / 10 % 10];
  o[4] = digit_[u % 10];
  switch (e.kind) {
    case EventKind::Keyboard:
      if (e.vk > kMaxVk) throw_problem(e, EncodeProblem::VkOutOfRange);
      o[1] = kbd_;
      o[5] = vk_[e.vk];
      o[6] = e.action == KeyAction::Press ? press_ : release_;
      o[7] = end_;
      return o + 8;
    case EventKind::MouseRaw: {
      if (e.button_flags > kMaxButtonFlags) throw_problem(e, EncodeProblem::ButtonFlagsOutOfRange);
      o[1] = mouse_;
      int32_t dx = clamp_delta(e.dx), dy = clamp_delta(e.dy);
      if (dx != e.dx || dy != e.dy) [[unlikely]] {
        if (stats) {
          ++stats->clamped_events;
          stats->clamped_values += (dx != e.dx) + (dy != e.dy);
        }
      }
      int32_t* p = o + 5;
      for (int32_t v : {dx, dy}) {
        unsigned a = static_cast<unsigned>(v < 0 ? -v : v);
        p[0] = v >= 0 ? plus_ : minus_;
        p[1] = digit_[a / 1000];
        p[2] = digit_[a / 100 % 10];
        p[3] = digit_[a / 10 % 10];
        p[4] = digit_[a % 10];
        p += 5;
      }
      p[0] = mb_[(e.button_flags >> 8) & 0xF];
      p[1] = mb_[(e.button_flags >> 4) & 0xF];
      p[2] = mb_[e.button_flags & 0xF];
      p += 3;
      if (e.button_data != 0) {
        int64_t sc = scroll_units(e.button_data);
        if (sc < -kMaxScroll || sc > kMaxScroll) throw_problem(e, EncodeProblem::ScrollOutOfRange);
        p[0] = sc >= 0 ? plus_ : minus_;
        p[1] = digit_[sc < 0 ? -sc : sc];
        p += 2;
      }
      *p++ = end_;
      return p;
    }
    case EventKind::Screen: {
      o[1] = screen_;
      int32_t* p = o + 5;
      if (img_prefix_ >= 0) *p++ = img_prefix_;
      p = std::fill_n(p, enc_.image().length, img_ctx_);
      if (img_suffix_ >= 0) *p++ = img_suffix_;
      *p++ = end_;
      return p;
    }
  }
  return o;
}

std::vector<int32_t> FactorizedIds::encode(const Event& e, EncodeStats* stats) const {
  if (auto p = FactorizedEncoder::check(e); p != EncodeProblem::None) throw_problem(e, p);
  std::vector<int32_t> v(token_count(e));
  int32_t* end = encode(e, v.data(), stats);
  v.resize(static_cast<size_t>(end - v.data()));
  return v;
}

std::vector<std::string_view> FactorizedIds::ids_to_tokens(std::span<const int32_t> ids) const {
  std::vector<std::string_view> out;
  out.reserve(ids.size());
  for (size_t i = 0; i < ids.size(); ++i) {
    const std::string* t = vocab_.token(ids[i]);
    if (!t) throw InvalidTokenError(fmt::format("token id {} at position {} is not an event token", ids[i], i));
    out.push_back(*t);
  }
  return out;
}

Event FactorizedIds::decode(std::span<const int32_t> ids, const Event* frame) const {
  if (ids.size() < 2 || ids.front() != start_ || ids.back() != end_)
    throw InvalidTokenError("Missing EVENT_START or EVENT_END tokens");
  // Collapse the image block: prefix, image tokens (any number), suffix -> placeholder.
  std::vector<std::string_view> inner;
  inner.reserve(ids.size());
  auto body = ids.subspan(1, ids.size() - 2);
  for (size_t i = 0; i < body.size(); ++i) {
    int32_t id = body[i];
    if ((img_prefix_ >= 0 && id == img_prefix_) || (img_prefix_ < 0 && id == img_ctx_)) {
      size_t j = img_prefix_ >= 0 ? i + 1 : i;
      while (j < body.size() && body[j] == img_ctx_) ++j;
      if (img_suffix_ < 0 || (j < body.size() && body[j] == img_suffix_)) {
        inner.push_back(enc_.image().placeholder);
        i = img_suffix_ < 0 ? j - 1 : j;
        continue;
      }
    }
    const std::string* t = vocab_.token(id);
    if (!t) throw InvalidTokenError(fmt::format("token id {} at position {} is not an event token", id, i + 1));
    inner.push_back(*t);
  }
  return enc_.decode_inner(inner, frame);
}

DecodedSequence FactorizedIds::decode_sequence(std::span<const int32_t> ids, const SequenceDecodeOptions& opt) const {
  DecodedSequence out;
  size_t i = 0;
  uint32_t frame_ordinal = 0;
  int64_t bias = 0, prev_raw = 0;
  bool have_prev = false;
  while (i < ids.size()) {
    if (ids[i] != start_) {
      if (!opt.skip_invalid)
        throw InvalidTokenError(fmt::format("expected <EVENT_START> at position {}, got id {}", i, ids[i]));
      ++out.invalid;
      while (i < ids.size() && ids[i] != start_) ++i;
      continue;
    }
    size_t j = i + 1;
    while (j < ids.size() && ids[j] != end_ && ids[j] != start_) ++j;
    if (j >= ids.size() || ids[j] != end_) {
      if (!opt.skip_invalid) throw InvalidTokenError(fmt::format("event at position {} has no <EVENT_END>", i));
      ++out.invalid;
      i = j;
      continue;
    }
    try {
      Event frame;
      frame.uri_index = frame_ordinal;
      Event e = decode(ids.subspan(i, j - i + 1), &frame);
      if (e.kind == EventKind::Screen) ++frame_ordinal;
      if (opt.unwrap_timestamps) {
        int64_t raw = e.timestamp_ns;
        if (have_prev) {
          if (raw - prev_raw < -kTimestampRangeNs / 2) bias += kTimestampRangeNs;
          else if (raw - prev_raw > kTimestampRangeNs / 2) bias -= kTimestampRangeNs;
        }
        prev_raw = raw;
        have_prev = true;
        e.timestamp_ns = raw + bias;
      }
      out.events.push_back(e);
    } catch (const InvalidTokenError& err) {
      if (!opt.skip_invalid) throw InvalidTokenError(fmt::format("event at position {}: {}", i, err.what()));
      ++out.invalid;
    } catch (const UnsupportedTokenError& err) {
      if (!opt.skip_invalid) throw UnsupportedTokenError(fmt::format("event at position {}: {}", i, err.what()));
      ++out.invalid;
    }
    i = j + 1;
  }
  return out;
}

std::string FactorizedIds::to_text(std::span<const int32_t> ids, bool collapse_images) const {
  std::string s;
  for (size_t i = 0; i < ids.size(); ++i) {
    if (collapse_images && ids[i] == img_ctx_) {
      size_t j = i;
      while (j < ids.size() && ids[j] == img_ctx_) ++j;
      s += fmt::format("{}x{}", enc_.image().token, j - i);
      i = j - 1;
      continue;
    }
    const std::string* t = vocab_.token(ids[i]);
    if (t) s += *t;
    else s += fmt::format("<id:{}>", ids[i]);
  }
  return s;
}

}  // namespace d2e::data
