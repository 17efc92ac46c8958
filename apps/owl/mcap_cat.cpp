// owl mcap cat FILE: print messages in log-time order.
#include "command.hpp"

#include "mcap_tools/cat.hpp"
#include "owa/reader.hpp"
#include "owa/summary.hpp"

#include <algorithm>
#include <cstdio>

using namespace d2e;

static owl::Command cat{
    "mcap", "cat", "Print messages in log-time order (readable text, or JSON lines with --json)", [](CLI::App& app) {
      struct Args {
        std::string file;
        std::vector<std::string> topics, exclude;
        uint64_t start = 0, end = ~uint64_t{0}, limit = 0;
        double from_s = -1, to_s = -1;
        bool json = false, reverse = false, recover = false, no_pretty = false;
      };
      auto a = std::make_shared<Args>();
      app.add_option("FILE", a->file, "MCAP file")->required();
      app.add_option("--topics", a->topics, "only these topics (repeatable)");
      app.add_option("--exclude", a->exclude, "leave out these topics (repeatable)");
      app.add_option("--from", a->from_s, "start, in seconds after the first message (inclusive)")
          ->check(CLI::NonNegativeNumber);
      app.add_option("--to", a->to_s, "end, in seconds after the first message (exclusive)")
          ->check(CLI::NonNegativeNumber);
      app.add_flag("--no-pretty", a->no_pretty, "OWA files: one line per message instead of indented JSON blocks");
      app.add_option("--start", a->start, "first log_time in ns (inclusive)");
      app.add_option("--end", a->end, "last log_time in ns (exclusive)");
      app.add_option("-n,--limit", a->limit, "print at most N messages (N >= 1)")->check(CLI::PositiveNumber);
      app.add_flag(
          "--json", a->json,
          "one JSON object per line: {\"topic\",\"log_time\",\"publish_time\",\"sequence\",\"schema\",\"data\"}");
      app.add_flag("--reverse", a->reverse, "newest first");
      app.add_flag("--recover", a->recover, "read a damaged or truncated file up to its damage");
      return owl::Run([a] {
        if (a->start > a->end) throw owl::UsageError("--start is after --end");
        if (a->from_s >= 0 && a->to_s >= 0 && a->from_s > a->to_s) throw owl::UsageError("--from is after --to");
        mcap::ReaderOptions ro;
        ro.recover = a->recover;
        mcap::Reader reader(a->file, ro);
        // Relative times (seconds after the first message) and --exclude.
        uint64_t first = reader.statistics() ? reader.statistics()->message_start_time : 0;
        uint64_t start = a->start, end = a->end;
        if (a->from_s >= 0) start = std::max(start, first + static_cast<uint64_t>(a->from_s * 1e9));
        if (a->to_s >= 0) end = std::min(end, first + static_cast<uint64_t>(a->to_s * 1e9));
        std::vector<std::string> topics = a->topics;
        if (!a->exclude.empty()) {
          if (topics.empty())
            for (auto& [id, ch] : reader.channels()) topics.push_back(ch.topic);
          std::erase_if(topics, [&](const std::string& t) {
            return std::find(a->exclude.begin(), a->exclude.end(), t) != a->exclude.end();
          });
          if (topics.empty()) return 0;  // everything excluded
        }
        if (!a->json && reader.header().profile == "owa") {  // readable OWA format
          owa::ReaderOptions oro;
          oro.recover = a->recover;
          owa::Reader owa_reader(a->file, oro);
          owa::ReadFilter f;
          f.topics = topics;
          f.start_time = start;
          f.end_time = end;
          f.reverse = a->reverse;
          std::string out;
          uint64_t n = 0;
          owa_reader.for_each(f, [&](const owa::McapMessage& m) {
            out.clear();
            if (a->no_pretty) owa::append_line(out, m);
            else owa::append_pretty(out, m);
            std::fwrite(out.data(), 1, out.size(), stdout);
            return a->limit == 0 || ++n < a->limit;
          });
          return 0;
        }
        mcap_tools::CatOptions opt;
        opt.read.topics = topics;
        opt.read.start_time = start;
        opt.read.end_time = end;
        opt.read.order = a->reverse ? mcap::ReadOrder::ReverseLogTime : mcap::ReadOrder::LogTime;
        opt.limit = a->limit;
        opt.format = a->json ? mcap_tools::CatFormat::JsonLines : mcap_tools::CatFormat::Text;
        for (auto& t : topics) {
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
