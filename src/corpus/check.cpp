#include "corpus/check.hpp"

#include "media/video_reader.hpp"
#include "owa/messages.hpp"
#include "owa/reader.hpp"
#include "util/error.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <climits>
#include <cmath>
#include <filesystem>
#include <stdexcept>

namespace fs = std::filesystem;

namespace d2e::corpus {

namespace {
constexpr int kW = 80, kH = 60;
// Two consecutive frames count as the same when, at 80x60 grey, their mean absolute difference is below
// kSameMad and no pixel differs by kSameMax or more. The second bound keeps small real changes: in a
// drawing program most frames differ from the last only by the cursor and a 1-px stroke, which move
// the mean by < 0.1 but a few pixels by 16..255 (mtPaint, 20 s: 404 of 406 pairs under the mean bound,
// 185 under both; exact repeats, which a CPU-starved game shows, differ by at most 3).
constexpr double kSameMad = 0.5;
constexpr int kSameMax = 16;

double mad(const std::vector<uint8_t>& a, const std::vector<uint8_t>& b) {
  int64_t s = 0;
  for (size_t i = 0; i < a.size(); ++i) s += std::abs(int(a[i]) - int(b[i]));
  return a.empty() ? 0 : double(s) / double(a.size());
}

bool same_frame(const std::vector<uint8_t>& a, const std::vector<uint8_t>& b) {
  int64_t s = 0;
  int most = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    const int d = std::abs(int(a[i]) - int(b[i]));
    s += d;
    most = std::max(most, d);
  }
  return a.empty() || (double(s) / double(a.size()) < kSameMad && most < kSameMax);
}
}  // namespace

bool CheckResult::ok() const {
  return std::all_of(items.begin(), items.end(), [](const CheckItem& c) { return c.ok; });
}

bool CheckResult::passed(const std::string& item) const {
  return std::all_of(items.begin(), items.end(), [&](const CheckItem& c) { return c.name != item || c.ok; });
}

std::string CheckResult::failures() const {
  std::string s;
  for (const auto& c : items)
    if (!c.ok) s += (s.empty() ? "" : "; ") + c.name + ": " + c.detail;
  return s;
}

