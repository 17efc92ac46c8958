#include "mcap/errors.hpp"

namespace d2e::mcap {

static std::string describe(const std::string& what, const std::string& file, uint64_t offset) {
  std::string s;
  if (!file.empty()) s += file + ": ";
  if (offset != Error::kNoOffset) s += "at byte " + std::to_string(offset) + ": ";
  return s + what;
}

Error::Error(std::string what, std::string file, uint64_t offset)
    : std::runtime_error(describe(what, file, offset)),
      reason_(std::move(what)),
      file_(std::move(file)),
      offset_(offset) {}

}  // namespace d2e::mcap
