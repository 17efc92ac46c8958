// Reader safety flags shared by the owl subcommands that read MCAP files:
//   --no-crc-check       do not verify chunk and summary CRCs (commands that only read)
//   --max-chunk-size N   absolute bound on one chunk's decompressed size (bytes)
//   --max-chunk-ratio N  bound relative to the file size (0: none)
// They set mcap::read_defaults(), which every reader opened afterwards uses.
#pragma once

#include <CLI/CLI.hpp>

#include <string>

namespace owl {

// Adds the flags that apply to `group name` (nothing for commands that read no MCAP).
void add_read_flags(CLI::App& app, const std::string& group, const std::string& name);

}  // namespace owl
