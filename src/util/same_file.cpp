#include "util/same_file.hpp"

#include <sys/stat.h>

namespace d2e {

namespace fs = std::filesystem;

namespace {

// The path with its folder resolved (symlinks, "." and ".."), for files that do not exist.
fs::path resolved_location(const fs::path& p) {
  std::error_code ec;
  fs::path abs = fs::absolute(p, ec);
  if (ec) return p.lexically_normal();
  fs::path r = fs::weakly_canonical(abs, ec);
  return ec ? abs.lexically_normal() : r;
}

}  // namespace

bool same_file(const fs::path& a, const fs::path& b) {
  struct stat sa {
  }, sb{};
  const bool ea = ::stat(a.c_str(), &sa) == 0, eb = ::stat(b.c_str(), &sb) == 0;
  if (ea && eb) return sa.st_dev == sb.st_dev && sa.st_ino == sb.st_ino;
  if (ea != eb) return false;  // one exists, the other does not
  // Neither exists yet (two outputs): the same folder and name after resolving the folder.
  return resolved_location(a) == resolved_location(b);
}

void ensure_output_distinct(const fs::path& output, const std::vector<fs::path>& inputs, const std::string& what) {
  for (const auto& in : inputs) {
    if (same_file(output, in)) {
      std::string msg = what + " " + output.string() + " is the same file as the input " + in.string();
      if (output.lexically_normal() != in.lexically_normal()) msg += " (another name for it)";
      throw SameFileError(msg + "; choose another output (nothing was written)");
    }
  }
}

void ensure_distinct_inputs(const std::vector<fs::path>& paths) {
  for (size_t i = 0; i < paths.size(); ++i)
    for (size_t j = i + 1; j < paths.size(); ++j)
      if (same_file(paths[i], paths[j]))
        throw SameFileError(paths[j].string() + " is the same file as " + paths[i].string() +
                            " (given twice); give each file once (nothing was changed)");
}

}  // namespace d2e
