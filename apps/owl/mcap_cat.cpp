// owl mcap cat FILE: print messages in log-time order.
#include "command.hpp"

#include "mcap_tools/cat.hpp"

#include <cstdio>

static owl::Command cat{
    "mcap", "cat", "Print messages in log-time order (readable text, or JSON lines with --json)",
    [](CLI::App& app) {
      struct Args {
        std::string file;
        std::vector<std::string> topics;
        uint64_t start = 0, end = ~uint64_t{0}, limit = 0;
        bool json = false, reverse = false, recover = false;
      };
      auto a = std::make_shared<Args>();
      app.add_option("FILE", a->file, "MCAP file")->required()->check(CLI::ExistingFile);
      app.add_option("--topics", a->topics, "only these topics (repeatable)");
      app.add_option("--start", a->start, "first log_time in ns (inclusive)");
      app.add_option("--end", a->end, "last log_time in ns (exclusive)");
      app.add_option("-n,--limit", a->limit, "print at most N messages");
      app.add_flag("--json", a->json,
                   "one JSON object per line: {\"topic\",\"log_time\",\"publish_time\",\"sequence\",\"schema\",\"data\"}");
      app.add_flag("--reverse", a->reverse, "newest first");
      app.add_flag("--recover", a->recover, "read a damaged or truncated file up to its damage");
      return owl::Run([a] {
        if (a->start > a->end) throw owl::UsageError("--start is after --end");
        mcap::ReaderOptions ro;
        ro.recover = a->recover;
        mcap::Reader reader(a->file, ro);
        mcap_tools::CatOptions opt;
        opt.read.topics = a->topics;
        opt.read.start_time = a->start;
        opt.read.end_time = a->end;
        opt.read.order = a->reverse ? mcap::ReadOrder::ReverseLogTime : mcap::ReadOrder::LogTime;
        opt.limit = a->limit;
        opt.format = a->json ? mcap_tools::CatFormat::JsonLines : mcap_tools::CatFormat::Text;
        for (auto& t : a->topics) {
          bool found = false;
          for (auto& [id, ch] : reader.channels()) found |= ch.topic == t;
          if (!found) std::fprintf(stderr, "owl: warning: no channel has topic '%s'\n", t.c_str());
        }
        mcap_tools::cat(reader, opt, stdout);
        if (reader.damage())
          std::fprintf(stderr, "owl: warning: %s: damaged at byte %llu: %s\n", a->file.c_str(),
                       static_cast<unsigned long long>(reader.damage()->offset), reader.damage()->reason.c_str());
        return 0;
      });
    }};
