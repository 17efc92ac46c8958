// OWA-aware summary of recordings (`owl mcap info`) and the readable message
// format of `owl mcap cat`.
#pragma once

#include "owa/reader.hpp"

#include <cstdio>
#include <string>
#include <vector>

namespace d2e::owa {

struct TopicSummary {
  std::string topic, type;
  uint64_t count = 0;
  double rate_hz = 0;  // count / duration
};

struct VideoSummary {
  std::string uri;            // as referenced by the screen messages
  std::string resolved_path;  // against the .mcap's folder
  bool exists = false;
  uint64_t size = 0;
  uint64_t frames = 0;  // screen messages referring to it
};

struct OwaSummary {
  std::string path;
  uint64_t mcap_size = 0;
  std::string profile, library, version;
  bool has_summary = false;
  uint64_t messages = 0, start_time = 0, end_time = 0;
  std::vector<TopicSummary> topics;
  std::vector<std::string> message_types;  // schema names; unknown ones marked by known=false below
  std::vector<std::string> unknown_types;
  std::vector<VideoSummary> videos;
  uint64_t embedded_images = 0, image_files = 0;
  uint64_t metadata = 0;
  std::vector<std::string> metadata_names;
  uint64_t duration() const { return end_time - start_time; }
};

// Reads the summary and scans the screen topic for referenced media.
OwaSummary summarize(const std::string& path, bool recover = false);

// The OWA part of `owl mcap info` for one file (added below the generic MCAP info).
std::string format_owa_details(const OwaSummary& s);
// `owl mcap info A B ...`: totals and a per-file table (the reference's layout).
std::string format_owa_table(const std::vector<OwaSummary>& files, const std::vector<std::string>& errors);

// Reference helpers: "5.5s", "1m3.5s", "1h2m3.0s"; "21.1 KiB".
std::string format_duration_short(double seconds);
std::string format_size(uint64_t bytes);

// Readable form of one message:
//   [2025-06-27 09:49:52.294] [screen]
//   { pretty JSON, indent 2, keys in order, raw UTF-8 }
//   ----...---- (80)
void append_pretty(std::string& out, const McapMessage& m);
// One line: "2025-06-27 09:49:52.294 screen  desktop/ScreenCaptured {"utc_ns":...}" plus a short
// description for input events (key names, decoded raw mouse buttons).
void append_line(std::string& out, const McapMessage& m);

}  // namespace d2e::owa
