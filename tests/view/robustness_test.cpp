// owl view under hostile or odd input (issue 28): one file as PATH, slow and oversized requests,
// FIFOs, extreme video shapes, the Host check on other loopback addresses, an FSL dataset cut
// short while served, out-of-range parameters, malformed ranges. Loopback only, bounded
// request counts and time.
#include "view/front.hpp"
#include "view/http_util.hpp"
#include "view_test_util.hpp"

#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <nlohmann/json.hpp>
#include <sys/socket.h>
#include <sys/stat.h>

#include <atomic>
#include <chrono>
#include <fcntl.h>
#include <fstream>
#include <httplib.h>
#include <poll.h>
#include <set>
#include <thread>
#include <unistd.h>

using namespace d2e;
using namespace d2e::view_test;
using nlohmann::json;
namespace fs = std::filesystem;
namespace detail = d2e::view::detail;
using Clock = std::chrono::steady_clock;

namespace {

std::string read_file(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

double seconds_since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

int connect_to(const std::string& ip, int port) {
  int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<uint16_t>(port));
  inet_pton(AF_INET, ip.c_str(), &a.sin_addr);
  if (connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    close(fd);
    return -1;
  }
  return fd;
}

bool send_all(int fd, const std::string& s) {
  size_t off = 0;
  while (off < s.size()) {
    ssize_t n = send(fd, s.data() + off, s.size() - off, MSG_NOSIGNAL);
    if (n <= 0) return false;
    off += static_cast<size_t>(n);
  }
  return true;
}

// Everything the server sends until it closes, or until timeout_ms pass.
std::string read_until_close(int fd, int timeout_ms) {
  std::string out;
  const auto until = Clock::now() + std::chrono::milliseconds(timeout_ms);
  char buf[65536];
  while (Clock::now() < until) {
    pollfd p{fd, POLLIN, 0};
    int left = static_cast<int>(std::chrono::duration_cast<std::chrono::milliseconds>(until - Clock::now()).count());
    if (poll(&p, 1, std::max(1, left)) <= 0) break;
    ssize_t n = recv(fd, buf, sizeof buf, 0);
    if (n <= 0) break;
    out.append(buf, static_cast<size_t>(n));
  }
  return out;
}

int status_of(const std::string& response) {
  return response.rfind("HTTP/1.", 0) == 0 && response.size() > 12 ? std::stoi(response.substr(9, 3)) : -1;
}

std::string request(const std::string& ip, int port, const std::string& raw, int timeout_ms = 10000) {
  int fd = connect_to(ip, port);
  if (fd < 0) return "";
  send_all(fd, raw);
  std::string r = read_until_close(fd, timeout_ms);
  close(fd);
  return r;
}

std::string get(int port, const std::string& target, const std::string& host = "127.0.0.1",
                const std::string& ip = "127.0.0.1") {
  return request(ip, port, "GET " + target + " HTTP/1.1\r\nHost: " + host + "\r\nConnection: close\r\n\r\n");
}

int64_t proc_status_kb(const char* key) {
  std::ifstream f("/proc/self/status");
  std::string line;
  while (std::getline(f, line))
    if (line.rfind(key, 0) == 0) return std::stoll(line.substr(std::strlen(key)));
  return -1;
}

}  // namespace

