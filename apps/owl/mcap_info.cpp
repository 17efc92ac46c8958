// owl mcap info FILE...: summary of MCAP files.
#include "command.hpp"

#include "mcap_tools/info.hpp"

#include <cstdio>

static owl::Group mcap_group{"mcap", "Inspect, check, repair and print MCAP / OWAMcap files"};

static owl::Command info{
    "mcap", "info", "Summarize MCAP files: profile, messages, time span, channels, chunks, compression",
    [](CLI::App& app) {
      auto files = std::make_shared<std::vector<std::string>>();
      auto recover = std::make_shared<bool>(false);
      app.add_option("FILE", *files, "MCAP files")->required()->check(CLI::ExistingFile);
      app.add_flag("--recover", *recover, "describe a damaged or truncated file up to its damage");
      return owl::Run([files, recover] {
        int rc = 0;
        for (size_t i = 0; i < files->size(); ++i) {
          try {
            auto fi = mcap_tools::inspect_file((*files)[i], *recover);
            if (i) std::fputs("\n", stdout);
            std::fputs(mcap_tools::format_info(fi).c_str(), stdout);
          } catch (const std::exception& e) {
            std::fprintf(stderr, "owl: error: %s\n", e.what());
            rc = 1;
          }
        }
        return rc;
      });
    }};
