#include "util/progress.hpp"

#include <algorithm>
#include <cinttypes>
#include <unistd.h>

namespace d2e {

Progress::Progress(std::string label, uint64_t total, std::string unit, std::FILE* out)
    : label_(std::move(label)), unit_(std::move(unit)), total_(total), out_(out) {
  tty_ = out_ && isatty(fileno(out_));
  start_ = last_draw_ = std::chrono::steady_clock::now();
}

Progress::~Progress() {
  if (!finished_) finish();
}

void Progress::update(uint64_t done) {
  done_ = done;
  if (!enabled_ || !out_) return;
  auto now = std::chrono::steady_clock::now();
  auto since = now - last_draw_;
  if (since < (tty_ ? std::chrono::milliseconds(100) : std::chrono::seconds(5))) return;
  last_draw_ = now;
  draw(false);
}

void Progress::finish() {
  if (finished_) return;
  finished_ = true;
  if (enabled_ && out_) draw(true);
}

void Progress::draw(bool final) {
  double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  double rate = secs > 0 ? done_ / secs : 0.0;
  char bar[41] = {};
  std::string pct;
  if (total_ > 0) {
    double f = std::min(1.0, static_cast<double>(done_) / static_cast<double>(total_));
    int filled = static_cast<int>(f * 40);
    for (int i = 0; i < 40; ++i) bar[i] = i < filled ? '#' : '.';
    char buf[16];
    std::snprintf(buf, sizeof buf, "%5.1f%%", f * 100);
    pct = buf;
  }
  const char* unit = unit_.c_str();
  if (tty_) std::fputc('\r', out_);
  if (total_ > 0)
    std::fprintf(out_, "%s [%s] %s %" PRIu64 "/%" PRIu64 " %s %.1fs (%.1f %s/s)", label_.c_str(), bar, pct.c_str(),
                 done_, total_, unit, secs, rate, unit);
  else std::fprintf(out_, "%s %" PRIu64 " %s %.1fs (%.1f %s/s)", label_.c_str(), done_, unit, secs, rate, unit);
  if (tty_) std::fputs("\x1b[K", out_);
  if (final || !tty_) std::fputc('\n', out_);
  std::fflush(out_);
}

}  // namespace d2e
