// Migration of OWAMcap files written by older mcap-owa-support versions
// (0.3.x module-style schema names and ScreenEmitted path/pts, 0.4.x
// original_shape/path/pts, 0.5.0 typed media_ref, pre-0.5.5 RawMouseEvent dx/dy,
// pre-0.5.6 pointer_ballistics_config curves in base64) to the current form
// (0.6.6 schemas and payloads). Every message (topic, log time, publish time,
// values) and every metadata record is preserved; the result is verified by
// re-reading before the original is replaced.
#pragma once

#include "owa/reader.hpp"

#include <string>
#include <vector>

namespace d2e::owa {

struct MigrationCheck {
  std::string path;
  std::string version;  // writer version from the header ("unknown" for foreign writers)
  bool needed = false;
  std::vector<std::string> reasons;  // why (legacy schema names, old payloads, old version, ...)
};

// Inspects a file (reads its payloads) and says whether it needs migrating.
MigrationCheck check_migration(const std::string& path);

struct MigrateOptions {
  bool dry_run = false;  // do everything (incl. verification) but leave the original in place
  bool backup = true;    // keep the original as <file>.backup
  bool force = false;    // rewrite even if no migration is needed
  bool progress = false;
};

struct MigrateResult {
  std::string path;
  std::string from_version;
  bool migrated = false;  // false: nothing to do (or dry run)
  bool dry_run = false;
  uint64_t messages = 0;
  uint64_t changed_messages = 0;  // payloads whose JSON changed
  uint64_t renamed_schemas = 0;
  uint64_t metadata = 0;
  uint64_t converted_metadata = 0;
  std::string backup_path;
  std::vector<std::string> reasons;
};

MigrateResult migrate_file(const std::string& path, const MigrateOptions& options = {});

// Writes the current form of `in` to `out` (no verification, no replacement).
MigrateResult write_migrated(const std::string& in, const std::string& out, bool progress = false);

}  // namespace d2e::owa
