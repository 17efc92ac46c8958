#include "idm/tokens.hpp"

#include "data/vocabulary.hpp"

#include <fmt/format.h>

namespace d2e::idm {

TokenIds TokenIds::from_vocabulary(const data::Vocabulary& v, const std::string& image_token) {
  TokenIds t;
  t.pad = v.pad_id();
  t.image_context = v.id(image_token);
  t.event_start = v.id("<EVENT_START>");
  t.event_end = v.id("<EVENT_END>");
  t.keyboard = v.id("<KEYBOARD>");
  t.mouse = v.id("<MOUSE>");
  t.screen = v.id("<SCREEN>");
  t.press = v.id("<press>");
  t.release = v.id("<release>");
  int32_t max_id = 0;
  for (const auto& s : v.sorted_tokens()) max_id = std::max(max_id, v.id(s));
  t.is_vk.assign(max_id + 1, 0);
  t.is_mb.assign(max_id + 1, 0);
  for (int i = 0; i < 256; ++i) t.is_vk[v.id(fmt::format("<VK_{}>", i))] = 1;
  for (int i = 0; i < 16; ++i) t.is_mb[v.id(fmt::format("<MB_{}>", i))] = 1;
  return t;
}

namespace {
inline bool valid_target(int32_t tok, uint8_t m, const TokenIds& ids) {
  return m != 0 && tok != ids.pad && tok != ids.image_context;
}
}  // namespace

void classify_targets(std::span<const int32_t> tokens, std::span<const uint8_t> attention_mask, const TokenIds& ids,
                      TargetInfo& out) {
  const size_t L = tokens.size();
  const size_t n = L ? L - 1 : 0;
  out.mask.assign(n, 0);
  out.kind.assign(n, static_cast<uint8_t>(TargetKind::Other));
  out.role.assign(n, static_cast<uint8_t>(TargetRole::Structure));
  TargetKind kind = TargetKind::Other;
  int offset = -1;  // position within the current event (0 = <EVENT_START>)
  for (size_t i = 0; i < L; ++i) {
    const int32_t tok = tokens[i];
    if (tok == ids.event_start) {
      // the <EVENT_START> target belongs to the event it opens (its type token follows)
      offset = 0;
      const int32_t type = i + 1 < L ? tokens[i + 1] : -1;
      kind = type == ids.keyboard ? TargetKind::Keyboard
             : type == ids.mouse  ? TargetKind::Mouse
             : type == ids.screen ? TargetKind::Screen
                                  : TargetKind::Other;
    } else if (offset >= 0) {
      ++offset;
    }
    if (i == 0) continue;  // token 0 is nobody's target
    const size_t t = i - 1;
    out.mask[t] = valid_target(tok, attention_mask.empty() ? 1 : attention_mask[i], ids);
    out.kind[t] = static_cast<uint8_t>(offset >= 0 ? kind : TargetKind::Other);
    TargetRole role = TargetRole::Structure;
    const bool vk = tok >= 0 && size_t(tok) < ids.is_vk.size() && ids.is_vk[tok];
    const bool mb = tok >= 0 && size_t(tok) < ids.is_mb.size() && ids.is_mb[tok];
    if (offset == 1) {
      role = TargetRole::EventType;
    } else if (offset >= 2 && offset <= 4) {
      role = TargetRole::Timestamp;
    } else if (kind == TargetKind::Keyboard && (vk || tok == ids.press || tok == ids.release)) {
      role = TargetRole::Key;
    } else if (kind == TargetKind::Mouse && mb) {
      role = TargetRole::Button;
    } else if (kind == TargetKind::Mouse && offset >= 5 && offset <= 14) {
      role = TargetRole::Delta;
    } else if (kind == TargetKind::Mouse && offset >= 18 && offset <= 19 && tok != ids.event_end) {
      role = TargetRole::Scroll;
    }
    out.role[t] = static_cast<uint8_t>(role);
  }
}

uint64_t count_targets(std::span<const int32_t> tokens, std::span<const uint8_t> attention_mask, const TokenIds& ids) {
  uint64_t n = 0;
  for (size_t i = 1; i < tokens.size(); ++i)
    n += valid_target(tokens[i], attention_mask.empty() ? 1 : attention_mask[i], ids);
  return n;
}

}  // namespace d2e::idm
