// owl data synth: writes synthetic events in the JSONL event format (for trying the
// pipeline and for benchmarks without recordings).
#include "command.hpp"

#include "data/synthetic.hpp"

#include <fmt/format.h>

#include <cstdio>
#include <filesystem>
#include <fstream>

using namespace d2e;

static owl::Command synth_cmd{
    "data", "synth", "Write synthetic desktop events (20 Hz screen + mouse, clicks, wheel, keys) as JSONL",
    [](CLI::App& app) {
      struct Opts {
        size_t events = 10000, per_episode = 6000;
        uint64_t seed = 1;
        std::string output;
      };
      auto o = std::make_shared<Opts>();
      app.add_option("-o,--output", o->output, "output .jsonl file")->required();
      app.add_option("-n,--events", o->events, "number of events")->check(CLI::PositiveNumber)->capture_default_str();
      app.add_option("--per-episode", o->per_episode, "events per episode")
          ->check(CLI::Range(size_t{1}, size_t{1} << 40))
          ->capture_default_str();
      app.add_option("--seed", o->seed, "random seed")->capture_default_str();
      return owl::Run([o] {
        auto eps = data::synthetic_episodes(o->events, o->per_episode, o->seed);
        std::ofstream f(o->output);
        if (!f) throw std::runtime_error(o->output + ": cannot create");
        data::write_events_jsonl(eps, f);
        f.flush();
        if (!f) {
          f.close();
          if (std::filesystem::is_regular_file(o->output))
            std::remove(o->output.c_str());  // no empty or partial output left behind
          throw std::runtime_error(o->output + ": write failed (no space left?); nothing was written");
        }
        fmt::print("{}: {} events in {} episodes\n", o->output, o->events, eps.size());
        return 0;
      });
    }};
