// owl data synth: writes synthetic events in the JSONL event format (for trying the
// pipeline and for benchmarks without recordings).
#include "command.hpp"

#include "data/synthetic.hpp"
#include "data/synthetic_recording.hpp"

#include <fmt/format.h>

#include <cstdio>
#include <filesystem>
#include <fstream>

using namespace d2e;

static owl::Command synth_cmd{
    "data", "synth",
    "Write synthetic desktop events as JSONL, or (--kind pan) recordings with a known answer: a picture that moves "
    "exactly with the mouse and shows each held key",
    [](CLI::App& app) {
      struct Opts {
        size_t events = 10000, per_episode = 6000;
        uint64_t seed = 1;
        std::string output, kind = "events", motion = "iid";
        unsigned episodes = 10;
        data::PanSceneOptions pan;
      };
      auto o = std::make_shared<Opts>();
      app.add_option("-o,--output", o->output, "output: a .jsonl file (events), a folder of recordings (pan)")
          ->required();
      app.add_option("--kind", o->kind,
                     "events: synthetic events (20 Hz screen + mouse, clicks, wheel, keys) without video; pan: "
                     "OWAMcap recordings (NAME.mcap + NAME.mkv) of a scene that pans with the mouse and lights a "
                     "block per held key (W A S D), for checking that an IDM learns (docs/data.md)")
          ->check(CLI::IsMember({"events", "pan"}))
          ->capture_default_str();
      app.add_option("--episodes", o->episodes, "pan: recordings to write (pan-000, pan-001, ...)")
          ->check(CLI::Range(1u, 100000u))
          ->capture_default_str();
      app.add_option("--seconds", o->pan.seconds, "pan: seconds per recording")
          ->check(CLI::Range(0.1, 86400.0))
          ->capture_default_str();
      app.add_option("--size", o->pan.size, "pan: frame width and height in pixels (even)")
          ->check(CLI::Range(32, 1024))
          ->capture_default_str();
      app.add_option("--max-delta", o->pan.max_delta, "pan: largest mouse delta per 50 ms frame, pixels")
          ->check(CLI::Range(1, 512))
          ->capture_default_str();
      app.add_option("--motion", o->motion,
                     "pan: iid (each gap moves or not, by a uniform delta, independently of the others: the "
                     "history predicts nothing) or smooth (idle and moving spells of a smooth velocity)")
          ->check(CLI::IsMember({"iid", "smooth"}))
          ->capture_default_str();
      app.add_option("--move-probability", o->pan.move_probability, "pan, iid motion: share of gaps with a move")
          ->check(CLI::Range(0.0, 1.0))
          ->capture_default_str();
      app.add_option("--key-rate", o->pan.key_presses_per_second,
                     "pan: key presses per second over the four keys (a held key is not pressed again)")
          ->check(CLI::Range(0.0, 80.0))
          ->capture_default_str();
      app.add_option("-n,--events", o->events, "number of events")->check(CLI::PositiveNumber)->capture_default_str();
      app.add_option("--per-episode", o->per_episode, "events per episode")
          ->check(CLI::Range(size_t{1}, size_t{1} << 40))
          ->capture_default_str();
      app.add_option("--seed", o->seed, "random seed")->capture_default_str();
      return owl::Run([o] {
        if (o->kind == "pan") {
          if (o->pan.size % 2) throw owl::UsageError("--size must be even");
          if (o->pan.max_delta > o->pan.size / 2) throw owl::UsageError("--max-delta must be at most --size / 2");
          o->pan.seed = o->seed;
          o->pan.motion = o->motion == "smooth" ? data::PanMotion::Smooth : data::PanMotion::Independent;
          uint64_t screens = 0, mouse = 0, keys = 0;
          for (unsigned k = 0; k < o->episodes; ++k) {
            auto st = data::write_pan_episode(o->output, fmt::format("pan-{:03d}", k), o->pan, k);
            screens += st.screens, mouse += st.mouse_events, keys += st.key_events;
          }
          fmt::print("{}: {} pan recordings of {} s ({} screens, {} mouse events, {} key events)\n", o->output,
                     o->episodes, o->pan.seconds, screens, mouse, keys);
          return 0;
        }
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
