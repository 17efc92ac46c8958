// owl corpus profiles: list the game profiles (and whether each game is installed).
#include "command.hpp"

#include "corpus/episode.hpp"
#include "corpus/profile.hpp"

#include <fmt/format.h>

static owl::Command profiles_cmd{
    "corpus", "profiles", "List the game profiles and whether each game is installed", [](CLI::App& app) {
      auto dir = std::make_shared<std::string>();
      app.add_option("--profiles", *dir, "profile directory (default: $D2E_CORPUS_PROFILES or corpus/profiles)");
      return owl::Run([dir] {
        namespace c = d2e::corpus;
        const std::string d = dir->empty() ? c::default_profile_dir() : *dir;
        for (const auto& p : c::load_profiles(d)) {
          std::string state = "installed";
          try {
            c::preflight(p);
          } catch (const std::exception& e) {
            state = e.what();
          }
          fmt::print("{:<16} {:<10} {}x{} {:>2.0f} fps  mouse {:<8} {} keys  {}  [{}]\n", p.name, p.kind, p.width,
                     p.height, p.fps, c::to_string(p.mouse.mode), p.actions.keys.size(), p.description, state);
        }
        return 0;
      });
    }};
