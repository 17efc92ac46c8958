// owl corpus merge: join corpus shards (owl corpus record --shard I/N) into one manifest.
#include "command.hpp"

#include "corpus/corpus.hpp"

#include <fmt/format.h>

static owl::Command merge_cmd{
    "corpus", "merge", "Join corpus shard folders into one manifest (episodes stay in place)", [](CLI::App& app) {
      auto dirs = std::make_shared<std::vector<std::string>>();
      auto out = std::make_shared<std::string>();
      app.add_option("SHARD", *dirs, "shard directories")->required();
      app.add_option("-o,--output", *out, "output directory (its manifest.json points into the shards)")->required();
      return owl::Run([dirs, out] {
        d2e::corpus::merge_corpora(*dirs, *out);
        fmt::print("{}: merged {} shard(s)\n", *out, dirs->size());
        return 0;
      });
    }};
