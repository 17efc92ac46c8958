// owl corpus validate: check game profiles (every field, key names, ranges) without running anything.
#include "command.hpp"

#include "corpus/profile.hpp"

#include <fmt/format.h>

#include <filesystem>

static owl::Command validate_cmd{
    "corpus", "validate", "Validate game profiles (files or the profile directory)", [](CLI::App& app) {
      auto files = std::make_shared<std::vector<std::string>>();
      app.add_option("PROFILE", *files, "profile .json files or directories (default: the profile directory)");
      app.footer("Exit status: 0 all valid, 1 some profile is invalid (each problem names the file and the field).");
      return owl::Run([files] {
        namespace c = d2e::corpus;
        std::vector<std::string> problems;
        std::vector<std::string> in = *files;
        if (in.empty()) in.push_back(c::default_profile_dir());
        size_t n = 0;
        for (const auto& f : in) {
          if (std::filesystem::is_directory(f)) {
            for (auto& e : std::filesystem::directory_iterator(f)) n += e.path().extension() == ".json";
            for (auto& p : c::validate_profiles(f)) problems.push_back(p);
          } else {
            ++n;
            try {
              c::load_profile(f);
            } catch (const c::ProfileError& e) {
              problems.push_back(e.what());
            }
          }
        }
        for (const auto& p : problems) fmt::print("{}\n", p);
        fmt::print("{} profile(s), {} problem(s)\n", n, problems.size());
        return problems.empty() ? 0 : 1;
      });
    }};
