// owl view's server: its JSON API on the real OWA recordings, the path rules, range requests,
// the browser-playable video, bad files, many clients at once.
#include "idm/eval.hpp"
#include "media/probe.hpp"
#include "media/transcode.hpp"
#include "owa/reader.hpp"
#include "view/errors.hpp"
#include "view/paths.hpp"
#include "view/video.hpp"
#include "view_test_util.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <sys/socket.h>

#include <atomic>
#include <fstream>
#include <httplib.h>
#include <thread>
#include <unistd.h>

using namespace d2e;
using namespace d2e::view_test;
using nlohmann::json;
namespace fs = std::filesystem;

namespace {

std::string read_file(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

// One raw request over a socket (the path exactly as given, nothing normalised).
std::string raw_get(int port, const std::string& target, const std::string& host = "127.0.0.1") {
  httplib::Client c("127.0.0.1", port);
  (void)c;
  int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) return "";
  std::string req = "GET " + target + " HTTP/1.1\r\nHost: " + host + "\r\nConnection: close\r\n\r\n";
  (void)!write(fd, req.data(), req.size());
  std::string out;
  char buf[4096];
  ssize_t n;
  while ((n = read(fd, buf, sizeof buf)) > 0) out.append(buf, static_cast<size_t>(n));
  close(fd);
  return out;
}

int status_of(const std::string& response) { return response.size() > 12 ? std::stoi(response.substr(9, 3)) : -1; }

class ViewServer : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { server_ = new RunningServer(owamcap_dir()); }
  static void TearDownTestSuite() {
    delete server_;
    server_ = nullptr;
  }
  httplib::Client client() { return httplib::Client("127.0.0.1", server_->port); }
  json get_json(const std::string& path, int expect = 200) {
    auto c = client();
    auto r = c.Get(path);
    EXPECT_TRUE(r) << path;
    if (!r) return {};
    EXPECT_EQ(r->status, expect) << path << ": " << r->body;
    EXPECT_EQ(r->get_header_value("Content-Type"), "application/json") << path;
    return json::parse(r->body);
  }
  static RunningServer* server_;
};
RunningServer* ViewServer::server_ = nullptr;

}  // namespace

TEST(ViewPaths, RefusesWhatLiesOutsideTheRoot) {
  TempDir t;
  fs::create_directories(t.path / "root/sub");
  std::ofstream(t.path / "root/sub/a.txt") << "a";
  std::ofstream(t.path / "secret.txt") << "s";
  fs::create_symlink(t.path / "secret.txt", t.path / "root/out.txt");
  fs::create_directory_symlink(t.path, t.path / "root/up");
  fs::create_symlink(t.path / "root/sub/a.txt", t.path / "root/in.txt");
  view::Root root(t.path / "root");
  auto status = [&](const std::string& rel) {
    try {
      root.resolve(rel);
      return 200;
    } catch (const view::HttpError& e) {
      return e.status();
    }
  };
  EXPECT_EQ(status("sub/a.txt"), 200);
  EXPECT_EQ(status("in.txt"), 200);  // a link that stays inside
  EXPECT_EQ(status(""), 200);
  EXPECT_EQ(status("../secret.txt"), 403);
  EXPECT_EQ(status("sub/../../secret.txt"), 403);
  EXPECT_EQ(status("sub/../sub/a.txt"), 403);  // ".." is refused outright
  EXPECT_EQ(status("/etc/passwd"), 403);
  EXPECT_EQ(status(t.path.string() + "/secret.txt"), 403);
  EXPECT_EQ(status("out.txt"), 403);        // a link out of the root
  EXPECT_EQ(status("up/secret.txt"), 403);  // a folder link out of the root
  EXPECT_EQ(status("missing.txt"), 404);
  EXPECT_EQ(status(std::string("sub/a.txt\0x", 11)), 400);
  EXPECT_EQ(root.resolve("in.txt"), fs::canonical(t.path / "root/sub/a.txt"));
  EXPECT_THROW(root.resolve_reference(t.path / "secret.txt"), view::HttpError);
}

