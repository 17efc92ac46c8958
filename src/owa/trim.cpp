#include "owa/trim.hpp"

#include "owa/file_ops.hpp"
#include "owa/reader.hpp"
#include "owa/writer.hpp"
#include "util/same_file.hpp"
#include "util/time.hpp"

#include <sys/wait.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <set>
#include <sstream>
#include <unistd.h>
#include <vector>

namespace d2e::owa {

namespace fs = std::filesystem;

namespace {
// Runs a program (no shell), returns its exit status; stdout is captured.
int run(const std::vector<std::string>& args, std::string* out) {
  int fds[2];
  if (pipe(fds) != 0) throw Error(std::string("pipe: ") + std::strerror(errno));
  pid_t pid = fork();
  if (pid < 0) throw Error(std::string("fork: ") + std::strerror(errno));
  if (pid == 0) {
    dup2(fds[1], 1);
    close(fds[0]);
    close(fds[1]);
    std::vector<char*> argv;
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    execvp(argv[0], argv.data());
    _exit(127);
  }
  close(fds[1]);
  std::string s;
  char buf[65536];
  ssize_t n;
  while ((n = read(fds[0], buf, sizeof buf)) > 0) s.append(buf, static_cast<size_t>(n));
  close(fds[0]);
  int st = 0;
  waitpid(pid, &st, 0);
  if (out) *out = std::move(s);
  if (WIFEXITED(st)) return WEXITSTATUS(st);
  return -1;
}

std::string fmt_seconds(double s) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6f", s);
  return buf;
}

// UTC (ns) at video PTS 0 from the first all-digit cue of the first subtitle track.
std::optional<int64_t> utc_from_subtitles(const std::string& video) {
  std::string srt;
  if (run({"ffmpeg", "-nostdin", "-v", "error", "-i", video, "-map", "0:s:0", "-f", "srt", "-"}, &srt) != 0)
    return std::nullopt;
  std::istringstream in(srt);
  std::string line, times;
  while (std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.find("-->") != std::string::npos) {
      times = line;
      continue;
    }
    if (!times.empty() && !line.empty() &&
        std::all_of(line.begin(), line.end(), [](char c) { return c >= '0' && c <= '9'; })) {
      int h, m, s, ms;
      if (std::sscanf(times.c_str(), "%d:%d:%d,%d", &h, &m, &s, &ms) != 4) return std::nullopt;
      int64_t cue = ((static_cast<int64_t>(h) * 60 + m) * 60 + s) * 1000000000LL + static_cast<int64_t>(ms) * 1000000LL;
      return std::stoll(line) - cue;
    }
    if (line.empty()) times.clear();
  }
  return std::nullopt;
}

struct Packets {
  double first = 0, last = 0, last_end = 0;  // first and last pts, last pts + duration
  std::vector<double> pts;                   // sorted
  bool any = false;
};
Packets video_packets(const std::string& video) {
  std::string out;
  if (run({"ffprobe", "-v", "error", "-select_streams", "v:0", "-show_entries", "packet=pts_time,duration_time", "-of",
           "csv=p=0", video},
          &out) != 0)
    throw Error("ffprobe cannot read the video packets of " + video);
  Packets p;
  std::istringstream in(out);
  std::string line;
  while (std::getline(in, line)) {
    double pts = 0, dur = 0;
    if (std::sscanf(line.c_str(), "%lf,%lf", &pts, &dur) < 1) continue;
    p.pts.push_back(pts);
    p.last_end = std::max(p.last_end, pts + dur);
  }
  std::sort(p.pts.begin(), p.pts.end());
  p.any = !p.pts.empty();
  if (p.any) {
    p.first = p.pts.front();
    p.last = p.pts.back();
  }
  return p;
}
}  // namespace

