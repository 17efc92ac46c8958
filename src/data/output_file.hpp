// An output file written under a unique temporary name next to its final path and renamed
// into place when complete, so that a crash, an error or a parallel run with the same output
// never leaves a half-written file under the final name, and parallel runs never share a
// temporary (names are PATH.tmp-PID-N). Space can be reserved up front (posix_fallocate): a
// full disk is then an error ("No space left on device") before any work, never a SIGBUS
// or a truncated file. Writes go straight to the file descriptor in large blocks.
// The destructor removes the temporary of a file that was not committed.
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

namespace d2e::data {

class OutputFile {
 public:
  explicit OutputFile(std::string path);
  ~OutputFile();
  OutputFile(const OutputFile&) = delete;
  OutputFile& operator=(const OutputFile&) = delete;

  // Reserves `bytes` of disk space (the file's final size). Throws data::Error naming the
  // file, e.g. "...: cannot reserve 600000000 bytes (No space left on device)".
  void reserve(uint64_t bytes);
  // Appends; throws data::Error with the system's reason.
  void write(const void* data, size_t size);
  void write(std::string_view s) { write(s.data(), s.size()); }
  // Writes at an offset (thread-safe; counts toward written()). For filling a reserved file
  // from several threads.
  void write_at(uint64_t offset, const void* data, size_t size);
  uint64_t written() const { return written_.load(); }
  // Closes and renames to the final path (after checking written() == reserved size, if reserved).
  void commit();

  const std::string& path() const { return path_; }
  const std::string& temp_path() const { return tmp_; }

 private:
  std::string path_, tmp_;
  int fd_ = -1;
  std::atomic<uint64_t> written_{0};
  uint64_t reserved_ = 0;
  bool has_reserve_ = false;
};

// Writes a whole small file through OutputFile.
void write_file_atomically(const std::string& path, std::string_view text);

}  // namespace d2e::data
