// Internal to d2e_idm: not part of its API.
// Which positions of an FSL sequence carry the next-token loss, and what each target token is
// (event kind and token role), for the loss and its splits. No libtorch.
//
// The loss at position t predicts token t+1 (the "target"). As the reference collator does
// (idm.md §1.4), a target is masked when it is padding (pad id or attention mask 0) or the
// image-context token; every other token carries loss, screen-event tokens included.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace d2e::data {
class Vocabulary;
}

namespace d2e::idm {

enum class TargetKind : uint8_t { Keyboard = 0, Mouse = 1, Screen = 2, Other = 3 };
// EventType: the token after <EVENT_START> (<SCREEN>, <MOUSE>, <KEYBOARD>): after a screen it is the
// "act or not" decision greedy labeling takes in every gap.
enum class TargetRole : uint8_t {
  Structure = 0,
  Timestamp = 1,
  Delta = 2,
  Key = 3,
  Button = 4,
  Scroll = 5,
  EventType = 6
};
inline constexpr int kTargetKinds = 4, kTargetRoles = 7;
inline constexpr std::array<const char*, kTargetKinds> kKindNames{"keyboard", "mouse", "screen", "other"};
inline constexpr std::array<const char*, kTargetRoles> kRoleNames{"structure", "timestamp", "delta",     "key",
                                                                  "button",    "scroll",    "event_type"};

// The ids of the tokens the classification needs, from a dataset vocabulary.
struct TokenIds {
  int32_t pad = 0, image_context = -1, event_start = -1, event_end = -1, keyboard = -1, mouse = -1, screen = -1;
  int32_t press = -1, release = -1;
  int32_t sign_plus = -1, sign_minus = -1;
  std::array<int32_t, 10> digit{-1, -1, -1, -1, -1, -1, -1, -1, -1, -1};  // <0> .. <9>
  std::vector<uint8_t> is_vk, is_mb;                                      // indexed by id
  std::vector<int16_t> vk_of;  // indexed by id: the virtual-key code of a <VK_n> token, else -1
  static TokenIds from_vocabulary(const data::Vocabulary& v, const std::string& image_token = "<IMG_CONTEXT>");
};

// Per target position t in [0, L-1): mask (1 = carries loss), kind and role of token t+1.
struct TargetInfo {
  std::vector<uint8_t> mask, kind, role;
};
void classify_targets(std::span<const int32_t> tokens, std::span<const uint8_t> attention_mask, const TokenIds& ids,
                      TargetInfo& out);
// The actions each frame of a sequence shows, for the auxiliary action loss (docs/idm.md): per frame (the
// image runs in token order) the summed (dx, dy) of the factorized mouse events and the virtual-key codes
// of the keyboard events whose time is after the previous screen's and not after this one's (10 ms units,
// unwrapped; NEP-tau moves events after later screens, their times say which frame shows them). A
// sequence's first frame has no target (valid false: in training it has no previous frame), nor has a frame
// whose events may lie past the sequence's end (its time + tau, in 10 ms units, after the last screen's time
// and after every event's time + tau); a frame without events has (0, 0) and no keys.
struct FrameActions {
  float dx = 0, dy = 0;
  std::vector<int16_t> keys;
  // the key events it shows as key-head outputs (2 vk for a press, 2 vk + 1 for a release; each once)
  std::vector<int16_t> key_events;
  bool valid = false;
};
std::vector<FrameActions> frame_action_targets(std::span<const int32_t> tokens, const TokenIds& ids, int64_t tau_units);

// Action-history dropout (train.history_dropout): each mouse event's delta tokens (the x and y signs and their
// digits) are replaced by <pad> with probability p in a copy of `tokens` that becomes the model's input; the
// targets stay the true tokens. Teacher-forced, a player's mouse deltas are predictable from the deltas just
// before them (the same turn continues), so a model can learn them without the screen and then, labeling from
// its own outputs, emits its prior (docs/results/idm-corpus.md, round 4). Whole events are dropped, decided by
// a generator seeded with `seed` (the same seed, the same result). Returns the number of events dropped.
size_t drop_mouse_history(std::span<int32_t> tokens, const TokenIds& ids, double p, uint64_t seed);

// Number of loss-carrying targets in a sequence.
uint64_t count_targets(std::span<const int32_t> tokens, std::span<const uint8_t> attention_mask, const TokenIds& ids);

}  // namespace d2e::idm
