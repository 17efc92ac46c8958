// owl corpus record: play and record games under private Xvfb servers into a corpus folder.
#include "command.hpp"

#include "corpus/corpus.hpp"
#include "media/errors.hpp"

#include <fmt/format.h>

#include <atomic>
#include <mutex>
#include <signal.h>

static owl::Group corpus_group{"corpus", "Gameplay corpus: real games under Xvfb, a scripted player, ocap recordings"};

namespace {
std::atomic<bool> g_stop{false};
void on_signal(int sig) {
  if (g_stop.exchange(true)) {  // second Ctrl-C: give up at once
    signal(sig, SIG_DFL);
    raise(sig);
  }
}
}  // namespace

static owl::Command record_cmd{
    "corpus", "record", "Record episodes of games (profiles) played by the scripted player", [](CLI::App& app) {
      struct Opts {
        std::vector<std::string> profiles;
        bool all = false, keep_home = false, quiet = false;
        int episodes = -1, parallel = 1, retries = 2;
        double seconds = -1, test_fraction = 0.2, max_repeated = -1, max_drops = 0;
        uint64_t seed = 1;
        std::string out, preset_name, shard, profile_dir, encoder = "libx264", enc_preset = "ultrafast";
      };
      auto o = std::make_shared<Opts>();
      app.add_option("PROFILE", o->profiles, "profile names (see `owl corpus profiles`) or .json files");
      app.add_flag("--all", o->all, "every profile in the profile directory");
      app.add_option("--preset", o->preset_name,
                     "default: every profile x 10 episodes x 60 s; quick: every profile x 1 x 12 s "
                     "(-n/--seconds/PROFILE override it)")
          ->check(CLI::IsMember({"default", "quick"}));
      app.add_option("-n,--episodes", o->episodes, "episodes per game (default 1)")->check(CLI::PositiveNumber);
      app.add_option("--seconds", o->seconds, "seconds of play per episode (default 60)")
          ->check(CLI::Range(1.0, 86400.0));
      app.add_option("--seed", o->seed, "corpus seed: episode seeds and the train/test split follow from it")
          ->capture_default_str();
      app.add_option("-j,--parallel", o->parallel, "episodes at once (lowered when frames drop)")
          ->check(CLI::Range(1, 64))
          ->capture_default_str();
      app.add_option("--shard", o->shard,
                     "I/N: record only episodes with index % N == I (default: from SLURM_ARRAY_TASK_ID/COUNT or "
                     "JOB_COMPLETION_INDEX + D2E_SHARD_COUNT); join with `owl corpus merge`");
      app.add_option("--retries", o->retries, "extra attempts for a failed episode")
          ->check(CLI::Range(0, 10))
          ->capture_default_str();
      app.add_option("--test-fraction", o->test_fraction,
                     "fraction of each game's episodes held out (the test split): round(episodes x F) per game, at "
                     "least one of two or more")
          ->check(CLI::Range(0.0, 1.0))
          ->capture_default_str();
      app.add_option("--max-repeated", o->max_repeated,
                     "bound on the fraction of repeated consecutive frames (default: each profile's max_repeated)")
          ->check(CLI::Range(0.0, 1.0));
      app.add_option(
             "--max-drops", o->max_drops,
             "fraction of dropped frames an episode may have (default 0: none; a shared machine may need a little)")
          ->check(CLI::Range(0.0, 1.0))
          ->capture_default_str();
      app.add_option("--profiles", o->profile_dir,
                     "profile directory (default: $D2E_CORPUS_PROFILES or corpus/profiles)");
      app.add_option("--encoder", o->encoder, "video encoder")->capture_default_str();
      app.add_option("--encoder-preset", o->enc_preset, "encoder preset")->capture_default_str();
      app.add_flag("--keep-home", o->keep_home, "keep each episode's game HOME (configs, worlds)");
      app.add_flag("-q,--quiet", o->quiet, "only the final summary");
      app.add_option("-o,--output", o->out, "corpus directory")->required();
      app.footer(
          "Each episode: its own Xvfb (first free display from :100), the game, the seeded player (XTest), an\n"
          "in-process ocap recording (screen, keyboard, mouse/raw, mouse, window; no audio), then the checks of\n"
          "`owl corpus check`. Failed episodes are recorded again (--retries), then reported as failed in\n"
          "OUT/manifest.json. Ctrl-C stops every episode cleanly (recordings finalized, marked interrupted).\n"
          "Exit status: 0 all episodes ok, 1 some failed or bad input, 2 bad usage, 130 interrupted.");
      return owl::Run([o] {
        namespace c = d2e::corpus;
        d2e::media::quiet_ffmpeg_logs();
        const std::string dir = o->profile_dir.empty() ? c::default_profile_dir() : o->profile_dir;
        c::RecordOptions ro;
        c::Preset pre{"", 1, 60, {}};
        if (!o->preset_name.empty()) pre = c::preset(o->preset_name);
        if (o->all && !o->profiles.empty()) throw owl::UsageError("give PROFILE names or --all, not both");
        if (!o->all && o->profiles.empty() && o->preset_name.empty())
          throw owl::UsageError("give PROFILE names, --all or --preset");
        if (o->profiles.empty()) {
          ro.profiles = c::load_profiles(dir);
        } else {
          for (const auto& n : o->profiles) ro.profiles.push_back(c::find_profile(n, dir));
        }
        ro.episodes = o->episodes > 0 ? o->episodes : pre.episodes;
        ro.seconds = o->seconds > 0 ? o->seconds : pre.seconds;
        ro.seed = o->seed;
        ro.parallel = o->parallel;
        try {
          std::tie(ro.shard_index, ro.shard_count) = c::parse_shard(o->shard);
        } catch (const std::invalid_argument& e) {
          throw owl::UsageError(e.what());
        }
        ro.out = o->out;
        ro.retries = o->retries;
        ro.test_fraction = o->test_fraction;
        ro.max_repeated = o->max_repeated;
        ro.max_drop_fraction = o->max_drops;
        ro.encoder = o->encoder, ro.preset = o->enc_preset;
        ro.keep_home = o->keep_home;
        ro.preset_name = o->preset_name;
        struct sigaction sa {};
        sa.sa_handler = on_signal;
        sigemptyset(&sa.sa_mask);
        sigaction(SIGINT, &sa, nullptr);
        sigaction(SIGTERM, &sa, nullptr);
        fmt::print(stderr, "corpus: {} game(s) x {} episode(s) x {:.0f} s{}, {} at once -> {}\n", ro.profiles.size(),
                   ro.episodes, ro.seconds,
                   ro.shard_count > 1 ? fmt::format(", shard {}/{}", ro.shard_index, ro.shard_count) : "", ro.parallel,
                   ro.out);
        std::mutex mu;
        const bool quiet = o->quiet;
        auto sum = c::record_corpus(ro, g_stop, [&](const std::string& l) {
          if (quiet) return;
          std::lock_guard lk(mu);
          fmt::print(stderr, "corpus: {}\n", l);
        });
        fmt::print(
            "{}: {} ok, {} failed, {} interrupted ({} attempts); {:.1f} min of gameplay in {:.1f} min "
            "({:.2f} gameplay-min per wall-min); at most {} at once\n",
            ro.out, sum.ok, sum.failed, sum.interrupted, sum.attempts, sum.gameplay_s / 60, sum.wall_s / 60,
            sum.wall_s > 0 ? sum.gameplay_s / sum.wall_s : 0.0, sum.final_parallel);
        for (const auto& [g, n] : sum.parallel_by_game)
          fmt::print("  {}: lowered to {} episode(s) at once (it starved beside others)\n", g, n);
        if (g_stop) return 130;
        return sum.failed > 0 ? 1 : 0;
      });
    }};
