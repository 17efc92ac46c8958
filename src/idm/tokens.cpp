#include "idm/tokens.hpp"

#include "data/factorized.hpp"
#include "data/vocabulary.hpp"

#include <fmt/format.h>

#include <algorithm>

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
  auto optional_id = [&](const std::string& tok) {
    int32_t id = -1;
    return v.find(tok, id) ? id : -1;
  };
  t.sign_plus = optional_id("<SIGN_PLUS>");
  t.sign_minus = optional_id("<SIGN_MINUS>");
  for (int d = 0; d < 10; ++d) t.digit[size_t(d)] = optional_id(fmt::format("<{}>", d));
  int32_t max_id = 0;
  for (const auto& s : v.sorted_tokens()) max_id = std::max(max_id, v.id(s));
  t.is_vk.assign(max_id + 1, 0);
  t.is_mb.assign(max_id + 1, 0);
  t.vk_of.assign(max_id + 1, -1);
  for (int i = 0; i < 256; ++i) {
    t.is_vk[v.id(fmt::format("<VK_{}>", i))] = 1;
    t.vk_of[v.id(fmt::format("<VK_{}>", i))] = int16_t(i);
  }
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

std::vector<FrameActions> frame_action_targets(std::span<const int32_t> tokens, const TokenIds& ids,
                                               int64_t tau_units) {
  std::vector<FrameActions> out;
  const size_t L = tokens.size();
  auto digit_of = [&](int32_t id) {
    for (int d = 0; d < 10; ++d)
      if (ids.digit[size_t(d)] == id && id >= 0) return d;
    return -1;
  };
  // a timestamp's three digits at i, in 10 ms units (-1: not three digits)
  auto units_at = [&](size_t i) -> int64_t {
    if (i + 3 > L) return -1;
    int64_t u = 0;
    for (size_t k = 0; k < 3; ++k) {
      const int d = digit_of(tokens[i + k]);
      if (d < 0) return -1;
      u = u * 10 + d;
    }
    return u;
  };
  constexpr int64_t W = data::kTimestampUnits;
  std::vector<int64_t> screen_t;  // unwrapped times of the frames
  struct Move {
    int64_t t;
    float dx, dy;
    int16_t vk;  // a keyboard event's key (-1: a mouse event)
    bool release = false;
  };
  std::vector<Move> moves;
  int64_t last_u = -1, last_abs = 0;
  for (size_t i = 0; i + 1 < L; ++i) {
    if (tokens[i] != ids.event_start) continue;
    const int32_t type = tokens[i + 1];
    const int64_t u = units_at(i + 2);
    if (type == ids.screen) {
      if (u < 0) {  // no timestamp: keep the frame count right, without a time
        screen_t.push_back(screen_t.empty() ? 0 : screen_t.back());
        continue;
      }
      last_abs = last_u < 0 ? u : last_abs + ((u - last_u) % W + W) % W;
      last_u = u;
      screen_t.push_back(last_abs);
    } else if (type == ids.mouse && u >= 0 && last_u >= 0 && i + data::kMouseDeltaEnd <= L) {
      // <SIGN> d d d d <SIGN> d d d d after the timestamp
      float v[2];
      bool ok = true;
      for (int a = 0; a < 2 && ok; ++a) {
        const size_t at = i + data::kMouseDeltaBegin + size_t(a) * data::kMouseAxisTokens;
        const int32_t sg = tokens[at];
        if (sg != ids.sign_plus && sg != ids.sign_minus) ok = false;
        int value = 0;
        for (size_t k = 1; k <= 4 && ok; ++k) {
          const int d = digit_of(tokens[at + k]);
          if (d < 0) ok = false;
          value = value * 10 + d;
        }
        v[a] = float(sg == ids.sign_minus ? -value : value);
      }
      if (!ok) continue;
      const int64_t rel = ((u - last_u + W / 2) % W + W) % W - W / 2;  // nearest to the last screen's time
      moves.push_back({last_abs + rel, v[0], v[1], -1});
    } else if (type == ids.keyboard && u >= 0 && last_u >= 0 && i + 5 < L) {
      const int32_t k = tokens[i + 5];
      if (k < 0 || size_t(k) >= ids.vk_of.size() || ids.vk_of[size_t(k)] < 0) continue;
      const int64_t rel = ((u - last_u + W / 2) % W + W) % W - W / 2;
      moves.push_back({last_abs + rel, 0, 0, ids.vk_of[size_t(k)], i + 6 < L && tokens[i + 6] == ids.release});
    }
  }
  out.resize(screen_t.size());
  // NEP-tau places an event at t + tau and a screen at its time s, so a frame's events (t <= s) are all in
  // the sequence only when it reaches s + tau: the last frames' events may lie past its end, and a (0, 0)
  // target there would be false. The sequence reaches the later of its last screen and its last event + tau.
  int64_t reach = screen_t.empty() ? 0 : screen_t.back();
  for (const auto& m : moves) reach = std::max(reach, m.t + tau_units);
  for (size_t f = 1; f < out.size(); ++f) out[f].valid = screen_t[f] + tau_units <= reach;
  for (const auto& m : moves) {
    // the first frame captured after the event (strictly later 10 ms unit)
    auto it = std::upper_bound(screen_t.begin(), screen_t.end(), m.t);
    if (it == screen_t.end() || !out[size_t(it - screen_t.begin())].valid) continue;
    auto& fm = out[size_t(it - screen_t.begin())];
    fm.dx += m.dx;
    fm.dy += m.dy;
    if (m.vk >= 0 && std::find(fm.keys.begin(), fm.keys.end(), m.vk) == fm.keys.end()) fm.keys.push_back(m.vk);
    if (m.vk >= 0 && m.vk < 256) {
      const auto out_index = static_cast<int16_t>(2 * m.vk + (m.release ? 1 : 0));
      if (std::find(fm.key_events.begin(), fm.key_events.end(), out_index) == fm.key_events.end())
        fm.key_events.push_back(out_index);
    }
  }
  return out;
}

