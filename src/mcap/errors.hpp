// The one exception type of the mcap library. Every error names where it
// happened: the file (when known), the byte offset, and what was expected.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>

namespace d2e::mcap {

class Error : public std::runtime_error {
 public:
  static constexpr uint64_t kNoOffset = ~uint64_t{0};
  Error(std::string what, std::string file = {}, uint64_t offset = kNoOffset);

  const std::string& file() const { return file_; }
  uint64_t offset() const { return offset_; }
  const std::string& reason() const { return reason_; }

 private:
  std::string reason_, file_;
  uint64_t offset_;
};

}  // namespace d2e::mcap
