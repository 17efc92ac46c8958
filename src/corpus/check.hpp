// Episode checks: reads a finished recording back (NAME.mcap with the owa reader, NAME.mkv
// decoded at 80x60) and decides whether it is usable training data.
//
//   auto r = d2e::corpus::check_episode("ep/ep.mcap", {.kind = "mouse_look", .seconds = 60, .fps = 20});
//   if (!r.ok()) for (auto& c : r.items) if (!c.ok) puts(c.detail.c_str());
//
// Checks (each a CheckItem with its value and limit):
//  readable   the .mcap has its summary (finalized) and the .mkv decodes, up to the last frame the screen
//             messages reference (a cut-short .mkv decodes without error, but fewer frames than referenced)
//  duration   screen span >= 90 % of the asked seconds
//  frame_rate frames / duration >= 90 % of the capture rate
//  drops      no dropped frames (video_stats metadata; max_drop_fraction allows a few)
//  rendered   frames are not black (mean luma > 8 or spread > 4) and not constant
//  repeated   fraction of consecutive frames that are the same (mean abs diff < 0.5 at 80x60, no pixel off by
//             16) <= limit; for mouse-look games, of the frame pairs with the view turning in between (a starved
//             game repeats those too; a still view repeats legitimately), when there are >= 20 of them
//  input      events per second by topic: keyboard / mouse/raw (or mouse for cursor games) > 0
//  mouse_effect  (mouse_look) frames change within 300 ms after mouse/raw motion in >= 50 % of motions
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <utility>
#include <vector>

namespace d2e::corpus {

struct CheckSpec {
  std::string kind;              // profile kind: mouse_look | keyboard | cursor ("" = generic)
  double seconds = 0;            // asked duration (0 = not checked)
  double fps = 20;               // capture rate
  double max_repeated = 0.5;     // bound on the repeated-frame fraction
  double max_drop_fraction = 0;  // dropped / (frames + dropped) allowed (0: none)
  bool expect_keys = true;       // the profile has keys
};

struct CheckItem {
  std::string name;
  bool ok = true;
  double value = 0;
  std::string detail;
};

struct EpisodeStats {
  bool has_summary = false;
  double duration_s = 0;        // first to last screen message
  uint64_t frames = 0;          // screen messages
  uint64_t decoded = 0;         // frames decoded from the .mkv
  uint64_t past_video_end = 0;  // screen messages whose media_ref pts lies after the last decoded frame
  uint64_t drops = 0;
  std::map<std::string, uint64_t> events;  // by topic
  double repeated_fraction = 0;            // of all consecutive frame pairs
  double repeated_turning_fraction = -1;   // mouse_look: of the pairs with the view turning (-1: not judged)
  uint64_t turning_pairs = 0;
  double black_fraction = 0;
  double mean_luma = 0;
  double motion_effect = -1;               // fraction of motion moments followed by a change (-1: not measured)
  int64_t raw_dx = 0, raw_dy = 0;          // sum of mouse/raw deltas
  std::vector<std::pair<bool, int>> keys;  // keyboard: (press, vk) in order
};

struct CheckResult {
  EpisodeStats stats;
  std::vector<CheckItem> items;
  bool ok() const;
  bool passed(const std::string& item) const;  // that item is ok (or absent)
  std::string failures() const;                // "drops: 3 dropped frames; repeated: ..."
};

// Throws std::runtime_error only for a missing file; everything else becomes a failed item.
CheckResult check_episode(const std::string& mcap_path, const CheckSpec& spec);

}  // namespace d2e::corpus