TEST_F(ViewServer, ServesThePageWithNothingFromOutside) {
  auto c = client();
  auto r = c.Get("/");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  EXPECT_NE(r->body.find("/static/app.js"), std::string::npos);
  for (const char* f : {"/static/app.js", "/static/style.css"}) {
    auto a = c.Get(f);
    ASSERT_TRUE(a);
    EXPECT_EQ(a->status, 200) << f;
    // works offline: no CDN, no absolute URL of any other site
    EXPECT_EQ(a->body.find("http://"), std::string::npos) << f;
    EXPECT_EQ(a->body.find("https://"), std::string::npos) << f;
  }
  EXPECT_EQ(c.Get("/static/nothing.js")->status, 404);
  EXPECT_EQ(c.Get("/no/such/route")->status, 404);
  auto cfg = get_json("/api/config");
  EXPECT_EQ(cfg["root"], "owamcap");
}

TEST_F(ViewServer, IsReadOnly) {
  auto c = client();
  for (const char* p : {"/api/list", "/files/0.5.1.mcap", "/"}) {
    auto r = c.Post(p, "x", "text/plain");
    ASSERT_TRUE(r);
    EXPECT_TRUE(r->status == 404 || r->status == 405) << p << " " << r->status;
    auto d = c.Delete(p);
    ASSERT_TRUE(d);
    EXPECT_TRUE(d->status == 404 || d->status == 405) << p;
  }
  EXPECT_TRUE(fs::exists(owamcap_dir() / "0.5.1.mcap"));
}

TEST_F(ViewServer, ListsTheRecordings) {
  auto j = get_json("/api/list");
  std::map<std::string, json> by_name;
  for (auto& e : j["entries"]) by_name[e["name"]] = e;
  ASSERT_TRUE(by_name.count("0.5.1.mcap"));
  ASSERT_TRUE(by_name.count("0.4.2.mkv"));
  const auto& r = by_name["0.5.1.mcap"];
  EXPECT_EQ(r["kind"], "recording");
  owa::Reader reader((owamcap_dir() / "0.5.1.mcap").string());
  EXPECT_EQ(r["duration_ns"].get<uint64_t>(), reader.duration());
  EXPECT_EQ(r["messages"].get<uint64_t>(), reader.message_count());
  EXPECT_EQ(r["size"].get<uint64_t>(), fs::file_size(owamcap_dir() / "0.5.1.mcap"));
  EXPECT_EQ(by_name["0.4.2.mkv"]["kind"], "video");
  get_json("/api/list?path=0.5.1.mcap", 400);  // a file is not a folder
}

TEST_F(ViewServer, RecordingHoldsTheMcapInfoFactsAndTimeline) {
  for (const char* name : {"0.5.1.mcap", "0.4.2.mcap"}) {
    auto j = get_json(std::string("/api/recording?path=") + name);
    owa::Reader reader((owamcap_dir() / name).string());
    EXPECT_EQ(j["message_count"].get<uint64_t>(), reader.message_count()) << name;
    EXPECT_EQ(j["start_time"], std::to_string(reader.start_time()));
    EXPECT_NE(j["info"].get<std::string>().find("channels:"), std::string::npos);
    EXPECT_NE(j["info"].get<std::string>().find("owa:"), std::string::npos);
    EXPECT_EQ(j["video"], std::string(name).substr(0, 5) + ".mkv");  // the legacy 0.4.2 screen form too
    uint64_t total = 0;
    for (auto& t : j["topics"]) {
      uint64_t binned = 0;
      for (auto n : t["bins"]) binned += n.get<uint64_t>();
      EXPECT_EQ(binned, t["count"].get<uint64_t>()) << t["topic"];
      total += binned;
    }
    EXPECT_EQ(total, reader.message_count());
    EXPECT_LT(j["t_begin"].get<int64_t>(), j["t_end"].get<int64_t>());
  }
}

