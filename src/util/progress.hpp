// Progress reporting for long operations: a single-line bar on a terminal,
// periodic plain lines otherwise (logs, CI). Thread-compatible, not thread-safe.
#pragma once

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <string>

namespace d2e {

class Progress {
 public:
  // total = 0 means unknown; unit is shown after the counts ("frames", "MB").
  Progress(std::string label, uint64_t total, std::string unit = "", std::FILE* out = stderr);
  ~Progress();
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  void set_total(uint64_t total) { total_ = total; }
  void update(uint64_t done);  // absolute position
  void advance(uint64_t n = 1) { update(done_ + n); }
  void finish();  // final line; called by the destructor if needed
  void set_enabled(bool enabled) { enabled_ = enabled; }

 private:
  void draw(bool final);
  std::string label_, unit_;
  uint64_t total_ = 0, done_ = 0;
  std::FILE* out_;
  bool tty_ = false, enabled_ = true, finished_ = false;
  std::chrono::steady_clock::time_point start_, last_draw_;
};

}  // namespace d2e
