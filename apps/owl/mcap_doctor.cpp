// owl mcap doctor FILE...: check structure, CRCs, indexes and statistics.
#include "command.hpp"

#include "mcap_tools/doctor.hpp"

#include <cstdio>

using namespace d2e;

static owl::Command doctor{
    "mcap", "doctor", "Check structure, every CRC, and that indexes and statistics agree with the data",
    [](CLI::App& app) {
      auto files = std::make_shared<std::vector<std::string>>();
      app.add_option("FILE", *files, "MCAP files")->required();
      return owl::Run([files] {
        int rc = 0;
        for (auto& f : *files) {
          auto rep = mcap_tools::doctor(f);
          for (auto& p : rep.problems)
            std::printf("%s: at byte %llu: %s\n", f.c_str(), static_cast<unsigned long long>(p.offset), p.what.c_str());
          std::printf("%s: %s (%llu records, %llu chunks, %llu messages, %zu problems)\n", f.c_str(),
                      rep.ok() ? "ok" : "PROBLEMS", static_cast<unsigned long long>(rep.records),
                      static_cast<unsigned long long>(rep.chunks), static_cast<unsigned long long>(rep.messages),
                      rep.problems.size());
          if (!rep.ok()) rc = 1;
        }
        return rc;
      });
    }};