TEST_F(ViewServer, EventWindowsTileTheRecording) {
  auto rec = get_json("/api/recording?path=0.5.1.mcap");
  const int64_t a = rec["t_begin"], b = rec["t_end"];
  const int64_t win = 500'000'000;  // small windows: many boundaries
  uint64_t total = 0;
  std::map<std::string, uint64_t> per_topic;
  for (int64_t w = a - win; w <= b + win; w += win) {
    auto j = get_json("/api/events?path=0.5.1.mcap&from=" + std::to_string(w) + "&to=" + std::to_string(w + win));
    EXPECT_FALSE(j["truncated"].get<bool>());
    int64_t last = INT64_MIN;
    for (auto& e : j["events"]) {
      int64_t t = e["t"];
      EXPECT_GE(t, w);
      EXPECT_LT(t, w + win);
      EXPECT_GE(t, last);  // in time order
      last = t;
      per_topic[e["topic"]]++;
      total++;
    }
  }
  EXPECT_EQ(total, rec["message_count"].get<uint64_t>());  // every message in exactly one window
  for (auto& t : rec["topics"]) EXPECT_EQ(per_topic[t["topic"]], t["count"].get<uint64_t>()) << t["topic"];

  auto k = get_json("/api/events?path=0.5.1.mcap&topics=keyboard&from=" + std::to_string(a) +
                    "&to=" + std::to_string(b + 1));
  ASSERT_FALSE(k["events"].empty());
  for (auto& e : k["events"]) EXPECT_EQ(e["topic"], "keyboard");
  auto lim = get_json("/api/events?path=0.5.1.mcap&limit=3&from=" + std::to_string(a) + "&to=" + std::to_string(b + 1));
  EXPECT_EQ(lim["events"].size(), 3u);
  EXPECT_TRUE(lim["truncated"].get<bool>());
  get_json("/api/events?path=0.5.1.mcap&from=abc", 400);
  get_json("/api/events?path=0.5.1.mcap&from=10&to=5", 400);
}

TEST_F(ViewServer, HeldKeysAreTheStateAtTheWindowStart) {
  auto rec = get_json("/api/recording?path=0.5.1.mcap");
  auto k = get_json("/api/events?path=0.5.1.mcap&topics=keyboard&from=" + rec["t_begin"].dump() +
                    "&to=" + std::to_string(rec["t_end"].get<int64_t>() + 1));
  // every press followed later by its release: just after the press the key is held, just after the release not
  int checked = 0;
  const auto& evs = k["events"];
  for (size_t i = 0; i < evs.size(); ++i) {
    if (evs[i]["d"]["event_type"] != "press") continue;
    const int64_t vk = evs[i]["d"]["vk"], tp = evs[i]["t"];
    for (size_t j = i + 1; j < evs.size(); ++j) {
      if (evs[j]["d"]["vk"] != vk) continue;
      if (evs[j]["d"]["event_type"] != "release") break;
      const int64_t tr = evs[j]["t"];
      if (tr - tp < 2) break;
      auto at = [&](int64_t t) {
        auto s = get_json("/api/events?path=0.5.1.mcap&from=" + std::to_string(t) + "&to=" + std::to_string(t + 1));
        auto held = s["held_keys"].get<std::vector<int64_t>>();
        return std::find(held.begin(), held.end(), vk) != held.end();
      };
      EXPECT_TRUE(at(tp + 1)) << "vk " << vk << " at " << tp;
      EXPECT_FALSE(at(tr + 1)) << "vk " << vk << " at " << tr;
      ++checked;
      break;
    }
    if (checked >= 4) break;
  }
  EXPECT_GE(checked, 2);
}

