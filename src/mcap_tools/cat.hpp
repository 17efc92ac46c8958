// `owl mcap cat`: messages as JSON lines or readable text.
//
// JSON lines (one object per line, keys in this order):
//   {"topic":str,"log_time":int,"publish_time":int,"sequence":int,"schema":str,"data":...}
// where data is the payload itself for JSON-encoded channels (validated, and
// minified when it spans lines; integers are copied as written, never through
// floating point) and {"base64":"..."} otherwise, or for a payload that is not
// valid JSON (reported once per channel on stderr).
#pragma once

#include "mcap/reader.hpp"

#include <cstdio>
#include <memory>
#include <string>

namespace d2e::mcap_tools {

enum class CatFormat { JsonLines, Text };

struct CatOptions {
  mcap::ReadOptions read;
  uint64_t limit = 0;  // 0: all
  CatFormat format = CatFormat::JsonLines;
};

// Formats messages; reuses buffers and the JSON parser between calls.
class MessageFormatter {
 public:
  MessageFormatter();
  ~MessageFormatter();
  // Appends one line (with '\n') for the message to out.
  void json_line(const mcap::MessageView& m, std::string& out);
  void text(const mcap::MessageView& m, std::string& out);
  // Channels whose payloads were not valid JSON (warned about).
  uint64_t invalid_json_count() const { return invalid_; }

 private:
  bool append_json_payload(const mcap::MessageView& m, std::string& out);
  struct Impl;
  std::unique_ptr<Impl> impl_;
  uint64_t invalid_ = 0;
};

// Writes the selected messages to out; returns how many were written.
uint64_t cat(mcap::Reader& reader, const CatOptions& options, std::FILE* out);

void append_base64(std::string& out, mcap::ByteView data);

}  // namespace d2e::mcap_tools
