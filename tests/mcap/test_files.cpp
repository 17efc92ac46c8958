#include "test_files.hpp"

#include <algorithm>
#include <atomic>
#include <fstream>
#include <unistd.h>

using namespace d2e;

namespace d2e::mcap_test {

TempDir::TempDir() {
  static std::atomic<int> counter{0};
  path_ = std::filesystem::path(D2E_BINARY_DIR) / "test-tmp" /
          ("t" + std::to_string(::getpid()) + "-" + std::to_string(counter++));
  std::filesystem::remove_all(path_);
  std::filesystem::create_directories(path_);
}

TempDir::~TempDir() {
  std::error_code ec;
  std::filesystem::remove_all(path_, ec);
}

std::vector<Written> write_sample(mcap::Writer& w, size_t n, uint32_t seed) {
  uint16_t s = w.add_schema("test/Event", "jsonschema", mcap::ByteBuffer{'{', '}'});
  uint16_t ca = w.add_channel("a", "json", s);
  uint16_t cb = w.add_channel("b", "application/octet-stream", 0, {{"k", "v"}});
  uint16_t cc = w.add_channel("c", "json", s);
  std::mt19937 rng(seed);
  std::vector<Written> out;
  uint64_t t = 1'700'000'000'000'000'000ull;
  for (size_t i = 0; i < n; ++i) {
    t += rng() % 1000;
    uint64_t lt = (rng() % 10 == 0) ? t - rng() % 5000 : t;  // some steps back
    int which = rng() % 3;
    Written m;
    m.channel_id = which == 0 ? ca : which == 1 ? cb : cc;
    m.topic = which == 0 ? "a" : which == 1 ? "b" : "c";
    m.log_time = lt;
    m.sequence = static_cast<uint32_t>(i);
    if (which == 1) {
      m.data.resize(rng() % 64);
      for (auto& ch : m.data) ch = static_cast<char>(rng());
    } else {
      m.data = "{\"i\":" + std::to_string(i) + ",\"t\":" + std::to_string(lt) + "}";
    }
    w.write(mcap::Message{m.channel_id, m.sequence, m.log_time, m.log_time + 1,
                          mcap::ByteView(reinterpret_cast<const uint8_t*>(m.data.data()), m.data.size())});
    out.push_back(std::move(m));
  }
  return out;
}

std::vector<Written> read_all(mcap::Reader& r, const mcap::ReadOptions& o) {
  std::vector<Written> out;
  auto c = r.messages(o);
  mcap::MessageView v;
  while (c.next(v))
    out.push_back({v.message.channel_id, v.message.log_time, v.message.sequence,
                   std::string(reinterpret_cast<const char*>(v.message.data.data()), v.message.data.size()),
                   v.channel->topic});
  return out;
}

std::vector<Written> expected(std::vector<Written> in, const mcap::ReadOptions& o) {
  std::vector<Written> f;
  for (auto& m : in) {
    if (!o.topics.empty() && std::find(o.topics.begin(), o.topics.end(), m.topic) == o.topics.end()) continue;
    if (m.log_time < o.start_time || m.log_time >= o.end_time) continue;
    f.push_back(m);
  }
  if (o.order == mcap::ReadOrder::LogTime)
    std::stable_sort(f.begin(), f.end(), [](auto& a, auto& b) { return a.log_time < b.log_time; });
  if (o.order == mcap::ReadOrder::ReverseLogTime) {
    std::reverse(f.begin(), f.end());
    std::stable_sort(f.begin(), f.end(), [](auto& a, auto& b) { return a.log_time > b.log_time; });
  }
  return f;
}

mcap::ByteBuffer read_bytes(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return mcap::ByteBuffer((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
}

void write_bytes(const std::string& path, const mcap::ByteBuffer& b) {
  std::ofstream f(path, std::ios::binary);
  f.write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(b.size()));
}

}  // namespace d2e::mcap_test