TEST_F(ViewServer, TraversalAndAbsolutePathsAreRefused) {
  const int p = server_->port;
  EXPECT_EQ(status_of(raw_get(p, "/files/0.5.1.mcap")), 200);
  EXPECT_EQ(status_of(raw_get(p, "/files/../../../etc/passwd")), 403);
  EXPECT_EQ(status_of(raw_get(p, "/files/%2e%2e/%2e%2e/etc/passwd")), 403);
  EXPECT_EQ(status_of(raw_get(p, "/files/..%2f..%2fetc%2fpasswd")), 403);
  EXPECT_EQ(status_of(raw_get(p, "/files//etc/passwd")), 403);
  EXPECT_EQ(status_of(raw_get(p, "/files/%2fetc%2fpasswd")), 403);
  EXPECT_EQ(status_of(raw_get(p, "/api/recording?path=/etc/passwd")), 403);
  EXPECT_EQ(status_of(raw_get(p, "/api/recording?path=..%2F..%2Fetc%2Fpasswd")), 403);
  EXPECT_EQ(status_of(raw_get(p, "/api/list?path=..")), 403);
  EXPECT_EQ(status_of(raw_get(p, "/api/video?path=%2Fetc%2Fpasswd")), 403);
  EXPECT_EQ(status_of(raw_get(p, "/files/nothing.mcap")), 404);
  EXPECT_EQ(status_of(raw_get(p, "/api/recording?path=nothing.mcap")), 404);
  EXPECT_EQ(status_of(raw_get(p, "/api/recording")), 400);
  for (auto r : {raw_get(p, "/files/../../../etc/passwd"), raw_get(p, "/api/recording?path=/etc/passwd")})
    EXPECT_EQ(r.find("root:"), std::string::npos);
  // A page of another site reaching 127.0.0.1 through its own name (DNS rebinding) is refused.
  EXPECT_EQ(status_of(raw_get(p, "/api/list", "evil.example:" + std::to_string(p))), 403);
  EXPECT_EQ(status_of(raw_get(p, "/api/list", "localhost:" + std::to_string(p))), 200);
}

TEST(ViewServerLinks, SymlinksOutOfTheRootAreRefused) {
  TempDir t;
  fs::create_directories(t.path / "root");
  fs::create_symlink(owamcap_dir() / "0.5.1.mcap", t.path / "root/linked.mcap");
  fs::create_directory_symlink(owamcap_dir(), t.path / "root/linked_dir");
  fs::create_symlink("/etc/passwd", t.path / "root/passwd");
  RunningServer s(t.path / "root");
  httplib::Client c("127.0.0.1", s.port);
  EXPECT_EQ(c.Get("/files/passwd")->status, 403);
  EXPECT_EQ(c.Get("/files/linked.mcap")->status, 403);
  EXPECT_EQ(c.Get("/files/linked_dir/0.5.1.mcap")->status, 403);
  EXPECT_EQ(c.Get("/api/recording?path=linked.mcap")->status, 403);
  EXPECT_EQ(c.Get("/api/list?path=linked_dir")->status, 403);
  auto l = json::parse(c.Get("/api/list")->body);
  EXPECT_TRUE(l["entries"].empty()) << l.dump();  // links out are not even listed
}

