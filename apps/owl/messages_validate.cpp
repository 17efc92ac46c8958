// owl messages validate [FILE...]: decode every message of OWAMcap files against
// their types (without FILE: check the message type registry itself).
#include "command.hpp"

#include "owa/catalog.hpp"

#include <cstdio>

using namespace d2e;

static owl::Command validate{
    "messages", "validate",
    "Check that every message in FILE... decodes as its type (no FILE: check the type registry)", [](CLI::App& app) {
      struct Args {
        std::vector<std::string> files;
        bool verbose = false, allow_non_owa = false;
        size_t max_errors = 20;
      };
      auto a = std::make_shared<Args>();
      app.add_option("FILE", a->files, "OWAMcap files");
      app.add_flag("-v,--verbose", a->verbose, "list every type / topic checked");
      app.add_option("--max-errors", a->max_errors, "print at most N errors per file");
      app.add_flag("--allow-non-owa", a->allow_non_owa, "read files whose MCAP profile is not 'owa'");
      return owl::Run([a] {
        if (a->files.empty()) {
          auto res = owa::validate_registry();
          int bad = 0;
          for (const auto& [name, problems] : res) {
            if (problems.empty()) {
              if (a->verbose) std::printf("\xE2\x9C\x93 %s\n", name.c_str());
            } else {
              ++bad;
              for (const auto& p : problems) std::printf("\xE2\x9C\x97 %s: %s\n", name.c_str(), p.c_str());
            }
          }
          std::printf("%zu message types: %zu valid, %d invalid\n", res.size(), res.size() - bad, bad);
          return bad ? 1 : 0;
        }
        // Every file is checked, whatever happened to the ones before it.
        int failed = 0;
        for (const auto& f : a->files) {
          owa::FileValidation v;
          try {
            v = owa::validate_file(f, a->max_errors, a->allow_non_owa);
          } catch (const std::exception& e) {
            std::fflush(stdout);
            std::fprintf(stderr, "owl: error: %s\n", e.what());
            std::printf("%s: FAILED (%s)\n", f.c_str(), e.what());
            ++failed;
            continue;
          }
          std::printf("%s: %llu messages, %llu valid, %llu invalid, %llu of unknown types\n", f.c_str(),
                      static_cast<unsigned long long>(v.messages), static_cast<unsigned long long>(v.valid),
                      static_cast<unsigned long long>(v.invalid), static_cast<unsigned long long>(v.unknown_type));
          for (const auto& t : v.unknown_types) std::printf("  unknown type (kept as raw JSON): %s\n", t.c_str());
          for (const auto& [topic, n] : v.invalid_per_topic)
            std::printf("  %s: %llu invalid\n", topic.c_str(), static_cast<unsigned long long>(n));
          for (const auto& e : v.errors) std::printf("  error: %s\n", e.c_str());
          if (v.invalid) ++failed;
        }
        if (a->files.size() > 1)
          std::printf("%zu files: %zu ok, %d failed\n", a->files.size(), a->files.size() - failed, failed);
        int rc = failed ? 1 : 0;
        return rc;
      });
    }};
