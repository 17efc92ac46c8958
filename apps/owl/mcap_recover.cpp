// owl mcap recover IN OUT: rewrite a damaged or summary-less file into a valid one.
#include "command.hpp"

#include "mcap_tools/recover.hpp"

#include <cstdio>

using namespace d2e;

static owl::Command recover{
    "mcap", "recover", "Rewrite a damaged or summary-less MCAP file into a valid one with every recoverable message",
    [](CLI::App& app) {
      struct Args {
        std::string in, out, compression = "zstd";
        uint64_t chunk_size = 1 << 20;
      };
      auto a = std::make_shared<Args>();
      app.add_option("IN", a->in, "damaged MCAP file")->required();
      app.add_option("OUT", a->out, "where to write the repaired file")->required();
      app.add_option("--compression", a->compression, "chunk compression of the output: zstd, lz4 or none")
          ->capture_default_str();
      app.add_option("--chunk-size", a->chunk_size, "chunk size of the output in bytes")->capture_default_str();
      return owl::Run([a] {
        auto c = mcap::parse_compression(a->compression);
        if (!c) throw owl::UsageError("--compression must be zstd, lz4 or none");
        mcap::WriterOptions o;
        o.compression = *c;
        o.chunk_size = a->chunk_size;
        auto rep = mcap_tools::recover_file(a->in, a->out, o);
        for (auto& d : rep.damages)
          std::fprintf(stderr, "%s: at byte %llu: %s\n", a->in.c_str(), static_cast<unsigned long long>(d.offset),
                       d.reason.c_str());
        std::printf(
            "recovered %llu messages, %llu schemas, %llu channels, %llu attachments, %llu metadata "
            "(%llu of %llu input bytes intact) -> %s\n",
            static_cast<unsigned long long>(rep.messages), static_cast<unsigned long long>(rep.schemas),
            static_cast<unsigned long long>(rep.channels), static_cast<unsigned long long>(rep.attachments),
            static_cast<unsigned long long>(rep.metadata), static_cast<unsigned long long>(rep.good_bytes),
            static_cast<unsigned long long>(rep.input_bytes), a->out.c_str());
        return 0;
      });
    }};
