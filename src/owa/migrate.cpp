#include "owa/migrate.hpp"

#include "owa/file_ops.hpp"
#include "owa/writer.hpp"
#include "util/progress.hpp"

#include <filesystem>
#include <set>

namespace d2e::owa {

namespace fs = std::filesystem;

namespace {
const Version kCurrentFormat = Version::parse("0.5.6");  // no payload changes after 0.5.6

bool has_key(std::string_view json, std::string_view key) {
  std::string k(1, '"');
  k += key;
  k += '"';
  return json.find(k) != std::string_view::npos;
}

// Legacy payload markers, checked cheaply on the raw JSON.
const char* legacy_payload(const McapMessage& m) {
  if (!m.type) return nullptr;
  switch (m.type->type) {
    case MessageType::ScreenCaptured:
      if (has_key(m.json, "original_shape")) return "ScreenCaptured with original_shape (0.4.x)";
      if (has_key(m.json, "path") && !has_key(m.json, "media_ref")) return "ScreenCaptured with path/pts (0.3.x-0.4.x)";
      if (has_key(m.json, "media_ref") && has_key(m.json, "type") && !has_key(m.json, "uri"))
        return "ScreenCaptured with a typed media_ref (0.5.0)";
      return nullptr;
    case MessageType::RawMouseEvent:
      if (has_key(m.json, "dx") && !has_key(m.json, "last_x")) return "RawMouseEvent with dx/dy (before 0.5.5)";
      return nullptr;
    case MessageType::KeyboardState:
      if (has_key(m.json, "pressed_vk_list")) return "KeyboardState with pressed_vk_list (before 0.3.2)";
      return nullptr;
    default: return nullptr;
  }
}

std::string expected_json(const McapMessage& m) {
  if (!m.type) return std::string(m.json);
  auto d = m.decode();
  return to_json(*d);
}

bool legacy_metadata(const mcap::Metadata& md) {
  if (md.name != PointerBallisticsConfig::kMetadataName) return false;
  for (const char* k : {"SmoothMouseXCurve", "SmoothMouseYCurve"}) {
    auto it = md.metadata.find(k);
    if (it == md.metadata.end() || PointerBallisticsConfig::is_legacy_curve(it->second)) return true;
  }
  return false;
}

std::map<std::string, std::string> migrate_metadata(const mcap::Metadata& md, bool* converted) {
  std::map<std::string, std::string> values(md.metadata.begin(), md.metadata.end());
  *converted = false;
  if (legacy_metadata(md)) {
    auto cfg = PointerBallisticsConfig::from_metadata(values);
    for (const char* k : {"SmoothMouseXCurve", "SmoothMouseYCurve"}) {
      std::string v = std::string(k) == "SmoothMouseXCurve" ? cfg.smooth_mouse_x_curve : cfg.smooth_mouse_y_curve;
      values.erase(std::string(k) == "SmoothMouseXCurve" ? "smooth_mouse_x_curve" : "smooth_mouse_y_curve");
      values[k] = v;
    }
    *converted = true;
  }
  return values;
}
}  // namespace

MigrationCheck check_migration(const std::string& path) {
  MigrationCheck c;
  c.path = path;
  Reader r(path);
  c.version = r.file_version().text;
  std::set<std::string> reasons;
  for (const auto& name : r.schema_names())
    if (is_legacy_type_name(name)) reasons.insert("legacy schema name " + name);
  if (r.file_version().known() && r.file_version().compare(kCurrentFormat) < 0)
    reasons.insert("written by mcap-owa-support " + c.version);
  r.for_each({}, [&](const McapMessage& m) {
    if (const char* why = legacy_payload(m)) reasons.insert(why);
    return true;
  });
  for (const auto& md : r.metadata())
    if (legacy_metadata(md)) reasons.insert("pointer_ballistics_config curves in the pre-0.5.6 form");
  c.reasons.assign(reasons.begin(), reasons.end());
  c.needed = !c.reasons.empty();
  return c;
}

MigrateResult write_migrated(const std::string& in, const std::string& out, bool progress) {
  MigrateResult res;
  res.path = in;
  Reader r(in);
  res.from_version = r.file_version().text;
  Writer w(out);
  // Channels in the source's order; known types get their current name and schema.
  std::map<uint16_t, uint16_t> channel_map;
  for (const auto& [id, ch] : r.mcap().channels()) {
    const mcap::Schema* s = r.mcap().schema(ch.schema_id);
    const TypeInfo* t = (s && ch.message_encoding == "json" && s->encoding == "jsonschema") ? find_type(s->name)
                                                                                            : nullptr;
    if (t) {
      if (s->name != t->name) ++res.renamed_schemas;
      channel_map[id] = w.ensure_channel(ch.topic, t->name);
    } else {
      std::string_view data = s ? std::string_view(reinterpret_cast<const char*>(s->data.data()), s->data.size()) : "";
      channel_map[id] = w.ensure_channel_raw(ch.topic, ch.message_encoding, s ? std::string_view(s->name) : "",
                                             s ? std::string_view(s->encoding) : "", data);
    }
  }
  for (const auto& md : r.metadata()) {
    bool converted = false;
    w.write_metadata(md.name, migrate_metadata(md, &converted));
    ++res.metadata;
    if (converted) ++res.converted_metadata;
  }
  d2e::Progress bar("migrate " + fs::path(in).filename().string(), r.message_count(), "msgs");
  bar.set_enabled(progress);
  auto cur = r.messages();
  McapMessage m;
  std::string json;
  while (cur.next(m)) {
    uint16_t ch = channel_map.at(m.channel_id);
    if (m.type) {
      json.clear();
      append_json(json, *m.decode());
      if (json != m.json) ++res.changed_messages;
      w.write_to_channel(ch, m.log_time, m.publish_time, json);
    } else {
      w.write_to_channel(ch, m.log_time, m.publish_time, m.json);
    }
    ++res.messages;
    if ((res.messages & 1023) == 0) bar.update(res.messages);
  }
  w.close();
  bar.update(res.messages);
  bar.finish();
  return res;
}

MigrateResult migrate_file(const std::string& path, const MigrateOptions& options) {
  if (!fs::exists(path)) throw Error(path + ": file not found");
  require_intact_summary(path, "migrate it");
  MigrationCheck check = check_migration(path);
  MigrateResult res;
  res.path = path;
  res.from_version = check.version;
  res.reasons = check.reasons;
  res.dry_run = options.dry_run;
  if (!check.needed && !options.force) return res;
  if (options.backup && !options.dry_run && fs::exists(backup_path_for(path)))
    throw Error("backup " + backup_path_for(path) +
                " already exists; remove it or pass --no-backup (nothing was changed)");

  TempFile tmp(temp_path_for(path));
  MigrateResult w = write_migrated(path, tmp.path(), options.progress);
  w.reasons = res.reasons;
  w.dry_run = options.dry_run;
  // Verify: every message with the same topic, log time, publish time and values, same metadata.
  verify_rewrite(path, tmp.path(), expected_json);
  {
    Reader check_new(tmp.path());
    for (const auto& name : check_new.schema_names())
      if (is_legacy_type_name(name))
        throw Error("verification of migrated " + path + " failed: legacy schema " + name + " remains");
    if (check_new.message_count() != w.messages)
      throw Error("verification of migrated " + path + " failed: summary counts " +
                  std::to_string(check_new.message_count()) + " messages, expected " + std::to_string(w.messages));
  }
  if (options.dry_run) return w;
  fs::permissions(tmp.path(), fs::status(path).permissions());
  w.backup_path = replace_file(path, tmp.path(), options.backup);
  tmp.release();
  w.migrated = true;
  return w;
}

}  // namespace d2e::owa
