// The D2E factorized event encoder (paper appendix D; owa-data FactorizedEventEncoder).
//
// Each event becomes a short run of tokens:
//   keyboard   <EVENT_START><KEYBOARD><t2><t1><t0><VK_n><press|release><EVENT_END>          8 tokens
//   mouse/raw  <EVENT_START><MOUSE><t2><t1><t0><SIGN_x><d3><d2><d1><d0><SIGN_y><d3><d2><d1><d0>
//              <MB_h2><MB_h1><MB_h0>[<SIGN_s><s0>]<EVENT_END>                             19 or 21
//   screen     <EVENT_START><SCREEN><t2><t1><t0><fake_image_placeholder><EVENT_END>         7, and the
//              placeholder expands to prefix + length x image-context token + suffix        (264 for InternVL3)
// Timestamp digits: (timestamp_ns // 10 ms) mod 1000, i.e. 10 ms steps in a 10 s cyclic window
// of the *absolute* timestamp. Mouse deltas: sign + |v| in bases [2,10,10,10], clamped to +-1999
// (clamping is counted, not an error). Button flags: 3 hex nibbles. Scroll (only when
// button_data != 0): button_data as signed 16 bit, floor-divided by 120, must lie in [-9, 9].
//
// FactorizedEncoder works on text (the reference's interface); FactorizedIds is the same
// encoding bound to a Vocabulary, writing token ids straight into a buffer (the fast path used
// by packing) and decoding ids back.
#pragma once

#include "data/errors.hpp"
#include "data/event.hpp"
#include "data/vocabulary.hpp"

#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace d2e::data {

inline constexpr int64_t kTimestampUnitNs = 10'000'000;  // 10 ms
inline constexpr int64_t kTimestampUnits = 1000;         // 3 decimal digits -> 10 s window
inline constexpr int64_t kTimestampRangeNs = kTimestampUnitNs * kTimestampUnits;
inline constexpr int32_t kMaxMouseDelta = 1999;
inline constexpr int32_t kMaxScroll = 9;
inline constexpr uint32_t kMaxButtonFlags = 0xFFF;
inline constexpr uint32_t kMaxVk = 255;
// A mouse event's tokens: <EVENT_START> <MOUSE> and 3 timestamp digits, then its deltas in [kMouseDeltaBegin,
// kMouseDeltaEnd): x's sign and 4 digits, y's sign and 4 digits (then the button nibbles, optional scroll, end).
inline constexpr size_t kMouseDeltaBegin = 5, kMouseDeltaEnd = 15, kMouseAxisTokens = 5;

// Why an event cannot be encoded at all (clamping is not a problem: it is counted instead).
enum class EncodeProblem : uint8_t { None = 0, VkOutOfRange, ButtonFlagsOutOfRange, ScrollOutOfRange };
inline constexpr int kEncodeProblems = 4;
const char* describe(EncodeProblem p);

struct EncodeStats {
  uint64_t clamped_events = 0;  // mouse events with at least one delta clamped
  uint64_t clamped_values = 0;  // clamped deltas (dx and dy counted separately)
  void operator+=(const EncodeStats& o) {
    clamped_events += o.clamped_events;
    clamped_values += o.clamped_values;
  }
};

// What an event's timestamp decodes to: (ts // 10 ms mod 1000) * 10 ms.
int64_t wrap_timestamp(int64_t timestamp_ns);
// The value decode(encode(e)) returns for an encodable event: timestamp wrapped, deltas clamped,
// button_data as signed floor(data/120)*120 (0 when it was 0).
Event canonical_event(const Event& e);

class FactorizedEncoder {
 public:
  explicit FactorizedEncoder(ImageTokenConfig image = {});
  const ImageTokenConfig& image() const { return image_; }

  // The 291 event tokens: 9 structure, 10 digits, 256 VK, 16 MB.
  static std::vector<std::string> event_tokens();
  // event_tokens() plus the image prefix, token and suffix: what a Vocabulary is built from.
  std::vector<std::string> vocabulary_tokens() const;
  Vocabulary make_vocabulary(const HostTokenizer& host = HostTokenizer::standalone()) const {
    return Vocabulary(vocabulary_tokens(), host);
  }

  static EncodeProblem check(const Event& e);
  // Token count after image expansion.
  uint32_t token_count(const Event& e) const {
    switch (e.kind) {
      case EventKind::Keyboard: return 8;
      case EventKind::MouseRaw: return e.button_data != 0 ? 21 : 19;
      case EventKind::Screen: return screen_tokens_;
    }
    return 0;
  }

  // Text with the image placeholder (reference `encode`). Throws InvalidInputError for
  // events check() rejects.
  std::string encode_text(const Event& e, EncodeStats* stats = nullptr) const;
  // Replaces each placeholder with prefix + token x length + suffix.
  std::string expand_images(std::string_view text) const;
  // Decodes one event's text (with the placeholder, or with an image block of any length).
  // A screen event takes uri_index/pts_ns from `frame` if given (else 0).
  Event decode_text(std::string_view text, const Event* frame = nullptr) const;
  // Decodes the tokens between <EVENT_START> and <EVENT_END> (image blocks already collapsed).
  Event decode_inner(std::span<const std::string_view> tokens, const Event* frame) const;

 private:
  ImageTokenConfig image_;
  uint32_t screen_tokens_;
};

struct SequenceDecodeOptions {
  bool skip_invalid = false;      // skip undecodable events (counted) instead of throwing
  bool unwrap_timestamps = true;  // undo the 10 s wrap (a step of more than 5 s either way is a wrap)
};

struct DecodedSequence {
  std::vector<Event> events;  // screen events have uri_index = ordinal of the frame in the sequence
  size_t invalid = 0;         // events skipped (skip_invalid)
};

class FactorizedIds {
 public:
  FactorizedIds(const FactorizedEncoder& encoder, const Vocabulary& vocab);
  const FactorizedEncoder& encoder() const { return enc_; }
  const Vocabulary& vocabulary() const { return vocab_; }

  uint32_t token_count(const Event& e) const { return enc_.token_count(e); }
  // Writes token_count(e) ids at out and returns the end. The event must pass check() (else
  // InvalidInputError is thrown, possibly after a partial write).
  int32_t* encode(const Event& e, int32_t* out, EncodeStats* stats = nullptr) const;
  std::vector<int32_t> encode(const Event& e, EncodeStats* stats = nullptr) const;

  // Decodes exactly one event (its ids from <EVENT_START> to <EVENT_END>).
  Event decode(std::span<const int32_t> ids, const Event* frame = nullptr) const;
  // Decodes a packed sequence: the valid (unpadded) ids, a concatenation of events.
  DecodedSequence decode_sequence(std::span<const int32_t> ids, const SequenceDecodeOptions& opt = {}) const;

  // Token text for display; with collapse_images a run of n image-context tokens prints as
  // "<IMG_CONTEXT>x256". Ids that are not ours print as "<id:N>".
  std::string to_text(std::span<const int32_t> ids, bool collapse_images = true) const;

  int32_t start_id() const { return start_; }
  int32_t end_id() const { return end_; }
  int32_t image_token_id() const { return img_ctx_; }

 private:
  FactorizedEncoder enc_;
  Vocabulary vocab_;
  int32_t start_, end_, kbd_, mouse_, screen_, press_, release_, plus_, minus_;
  int32_t img_prefix_ = -1, img_ctx_, img_suffix_ = -1;
  int32_t digit_[10], mb_[16], vk_[256];
  std::vector<std::string_view> ids_to_tokens(std::span<const int32_t> ids) const;
};

}  // namespace d2e::data
