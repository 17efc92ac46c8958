// owl corpus check: re-check every episode of a corpus folder from its files.
#include "command.hpp"

#include "corpus/corpus.hpp"

#include <fmt/format.h>

static owl::Command check_cmd{
    "corpus", "check", "Check a corpus folder: frames rendered, repeated-frame fraction, input, drops, duration",
    [](CLI::App& app) {
      auto dir = std::make_shared<std::string>();
      auto update = std::make_shared<bool>(false);
      app.add_option("DIR", *dir, "corpus directory (holds manifest.json)")->required();
      app.add_flag("--update", *update, "write the results into manifest.json (failing episodes become failed)");
      auto recheck = std::make_shared<bool>(false);
      app.add_flag("--recheck-failed", *recheck,
                   "also check again the episodes that failed a check when recorded (after the checks changed); "
                   "with --update one that passes now becomes ok");
      app.footer("Exit status: 0 every episode ok, 1 some episode failed (or was failed when recorded), 2 bad usage.");
      return owl::Run([dir, update, recheck] {
        const int bad = d2e::corpus::check_corpus(
            *dir, *update, [](const std::string& l) { fmt::print("{}\n", l); }, *recheck);
        fmt::print("{}: {}\n", *dir, bad == 0 ? "every episode passes" : fmt::format("{} episode(s) not usable", bad));
        return bad == 0 ? 0 : 1;
      });
    }};
