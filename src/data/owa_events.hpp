// Stage 1 conversion: one OWAMcap recording -> one data::Episode (the ONLY place where OWA
// messages become data::Event).
//
// Per recording:
//   1. intervals are selected (IntervalMode): Inactivity (default) keeps the stretches where
//      neither the screen stream has a gap > screen_gap_s nor the input streams (keyboard and
//      mouse/raw, or mouse with mouse_from_absolute) a gap > input_gap_s, intersected with
//      [first screen, last screen]; All keeps [first message, last message]; Given keeps
//      user intervals in seconds after the first message. Intervals are closed: the message at
//      an interval's end is kept (the reference drops it, docs/data-quirks.md #5).
//   2. messages of the kept topics inside an interval are converted and resampled, with fresh
//      resampler state per interval:
//        screen     drop to screen_hz (greedy: a frame is kept when >= screen_min_gap_ns(screen_hz)
//                   after the last kept one, i.e. 1/screen_hz less a 20 % tolerance, so a capture at
//                   screen_hz whose frames arrive a little early keeps every frame; the first frame
//                   of an interval is always kept)
//        mouse/raw  relative movement summed into one event per 1/mouse_hz; button and wheel
//                   events pass through (keeping their own delta). Pending movement is emitted
//                   (at the time of its last move) before a button event and at the interval's
//                   end, so no movement is lost or reordered after a click.
//        keyboard   pass-through
//      mouse_from_absolute derives mouse/raw from the absolute `mouse` topic (desktop/MouseEvent):
//      movement = difference of consecutive positions inside an interval (the first position of
//      an interval only sets the origin), clicks -> RI_MOUSE_*_DOWN/UP flags (after the movement
//      to the click position), scroll dy/dx -> WHEEL/HWHEEL with button_data = 120 * notches
//      (as USHORT, like RAWMOUSE).
//   3. bad input is classified and, per BadEventPolicy, either throws InvalidInputError (file,
//      topic, log time, reason) or is skipped and counted per episode:
//        unsupported    message of a kept topic that is not the expected type or cannot be
//                       decoded; raw mouse with us_flags != 0 (absolute); unknown mouse button;
//                       a screen frame that is not a video frame (still image, embedded, remote)
//        out_of_range   vk outside 0..255; a field that fails validation (button_flags > 0xFFF);
//                       a frame pts outside the video's [begin, end)
//        missing_media  a frame whose video is missing or cannot be opened
//      Messages of topics that are not kept are counted per topic (ignored_topics), not bad.
#pragma once

#include "data/event.hpp"
#include "data/fsl.hpp"

#include <array>
#include <cstdint>
#include <map>
#include <string>
#include <utility>
#include <vector>

namespace d2e::data {

enum class IntervalMode : uint8_t { Inactivity, All, Given };

struct Stage1Config {
  std::vector<std::string> topics = {"screen", "keyboard", "mouse/raw"};
  bool mouse_from_absolute = false;  // derive mouse/raw from `mouse` (kept when "mouse/raw" is in topics)
  IntervalMode intervals = IntervalMode::Inactivity;
  double screen_gap_s = 1.0, input_gap_s = 5.0;
  std::vector<std::pair<double, double>> given;  // [start, end] seconds after the first message
  double screen_hz = 20.0, mouse_hz = 20.0;      // 0 = pass-through
  BadEventPolicy on_bad = BadEventPolicy::Error;
  bool check_media = true;  // open each video once: existence and pts range
};

// The screen drop rule shared by Stage 1 and by `owl idm label` on a recording, so that training
// and labeling see the same screen spacing. A frame is kept when it comes at least
// screen_min_gap_ns(hz) = (1 - kScreenGapTolerance) / hz after the last kept one. The reference
// keeps a frame only when >= 1/hz after the last (docs/data-quirks.md): a 20 fps capture whose
// frames arrive 49.9 ms apart then keeps every other frame (12.5 Hz instead of 20 Hz). With the
// tolerance a capture at hz keeps all its frames (up to 10 ms early at 20 Hz) and a faster one is
// still dropped to about hz (60 fps -> every 3rd frame, 50 ms).
inline constexpr double kScreenGapTolerance = 0.2;
int64_t screen_min_gap_ns(double screen_hz);  // 0 (keep all) when screen_hz <= 0

// Topics Stage 1 can convert.
const std::vector<std::string>& stage1_supported_topics();

enum class BadInput : uint8_t { Unsupported = 0, OutOfRange = 1, MissingMedia = 2 };
inline constexpr int kBadInputKinds = 3;
const char* bad_input_name(BadInput b);  // "unsupported", "out_of_range", "missing_media"

struct Stage1Stats {
  std::map<std::string, uint64_t> messages;        // kept-topic messages read inside intervals
  std::map<std::string, uint64_t> ignored_topics;  // messages of topics not kept (whole file)
  std::array<uint64_t, kEventKinds> events{};      // output events per kind
  std::array<uint64_t, kBadInputKinds> bad{};
  std::vector<std::string> bad_examples;               // first few, "topic @ log_time: reason"
  std::vector<std::pair<int64_t, int64_t>> intervals;  // selected, log-time ns, closed
  int64_t kept_ns = 0;                                 // total length of the intervals
  uint64_t bad_total() const { return bad[0] + bad[1] + bad[2]; }
};

struct Stage1Result {
  Episode episode;
  Stage1Stats stats;
};

// Converts one recording. `episode_path` is the name stored in the dataset (relative to the
// dataset's mcap root); media uris are stored as written in the recording (relative paths are
// relative to the recording's folder). Throws InvalidInputError (on_bad == Error) or for an
// unreadable file.
Stage1Result convert_recording(const std::string& mcap_path, const std::string& episode_path,
                               const Stage1Config& config);

}  // namespace d2e::data
