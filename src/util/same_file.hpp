// Refusing outputs that are an input under another name. Paths are compared by file identity
// (device + inode, after following symlinks), so `a/x.mcap`, `a/./x.mcap`, `./a/../a/x.mcap`, a
// symlink to it and a hard link of it are all the same file. An output that does not exist yet
// is compared by its resolved folder + name (so it still matches another path of the same
// not-yet-existing file, e.g. a second output).
#pragma once

#include <filesystem>
#include <stdexcept>
#include <string>
#include <vector>

namespace d2e {

// An output that would overwrite an input; bad input (exit 1) for the programs.
struct SameFileError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// True when a and b name the same file.
bool same_file(const std::filesystem::path& a, const std::filesystem::path& b);

// Throws SameFileError ("OUTPUT is the same file as INPUT ...") when `output` names the same
// file as one of `inputs`. `what` names the output in the message ("output", "output video").
void ensure_output_distinct(const std::filesystem::path& output, const std::vector<std::filesystem::path>& inputs,
                            const std::string& what = "output");

// Throws SameFileError when two of `paths` name the same file (one input given twice, e.g. to a
// tool that rewrites each of its inputs in place).
void ensure_distinct_inputs(const std::vector<std::filesystem::path>& paths);

}  // namespace d2e
