// owl mcap sanitize FILE... (--keep-window NAME | --auto-detect-window): keep only
// events recorded while a chosen window was active.
#include "command.hpp"

#include "owa/tools.hpp"
#include "util/same_file.hpp"

#include <cstdio>
#include <filesystem>

using namespace d2e;

static owl::Command sanitize{
    "mcap", "sanitize",
    "Keep only the messages recorded while a chosen window was active (refuses to drop more than a ratio)",
    [](CLI::App& app) {
      struct Args {
        std::vector<std::string> files;
        std::string window;
        bool auto_detect = false, exact = false, dry_run = false, no_backup = false;
        double max_ratio = 0.2;
      };
      auto a = std::make_shared<Args>();
      app.add_option("FILE", a->files, "OWAMcap files")->required();
      auto* kw = app.add_option("--keep-window", a->window,
                                "window title to keep (case-insensitive substring by default)");
      auto* ad = app.add_flag("--auto-detect-window", a->auto_detect,
                              "keep the most frequent window title of each file");
      kw->excludes(ad);
      ad->excludes(kw);
      app.add_flag("--exact,!--substring", a->exact, "match the title exactly (default: substring)");
      app.add_option("--max-removal-ratio", a->max_ratio, "refuse to remove more than this fraction of messages")
          ->check(CLI::Range(0.0, 1.0));
      app.add_flag("--dry-run", a->dry_run, "report what would be removed, change nothing");
      app.add_flag("--no-backup,--no-backups", a->no_backup, "do not keep <file>.backup");
      return owl::Run([a] {
        if (a->window.empty() && !a->auto_detect)
          throw owl::UsageError("give --keep-window NAME or --auto-detect-window");
        d2e::ensure_distinct_inputs({a->files.begin(), a->files.end()});
        int ok = 0, failed = 0;
        for (const auto& f : a->files) {
          try {
            owa::SanitizeOptions o;
            o.keep_window = a->window;
            o.auto_detect = a->auto_detect;
            o.exact = a->exact;
            o.max_removal_ratio = a->max_ratio;
            o.dry_run = a->dry_run;
            o.backup = !a->no_backup;
            o.progress = true;
            auto r = owa::sanitize(f, o);
            std::printf("\xE2\x9C\x93 %s: %llu messages %sremoved (%.1f%%)%s\n",
                        std::filesystem::path(f).filename().string().c_str(),
                        static_cast<unsigned long long>(r.removed), a->dry_run ? "would be " : "", 100.0 * r.ratio(),
                        a->auto_detect ? (" (window: '" + r.window + "')").c_str() : "");
            ++ok;
          } catch (const std::exception& e) {
            std::fprintf(stderr, "\xE2\x9C\x97 %s\n", e.what());
            ++failed;
          }
        }
        std::printf("\nSanitization %s\nSuccessful: %d\nFailed: %d\n", a->dry_run ? "Analysis" : "Complete", ok,
                    failed);
        return failed ? 1 : 0;
      });
    }};
