// File tools behind `owl mcap rename-uri | sanitize | subtitle`. Rewrites go
// through a verified temporary file and keep `<file>.backup` unless told not to.
#pragma once

#include <cstdint>
#include <string>

namespace d2e::owa {

struct RewriteCommon {
  bool dry_run = false;  // compute and report, change nothing
  bool backup = true;
  bool progress = false;
};

// --- rename-uri: every ScreenCaptured media_ref gets `uri` (pts_ns kept).
struct RenameUriResult {
  uint64_t screen_messages = 0, updated = 0;
  std::string backup_path;
  bool written = false;
};
RenameUriResult rename_uri(const std::string& path, const std::string& uri, const RewriteCommon& options = {});

// --- sanitize: keep only events recorded while a chosen window was active.
// In log-time order each `window` message sets keep = title matches; every
// message (window messages included) is kept only while keep is true; messages
// before the first window message are dropped.
struct SanitizeOptions : RewriteCommon {
  std::string keep_window;         // title to match
  bool auto_detect = false;        // use the most frequent non-empty title
  bool exact = false;              // exact title match (default: case-insensitive substring)
  double max_removal_ratio = 0.2;  // refuse to drop more than this fraction
};
struct SanitizeResult {
  uint64_t total = 0, removed = 0;
  std::string window;  // the title matched
  std::string backup_path;
  bool written = false;
  double ratio() const { return total ? static_cast<double>(removed) / static_cast<double>(total) : 0.0; }
};
SanitizeResult sanitize(const std::string& path, const SanitizeOptions& options);

// --- subtitle: SRT or ASS showing keyboard and mouse activity over the video.
enum class SubtitleFormat { Srt, Ass };
struct SubtitleOptions {
  SubtitleFormat format = SubtitleFormat::Ass;
  int width = 1920, height = 1080;  // ASS PlayRes and cursor bounds
};
struct SubtitleResult {
  std::string text;
  uint64_t key_presses = 0, clicks = 0, cursor_moves = 0;
  uint64_t start_time = 0;  // log_time that subtitle time 0 corresponds to (video PTS 0)
};
SubtitleResult make_subtitles(const std::string& mcap_path, const SubtitleOptions& options = {});

// "HH:MM:SS,mmm" (SRT) and "H:MM:SS.cc" (ASS) from nanoseconds.
std::string srt_time(int64_t ns);
std::string ass_time(int64_t ns);

}  // namespace d2e::owa