TEST_F(ViewServer, RangeRequests) {
  const std::string whole = read_file(owamcap_dir() / "0.5.1.mkv");
  const size_t n = whole.size();
  auto c = client();
  auto full = c.Get("/files/0.5.1.mkv");
  ASSERT_TRUE(full);
  EXPECT_EQ(full->status, 200);
  EXPECT_EQ(full->body, whole);
  EXPECT_EQ(full->get_header_value("Accept-Ranges"), "bytes");
  auto range = [&](const std::string& spec) { return c.Get("/files/0.5.1.mkv", {{"Range", spec}}); };
  auto r = range("bytes=0-99");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 206);
  EXPECT_EQ(r->body, whole.substr(0, 100));
  EXPECT_EQ(r->get_header_value("Content-Range"), "bytes 0-99/" + std::to_string(n));
  r = range("bytes=1000-");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 206);
  EXPECT_EQ(r->body, whole.substr(1000));
  r = range("bytes=-50");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 206);
  EXPECT_EQ(r->body, whole.substr(n - 50));
  r = range("bytes=" + std::to_string(n - 10) + "-" + std::to_string(n + 1000));  // past the end: clipped
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 206);
  EXPECT_EQ(r->body, whole.substr(n - 10));
  EXPECT_EQ(r->get_header_value("Content-Range"),
            "bytes " + std::to_string(n - 10) + "-" + std::to_string(n - 1) + "/" + std::to_string(n));
  r = range("bytes=0-1,5-6");  // several ranges: the whole file
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  EXPECT_EQ(r->body, whole);
  for (std::string bad :
       {"bytes=" + std::to_string(n) + "-", "bytes=" + std::to_string(n + 5000) + "-" + std::to_string(n + 6000),
        std::string("bytes=50-10"), std::string("bytes=abc"), std::string("items=0-5")}) {
    auto b = range(bad);
    ASSERT_TRUE(b) << bad;
    EXPECT_EQ(b->status, 416) << bad;
  }
  // the converted video answers ranges too
  auto v = c.Get("/api/video?path=0.5.1.mcap");
  ASSERT_TRUE(v);
  ASSERT_EQ(v->status, 200);
  auto vr = c.Get("/api/video?path=0.5.1.mcap", {{"Range", "bytes=8-23"}});
  ASSERT_TRUE(vr);
  EXPECT_EQ(vr->status, 206);
  EXPECT_EQ(vr->body, v->body.substr(8, 16));
  // the server is still fine
  EXPECT_EQ(c.Get("/api/config")->status, 200);
}

TEST_F(ViewServer, HevcVideoIsTranscodedToH264StartingAtZero) {
  auto info = get_json("/api/video_info?path=0.5.1.mcap");
  EXPECT_EQ(info["codec"], "hevc");
  EXPECT_TRUE(info["transcoded"].get<bool>());
  auto src = media::list_video_packets((owamcap_dir() / "0.5.1.mkv").string());
  ASSERT_FALSE(src.empty());
  EXPECT_EQ(info["start_ns"].get<int64_t>(), src.front().pts_ns);
  auto c = client();
  auto v = c.Get(info["url"].get<std::string>());
  ASSERT_TRUE(v);
  EXPECT_EQ(v->get_header_value("Content-Type"), "video/mp4");
  TempDir t;
  std::ofstream(t.path / "v.mp4", std::ios::binary) << v->body;
  auto p = media::probe_video((t.path / "v.mp4").string());
  EXPECT_EQ(p.codec, "h264");
  EXPECT_EQ(p.frame_count, static_cast<int64_t>(src.size()));
  // every source frame at its own time (relative to the first)
  ASSERT_EQ(p.frames.size(), src.size());
  for (size_t i = 0; i < src.size(); ++i)
    EXPECT_NEAR(p.frames[i].pts_ns, src[i].pts_ns - src.front().pts_ns, 1'000'000) << i;
  // fragmented MP4: a moof box
  EXPECT_NE(v->body.find("moof"), std::string::npos);
}

TEST(ViewVideo, H264IsRemuxedNotReencoded) {
  TempDir t;
  media::TranscodeOptions o;
  o.preset = "ultrafast";
  o.progress = false;
  const std::string h264 = (t.path / "h264.mkv").string(), out = (t.path / "out.mp4").string();
  media::transcode((owamcap_dir() / "0.4.2.mkv").string(), h264, o);
  auto v = view::make_playable(h264, out);
  EXPECT_FALSE(v.transcoded);
  EXPECT_EQ(v.source_codec, "h264");
  auto src = media::list_video_packets(h264);
  auto dst = media::list_video_packets(out);
  ASSERT_EQ(src.size(), dst.size());
  for (size_t i = 0; i < src.size(); ++i) {
    EXPECT_EQ(src[i].size, dst[i].size) << i;  // the same packets
    EXPECT_NEAR(dst[i].pts_ns, src[i].pts_ns - v.start_ns, 1'000'000) << i;
  }
  EXPECT_THROW(view::make_playable((owamcap_dir() / "0.4.2.mcap").string(), out), std::exception);
  EXPECT_FALSE(fs::exists(out));  // no partial output
}