TrimResult trim(const std::string& in, const std::string& out_mcap, const TrimOptions& o) {
  bool by_video = o.video_start || o.video_end;
  bool by_mcap = o.mcap_start || o.mcap_end;
  if (by_video == by_mcap) throw Error("trim: give either --video-start/--video-end or --mcap-start/--mcap-end");
  std::optional<double> s = by_video ? o.video_start : o.mcap_start, e = by_video ? o.video_end : o.mcap_end;
  if (!s || !e) throw Error("trim: both the start and the end of the range are needed");
  if (*s < 0 || *e <= *s) throw Error("trim: the end must be after the start, and the start not negative");
  if (!fs::exists(in)) throw Error(in + ": file not found");
  d2e::ensure_output_distinct(out_mcap, {in}, "trim: output");
  if (run({"ffmpeg", "-version"}, nullptr) != 0 || run({"ffprobe", "-version"}, nullptr) != 0)
    throw Error("trim needs ffmpeg and ffprobe on PATH");

  require_intact_summary(in, "trim it");
  TrimResult res;
  res.output_mcap = out_mcap;
  Reader r(in);
  std::string base = media_base_dir(in);
  // The referenced video, and the first screen message for the fallback mapping.
  std::set<std::string> videos;
  std::optional<int64_t> screen_utc0;
  r.for_each({}, [&](const McapMessage& m) {
    if (m.type && m.type->type == MessageType::ScreenCaptured) {
      auto sc = m.as<ScreenCaptured>();
      if (sc.media_ref->is_video()) {
        MediaRef ref = sc.media_ref->resolved(base);
        std::string p = ref.local_path();
        if (!fs::exists(p) && fs::exists(sc.media_ref->uri)) p = sc.media_ref->uri;  // relative to the CWD
        videos.insert(p);
        if (!screen_utc0)
          screen_utc0 = static_cast<int64_t>(sc.utc_ns.value_or(log_time_to_ns(m.log_time))) - *sc.media_ref->pts_ns;
      }
    }
    return true;
  });
  if (videos.empty()) throw Error(in + ": No MKV files found (no screen message references a video)");
  if (videos.size() > 1)
    throw Error(in + ": the screen messages reference " + std::to_string(videos.size()) + " videos; trim supports one");
  res.input_video = *videos.begin();
  if (!fs::exists(res.input_video)) throw Error("video " + res.input_video + " not found");
  int64_t utc0;
  if (auto u = utc_from_subtitles(res.input_video)) {
    utc0 = *u;
    res.utc_from_subtitles = true;
  } else {
    utc0 = *screen_utc0;
  }
  Packets src = video_packets(res.input_video);
  if (!src.any) throw Error("video " + res.input_video + " has no video packets");

  uint64_t mcap_start = r.start_time();
  auto to_ns = [](double sec) { return static_cast<int64_t>(std::llround(sec * 1e9)); };
  int64_t t0 = by_video ? utc0 + to_ns(*s) : static_cast<int64_t>(mcap_start) + to_ns(*s);
  int64_t t1 = by_video ? utc0 + to_ns(*e) : static_cast<int64_t>(mcap_start) + to_ns(*e);
  res.target_start = static_cast<uint64_t>(t0);
  res.target_end = static_cast<uint64_t>(t1);
  double v0 = static_cast<double>(t0 - utc0) / 1e9, v1 = static_cast<double>(t1 - utc0) / 1e9;
  if (v0 < src.first - 1e-6)
    throw Error("trim: the range starts " + fmt_seconds(src.first - v0) + " s before the video does");
  if (v1 > src.last_end + 1e-6)
    throw Error("trim: the range ends after the video (" + fmt_seconds(src.last_end) + " s)");

  fs::path out_video_path = fs::path(out_mcap).replace_extension(".mkv");
  res.output_video = out_video_path.string();
  d2e::ensure_output_distinct(out_video_path, {res.input_video, in}, "trim: output video");
  d2e::ensure_output_distinct(out_mcap, {res.input_video}, "trim: output");
  TempFile tmp_video(temp_path_for(res.output_video));
  Packets cut;
  bool ok = false;
  for (double margin : {0.5, 1.0, 2.0, 3.0, 5.0, 8.0, 10.0, 15.0, 20.0}) {
    double ss = std::max(0.0, v0 - margin);
    double dur = (v1 - ss) + margin;
    if (run({"ffmpeg", "-nostdin", "-v", "error", "-y", "-ss", fmt_seconds(ss), "-i", res.input_video, "-t",
             fmt_seconds(dur), "-copyts", "-map", "0", "-c", "copy", "-f", "matroska", tmp_video.path()},
            nullptr) != 0)
      throw Error("ffmpeg failed to cut " + res.input_video);
    cut = video_packets(tmp_video.path());
    if (!cut.any) continue;
    // A frame is shown until the next one (VFR): the cut covers up to the source's
    // next frame after its last one.
    auto next = std::upper_bound(src.pts.begin(), src.pts.end(), cut.last + 1e-6);
    double covered_to = next == src.pts.end() ? src.last_end : *next;
    if (cut.first <= v0 + 1e-6 && covered_to >= v1 - 1e-6) {
      ok = true;
      break;
    }
  }
  if (!ok) throw Error("trim: could not cut the video so that it covers the range");
  res.extra_before = v0 - cut.first;
  res.extra_after = std::max(0.0, cut.last_end - v1);  // frames shown after the range
  if (std::max(res.extra_before, res.extra_after) > o.max_margin) {
    char buf[256];
    std::snprintf(buf, sizeof buf,
                  "Privacy violation: output contains %.3f s of extra content (max allowed: %.3f s). Before: %.3f s, "
                  "After: %.3f s",
                  std::max(res.extra_before, res.extra_after), o.max_margin, res.extra_before, res.extra_after);
    throw Error(buf);
  }
  // The events are cut to exactly the requested range.
  res.actual_start = res.target_start;
  res.actual_end = res.target_end;

  // Events of the covered range; screen frames point at the new video (same pts_ns).
  std::string new_uri = out_video_path.filename().string();
  TempFile tmp_mcap(temp_path_for(out_mcap));
  {
    Writer w(tmp_mcap.path());
    std::map<uint16_t, uint16_t> channel_map;
    for (const auto& [id, ch] : r.mcap().channels()) {
      const mcap::Schema* sc = r.mcap().schema(ch.schema_id);
      std::string_view data = sc ? std::string_view(reinterpret_cast<const char*>(sc->data.data()), sc->data.size())
                                 : "";
      channel_map[id] = w.ensure_channel_raw(ch.topic, ch.message_encoding, sc ? std::string_view(sc->name) : "",
                                             sc ? std::string_view(sc->encoding) : "", data);
    }
    for (const auto& md : r.metadata())
      w.write_metadata(md.name, std::map<std::string, std::string>(md.metadata.begin(), md.metadata.end()));
    ReadFilter f;
    f.start_time = res.actual_start;
    f.end_time = res.actual_end;
    std::string json;
    r.for_each(f, [&](const McapMessage& m) {
      if (m.type && m.type->type == MessageType::ScreenCaptured) {
        auto sc = m.as<ScreenCaptured>();
        if (sc.media_ref->is_video()) {
          double pts = static_cast<double>(*sc.media_ref->pts_ns) / 1e9;
          if (pts < cut.first - 1e-3 || pts > cut.last + 1e-3) return true;  // frame not in the cut
          sc.media_ref->uri = new_uri;
        }
        json = to_json(sc);
        w.write_to_channel(channel_map.at(m.channel_id), m.log_time, m.publish_time, json);
        ++res.screen_messages;
      } else {
        w.write_to_channel(channel_map.at(m.channel_id), m.log_time, m.publish_time, m.json);
      }
      ++res.messages;
      return true;
    });
    w.close();
  }
  {
    Reader check(tmp_mcap.path());
    if (check.message_count() != res.messages) throw Error("trim: verification of the output failed");
  }
  std::error_code ec;
  const auto perms = fs::perms::owner_read | fs::perms::owner_write | fs::perms::group_read | fs::perms::others_read;
  fs::permissions(tmp_video.path(), perms, ec);
  fs::permissions(tmp_mcap.path(), perms, ec);
  fs::rename(tmp_video.path(), res.output_video, ec);
  if (ec) throw Error("cannot write " + res.output_video + ": " + ec.message());
  tmp_video.release();
  fs::rename(tmp_mcap.path(), out_mcap, ec);
  if (ec) {
    fs::remove(res.output_video);
    throw Error("cannot write " + out_mcap + ": " + ec.message());
  }
  tmp_mcap.release();
  return res;
}

}  // namespace d2e::owa
