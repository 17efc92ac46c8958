// The hierarchical event encoder (owa-data HierarchicalEventEncoder), text level.
//
// Vocabulary (263): <EVENT_START> <EVENT_END> <KEYBOARD> <MOUSE> <SCREEN> <press> <release> and
// the numbers <0>..<255>. Timestamps: 10 ms units mod 1600 in bases [16,10,10] (16 s window).
// Mouse: dx, dy clamped to [-2000, 1999], each taken mod 4000 in bases [2,20,10,10] and the two
// digit lists interleaved (dx0 dy0 dx1 dy1 ...), then 3 flag nibbles <0..15>, then, when
// button_data != 0, the scroll (signed floor(data/120) in [-10, 9]) mod 20 in bases [2,10].
// Keyboard <vk><press|release>; screen uses the image placeholder like the factorized encoder.
#pragma once

#include "data/errors.hpp"
#include "data/event.hpp"
#include "data/factorized.hpp"

#include <string>
#include <string_view>
#include <vector>

namespace d2e::data {

class HierarchicalEncoder {
 public:
  static constexpr int64_t kTimestampUnits = 1600;
  static constexpr int32_t kMinDelta = -2000, kMaxDelta = 1999;
  static constexpr int32_t kMinScroll = -10, kMaxScroll = 9;

  explicit HierarchicalEncoder(ImageTokenConfig image = {}) : image_(std::move(image)) {}
  static std::vector<std::string> event_tokens();  // 263 tokens
  std::vector<std::string> vocabulary_tokens() const;

  std::string encode_text(const Event& e, EncodeStats* stats = nullptr) const;
  Event decode_text(std::string_view text, const Event* frame = nullptr) const;
  // What decode(encode(e)) gives: ts mod 16 s, deltas clamped, scroll floor(data/120)*120.
  static Event canonical_event(const Event& e);

 private:
  ImageTokenConfig image_;
};

}  // namespace d2e::data