size_t drop_mouse_history(std::span<int32_t> tokens, const TokenIds& ids, double p, uint64_t seed) {
  if (!(p > 0)) return 0;
  const size_t L = tokens.size();
  auto is_digit = [&](int32_t id) { return std::find(ids.digit.begin(), ids.digit.end(), id) != ids.digit.end(); };
  auto is_sign = [&](int32_t id) { return id == ids.sign_plus || id == ids.sign_minus; };
  uint64_t state = seed;
  auto uniform = [&] {  // splitmix64, as a double in [0, 1)
    uint64_t z = (state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return double((z ^ (z >> 31)) >> 11) * 0x1.0p-53;
  };
  size_t dropped = 0;
  // <EVENT_START> <MOUSE> t t t <SIGN> d d d d <SIGN> d d d d ...: the delta tokens (data/factorized.hpp)
  for (size_t i = 0; i + data::kMouseDeltaEnd <= L; ++i) {
    if (tokens[i] != ids.event_start || tokens[i + 1] != ids.mouse) continue;
    bool layout = true;
    for (size_t a = 0; a < 2 && layout; ++a) {
      const size_t at = i + data::kMouseDeltaBegin + a * data::kMouseAxisTokens;
      layout = is_sign(tokens[at]);
      for (size_t k = 1; k <= 4 && layout; ++k) layout = is_digit(tokens[at + k]);
    }
    if (!layout || uniform() >= p) continue;
    std::fill(tokens.begin() + ptrdiff_t(i + data::kMouseDeltaBegin),
              tokens.begin() + ptrdiff_t(i + data::kMouseDeltaEnd), ids.pad);
    ++dropped;
  }
  return dropped;
}

}  // namespace d2e::idm
