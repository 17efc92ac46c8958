// `owl mcap doctor`: checks an MCAP file's structure, every CRC, and that its
// indexes and statistics agree with its data.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace d2e::mcap_tools {

struct Problem {
  uint64_t offset = 0;  // file offset the problem is about
  std::string what;
};

struct DoctorReport {
  std::string path;
  std::vector<Problem> problems;
  uint64_t records = 0, chunks = 0, messages = 0;
  bool ok() const { return problems.empty(); }
};

DoctorReport doctor(const std::string& path);

}  // namespace d2e::mcap_tools
