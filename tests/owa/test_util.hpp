// Helpers for the owa tests: temporary folders and the shared sample recordings.
#pragma once

#include <cstdlib>
#include <filesystem>
#include <string>

namespace owa_test {

namespace fs = std::filesystem;

struct TempDir {
  fs::path path;
  TempDir() {
    char tmpl[] = "/tmp/owa_test_XXXXXX";
    path = mkdtemp(tmpl);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
  std::string file(const std::string& name) const { return (path / name).string(); }
};

inline std::string sample(const std::string& name) { return std::string(D2E_SHARED_DIR) + "/testdata/owamcap/" + name; }

// Copies a sample recording (and its .mkv) into dir; returns the .mcap path.
inline std::string copy_sample(const TempDir& dir, const std::string& stem) {
  fs::copy_file(sample(stem + ".mcap"), dir.path / (stem + ".mcap"));
  if (fs::exists(sample(stem + ".mkv"))) fs::copy_file(sample(stem + ".mkv"), dir.path / (stem + ".mkv"));
  return dir.file(stem + ".mcap");
}

}  // namespace owa_test
