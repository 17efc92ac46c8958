// JSON text helpers shared by every library that writes JSON by hand (the OWA
// message codecs, `owl mcap cat --json`): string literals exactly as the OWA
// reference writer escapes them (raw UTF-8; only '"', '\\' and control characters
// escaped, lowercase \u00xx) and UTF-8 validation.
#pragma once

#include <cstddef>
#include <string>
#include <string_view>

namespace d2e {

// Appends s as a JSON string literal (with quotes). Invalid UTF-8 bytes become U+FFFD,
// so the output is always valid JSON text.
void append_json_string(std::string& out, std::string_view s);

// Length of the valid UTF-8 sequence that starts at s[i] (0 if it is not valid UTF-8).
size_t utf8_sequence_length(std::string_view s, size_t i);

}  // namespace d2e
