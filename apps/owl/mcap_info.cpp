// owl mcap info FILE...: summary of MCAP files.
#include "command.hpp"

#include "mcap_tools/info.hpp"
#include "owa/summary.hpp"

#include <algorithm>
#include <cstdio>

using namespace d2e;

static owl::Group mcap_group{"mcap", "Inspect, check, repair and print MCAP / OWAMcap files"};

static owl::Command info{
    "mcap", "info", "Summarize MCAP files: profile, messages, time span, channels, chunks, compression",
    [](CLI::App& app) {
      auto files = std::make_shared<std::vector<std::string>>();
      auto recover = std::make_shared<bool>(false);
      auto table_only = std::make_shared<bool>(false);
      app.add_option("FILE", *files, "MCAP files")->required();
      app.add_flag("--recover", *recover, "describe a damaged or truncated file up to its damage");
      app.add_flag("--table", *table_only, "several files: only the OWA summary table, not each file's info");
      return owl::Run([files, recover, table_only] {
        int rc = 0;
        // Several files: an OWA summary table (after each file's info unless --table).
        auto table = [&] {
          std::vector<owa::OwaSummary> sums;
          std::vector<std::string> errors;
          for (const auto& f : *files) {
            try {
              sums.push_back(owa::summarize(f, *recover));
            } catch (const std::exception& e) {
              errors.push_back("Error processing " + f + ": " + e.what());
            }
          }
          if (sums.empty()) {
            std::fprintf(stderr, "No valid MCAP files could be processed.\n");
            return 1;
          }
          std::fputs(owa::format_owa_table(sums, errors).c_str(), stdout);
          return errors.empty() ? 0 : 1;
        };
        if (files->size() > 1 && *table_only) return table();
        for (size_t i = 0; i < files->size(); ++i) {
          try {
            auto fi = mcap_tools::inspect_file((*files)[i], *recover);
            if (i) std::fputs("\n", stdout);
            std::fputs(mcap_tools::format_info(fi).c_str(), stdout);
            if (fi.header.profile == "owa")  // OWA-aware part: rates, types, referenced videos
              std::fputs(owa::format_owa_details(owa::summarize((*files)[i], *recover)).c_str(), stdout);
          } catch (const std::exception& e) {
            std::fprintf(stderr, "owl: error: %s\n", e.what());
            rc = 1;
          }
        }
        if (files->size() > 1) {
          std::fputs("\n", stdout);
          rc = std::max(rc, table());
        }
        return rc;
      });
    }};