// Item 7: `owl view site/0.5.1.mcap` serves that file and its video, nothing else of site/.
TEST(ViewOneFile, ServesOnlyThatFileAndItsVideo) {
  TempDir t;
  const fs::path site = t.path / "site";
  fs::create_directories(site / "sub");
  fs::copy_file(owamcap_dir() / "0.5.1.mcap", site / "0.5.1.mcap");
  fs::copy_file(owamcap_dir() / "0.5.1.mkv", site / "0.5.1.mkv");
  fs::copy_file(owamcap_dir() / "0.4.2.mcap", site / "0.4.2.mcap");
  std::ofstream(site / "id_rsa") << "-----BEGIN PRIVATE KEY-----";
  std::ofstream(site / "sub/notes.txt") << "private";
  fs::create_symlink(site / "id_rsa", site / "key.txt");
  {
    RunningServer s(site / "0.5.1.mcap");
    httplib::Client c("127.0.0.1", s.port);
    for (const char* p : {"/files/id_rsa", "/files/key.txt", "/files/0.4.2.mcap", "/files/sub/notes.txt",
                          "/api/recording?path=0.4.2.mcap", "/api/list?path=sub", "/api/run?path=sub",
                          "/api/fsl?path=sub", "/api/compare?gt=0.5.1.mcap&pred=0.4.2.mcap"}) {
      auto r = c.Get(p);
      ASSERT_TRUE(r) << p;
      EXPECT_EQ(r->status, 403) << p << ": " << r->body;
      EXPECT_EQ(r->body.find("PRIVATE"), std::string::npos) << p;
    }
    auto f = c.Get("/files/0.5.1.mcap");
    ASSERT_TRUE(f);
    EXPECT_EQ(f->status, 200);
    EXPECT_EQ(f->body, read_file(site / "0.5.1.mcap"));
    auto v = c.Get("/files/0.5.1.mkv");  // its media
    ASSERT_TRUE(v);
    EXPECT_EQ(v->status, 200);
    EXPECT_EQ(c.Get("/api/recording?path=0.5.1.mcap")->status, 200);
    EXPECT_EQ(c.Get("/api/frame?path=0.5.1.mcap&width=64")->status, 200);
    auto l = json::parse(c.Get("/api/list")->body);
    std::set<std::string> names;
    for (auto& e : l["entries"]) names.insert(e["name"].get<std::string>());
    EXPECT_EQ(names, (std::set<std::string>{"0.5.1.mcap", "0.5.1.mkv"})) << l.dump();
    EXPECT_EQ(json::parse(c.Get("/api/config")->body)["default"], "0.5.1.mcap");
  }
  {
    RunningServer s(site / "0.5.1.mkv");  // a video as PATH: only it
    httplib::Client c("127.0.0.1", s.port);
    EXPECT_EQ(c.Get("/files/0.5.1.mkv")->status, 200);
    EXPECT_EQ(c.Get("/files/0.5.1.mcap")->status, 403);
    EXPECT_EQ(c.Get("/files/id_rsa")->status, 403);
  }
}

