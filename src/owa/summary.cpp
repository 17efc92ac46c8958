#include "owa/summary.hpp"

#include "owa/json.hpp"
#include "owa/vk.hpp"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <map>

namespace d2e::owa {

namespace fs = std::filesystem;

OwaSummary summarize(const std::string& path, bool recover) {
  OwaSummary s;
  s.path = path;
  std::error_code ec;
  s.mcap_size = fs::file_size(path, ec);
  ReaderOptions ro;
  ro.allow_non_owa = true;
  ro.recover = recover;
  ro.warn = [](const std::string&) {};
  Reader r(path, ro);
  s.profile = r.profile();
  s.library = r.library();
  s.version = r.file_version().text;
  s.has_summary = r.has_summary();
  s.messages = r.message_count();
  s.start_time = r.start_time();
  s.end_time = r.end_time();
  double dur = static_cast<double>(s.duration()) / 1e9;
  for (const auto& t : r.topics()) {
    TopicSummary ts{t.topic, t.type, t.count, dur >= 0.001 ? static_cast<double>(t.count) / dur : 0.0};
    s.topics.push_back(ts);
  }
  for (const auto& n : r.schema_names()) {
    s.message_types.push_back(n);
    if (!find_type(n)) s.unknown_types.push_back(n);
  }
  std::string base = media_base_dir(path);
  std::map<std::string, size_t> video_index;
  // Only ScreenCaptured topics are scanned.
  std::vector<std::string> screen_topics;
  for (const auto& [id, ch] : r.mcap().channels()) {
    const mcap::Schema* sc = r.mcap().schema(ch.schema_id);
    const TypeInfo* t = sc ? find_type(sc->name) : nullptr;
    if (t && t->type == MessageType::ScreenCaptured) screen_topics.push_back(ch.topic);
  }
  if (!screen_topics.empty()) {
    ReadFilter f;
    f.topics = screen_topics;
    f.file_order = true;
    r.for_each(f, [&](const McapMessage& m) {
      ScreenCaptured sc;
      try {
        sc = m.as<ScreenCaptured>();
      } catch (const Error&) {
        return true;  // `owl messages validate` reports bad payloads
      }
      const MediaRef& ref = *sc.media_ref;
      if (ref.is_embedded()) {
        ++s.embedded_images;
      } else if (!ref.is_video()) {
        ++s.image_files;
      } else {
        auto it = video_index.find(ref.uri);
        if (it == video_index.end()) {
          VideoSummary v;
          v.uri = ref.uri;
          v.resolved_path = ref.is_cloud() ? ref.uri : ref.resolved(base).local_path();
          v.exists = !ref.is_cloud() && fs::exists(v.resolved_path, ec);
          if (v.exists) v.size = fs::file_size(v.resolved_path, ec);
          it = video_index.emplace(ref.uri, s.videos.size()).first;
          s.videos.push_back(v);
        }
        ++s.videos[it->second].frames;
      }
      return true;
    });
  }
  // The companion <stem>.mkv also counts when nothing references it.
  fs::path mkv = fs::path(path).replace_extension(".mkv");
  bool listed = false;
  for (const auto& v : s.videos) listed |= fs::path(v.resolved_path).lexically_normal() == mkv.lexically_normal();
  if (!listed && fs::exists(mkv, ec)) {
    VideoSummary v;
    v.uri = mkv.filename().string();
    v.resolved_path = mkv.string();
    v.exists = true;
    v.size = fs::file_size(mkv, ec);
    s.videos.push_back(v);
  }
  for (const auto& idx : r.mcap().metadata_indexes()) s.metadata_names.push_back(idx.name);
  s.metadata = s.metadata_names.size();
  return s;
}

std::string format_duration_short(double seconds) {
  char buf[64];
  if (seconds < 60) {
    std::snprintf(buf, sizeof buf, "%.1fs", seconds);
  } else if (seconds < 3600) {
    int m = static_cast<int>(seconds / 60);
    std::snprintf(buf, sizeof buf, "%dm%.1fs", m, seconds - m * 60);
  } else {
    int h = static_cast<int>(seconds / 3600);
    int m = static_cast<int>((seconds - h * 3600) / 60);
    std::snprintf(buf, sizeof buf, "%dh%dm%.1fs", h, m, seconds - h * 3600 - m * 60);
  }
  return buf;
}

std::string format_size(uint64_t bytes) {
  char buf[64];
  if (bytes < 1024) {
    std::snprintf(buf, sizeof buf, "%llu B", static_cast<unsigned long long>(bytes));
    return buf;
  }
  const char* units[] = {"KiB", "MiB", "GiB", "TiB"};
  double v = static_cast<double>(bytes) / 1024;
  int u = 0;
  while (v >= 1024 && u < 3) {
    v /= 1024;
    ++u;
  }
  std::snprintf(buf, sizeof buf, "%.1f %s", v, units[u]);
  return buf;
}

namespace {
std::string thousands(uint64_t v) {
  std::string digits = std::to_string(v), s;
  for (size_t i = 0; i < digits.size(); ++i) {
    if (i && (digits.size() - i) % 3 == 0) s += ',';
    s += digits[i];
  }
  return s;
}
}  // namespace

std::string format_owa_details(const OwaSummary& s) {
  std::string out;
  char buf[512];
  out += "owa:\n";
  std::snprintf(buf, sizeof buf, "\tformat version: %s%s\n", s.version.c_str(),
                s.profile == "owa" ? "" : "  (profile is not 'owa')");
  out += buf;
  std::snprintf(buf, sizeof buf, "\tduration: %s (%s messages)\n", format_seconds(s.duration()).c_str(),
                thousands(s.messages).c_str());
  out += buf;
  out += "\ttopics:\n";
  size_t w = 5;
  for (const auto& t : s.topics) w = std::max(w, t.topic.size());
  for (const auto& t : s.topics) {
    std::snprintf(buf, sizeof buf, "\t\t%-*s %8llu msgs %9.2f Hz  %s%s\n", static_cast<int>(w), t.topic.c_str(),
                  static_cast<unsigned long long>(t.count), t.rate_hz, t.type.c_str(),
                  find_type(t.type) ? "" : "  (unknown type)");
    out += buf;
  }
  out += "\tmessage types: ";
  for (size_t i = 0; i < s.message_types.size(); ++i) out += (i ? ", " : "") + s.message_types[i];
  out += "\n";
  if (s.videos.empty() && !s.embedded_images && !s.image_files) out += "\tmedia: none referenced\n";
  for (const auto& v : s.videos) {
    std::snprintf(buf, sizeof buf, "\tvideo: %s -> %s  %s%s\n", v.uri.c_str(), v.resolved_path.c_str(),
                  v.exists ? ("exists, " + format_size(v.size)).c_str() : "MISSING",
                  v.frames ? (", " + std::to_string(v.frames) + " frames referenced").c_str() : ", not referenced");
    out += buf;
  }
  if (s.embedded_images) out += "\tembedded images: " + std::to_string(s.embedded_images) + "\n";
  if (s.image_files) out += "\timage files: " + std::to_string(s.image_files) + "\n";
  if (!s.metadata_names.empty()) {
    out += "\tmetadata records: ";
    for (size_t i = 0; i < s.metadata_names.size(); ++i) out += (i ? ", " : "") + s.metadata_names[i];
    out += "\n";
  }
  return out;
}

std::string format_owa_table(const std::vector<OwaSummary>& files, const std::vector<std::string>& errors) {
  std::string out;
  char buf[512];
  uint64_t total_msgs = 0, total_mcap = 0, total_mkv = 0, with_mkv = 0;
  double total_dur = 0;
  for (const auto& f : files) {
    total_msgs += f.messages;
    total_mcap += f.mcap_size;
    total_dur += static_cast<double>(f.duration()) / 1e9;
    uint64_t mkv = 0;
    for (const auto& v : f.videos) mkv += v.size;
    total_mkv += mkv;
    if (mkv) ++with_mkv;
  }
  std::snprintf(buf, sizeof buf, "Summary for %zu MCAP files:\n", files.size());
  out += buf;
  out += std::string(50, '=') + "\n";
  out += "Total messages:     " + thousands(total_msgs) + "\n";
  out += "Total duration:     " + format_duration_short(total_dur) + "\n";
  out += "Total MCAP size:    " + format_size(total_mcap) + "\n";
  if (total_mkv) {
    out += "Total MKV size:     " + format_size(total_mkv) + "\n";
    out += "Files with MKV:     " + std::to_string(with_mkv) + "/" + std::to_string(files.size()) + "\n";
  }
  out += "Files processed:    " + std::to_string(files.size()) + "\n\n";
  const size_t kMaxRows = 25;
  if (files.size() > kMaxRows) {
    std::snprintf(buf, sizeof buf, "Per-file breakdown (showing first %zu of %zu files):\n", kMaxRows, files.size());
    out += buf;
  } else {
    out += "Per-file breakdown:\n";
  }
  std::snprintf(buf, sizeof buf, "%-25s %-10s %-12s %-12s %-12s %-5s %s\n", "File", "Messages", "Duration", "MCAP Size",
                "Total Size", "MKV", "Ch");
  out += buf;
  out += std::string(25, '-') + " " + std::string(10, '-') + " " + std::string(12, '-') + " " + std::string(12, '-') +
         " " + std::string(12, '-') + " " + std::string(5, '-') + " " + std::string(4, '-') + "\n";
  for (size_t i = 0; i < files.size() && i < kMaxRows; ++i) {
    const auto& f = files[i];
    std::string name = fs::path(f.path).filename().string();
    if (name.size() > 23) name = name.substr(0, 20) + "...";
    uint64_t mkv = 0;
    bool has = false;
    for (const auto& v : f.videos) {
      mkv += v.size;
      has |= v.exists;
    }
    std::snprintf(buf, sizeof buf, "%-25s %-10s %-12s %-12s %-12s %s %zu\n", name.c_str(),
                  thousands(f.messages).c_str(), format_duration_short(static_cast<double>(f.duration()) / 1e9).c_str(),
                  format_size(f.mcap_size).c_str(), format_size(f.mcap_size + mkv).c_str(),
                  has ? "\xE2\x9C\x93    " : "-    ", f.topics.size());
    out += buf;
  }
  if (files.size() > kMaxRows)
    out += "... and " + std::to_string(files.size() - kMaxRows) +
           " more files (use individual file info command for details)\n";
  if (!errors.empty()) {
    out += "\nErrors encountered:\n";
    for (const auto& e : errors) out += "  " + e + "\n";
  }
  return out;
}

void append_pretty(std::string& out, const McapMessage& m) {
  out += '[';
  out += format_utc_ms(m.log_time);
  out += "] [";
  out += m.topic;
  out += "]\n";
  try {
    out += json::pretty(m.json);
  } catch (const DecodeError& e) {
    out += "<invalid JSON: ";
    out += e.what();
    out += ">";
  }
  out += '\n';
  out.append(80, '-');
  out += '\n';
}

void append_line(std::string& out, const McapMessage& m) {
  out += format_utc_ms(m.log_time);
  out += ' ';
  out += m.topic;
  out += ' ';
  out += m.json;
  if (m.type) {
    try {
      auto d = m.decode();
      if (auto* k = std::get_if<KeyboardEvent>(&*d)) {
        out += "  # ";
        out += to_string(k->event_type);
        out += ' ';
        auto n = vk_name(k->vk);
        if (n.empty()) {
          out += '?';
          out += std::to_string(k->vk);
        } else {
          out += n;
        }
      } else if (auto* r = std::get_if<RawMouseEvent>(&*d)) {
        out += "  # ";
        out += button_flags_string(r->button_flags);
        if (int w = r->wheel_delta()) out += " wheel " + std::to_string(w);
      }
    } catch (const Error&) {
      out += "  # invalid payload";
    }
  }
  out += '\n';
}

}  // namespace d2e::owa
