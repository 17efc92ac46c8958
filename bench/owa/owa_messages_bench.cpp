// Typed OWAMcap decode/encode and `owl mcap cat --json` on a file of N input
// events (default 1,000,000: mouse moves, raw mouse, keys, clicks), against
// the raw MCAP read speed of the same file measured in the same run.
//
//   build/bench/owa/bench_owa_messages [N] [--no-cat]
#include "mcap/reader.hpp"
#include "owa/reader.hpp"
#include "owa/writer.hpp"

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <unistd.h>

using namespace d2e;
using namespace owa;
using Clock = std::chrono::steady_clock;

namespace {
double seconds_since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

// The i-th synthetic event, as a recorder would produce (deterministic).
AnyMessage event(uint64_t i, const char** topic) {
  switch (i % 8) {
    case 0:
    case 1:
    case 2: {
      *topic = "mouse";
      return MouseEvent{
          MouseEventType::Move, static_cast<int64_t>(i % 1920), static_cast<int64_t>(i % 1080), {}, {}, {}, {}, {}};
    }
    case 3:
    case 4:
    case 5: {
      *topic = "mouse/raw";
      RawMouseEvent r;
      r.last_x = static_cast<int64_t>(i % 7) - 3;
      r.last_y = static_cast<int64_t>(i % 5) - 2;
      r.button_flags = i % 64 == 3 ? raw_mouse::kLeftDown : 0;
      r.device_handle = 65539;
      r.timestamp = 1751017792129876000LL + static_cast<int64_t>(i) * 1000;
      return r;
    }
    case 6: {
      *topic = "keyboard";
      return KeyboardEvent{
          i % 16 == 6 ? KeyEventType::Press : KeyEventType::Release, static_cast<int64_t>(65 + i % 26), {}};
    }
    default: {
      *topic = "mouse";
      return MouseEvent{MouseEventType::Click, 872, 579, MouseButton::Left, i % 16 == 7, {}, {}, {}};
    }
  }
}

void row(const char* name, uint64_t n, double secs, double baseline_rate) {
  double rate = n / secs;
  std::printf("%-34s %10.3f s %12.0f msg/s %8.2fx raw\n", name, secs, rate,
              baseline_rate > 0 ? rate / baseline_rate : 1.0);
}
}  // namespace

int main(int argc, char** argv) {
  uint64_t n = 1000000;
  bool run_cat = true;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--no-cat") == 0) run_cat = false;
    else n = std::strtoull(argv[i], nullptr, 10);
  }
  char tmpl[] = "/tmp/owa_bench_XXXXXX";
  std::string dir = mkdtemp(tmpl);
  std::string path = dir + "/events.mcap";
  const uint64_t t0 = 1751017792129876000ULL;

  // 1. Encode only (typed -> JSON), into a reused buffer.
  std::vector<AnyMessage> msgs;
  std::vector<const char*> topics;
  msgs.reserve(n);
  for (uint64_t i = 0; i < n; ++i) {
    const char* t;
    msgs.push_back(event(i, &t));
    topics.push_back(t);
  }
  std::string buf;
  uint64_t bytes = 0;
  auto t = Clock::now();
  for (uint64_t i = 0; i < n; ++i) {
    buf.clear();
    append_json(buf, msgs[i]);
    bytes += buf.size();
  }
  double enc_s = seconds_since(t);

  // 2. Encode + write the OWAMcap file (zstd 3, 1 MiB chunks).
  t = Clock::now();
  {
    Writer w(path);
    for (uint64_t i = 0; i < n; ++i) w.write(topics[i], t0 + i * 1000, msgs[i]);
    w.close();
  }
  double write_s = seconds_since(t);
  msgs.clear();
  msgs.shrink_to_fit();
  uint64_t file_size = std::filesystem::file_size(path);

  // 3. Baseline: raw MCAP read of every message (log-time order), touching the payload.
  uint64_t sink = 0, count = 0;
  t = Clock::now();
  {
    mcap::Reader r(path);
    auto c = r.messages();
    mcap::MessageView v;
    while (c.next(v)) {
      sink += v.message.data.size() + v.message.data[0];
      ++count;
    }
  }
  double raw_s = seconds_since(t);
  double raw_rate = count / raw_s;

  // 4. Typed decode through the OWA reader.
  uint64_t typed = 0;
  t = Clock::now();
  {
    Reader r(path);
    auto c = r.messages();
    McapMessage m;
    while (c.next(m)) {
      auto d = m.decode();
      typed += d->index();
    }
  }
  double dec_s = seconds_since(t);

  // 5. Decode only (JSON -> typed), no file access: the parser's own speed.
  std::vector<std::string> payloads;
  std::vector<MessageType> types;
  for (uint64_t i = 0; i < std::min<uint64_t>(n, 200000); ++i) {
    const char* tp;
    AnyMessage m = event(i, &tp);
    payloads.push_back(to_json(m));
    types.push_back(type_of(m));
  }
  t = Clock::now();
  for (size_t i = 0; i < payloads.size(); ++i) typed += decode(types[i], payloads[i]).index();
  double parse_s = seconds_since(t);

  std::printf("OWAMcap typed codec benchmark: %llu input events, file %.1f MiB, %.1f bytes JSON/message\n",
              static_cast<unsigned long long>(n), file_size / 1048576.0, static_cast<double>(bytes) / n);
  std::printf("%-34s %12s %18s %12s\n", "operation", "time", "rate", "vs raw read");
  row("raw MCAP read (baseline)", count, raw_s, raw_rate);
  row("typed decode (OWA reader)", count, dec_s, raw_rate);
  row("typed decode (JSON only)", payloads.size(), parse_s, raw_rate);
  row("typed encode (JSON only)", n, enc_s, raw_rate);
  row("typed encode + write (zstd 3)", n, write_s, raw_rate);

  if (run_cat) {
    std::string owl = std::string(D2E_BINARY_DIR) + "/apps/owl/owl";
    if (access(owl.c_str(), X_OK) == 0) {
      std::string cmd = owl + " mcap cat --json " + path + " > /dev/null";
      t = Clock::now();
      int rc = std::system(cmd.c_str());
      double cat_s = seconds_since(t);
      if (rc == 0) row("owl mcap cat --json > /dev/null", count, cat_s, raw_rate);
      else std::printf("owl mcap cat --json failed (exit %d)\n", rc);
    } else {
      std::printf("(owl not built: skipping owl mcap cat --json)\n");
    }
  }
  std::filesystem::remove_all(dir);
  return sink == 42 && typed == 42 ? 1 : 0;
}
