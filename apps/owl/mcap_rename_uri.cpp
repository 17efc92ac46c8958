// owl mcap rename-uri FILE... --uri URI: point every screen frame at another video.
#include "command.hpp"

#include "owa/tools.hpp"
#include "util/same_file.hpp"

#include <cstdio>
#include <filesystem>

using namespace d2e;

static owl::Command rename_uri{
    "mcap", "rename-uri", "Set the media_ref uri of every screen message (pts_ns kept), keeping <file>.backup",
    [](CLI::App& app) {
      struct Args {
        std::vector<std::string> files;
        std::string uri;
        bool dry_run = false, no_backup = false;
      };
      auto a = std::make_shared<Args>();
      app.add_option("FILE", a->files, "OWAMcap files")->required();
      app.add_option("--uri", a->uri, "new media uri, e.g. recording.mkv (relative to the .mcap's folder)")->required();
      app.add_flag("--dry-run", a->dry_run, "count, change nothing");
      app.add_flag("--no-backup,--no-backups", a->no_backup, "do not keep <file>.backup");
      return owl::Run([a] {
        if (a->uri.empty()) throw owl::UsageError("--uri must not be empty");
        d2e::ensure_distinct_inputs({a->files.begin(), a->files.end()});
        int failed = 0;
        for (const auto& f : a->files) {
          try {
            owa::RewriteCommon o;
            o.dry_run = a->dry_run;
            o.backup = !a->no_backup;
            auto r = owa::rename_uri(f, a->uri, o);
            std::string name = std::filesystem::path(f).filename().string();
            if (r.updated)
              std::printf("\xE2\x9C\x93 %s: %llu URIs %supdated out of %llu screen messages\n", name.c_str(),
                          static_cast<unsigned long long>(r.updated), a->dry_run ? "would be " : "",
                          static_cast<unsigned long long>(r.screen_messages));
            else
              std::printf("\xE2\x97\x8B %s: No matching URIs found in %llu screen messages\n", name.c_str(),
                          static_cast<unsigned long long>(r.screen_messages));
          } catch (const std::exception& e) {
            std::fprintf(stderr, "owl: error: %s\n", e.what());
            ++failed;
          }
        }
        return failed ? 1 : 0;
      });
    }};