CheckResult check_episode(const std::string& mcap_path, const CheckSpec& spec) {
  if (!fs::exists(mcap_path)) throw d2e::Error("no such recording", mcap_path);
  CheckResult r;
  auto& st = r.stats;
  auto add = [&](std::string name, bool ok, double value, std::string detail) {
    r.items.push_back({std::move(name), ok, value, std::move(detail)});
  };

  std::vector<int64_t> raw_times;  // log time of raw motion of >= 3 px
  std::vector<int64_t> ref_pts;    // the video pts each screen message references
  int64_t video_start_utc = 0;
  int64_t first_screen = -1, last_screen = -1;
  try {
    owa::Reader reader(mcap_path);
    st.has_summary = reader.has_summary();
    owa::McapMessage m;
    auto cur = reader.messages();
    while (cur.next(m)) {
      const std::string topic(m.topic);
      ++st.events[topic];
      if (topic == "screen") {
        const int64_t t = static_cast<int64_t>(m.log_time);
        if (first_screen < 0) first_screen = t;
        last_screen = t;
        auto sc = m.as<owa::ScreenCaptured>();
        if (sc.media_ref && sc.media_ref->pts_ns) ref_pts.push_back(*sc.media_ref->pts_ns);
      } else if (topic == "mouse/raw") {
        auto e = m.as<owa::RawMouseEvent>();
        if (e.is_relative()) {
          st.raw_dx += e.last_x, st.raw_dy += e.last_y;
          if (std::abs(e.last_x) + std::abs(e.last_y) >= 3) raw_times.push_back(static_cast<int64_t>(m.log_time));
        }
      } else if (topic == "keyboard") {
        auto e = m.as<owa::KeyboardEvent>();
        st.keys.emplace_back(e.event_type == owa::KeyEventType::Press, static_cast<int>(e.vk));
      }
    }
    for (const auto& md : reader.metadata()) {
      if (md.name != "video_stats") continue;
      auto it = md.metadata.find("dropped_frames");
      if (it != md.metadata.end()) st.drops = std::stoull(it->second);
      it = md.metadata.find("video_start_utc_ns");
      if (it != md.metadata.end()) video_start_utc = std::stoll(it->second);
    }
  } catch (const std::exception& e) {
    add("readable", false, 0, fmt::format("{}: {}", mcap_path, e.what()));
    return r;
  }
  st.frames = st.events["screen"];
  st.duration_s = first_screen >= 0 ? double(last_screen - first_screen) / 1e9 : 0;

  // Frames, decoded small and grey.
  std::vector<std::vector<uint8_t>> grey;
  std::vector<int64_t> frame_utc;
  const std::string mkv = fs::path(mcap_path).replace_extension(".mkv").string();
  std::string video_error;
  int64_t last_pts = INT64_MIN;
  try {
    media::VideoReader vr(mkv);
    vr.decode_all({media::PixelFormat::RGB24, kW, kH}, [&](const media::Image& img) {
      std::vector<uint8_t> g(kW * kH);
      for (int i = 0; i < kW * kH; ++i) {
        const uint8_t* p = &img.data[size_t(i) * 3];
        g[i] = static_cast<uint8_t>((p[0] * 77 + p[1] * 150 + p[2] * 29) >> 8);
      }
      grey.push_back(std::move(g));
      frame_utc.push_back(video_start_utc + img.pts_ns);
      last_pts = std::max(last_pts, img.pts_ns);
    });
  } catch (const std::exception& e) {
    video_error = e.what();
  }
  st.decoded = grey.size();
  // Every referenced frame must be in the video: a frame pts more than half a frame interval after the last
  // decoded one is past the end of a cut-short (or damaged) .mkv, which decodes without error up to there.
  const int64_t half_frame = static_cast<int64_t>(0.5e9 / std::max(spec.fps, 1.0));
  int64_t first_missing = INT64_MAX;
  if (!grey.empty())
    for (int64_t p : ref_pts)
      if (p > last_pts + half_frame) ++st.past_video_end, first_missing = std::min(first_missing, p);
  const bool readable = st.has_summary && video_error.empty() && !grey.empty() && st.past_video_end == 0;
  add("readable", readable, readable ? 1 : 0,
      !st.has_summary        ? "the .mcap has no summary (not finalized; `owl mcap recover` restores it)"
      : !video_error.empty() ? mkv + ": " + video_error
      : grey.empty()         ? mkv + ": no frames"
      : st.past_video_end
          ? fmt::format("{}: {} frames decode, to {:.3f} s; {} of the {} screen messages reference frames after that "
                        "(from {:.3f} s): the video is cut short or damaged",
                        mkv, st.decoded, double(last_pts) / 1e9, st.past_video_end, ref_pts.size(),
                        double(first_missing) / 1e9)
          : "finalized .mcap, .mkv decodes");

  if (spec.seconds > 0)
    add("duration", st.duration_s >= 0.9 * spec.seconds, st.duration_s,
        fmt::format("{:.1f} s of screen (asked {:.0f} s)", st.duration_s, spec.seconds));
  const double rate = st.duration_s > 0 ? double(st.frames) / st.duration_s : 0;
  add("frame_rate", rate >= 0.9 * spec.fps, rate, fmt::format("{:.1f} fps (capture rate {:.0f})", rate, spec.fps));
  const double drop_fraction = st.drops ? double(st.drops) / double(st.drops + st.frames) : 0;
  add("drops", st.drops == 0 || drop_fraction <= spec.max_drop_fraction, double(st.drops),
      fmt::format("{} dropped frames ({:.1f} %, limit {:.1f} %)", st.drops, 100 * drop_fraction,
                  100 * spec.max_drop_fraction));

  // Black / constant / repeated frames.
  uint64_t black = 0, same = 0;
  double luma_sum = 0;
  for (size_t i = 0; i < grey.size(); ++i) {
    double mean = 0, var = 0;
    for (uint8_t v : grey[i]) mean += v;
    mean /= double(grey[i].size());
    for (uint8_t v : grey[i]) var += (v - mean) * (v - mean);
    const double sd = std::sqrt(var / double(grey[i].size()));
    luma_sum += mean;
    if (mean <= 8 && sd <= 4) ++black;
    if (i > 0 && same_frame(grey[i], grey[i - 1])) ++same;
  }
  st.black_fraction = grey.empty() ? 1 : double(black) / double(grey.size());
  st.mean_luma = grey.empty() ? 0 : luma_sum / double(grey.size());
  st.repeated_fraction = grey.size() > 1 ? double(same) / double(grey.size() - 1) : 1;
  const bool constant = grey.size() > 1 && same == grey.size() - 1;
  add("rendered", st.black_fraction < 0.5 && !constant, 1 - st.black_fraction,
      constant ? "every frame is the same (frozen or blank screen)"
               : fmt::format("{:.0f} % of frames black", 100 * st.black_fraction));
  // Mouse-look games: a frame pair with the view turning in between (at least two raw motions of >= 3 px from
  // 100 ms before the first frame to 10 ms before the second) must differ; a CPU-starved game repeats those too,
  // while a still view (idle spells, the player against a wall) repeats legitimately. The bound applies to the
  // turning pairs when there are enough of them, else to all pairs.
  if (spec.kind == "mouse_look" && grey.size() == frame_utc.size()) {
    uint64_t turning = 0, turning_same = 0;
    for (size_t i = 1; i < grey.size(); ++i) {
      auto lo = std::lower_bound(raw_times.begin(), raw_times.end(), frame_utc[i - 1] - 100'000'000);
      auto hi = std::lower_bound(raw_times.begin(), raw_times.end(), frame_utc[i] - 10'000'000);
      if (hi - lo < 2) continue;
      ++turning;
      if (same_frame(grey[i], grey[i - 1])) ++turning_same;
    }
    st.turning_pairs = turning;
    if (turning >= 20) st.repeated_turning_fraction = double(turning_same) / double(turning);
  }
  if (st.repeated_turning_fraction >= 0)
    add("repeated", st.repeated_turning_fraction <= spec.max_repeated, st.repeated_turning_fraction,
        fmt::format("{:.1f} % of {} frame pairs with the view turning repeat (limit {:.0f} %); {:.1f} % of all "
                    "consecutive frames",
                    100 * st.repeated_turning_fraction, st.turning_pairs, 100 * spec.max_repeated,
                    100 * st.repeated_fraction));
  else
    add("repeated", st.repeated_fraction <= spec.max_repeated, st.repeated_fraction,
        fmt::format("{:.1f} % of consecutive frames repeat (limit {:.0f} %)", 100 * st.repeated_fraction,
                    100 * spec.max_repeated));

  // Input delivered.
  const double dur = std::max(st.duration_s, 1e-9);
  auto per_s = [&](const char* t) { return double(st.events.count(t) ? st.events.at(t) : 0) / dur; };
  std::string rates = fmt::format("keyboard {:.2f}/s, mouse/raw {:.2f}/s, mouse {:.2f}/s", per_s("keyboard"),
                                  per_s("mouse/raw"), per_s("mouse"));
  bool input_ok = true;
  if (spec.expect_keys && per_s("keyboard") <= 0) input_ok = false;
  if (spec.kind == "mouse_look" && per_s("mouse/raw") <= 0) input_ok = false;
  if (spec.kind == "cursor" && per_s("mouse") <= 0) input_ok = false;
  add("input", input_ok, per_s("keyboard") + per_s("mouse/raw"), rates);

  // Visible effect of mouse motion (mouse-look games): a frame within 300 ms after a motion
  // differs from the frame on screen when it started.
  if (spec.kind == "mouse_look" && !grey.empty()) {
    std::vector<int64_t> moments;
    for (int64_t t : raw_times)
      if (moments.empty() || t - moments.back() >= 500'000'000) moments.push_back(t);
    size_t changed = 0, counted = 0;
    for (int64_t t : moments) {
      auto it = std::upper_bound(frame_utc.begin(), frame_utc.end(), t);
      if (it == frame_utc.begin() || it == frame_utc.end()) continue;
      const size_t a = size_t(it - frame_utc.begin()) - 1;
      ++counted;
      for (size_t b = a + 1; b < frame_utc.size() && frame_utc[b] <= t + 300'000'000; ++b)
        if (mad(grey[a], grey[b]) >= 1.0) {
          ++changed;
          break;
        }
    }
    st.motion_effect = counted ? double(changed) / double(counted) : -1;
    add("mouse_effect", counted >= 3 && st.motion_effect >= 0.5, st.motion_effect,
        counted < 3 ? fmt::format("only {} mouse motions to judge", counted)
                    : fmt::format("{:.0f} % of {} mouse motions changed the picture within 300 ms",
                                  100 * st.motion_effect, counted));
  }
  return r;
}

}  // namespace d2e::corpus
