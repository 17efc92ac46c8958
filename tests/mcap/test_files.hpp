// Helpers for mcap tests: temporary folders and deterministic test recordings.
#pragma once

#include "mcap/reader.hpp"
#include "mcap/writer.hpp"

#include <filesystem>
#include <random>
#include <string>
#include <vector>

namespace d2e::mcap_test {

// A fresh folder under the build tree, removed when the object dies.
class TempDir {
 public:
  TempDir();
  ~TempDir();
  std::string file(const std::string& name) const { return (path_ / name).string(); }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

struct Written {
  uint16_t channel_id;
  uint64_t log_time;
  uint32_t sequence;
  std::string data;
  std::string topic;
};

// Writes `n` messages on three topics ("a", "b", "c"; b is schemaless and
// binary) with log times that mostly increase but sometimes step back.
std::vector<Written> write_sample(mcap::Writer& w, size_t n, uint32_t seed = 1);

std::vector<Written> read_all(mcap::Reader& r, const mcap::ReadOptions& o = {});

// Expected order for a read: stable sort by log_time (reverse for ReverseLogTime).
std::vector<Written> expected(std::vector<Written> in, const mcap::ReadOptions& o);

mcap::ByteBuffer read_bytes(const std::string& path);
void write_bytes(const std::string& path, const mcap::ByteBuffer& b);

}  // namespace d2e::mcap_test
