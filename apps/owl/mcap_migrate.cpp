// owl mcap migrate FILE...: rewrite recordings of older OWA versions in the current form.
#include "command.hpp"

#include "owa/migrate.hpp"
#include "util/same_file.hpp"

#include <cstdio>
#include <filesystem>

using namespace d2e;

static owl::Command migrate{
    "mcap", "migrate",
    "Rewrite OWAMcap files of older versions (0.3.x-0.5.x) in the current form, verified, keeping <file>.backup",
    [](CLI::App& app) {
      struct Args {
        std::vector<std::string> files;
        bool dry_run = false, no_backup = false, force = false, verbose = false;
      };
      auto a = std::make_shared<Args>();
      app.add_option("FILE", a->files, "OWAMcap files (.mcap)")->required();
      app.add_flag("--dry-run", a->dry_run, "check, convert and verify, but leave the files unchanged");
      app.add_flag("--no-backup,--no-backups", a->no_backup, "do not keep the original as <file>.backup");
      app.add_flag("--force", a->force, "rewrite even files that need no migration");
      app.add_flag("-v,--verbose", a->verbose, "say why each file needs migrating");
      return owl::Run([a] {
        std::printf("MCAP Migration Tool\nTarget version: 0.6.6 (current)\nFiles to process: %zu\n", a->files.size());
        if (a->dry_run) std::printf("DRY RUN MODE - No files will be modified\n");
        d2e::ensure_distinct_inputs({a->files.begin(), a->files.end()});
        int ok = 0, failed = 0, current = 0;
        for (const auto& f : a->files) {
          if (!std::filesystem::exists(f)) {
            std::fprintf(stderr, "File not found: %s\n", f.c_str());
            ++failed;
            continue;
          }
          if (std::filesystem::path(f).extension() != ".mcap") {
            std::fprintf(stderr, "Skipping non-MCAP file: %s\n", f.c_str());
            continue;
          }
          try {
            owa::MigrateOptions o;
            o.dry_run = a->dry_run;
            o.backup = !a->no_backup;
            o.force = a->force;
            o.progress = true;
            auto r = owa::migrate_file(f, o);
            if (r.reasons.empty() && !a->force) {
              std::printf("%s: version %s, OK (already current)\n", f.c_str(), r.from_version.c_str());
              ++current;
              continue;
            }
            if (a->verbose)
              for (const auto& why : r.reasons) std::printf("  %s: %s\n", f.c_str(), why.c_str());
            std::printf(
                "%s: %s %s -> 0.6.6: %llu messages (%llu changed), %llu schemas renamed, %llu metadata records "
                "(%llu converted)%s\n",
                f.c_str(), a->dry_run ? "would migrate" : "migrated", r.from_version.c_str(),
                static_cast<unsigned long long>(r.messages), static_cast<unsigned long long>(r.changed_messages),
                static_cast<unsigned long long>(r.renamed_schemas), static_cast<unsigned long long>(r.metadata),
                static_cast<unsigned long long>(r.converted_metadata),
                r.backup_path.empty() ? "" : (", backup " + r.backup_path).c_str());
            ++ok;
          } catch (const std::exception& e) {
            std::fprintf(stderr, "Migration failed: %s\n", e.what());
            ++failed;
          }
        }
        std::printf("\nMigration %s\nSuccessful: %d\nAlready current: %d\nFailed: %d\n",
                    a->dry_run ? "Analysis" : "Complete", ok, current, failed);
        return failed ? 1 : 0;
      });
    }};
