#include "owa/file_ops.hpp"

#include "util/progress.hpp"

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <unistd.h>

namespace d2e::owa {

namespace fs = std::filesystem;

std::string temp_path_for(const std::string& target) {
  fs::path t(target);
  fs::path dir = t.parent_path();
  std::string name(".");
  name += t.filename().string();
  name += ".tmp-XXXXXX";
  std::string tmpl = (dir / name).string();
  std::vector<char> buf(tmpl.begin(), tmpl.end());
  buf.push_back('\0');
  int fd = mkstemp(buf.data());
  if (fd < 0) throw Error("cannot create a temporary file next to " + target + ": " + std::strerror(errno));
  ::close(fd);
  return std::string(buf.data());
}

TempFile::~TempFile() {
  if (!path_.empty()) {
    std::error_code ec;
    fs::remove(path_, ec);
  }
}

std::string backup_path_for(const std::string& original) { return original + ".backup"; }

std::string replace_file(const std::string& original, const std::string& replacement, bool keep_backup) {
  std::string backup;
  std::error_code ec;
  if (keep_backup) {
    backup = backup_path_for(original);
    if (fs::exists(backup, ec))
      throw Error("backup " + backup + " already exists; remove it or pass --no-backup (nothing was changed)");
    // A hard link keeps the original's bytes under the backup name without a copy;
    // fall back to copying where links are not possible.
    if (::link(original.c_str(), backup.c_str()) != 0) {
      fs::copy_file(original, backup, fs::copy_options::none, ec);
      if (ec) throw Error("cannot create backup " + backup + ": " + ec.message() + " (nothing was changed)");
    }
  }
  fs::rename(replacement, original, ec);
  if (ec) {
    if (!backup.empty()) fs::remove(backup);
    throw Error("cannot replace " + original + ": " + ec.message() + " (the original is unchanged)");
  }
  return backup;
}

void require_intact_summary(const std::string& path, const std::string& operation) {
  auto src = mcap::open_file(path);
  mcap::SummaryCrcCheck c = mcap::check_summary_crc(*src);
  if (c.ok) return;
  char crcs[96];
  std::snprintf(crcs, sizeof crcs, "expected 0x%08x (Footer), found 0x%08x", c.expected, c.found);
  throw Error(path + ": at byte " + std::to_string(c.summary_start) + ": summary CRC mismatch (" + crcs +
              "): refusing to " + operation +
              " from a damaged summary (nothing was changed); rebuild the summary from the data section first with "
              "`owl mcap recover " +
              path + " OUT`");
}

RewriteStats rewrite_mcap(const std::string& in, const std::string& out, const MessageEditor& edit, bool copy_metadata,
                          bool progress, ReaderOptions reader_options) {
  require_intact_summary(in, "rewrite it");
  Reader r(in, reader_options);
  Writer w(out);
  RewriteStats st;
  // Register channels in the source's order, with the source's schemas.
  std::map<uint16_t, uint16_t> channel_map;
  for (const auto& [id, ch] : r.mcap().channels()) {
    const mcap::Schema* s = r.mcap().schema(ch.schema_id);
    std::string_view data = s ? std::string_view(reinterpret_cast<const char*>(s->data.data()), s->data.size()) : "";
    channel_map[id] = w.ensure_channel_raw(ch.topic, ch.message_encoding, s ? std::string_view(s->name) : "",
                                           s ? std::string_view(s->encoding) : "", data);
  }
  if (copy_metadata) {
    for (const auto& md : r.metadata()) {
      w.write_metadata(md.name, std::map<std::string, std::string>(md.metadata.begin(), md.metadata.end()));
      ++st.metadata;
    }
  }
  d2e::Progress bar("rewrite " + fs::path(in).filename().string(), r.message_count(), "msgs");
  bar.set_enabled(progress);
  auto cur = r.messages();
  McapMessage m;
  MessageEdit e;
  while (cur.next(m)) {
    ++st.read;
    e.keep = true;
    e.changed = false;
    e.json.clear();
    edit(m, e);
    if (!e.keep) {
      ++st.dropped;
    } else {
      w.write_to_channel(channel_map.at(m.channel_id), m.log_time, m.publish_time, e.changed ? e.json : m.json);
      ++st.written;
      if (e.changed && e.json != m.json) ++st.changed;
    }
    if ((st.read & 1023) == 0) bar.update(st.read);
  }
  w.close();
  bar.update(st.read);
  bar.finish();
  return st;
}

namespace {
struct Item {
  std::string topic;
  uint64_t publish_time;
  std::string json;
  bool operator<(const Item& o) const {
    return std::tie(topic, publish_time, json) < std::tie(o.topic, o.publish_time, o.json);
  }
  bool operator==(const Item& o) const = default;
};
}  // namespace

void verify_rewrite(const std::string& a_path, const std::string& b_path, const ExpectedJson& expected,
                    const std::function<bool(const McapMessage&)>& keep, bool check_metadata) {
  Reader a(a_path, ReaderOptions{true, false, true, {}});
  Reader b(b_path, ReaderOptions{true, false, true, {}});
  auto ca = a.messages();
  auto cb = b.messages();
  McapMessage ma, mb;
  bool ha = ca.next(ma), hb = cb.next(mb);
  auto skip_a = [&] {
    while (ha && keep && !keep(ma)) ha = ca.next(ma);
  };
  skip_a();
  uint64_t n = 0;
  std::vector<Item> ga, gb;
  while (ha || hb) {
    if (!ha)
      throw Error("verification of " + b_path + " failed: it has an extra message on '" + std::string(mb.topic) +
                  "' at log_time " + std::to_string(mb.log_time));
    if (!hb)
      throw Error("verification of " + b_path + " failed: message " + std::to_string(n) + " on '" +
                  std::string(ma.topic) + "' at log_time " + std::to_string(ma.log_time) + " is missing");
    if (ma.log_time != mb.log_time)
      throw Error("verification of " + b_path + " failed: message " + std::to_string(n) + " has log_time " +
                  std::to_string(mb.log_time) + ", expected " + std::to_string(ma.log_time) + " (topic '" +
                  std::string(ma.topic) + "')");
    uint64_t t = ma.log_time;
    ga.clear();
    gb.clear();
    while (ha && ma.log_time == t) {
      ga.push_back({std::string(ma.topic), ma.publish_time, expected(ma)});
      ha = ca.next(ma);
      skip_a();
    }
    while (hb && mb.log_time == t) {
      gb.push_back({std::string(mb.topic), mb.publish_time, std::string(mb.json)});
      hb = cb.next(mb);
    }
    std::sort(ga.begin(), ga.end());
    std::sort(gb.begin(), gb.end());
    if (ga != gb) {
      size_t i = 0;
      while (i < ga.size() && i < gb.size() && ga[i] == gb[i]) ++i;
      std::string want = i < ga.size() ? "'" + ga[i].topic + "' " + ga[i].json : "nothing";
      std::string got = i < gb.size() ? "'" + gb[i].topic + "' " + gb[i].json : "nothing";
      throw Error("verification of " + b_path + " failed at log_time " + std::to_string(t) + ": expected " + want +
                  ", found " + got);
    }
    n += ga.size();
  }
  if (check_metadata) {
    auto na = a.metadata(), nb = b.metadata();
    if (na.size() != nb.size())
      throw Error("verification of " + b_path + " failed: " + std::to_string(nb.size()) +
                  " metadata records, expected " + std::to_string(na.size()));
    for (size_t i = 0; i < na.size(); ++i)
      if (na[i].name != nb[i].name)
        throw Error("verification of " + b_path + " failed: metadata record " + std::to_string(i) + " is '" +
                    nb[i].name + "', expected '" + na[i].name + "'");
  }
}

}  // namespace d2e::owa