TEST(ViewServerBadFiles, CorruptOrMissingFilesGiveAnErrorAndTheServerGoesOn) {
  TempDir t;
  std::ofstream(t.path / "garbage.mcap") << "this is not an MCAP file";
  const std::string whole = read_file(owamcap_dir() / "0.5.1.mcap");
  std::ofstream(t.path / "cut.mcap", std::ios::binary) << whole.substr(0, whole.size() / 3);
  std::ofstream(t.path / "bad.mkv") << "not a video";
  fs::create_directory(t.path / "run");
  RunningServer s(t.path);
  httplib::Client c("127.0.0.1", s.port);
  for (const char* p : {"/api/recording?path=garbage.mcap", "/api/recording?path=cut.mcap",
                        "/api/events?path=garbage.mcap", "/api/video_info?path=bad.mkv", "/api/video?path=bad.mkv",
                        "/api/frame?path=bad.mkv", "/api/compare?gt=garbage.mcap&pred=cut.mcap", "/api/fsl?path=run"}) {
    auto r = c.Get(p);
    ASSERT_TRUE(r) << p;
    EXPECT_EQ(r->status, 422) << p << ": " << r->body;
    auto j = json::parse(r->body);
    EXPECT_FALSE(j["error"].get<std::string>().empty()) << p;
  }
  EXPECT_EQ(c.Get("/api/run?path=run")->status, 404);  // no metrics.jsonl in it
  auto l = json::parse(c.Get("/api/list")->body);
  bool garbage_listed_with_error = false;
  for (auto& e : l["entries"])
    if (e["name"] == "garbage.mcap") garbage_listed_with_error = e.contains("error");
  EXPECT_TRUE(garbage_listed_with_error);
  EXPECT_EQ(c.Get("/api/config")->status, 200);
}

TEST_F(ViewServer, FiftyConcurrentClients) {
  std::atomic<int> ok{0}, bad{0};
  std::vector<std::thread> ts;
  for (int i = 0; i < 50; ++i)
    ts.emplace_back([&, i] {
      httplib::Client c("127.0.0.1", server_->port);
      c.set_read_timeout(60, 0);
      const std::string rec = i % 2 ? "0.5.1.mcap" : "0.4.2.mcap";
      for (const std::string& p : {"/api/recording?path=" + rec, "/api/events?path=" + rec + "&from=0&to=2000000000",
                                   "/files/" + rec, "/api/video_info?path=" + rec, std::string("/")}) {
        auto r = c.Get(p);
        (r && r->status == 200 ? ok : bad)++;
      }
    });
  for (auto& t : ts) t.join();
  EXPECT_EQ(ok.load(), 250);
  EXPECT_EQ(bad.load(), 0);
}

TEST_F(ViewServer, FrameThumbnailIsJpeg) {
  auto c = client();
  auto r = c.Get("/api/frame?path=0.5.1.mcap&width=160");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  EXPECT_EQ(r->get_header_value("Content-Type"), "image/jpeg");
  ASSERT_GT(r->body.size(), 100u);
  EXPECT_EQ(static_cast<unsigned char>(r->body[0]), 0xFF);
  EXPECT_EQ(static_cast<unsigned char>(r->body[1]), 0xD8);
}