// Item 8: clients that send their head a line at a time hold no worker, and are cut off once
// the head deadline passes.
TEST(ViewFront, SlowClientsDoNotStallOthers) {
  view::ServerOptions o;
  o.root = owamcap_dir();
  o.head_timeout_ms = 2000;
  RunningServer s(o);
  constexpr int kSlow = 48;  // more than the 32 workers
  std::vector<int> slow;
  std::vector<Clock::time_point> opened;
  for (int i = 0; i < kSlow; ++i) {
    int fd = connect_to("127.0.0.1", s.port);
    ASSERT_GE(fd, 0);
    ASSERT_TRUE(send_all(fd, "GET /api/config HTTP/1.1\r\nHost: 127.0.0.1\r\n"));
    slow.push_back(fd);
    opened.push_back(Clock::now());
  }
  std::atomic<bool> done{false};
  std::thread dripper([&] {  // one more header line on each every 300 ms
    while (!done) {
      for (int fd : slow) send(fd, "X-Slow: 1\r\n", 11, MSG_NOSIGNAL);
      std::this_thread::sleep_for(std::chrono::milliseconds(300));
    }
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  std::atomic<int> ok{0};
  std::atomic<double> slowest{0};
  std::vector<std::thread> clients;
  for (int i = 0; i < 20; ++i)
    clients.emplace_back([&] {
      httplib::Client c("127.0.0.1", s.port);
      c.set_read_timeout(5, 0);
      auto t0 = Clock::now();
      auto r = c.Get("/api/config");
      if (r && r->status == 200) ok++;
      double dt = seconds_since(t0);
      double cur = slowest.load();
      while (dt > cur && !slowest.compare_exchange_weak(cur, dt)) {
      }
    });
  for (auto& c : clients) c.join();
  EXPECT_EQ(ok.load(), 20);
  // (The slow clients would hold them forever on a server that gave them workers.)
  EXPECT_LT(slowest.load(), 2.5) << "a normal request waited behind the slow clients";
  // Every slow client gets 408 and is closed once its head is 2 s late (some slack for a busy machine).
  int cut = 0;
  for (size_t i = 0; i < slow.size(); ++i) {
    std::string r = read_until_close(slow[i], 6000);
    const double after = seconds_since(opened[i]);
    if (status_of(r) == 408 && after < 6.0) ++cut;
    if (i == 0) {
      EXPECT_EQ(status_of(r), 408) << r;
      EXPECT_GE(after, 1.9);
      EXPECT_NE(r.find("not complete within 2 s"), std::string::npos) << r;
    }
  }
  done = true;
  dripper.join();
  for (int fd : slow) close(fd);
  EXPECT_EQ(cut, kSlow);
  EXPECT_EQ(get(s.port, "/api/config").find("200 OK") != std::string::npos, true);
}

// Item 8: connections beyond max_connections close the oldest waiting one, so new clients are
// still served.
TEST(ViewFront, TooManyConnectionsCloseTheOldestWaiting) {
  view::ServerOptions o;
  o.root = owamcap_dir();
  o.max_connections = 40;
  RunningServer s(o);
  std::vector<int> idle;
  for (int i = 0; i < 60; ++i) {
    int fd = connect_to("127.0.0.1", s.port);
    ASSERT_GE(fd, 0);
    idle.push_back(fd);
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  auto t0 = Clock::now();
  std::string r = get(s.port, "/api/config");
  EXPECT_EQ(status_of(r), 200);
  EXPECT_LT(seconds_since(t0), 2.5);
  // The first ones were closed (EOF at once), the last ones are still open.
  EXPECT_EQ(read_until_close(idle.front(), 500), "");
  pollfd p{idle.front(), POLLIN, 0};
  EXPECT_EQ(poll(&p, 1, 0), 1);  // readable: end of stream
  char b;
  EXPECT_EQ(recv(idle.front(), &b, 1, MSG_DONTWAIT), 0);
  pollfd q{idle.back(), POLLIN, 0};
  EXPECT_EQ(poll(&q, 1, 0), 0);  // still waiting for its request
  for (int fd : idle) close(fd);
}

// Item 10: nothing of a body, and no more than the head limit of headers, is buffered; the
// refusal comes before the body. Peak memory (VmHWM) grows by far less than what was sent.
TEST(ViewFront, BodiesAndHugeHeadsAreNotBuffered) {
  RunningServer s(owamcap_dir());
  ASSERT_EQ(status_of(get(s.port, "/api/config")), 200);
  // Reset the peak RSS (Linux: "5" to clear_refs) so each case measures its own peak.
  auto reset_peak = [] {
    std::ofstream f("/proc/self/clear_refs");
    f << "5";
  };
  constexpr size_t kSend = 64u << 20;  // per case, unless the server closes first
  struct Case {
    const char* name;
    std::string head;
    std::string filler;  // repeated after the head
    int status;
  };
  std::vector<Case> cases = {
      {"GET with a 300 MB body", "GET /api/config HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: 300000000\r\n\r\n",
       std::string(1 << 20, 'x'), 413},
      {"one 300 MB header line", "GET /api/config HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Big: ", std::string(1 << 20, 'a'),
       431},
      {"300 MB of header lines", "GET /api/config HTTP/1.1\r\nHost: 127.0.0.1\r\n",
       [] {
         std::string s;
         while (s.size() < (1u << 20)) s += "X-Line: " + std::string(990, 'b') + "\r\n";
         return s;
       }(),
       431},
      {"a chunked body", "GET /api/config HTTP/1.1\r\nHost: 127.0.0.1\r\nTransfer-Encoding: chunked\r\n\r\n",
       "100000\r\n" + std::string(0x100000, 'c') + "\r\n", 413},
      {"a 400 MB POST with a foreign Host",
       "POST /api/list HTTP/1.1\r\nHost: evil.example\r\nContent-Length: 400000000\r\n\r\n", std::string(1 << 20, 'd'),
       403},
      {"a POST", "POST /api/list HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: 300000000\r\n\r\n",
       std::string(1 << 20, 'e'), 405},
      {"junk after a request", "GET /api/config HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n", std::string(1 << 20, 'f'), 200},
  };
  for (const auto& c : cases) {
    reset_peak();
    const int64_t before = proc_status_kb("VmHWM:");
    int fd = connect_to("127.0.0.1", s.port);
    ASSERT_GE(fd, 0);
    size_t sent = 0;
    std::thread sender([&] {
      if (!send_all(fd, c.head)) return;
      while (sent < kSend && send_all(fd, c.filler)) sent += c.filler.size();
    });
    std::string r = read_until_close(fd, 10000);
    shutdown(fd, SHUT_RDWR);
    sender.join();
    close(fd);
    const int64_t after = proc_status_kb("VmHWM:");
    EXPECT_EQ(status_of(r), c.status) << c.name << ": " << r.substr(0, 200);
    EXPECT_LT(sent, kSend) << c.name << ": the server took all of it";
    EXPECT_LT(after - before, 16 * 1024) << c.name << ": peak RSS grew by " << (after - before) << " KB";
    if (c.status != 200) {
      EXPECT_NE(r.find("Connection: close"), std::string::npos) << c.name;
    }
  }
  EXPECT_EQ(status_of(get(s.port, "/api/config")), 200);
  // the limits on the head, checked exactly
  detail::FrontLimits lim;
  detail::RequestHead h;
  EXPECT_EQ(detail::parse_request_head("GET / HTTP/1.1\r\nHost: a\r\n\r\n", lim, h).status, 0);
  EXPECT_EQ(h.target, "/");
  EXPECT_EQ(*h.find("host"), "a");
  for (const std::string& bad : std::vector<std::string>{
           "GET / HTTP/1.1\r\nHost: a\r\n folded\r\n\r\n", "GET / HTTP/1.1\r\nHost: a\nX: b\r\n\r\n",
           "GET / HTTP/1.1\r\nBad Name: a\r\n\r\n", "GET /\r\n\r\n", std::string("GET /\0 HTTP/1.1\r\n\r\n", 19),
           "GET / HTTP/1.1\r\n: empty\r\n\r\n"}) {
    detail::RequestHead x;
    EXPECT_EQ(detail::parse_request_head(bad, lim, x).status, 400) << bad;
  }
  detail::RequestHead x;
  EXPECT_EQ(detail::parse_request_head("GET /" + std::string(9000, 'a') + " HTTP/1.1\r\n\r\n", lim, x).status, 414);
  std::string many = "GET / HTTP/1.1\r\n";
  for (int i = 0; i < 101; ++i) many += "X-" + std::to_string(i) + ": 1\r\n";
  EXPECT_EQ(detail::parse_request_head(many + "\r\n", lim, x).status, 431);
  EXPECT_EQ(detail::parse_request_head("GET / HTTP/2.0\r\n\r\n", lim, x).status, 505);
}

// Item 9: FIFOs (and other non-regular files) are never opened for reading.
TEST(ViewFifo, FifosAreRefusedWithoutBlocking) {
  TempDir t;
  fs::create_directories(t.path / "run");
  fs::create_directories(t.path / "fsl");
  fs::copy_file(owamcap_dir() / "0.5.1.mcap", t.path / "0.5.1.mcap");
  std::vector<fs::path> fifos = {t.path / "pipe.jsonl",    t.path / "rec.mcap",  t.path / "run/metrics.jsonl",
                                 t.path / "fsl/meta.json", t.path / "0.5.1.mkv", t.path / "clip.mkv"};
  for (const auto& f : fifos) ASSERT_EQ(mkfifo(f.c_str(), 0600), 0) << f;
  // Whatever happens, release a reader blocked on a FIFO so the server can be stopped.
  struct Unblock {
    std::vector<fs::path>& fifos;
    ~Unblock() {
      for (const auto& f : fifos) {
        int fd = open(f.c_str(), O_RDWR | O_NONBLOCK);
        if (fd >= 0) close(fd);
      }
    }
  };
  RunningServer s(t.path);
  Unblock unblock{fifos};
  auto t0 = Clock::now();
  std::atomic<int> refused{0};
  std::vector<std::thread> ts;
  for (int i = 0; i < 40; ++i)
    ts.emplace_back([&] {
      httplib::Client c("127.0.0.1", s.port);
      c.set_read_timeout(5, 0);
      auto r = c.Get("/api/run?path=pipe.jsonl");
      if (r && r->status == 400) refused++;
    });
  for (auto& th : ts) th.join();
  EXPECT_EQ(refused.load(), 40);
  httplib::Client c("127.0.0.1", s.port);
  c.set_read_timeout(5, 0);
  for (auto [p, status] : std::vector<std::pair<std::string, int>>{{"/files/pipe.jsonl", 400},
                                                                   {"/api/run?path=run", 400},
                                                                   {"/api/recording?path=rec.mcap", 400},
                                                                   {"/api/video?path=clip.mkv", 400},
                                                                   {"/api/frame?path=clip.mkv", 400},
                                                                   {"/api/fsl?path=fsl", 422},
                                                                   {"/api/frame?path=0.5.1.mcap", 422},
                                                                   {"/api/video_info?path=0.5.1.mcap", 422}}) {
    auto r = c.Get(p);
    ASSERT_TRUE(r) << p;
    EXPECT_EQ(r->status, status) << p << ": " << r->body;
    EXPECT_NE(r->body.find("regular file"), std::string::npos) << p << ": " << r->body;
  }
  auto l = c.Get("/api/list");
  ASSERT_TRUE(l);
  std::map<std::string, std::string> kinds;
  const json listing = json::parse(l->body);
  for (auto& e : listing["entries"]) kinds[e["name"]] = e["kind"];
  EXPECT_EQ(l->status, 200) << l->body;
  EXPECT_EQ(kinds["rec.mcap"], "other");
  EXPECT_EQ(kinds["pipe.jsonl"], "other");
  EXPECT_EQ(kinds["0.5.1.mcap"], "recording");
  EXPECT_EQ(kinds["fsl"], "dir");
  EXPECT_LT(seconds_since(t0), 5.0);
}

// Item 11: a thumbnail of a very tall video is at most 1920 on either side.
TEST(ViewFrame, ThumbnailOfATallVideoIsBounded) {
  TempDir t;
  const std::string cmd = "ffmpeg -nostdin -v error -y -f lavfi -i color=s=2x8192:d=1:r=5 -c:v ffv1 '" +
                          (t.path / "tall.mkv").string() + "'";
  if (std::system(cmd.c_str()) != 0) GTEST_SKIP() << "ffmpeg could not make the test video";
  RunningServer s(t.path);
  httplib::Client c("127.0.0.1", s.port);
  c.set_read_timeout(20, 0);
  auto jpeg_size = [](const std::string& j) {  // (width, height) from the SOF marker
    for (size_t i = 2; i + 9 < j.size();) {
      if (static_cast<unsigned char>(j[i]) != 0xFF) return std::pair(-1, -1);
      const unsigned m = static_cast<unsigned char>(j[i + 1]);
      const size_t len = (static_cast<unsigned char>(j[i + 2]) << 8) | static_cast<unsigned char>(j[i + 3]);
      if (m >= 0xC0 && m <= 0xC3) {
        auto at = [&](size_t k) {
          return (static_cast<unsigned char>(j[k]) << 8) | static_cast<unsigned char>(j[k + 1]);
        };
        return std::pair(at(i + 7), at(i + 5));
      }
      i += 2 + len;
    }
    return std::pair(-1, -1);
  };
  for (const char* p : {"/api/frame?path=tall.mkv", "/api/frame?path=tall.mkv&width=1920"}) {
    auto t0 = Clock::now();
    auto r = c.Get(p);
    ASSERT_TRUE(r) << p;
    ASSERT_EQ(r->status, 200) << p << ": " << r->body;
    auto [w, h] = jpeg_size(r->body);
    EXPECT_EQ(h, 1920) << p;
    EXPECT_GE(w, 2) << p;
    EXPECT_LE(w, 16) << p;
    EXPECT_LT(seconds_since(t0), 5.0) << p;
  }
}

// Item 12: bound to another loopback address, the Host check still holds.
TEST(ViewHost, HostIsCheckedOnEveryAddress) {
  view::ServerOptions o;
  o.root = owamcap_dir();
  o.host = "127.0.0.2";
  RunningServer s(o);
  const std::string port = std::to_string(s.port);
  EXPECT_EQ(status_of(get(s.port, "/files/0.5.1.mcap", "evil.example", "127.0.0.2")), 403);
  EXPECT_EQ(status_of(get(s.port, "/files/0.5.1.mcap", "evil.example:" + port, "127.0.0.2")), 403);
  EXPECT_EQ(status_of(get(s.port, "/files/0.5.1.mcap", "127.0.0.2:" + port, "127.0.0.2")), 200);
  EXPECT_EQ(status_of(get(s.port, "/api/config", "localhost:" + port, "127.0.0.2")), 200);
  EXPECT_EQ(status_of(request("127.0.0.2", s.port, "GET /api/config HTTP/1.0\r\n\r\n")), 403);  // no Host
  // the rule itself
  using detail::host_allowed;
  EXPECT_TRUE(host_allowed("127.0.0.1", "127.0.0.1", 80));
  EXPECT_TRUE(host_allowed("127.0.0.1:80", "127.0.0.1", 80));
  EXPECT_TRUE(host_allowed("LOCALHOST:80", "127.0.0.1", 80));
  EXPECT_TRUE(host_allowed("[::1]:80", "::1", 80));
  EXPECT_TRUE(host_allowed("192.168.1.5:80", "0.0.0.0", 80));
  EXPECT_TRUE(host_allowed("mybox.lan:80", "mybox.lan", 80));  // the name given to --host
  EXPECT_FALSE(host_allowed("127.0.0.1:81", "127.0.0.1", 80));
  EXPECT_FALSE(host_allowed("127.0.0.1.evil.example", "127.0.0.1", 80));
  EXPECT_FALSE(host_allowed("evil.example", "0.0.0.0", 80));
  EXPECT_FALSE(host_allowed("localhost.evil.example", "127.0.0.1", 80));
  EXPECT_FALSE(host_allowed("", "127.0.0.1", 80));
  EXPECT_FALSE(host_allowed("[::1", "::1", 80));
  EXPECT_FALSE(host_allowed("127.0.0.1:", "127.0.0.1", 80));
}

// Item 13: an FSL dataset cut short while served is an error answer, not SIGBUS.
TEST(ViewFsl, TokensCutShortWhileServedAreAnError) {
  TempDir t;
  ASSERT_TRUE(make_fsl_dataset(t.path));  // t.path/ev and t.path/fsl from the shared recordings
  const fs::path tokens = t.path / "fsl/tokens.npy";
  const std::string whole = read_file(tokens);
  RunningServer s(t.path);
  httplib::Client c("127.0.0.1", s.port);
  auto first = c.Get("/api/fsl/sequence?path=fsl&index=1");
  ASSERT_TRUE(first);
  ASSERT_EQ(first->status, 200) << first->body;
  fs::resize_file(tokens, 0);  // truncate -s 0 while the dataset is open (and mapped)
  for (const char* p :
       {"/api/fsl/sequence?path=fsl&index=1", "/api/fsl/sequence?path=fsl&index=0", "/api/fsl?path=fsl"}) {
    auto r = c.Get(p);
    ASSERT_TRUE(r) << p;
    EXPECT_EQ(r->status, 422) << p << ": " << r->body;
  }
  fs::resize_file(tokens, whole.size() / 2);  // cut in the middle: the second row is gone
  auto half = c.Get("/api/fsl/sequence?path=fsl&index=1");
  ASSERT_TRUE(half);
  EXPECT_EQ(half->status, 422) << half->body;
  { std::ofstream(tokens, std::ios::binary | std::ios::trunc) << whole; }  // restored: served again
  auto again = c.Get("/api/fsl/sequence?path=fsl&index=1");
  ASSERT_TRUE(again);
  ASSERT_EQ(again->status, 200) << again->body;
  EXPECT_EQ(json::parse(again->body)["tokens"], json::parse(first->body)["tokens"]);
  EXPECT_EQ(c.Get("/api/config")->status, 200);
}

// Item 20: parameters that do not fit are refused, not wrapped.
TEST(ViewCompare, BinMsOutOfRangeIsRefused) {
  RunningServer s(owamcap_dir());
  httplib::Client c("127.0.0.1", s.port);
  for (const char* v : {"4294967297", "0", "-1", "3600001", "9223372036854775807"}) {
    auto r = c.Get(std::string("/api/compare?gt=0.5.1.mcap&pred=0.5.1.mcap&bin_ms=") + v);
    ASSERT_TRUE(r) << v;
    EXPECT_EQ(r->status, 400) << v << ": " << r->body;
    EXPECT_NE(json::parse(r->body)["error"].get<std::string>().find("bin_ms"), std::string::npos) << r->body;
  }
  auto r = c.Get("/api/compare?gt=0.5.1.mcap&pred=0.5.1.mcap&bin_ms=3600000");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200) << r->body;
  EXPECT_EQ(json::parse(r->body)["bin_ms"], 3600000);
}

// Item 24: malformed ranges get 416 with Content-Range: bytes */SIZE, as docs/view.md says.
TEST(ViewRange, MalformedRangesGet416WithTheSize) {
  RunningServer s(owamcap_dir());
  httplib::Client c("127.0.0.1", s.port);
  const auto size = std::to_string(fs::file_size(owamcap_dir() / "0.5.1.mcap"));
  for (const char* bad : {"bytes=10-5", "bytes=abc", "bytes=", "bytes", "items=0-5", "bytes=5", "bytes=--5",
                          "bytes=0-1,abc", "bytes=-0", "bytes=99999999-"}) {
    auto r = c.Get("/files/0.5.1.mcap", {{"Range", bad}});
    ASSERT_TRUE(r) << bad;
    EXPECT_EQ(r->status, 416) << bad;
    EXPECT_EQ(r->get_header_value("Content-Range"), "bytes */" + size) << bad;
  }
  auto r = c.Get("/files/0.5.1.mcap", {{"Range", "Bytes = 2-3"}});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 206);
  EXPECT_EQ(r->body, read_file(owamcap_dir() / "0.5.1.mcap").substr(2, 2));
  auto huge = c.Get("/files/0.5.1.mcap", {{"Range", "bytes=0-99999999999999999999999"}});  // saturates: the whole file
  ASSERT_TRUE(huge);
  EXPECT_EQ(huge->status, 206);
  EXPECT_EQ(huge->get_header_value("Content-Range"), "bytes 0-" + std::to_string(std::stoull(size) - 1) + "/" + size);
  std::vector<detail::ByteRange> rs;
  EXPECT_TRUE(detail::parse_byte_ranges("bytes=0-1, 5-, -3,", rs));
  ASSERT_EQ(rs.size(), 3u);
  EXPECT_TRUE(rs[1].open_end);
  EXPECT_TRUE(rs[2].suffix);
  EXPECT_EQ(rs[2].last, 3u);
}
