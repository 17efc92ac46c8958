// owl corpus script: print the player's action script for a profile and seed (no game needed).
#include "command.hpp"

#include "corpus/player.hpp"
#include "corpus/profile.hpp"

#include <fmt/format.h>

static owl::Command script_cmd{
    "corpus", "script", "Print the scripted player's actions for a profile and seed (same seed, same script)",
    [](CLI::App& app) {
      struct Opts {
        std::string profile, dir;
        uint64_t seed = 1;
        double seconds = 10;
        bool summary = false;
      };
      auto o = std::make_shared<Opts>();
      app.add_option("PROFILE", o->profile, "profile name or .json file")->required();
      app.add_option("--seed", o->seed, "player seed")->capture_default_str();
      app.add_option("--seconds", o->seconds, "script length")->capture_default_str()->check(CLI::Range(0.1, 86400.0));
      app.add_option("--profiles", o->dir, "profile directory");
      app.add_flag("--summary", o->summary, "only counts");
      return owl::Run([o] {
        namespace c = d2e::corpus;
        auto p = c::find_profile(o->profile, o->dir.empty() ? c::default_profile_dir() : o->dir);
        auto s = c::make_script(p, o->seed, o->seconds);
        using T = c::Action::Type;
        if (!o->summary) fmt::print("{}", s.to_text());
        fmt::print(
            "# {} seed {} {:.1f} s: {} actions: {} key presses, {} moves (sum dx {} dy {}), {} absolute moves, {} "
            "button presses\n",
            p.name, o->seed, s.duration_s, s.actions.size(), s.count(T::KeyDown), s.count(T::Move), s.sum_dx(),
            s.sum_dy(), s.count(T::MoveTo), s.count(T::ButtonDown));
        return 0;
      });
    }};
