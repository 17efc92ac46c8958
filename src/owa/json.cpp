#include "owa/json.hpp"

#include "util/json_text.hpp"

#include <charconv>
#include <cmath>
#include <cstring>

namespace d2e::owa::json {

namespace {
void append_utf8(std::string& out, uint32_t cp) {
  if (cp < 0x80) {
    out += static_cast<char>(cp);
  } else if (cp < 0x800) {
    out += static_cast<char>(0xC0 | (cp >> 6));
    out += static_cast<char>(0x80 | (cp & 0x3F));
  } else if (cp < 0x10000) {
    out += static_cast<char>(0xE0 | (cp >> 12));
    out += static_cast<char>(0x80 | ((cp >> 6) & 0x3F));
    out += static_cast<char>(0x80 | (cp & 0x3F));
  } else {
    out += static_cast<char>(0xF0 | (cp >> 18));
    out += static_cast<char>(0x80 | ((cp >> 12) & 0x3F));
    out += static_cast<char>(0x80 | ((cp >> 6) & 0x3F));
    out += static_cast<char>(0x80 | (cp & 0x3F));
  }
}

}  // namespace

void append_int(std::string& out, int64_t v) {
  char buf[24];
  auto r = std::to_chars(buf, buf + sizeof buf, v);
  out.append(buf, r.ptr);
}

void Cursor::fail(const std::string& what) const { fail_at(pos_, what); }

void Cursor::fail_at(size_t pos, const std::string& what) const {
  throw DecodeError(what + " at byte " + std::to_string(pos) + " of the JSON payload", pos);
}

void Cursor::expect(char c) {
  char got = peek();
  if (got != c) {
    if (got == '\0') fail(std::string("expected '") + c + "' but the payload ended");
    fail(std::string("expected '") + c + "' but found '" + got + "'");
  }
  ++pos_;
}

void Cursor::begin_object() {
  if (peek() != '{') fail("expected a JSON object");
  ++pos_;
  if (depth_ >= kMaxDepth) fail("JSON nested too deeply");
  first_[depth_++] = true;
}

bool Cursor::next_key(std::string_view& key) {
  if (depth_ == 0) fail("internal: next_key outside an object");
  bool& first = first_[depth_ - 1];
  char c = peek();
  if (c == '}') {
    ++pos_;
    --depth_;
    return false;
  }
  if (!first) {
    if (c != ',') fail("expected ',' or '}' in object");
    ++pos_;
    c = peek();
  }
  first = false;
  if (c != '"') fail("expected a string key in object");
  key = string();
  expect(':');
  return true;
}

void Cursor::begin_array() {
  if (peek() != '[') fail("expected a JSON array");
  ++pos_;
  if (depth_ >= kMaxDepth) fail("JSON nested too deeply");
  first_[depth_++] = true;
}

bool Cursor::next_element() {
  if (depth_ == 0) fail("internal: next_element outside an array");
  bool& first = first_[depth_ - 1];
  char c = peek();
  if (c == ']') {
    ++pos_;
    --depth_;
    return false;
  }
  if (!first) {
    if (c != ',') fail("expected ',' or ']' in array");
    ++pos_;
  }
  first = false;
  return true;
}

bool Cursor::is_null() {
  if (peek() == 'n') {
    if (s_.substr(pos_, 4) != "null") fail("invalid literal (expected null)");
    pos_ += 4;
    return true;
  }
  return false;
}

std::string_view Cursor::string() {
  if (peek() != '"') fail("expected a string");
  return parse_string_at();
}

std::string_view Cursor::parse_string_at() {
  // s_[pos_] == '"'
  size_t start = ++pos_;
  // Fast path: no escapes.
  while (pos_ < s_.size()) {
    unsigned char c = static_cast<unsigned char>(s_[pos_]);
    if (c == '"') {
      return s_.substr(start, pos_++ - start);
    }
    if (c == '\\') break;
    if (c < 0x20) fail("control character in string");
    if (c >= 0x80) {
      size_t n = d2e::utf8_sequence_length(s_, pos_);
      if (!n) fail("invalid UTF-8 in string");
      pos_ += n;
      continue;
    }
    ++pos_;
  }
  if (pos_ >= s_.size()) fail_at(start - 1, "unterminated string");
  scratch_.assign(s_.data() + start, pos_ - start);
  while (true) {
    if (pos_ >= s_.size()) fail_at(start - 1, "unterminated string");
    unsigned char c = static_cast<unsigned char>(s_[pos_]);
    if (c == '"') {
      ++pos_;
      return scratch_;
    }
    if (c < 0x20) fail("control character in string");
    if (c >= 0x80) {
      size_t n = d2e::utf8_sequence_length(s_, pos_);
      if (!n) fail("invalid UTF-8 in string");
      scratch_.append(s_.data() + pos_, n);
      pos_ += n;
      continue;
    }
    if (c != '\\') {
      scratch_ += static_cast<char>(c);
      ++pos_;
      continue;
    }
    if (pos_ + 1 >= s_.size()) fail("unterminated escape");
    char e = s_[pos_ + 1];
    pos_ += 2;
    switch (e) {
      case '"': scratch_ += '"'; break;
      case '\\': scratch_ += '\\'; break;
      case '/': scratch_ += '/'; break;
      case 'b': scratch_ += '\b'; break;
      case 'f': scratch_ += '\f'; break;
      case 'n': scratch_ += '\n'; break;
      case 'r': scratch_ += '\r'; break;
      case 't': scratch_ += '\t'; break;
      case 'u': {
        auto hex4 = [&](size_t at) -> uint32_t {
          if (at + 4 > s_.size()) fail_at(at, "truncated \\u escape");
          uint32_t v = 0;
          for (size_t k = 0; k < 4; ++k) {
            char h = s_[at + k];
            v <<= 4;
            if (h >= '0' && h <= '9') v |= h - '0';
            else if (h >= 'a' && h <= 'f') v |= h - 'a' + 10;
            else if (h >= 'A' && h <= 'F') v |= h - 'A' + 10;
            else fail_at(at + k, "invalid hex digit in \\u escape");
          }
          return v;
        };
        uint32_t cp = hex4(pos_);
        pos_ += 4;
        if (cp >= 0xD800 && cp < 0xDC00) {
          if (pos_ + 6 <= s_.size() && s_[pos_] == '\\' && s_[pos_ + 1] == 'u') {
            uint32_t lo = hex4(pos_ + 2);
            if (lo >= 0xDC00 && lo < 0xE000) {
              pos_ += 6;
              cp = 0x10000 + ((cp - 0xD800) << 10) + (lo - 0xDC00);
            } else {
              fail("invalid UTF-16 surrogate pair");
            }
          } else {
            fail("lone UTF-16 surrogate");
          }
        } else if (cp >= 0xDC00 && cp < 0xE000) {
          fail("lone UTF-16 surrogate");
        }
        append_utf8(scratch_, cp);
        break;
      }
      default: fail(std::string("invalid escape '\\") + e + "'");
    }
  }
}

void Cursor::skip_number() {
  size_t start = pos_;
  if (pos_ < s_.size() && s_[pos_] == '-') ++pos_;
  size_t digits = pos_;
  while (pos_ < s_.size() && s_[pos_] >= '0' && s_[pos_] <= '9') ++pos_;
  if (pos_ == digits) fail_at(start, "invalid number");
  if (s_[digits] == '0' && pos_ - digits > 1) fail_at(start, "invalid number (leading zero)");
  if (pos_ < s_.size() && s_[pos_] == '.') {
    ++pos_;
    size_t f = pos_;
    while (pos_ < s_.size() && s_[pos_] >= '0' && s_[pos_] <= '9') ++pos_;
    if (pos_ == f) fail_at(start, "invalid number");
  }
  if (pos_ < s_.size() && (s_[pos_] == 'e' || s_[pos_] == 'E')) {
    ++pos_;
    if (pos_ < s_.size() && (s_[pos_] == '+' || s_[pos_] == '-')) ++pos_;
    size_t f = pos_;
    while (pos_ < s_.size() && s_[pos_] >= '0' && s_[pos_] <= '9') ++pos_;
    if (pos_ == f) fail_at(start, "invalid number");
  }
}

int64_t Cursor::int_from_number(size_t start, size_t end) {
  const char* b = s_.data() + start;
  const char* e = s_.data() + end;
  int64_t v = 0;
  auto r = std::from_chars(b, e, v);
  if (r.ec == std::errc() && r.ptr == e) return v;
  if (r.ec == std::errc::result_out_of_range) fail_at(start, "integer out of int64 range");
  // A float: accepted when it has no fractional part (pydantic lax mode).
  double d = 0;
  auto rd = std::from_chars(b, e, d);
  if (rd.ec != std::errc() || rd.ptr != e) fail_at(start, "expected an integer");
  if (!std::isfinite(d) || d != std::floor(d)) fail_at(start, "expected an integer, got a number with a fraction");
  if (d < -9.2233720368547758e18 || d >= 9.2233720368547758e18) fail_at(start, "integer out of int64 range");
  return static_cast<int64_t>(d);
}

int64_t Cursor::int64() {
  char c = peek();
  if (c == '"') {
    size_t at = pos_;
    std::string_view t = string();
    while (!t.empty() && (t.front() == ' ' || t.front() == '\t')) t.remove_prefix(1);
    while (!t.empty() && (t.back() == ' ' || t.back() == '\t')) t.remove_suffix(1);
    int64_t v = 0;
    auto r = std::from_chars(t.data(), t.data() + t.size(), v);
    if (t.empty() || r.ec != std::errc() || r.ptr != t.data() + t.size())
      fail_at(at, "expected an integer, got a string that is not one");
    return v;
  }
  if (c == '-' || (c >= '0' && c <= '9')) {
    size_t start = pos_;
    // Fast path for plain integers.
    bool neg = s_[pos_] == '-';
    size_t p = pos_ + neg;
    uint64_t acc = 0;
    size_t d0 = p;
    while (p < s_.size() && s_[p] >= '0' && s_[p] <= '9' && p - d0 < 18) {
      acc = acc * 10 + (s_[p] - '0');
      ++p;
    }
    if (p > d0 &&
        (p >= s_.size() || (s_[p] != '.' && s_[p] != 'e' && s_[p] != 'E' && !(s_[p] >= '0' && s_[p] <= '9')))) {
      if (s_[d0] == '0' && p - d0 > 1) fail_at(start, "invalid number (leading zero)");
      pos_ = p;
      return neg ? -static_cast<int64_t>(acc) : static_cast<int64_t>(acc);
    }
    skip_number();
    return int_from_number(start, pos_);
  }
  if (c == 't' || c == 'f') fail("expected an integer, got a boolean");
  if (c == 'n') fail("expected an integer, got null");
  fail("expected an integer");
}

bool Cursor::boolean() {
  char c = peek();
  if (c == 't') {
    if (s_.substr(pos_, 4) != "true") fail("invalid literal");
    pos_ += 4;
    return true;
  }
  if (c == 'f') {
    if (s_.substr(pos_, 5) != "false") fail("invalid literal");
    pos_ += 5;
    return false;
  }
  size_t at = pos_;
  if (c == '"') {
    std::string_view t = string();
    if (t == "true" || t == "1" || t == "yes" || t == "on" || t == "t" || t == "y") return true;
    if (t == "false" || t == "0" || t == "no" || t == "off" || t == "f" || t == "n") return false;
    fail_at(at, "expected a boolean");
  }
  if (c == '-' || (c >= '0' && c <= '9')) {
    int64_t v = int64();
    if (v == 0) return false;
    if (v == 1) return true;
    fail_at(at, "expected a boolean (0 or 1)");
  }
  fail("expected a boolean");
}

void Cursor::skip_value() {
  char c = peek();
  switch (c) {
    case '{': {
      begin_object();
      std::string_view k;
      while (next_key(k)) skip_value();
      return;
    }
    case '[': {
      begin_array();
      while (next_element()) skip_value();
      return;
    }
    case '"': parse_string_at(); return;
    case 't': boolean(); return;
    case 'f': boolean(); return;
    case 'n': is_null(); return;
    default:
      if (c == '-' || (c >= '0' && c <= '9')) {
        skip_number();
        return;
      }
      if (c == '\0') fail("expected a value but the payload ended");
      fail(std::string("unexpected character '") + c + "'");
  }
}

std::string_view Cursor::raw_value() {
  size_t start = (skip_ws(), pos_);
  skip_value();
  return s_.substr(start, pos_ - start);
}

void Cursor::end() {
  skip_ws();
  if (pos_ != s_.size()) fail("unexpected data after the JSON value");
}

void validate(std::string_view text) {
  Cursor c(text);
  c.skip_value();
  c.end();
}

namespace {
void pretty_value(Cursor& c, std::string& out, int indent, int level) {
  auto newline = [&](int lv) {
    out += '\n';
    out.append(static_cast<size_t>(indent * lv), ' ');
  };
  char ch = c.peek();
  if (ch == '{') {
    c.begin_object();
    std::string_view k;
    bool any = false;
    while (c.next_key(k)) {
      out += any ? "," : "{";
      any = true;
      newline(level + 1);
      append_string(out, k);
      out += ": ";
      pretty_value(c, out, indent, level + 1);
    }
    if (!any) {
      out += "{}";
    } else {
      newline(level);
      out += '}';
    }
  } else if (ch == '[') {
    c.begin_array();
    bool any = false;
    while (c.next_element()) {
      out += any ? "," : "[";
      any = true;
      newline(level + 1);
      pretty_value(c, out, indent, level + 1);
    }
    if (!any) {
      out += "[]";
    } else {
      newline(level);
      out += ']';
    }
  } else if (ch == '"') {
    append_string(out, c.string());
  } else {
    out += c.raw_value();
  }
}
}  // namespace

std::string pretty(std::string_view text, int indent) {
  Cursor c(text);
  std::string out;
  out.reserve(text.size() * 2);
  pretty_value(c, out, indent, 0);
  c.end();
  return out;
}

}  // namespace d2e::owa::json