TEST(ViewCompare, MetricsAreThoseOfIdmEval) {
  TempDir t;
  fs::copy_file(owamcap_dir() / "0.5.1.mcap", t.path / "gt.mcap");
  write_pseudo_labels((t.path / "gt.mcap").string(), (t.path / "pred.mcap").string());
  RunningServer s(t.path);
  httplib::Client c("127.0.0.1", s.port);
  auto r = c.Get("/api/compare?gt=gt.mcap&pred=pred.mcap&bin_ms=50");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  auto j = json::parse(r->body);
  idm::EvalOptions o;
  auto expect = idm::evaluate_files((t.path / "gt.mcap").string(), (t.path / "pred.mcap").string(), o);
  EXPECT_EQ(j["metrics"], json::parse(idm::metrics_json(expect.metrics)));
  ASSERT_TRUE(expect.metrics.key_accuracy);
  EXPECT_LT(*expect.metrics.key_accuracy, 1.0);  // the pseudo-labels miss keys
  EXPECT_EQ(c.Get("/api/compare?gt=gt.mcap&pred=pred.mcap&bin_ms=0")->status, 400);
}

TEST(ViewRun, MetricsJsonlIsReadIncrementally) {
  TempDir t;
  fs::create_directory(t.path / "run1");
  {
    std::ofstream f(t.path / "run1/metrics.jsonl");
    f << R"({"step":1,"loss":2.5})"
      << "\n"
      << R"({"step":2,"loss":2.0})"
      << "\n"
      << R"({"step":3,"lo)";
  }
  RunningServer s(t.path);
  httplib::Client c("127.0.0.1", s.port);
  auto j = json::parse(c.Get("/api/run?path=run1")->body);
  ASSERT_EQ(j["records"].size(), 2u);  // the unfinished line waits
  EXPECT_EQ(j["records"][1]["loss"], 2.0);
  const uint64_t off = j["offset"];
  {
    std::ofstream f(t.path / "run1/metrics.jsonl", std::ios::app);
    f << R"(ss":1.5})"
      << "\n"
      << R"({"step":3,"split":"val","loss":1.7})"
      << "\n";
  }
  auto k = json::parse(c.Get("/api/run?path=run1/metrics.jsonl&offset=" + std::to_string(off))->body);
  ASSERT_EQ(k["records"].size(), 2u);
  EXPECT_EQ(k["records"][0]["loss"], 1.5);
  EXPECT_EQ(k["records"][1]["split"], "val");
  auto l = json::parse(c.Get("/api/list")->body);
  EXPECT_EQ(l["entries"][0]["kind"], "run");
}

TEST(ViewFsl, DatasetBySequenceWithTokenText) {
  TempDir t;
  ASSERT_TRUE(make_fsl_dataset(t.path));  // t.path/ev and t.path/fsl from the shared recordings
  RunningServer s(t.path);
  httplib::Client c("127.0.0.1", s.port);
  auto l = json::parse(c.Get("/api/list")->body);
  std::map<std::string, std::string> kinds;
  for (auto& e : l["entries"]) kinds[e["name"]] = e["kind"];
  EXPECT_EQ(kinds["fsl"], "fsl");
  EXPECT_EQ(kinds["ev"], "events");
  auto ds = json::parse(c.Get("/api/fsl?path=fsl")->body);
  ASSERT_EQ(ds["num_sequences"], 2);
  EXPECT_EQ(ds["episodes"].size(), 2u);
  auto seq = json::parse(c.Get("/api/fsl/sequence?path=fsl&index=1")->body);
  EXPECT_EQ(seq["tokens"].size(), seq["num_tokens"].get<size_t>());
  bool event_token = false;
  for (auto& tk : seq["tokens"]) event_token |= tk[1].get<std::string>().find("EVENT") != std::string::npos;
  EXPECT_TRUE(event_token);
  EXPECT_FALSE(seq["frames"].empty());
  EXPECT_EQ(c.Get("/api/fsl/sequence?path=fsl&index=2")->status, 404);
  EXPECT_EQ(c.Get("/api/fsl/sequence?path=fsl&index=-1")->status, 400);
}
