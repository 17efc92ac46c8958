// `owl mcap trim`: cut a recording (the .mcap and its video) to a time range.
//
// Time mapping: the video's UTC at PTS 0 comes from its UTC subtitle track (the
// one ocap writes: cue text = time_ns at emission), or, without one, from the
// first screen message ((utc_ns or log_time) - pts_ns). The video is cut with
// `ffmpeg -c copy -copyts`, so frames keep their container PTS and the screen
// messages keep their pts_ns (MediaRef pts_ns is an absolute container PTS);
// only media_ref.uri changes to the new video. A stream copy starts at a
// keyframe, so the video holds some extra content before (and after) the range;
// more than max_margin seconds of it is refused ("privacy" check). The events
// are cut to exactly the requested range [start, end). Needs ffmpeg and ffprobe.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

namespace d2e::owa {

struct TrimOptions {
  // Exactly one pair: seconds of video time, or seconds after the first message.
  std::optional<double> video_start, video_end, mcap_start, mcap_end;
  double max_margin = 5.0;
};

struct TrimResult {
  std::string output_mcap, output_video, input_video;
  uint64_t target_start = 0, target_end = 0;  // requested range (log time, ns)
  uint64_t actual_start = 0, actual_end = 0;  // range kept (log time, ns)
  double extra_before = 0, extra_after = 0;   // seconds beyond the requested range
  uint64_t messages = 0, screen_messages = 0;
  bool utc_from_subtitles = false;
};

TrimResult trim(const std::string& input_mcap, const std::string& output_mcap, const TrimOptions& options);

}  // namespace d2e::owa
