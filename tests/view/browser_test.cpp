// owl view in a real browser: Debian's Chromium, headless, driven over the DevTools protocol
// (--remote-debugging-pipe: JSON messages separated by NUL bytes on fds 3 and 4), started and
// stopped by the test. Skipped when chromium is not installed.
#include "browser.hpp"

#include "owa/reader.hpp"
#include "view_test_util.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <sys/wait.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fcntl.h>
#include <fstream>
#include <httplib.h>
#include <poll.h>
#include <signal.h>
#include <thread>
#include <unistd.h>

using namespace d2e;
using namespace d2e::view_test;
using nlohmann::json;
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

TEST_F(ViewBrowser, RecordingViewPlaysWithSyncedOverlaysAndComparison) {
  // Root: the real recording and a pseudo-label file made from it (a temporary copy: the served
  // folder must hold both, and nothing is written next to the shared test data).
  TempDir t;
  fs::create_directory(t.path / "root");
  fs::copy_file(owamcap_dir() / "0.5.1.mcap", t.path / "root/rec.mcap");
  fs::copy_file(owamcap_dir() / "0.5.1.mkv", t.path / "root/0.5.1.mkv");
  write_pseudo_labels((t.path / "root/rec.mcap").string(), (t.path / "root/rec.pred.mcap").string());
  RunningServer server(t.path / "root");
  const std::string base = "http://127.0.0.1:" + std::to_string(server.port) + "/";

  // A time at which a key is held: the middle of the first press..release of one key.
  httplib::Client c("127.0.0.1", server.port);
  auto rec = json::parse(c.Get("/api/recording?path=rec.mcap")->body);
  auto kev = json::parse(c.Get("/api/events?path=rec.mcap&topics=keyboard&from=" + rec["t_begin"].dump() +
                               "&to=" + std::to_string(rec["t_end"].get<int64_t>() + 1))
                             ->body)["events"];
  int64_t held_vk = -1, held_t = 0;
  for (size_t i = 0; i < kev.size() && held_vk < 0; ++i) {
    if (kev[i]["d"]["event_type"] != "press") continue;
    for (size_t j = i + 1; j < kev.size(); ++j)
      if (kev[j]["d"]["vk"] == kev[i]["d"]["vk"]) {
        if (kev[j]["d"]["event_type"] == "release" &&
            kev[j]["t"].get<int64_t>() - kev[i]["t"].get<int64_t>() > 20'000'000 &&
            kev[i]["t"].get<int64_t>() > 100'000'000) {
          held_vk = kev[i]["d"]["vk"];
          held_t = (kev[i]["t"].get<int64_t>() + kev[j]["t"].get<int64_t>()) / 2;
        }
        break;
      }
  }
  ASSERT_GE(held_vk, 0) << "no key press with its release in the recording";

  Browser b(exe_, t.path / "profile");

  // The directory view lists the recordings.
  b.navigate(base + "#/dir?path=");
  ASSERT_TRUE(b.wait_for("document.querySelector('#main').dataset.ready === 'dir'"))
      << b.eval("document.body.innerText");
  EXPECT_GE(b.eval("document.querySelectorAll('tr.entry[data-kind=recording]').length").get<int>(), 2);

  // The recording view: the page loads, the event list renders, the video element plays.
  b.navigate(base + "#/rec?path=rec.mcap");
  ASSERT_TRUE(b.wait_for("document.querySelector('#main').dataset.ready === 'rec'"))
      << b.eval("document.body.innerText");
  ASSERT_TRUE(b.wait_for("document.querySelectorAll('#evlist .ev[data-topic]').length > 5"))
      << b.eval("document.querySelector('#evlist').innerText");
  ASSERT_TRUE(b.wait_for("document.querySelector('video').readyState >= 2", 60))
      << b.eval("document.querySelector('#status').innerText") << " error "
      << b.eval("String(document.querySelector('video').error && document.querySelector('video').error.message)");
  EXPECT_GT(b.eval("document.querySelector('video').duration").get<double>(), 2.5);
  EXPECT_NE(b.eval("document.querySelector('#info').textContent").get<std::string>().find("channels:"),
            std::string::npos);

  // It plays, and reaches a requested time.
  b.eval("document.querySelector('video').play()");
  EXPECT_TRUE(b.wait_for("document.querySelector('video').currentTime > 0.3", 20))
      << b.eval("document.querySelector('video').currentTime");
  b.eval("document.querySelector('video').pause()");
  b.eval("owlView.seek(2000000000)");
  EXPECT_TRUE(
      b.wait_for("!document.querySelector('video').seeking && Math.abs(document.querySelector('video').currentTime - "
                 "2.0) < 0.01"));

  // At a time when the recording holds a key, the keyboard widget shows that key.
  b.eval("owlView.seek(" + std::to_string(held_t) + ")");
  const std::string key_down = "document.querySelector('#kbd .key.down[data-vk=\"" + std::to_string(held_vk) + "\"]')";
  EXPECT_TRUE(b.wait_for(key_down, 10))
      << "vk " << held_vk << " at " << held_t << ": "
      << b.eval("[...document.querySelectorAll('#kbd .key.down')].map(k => k.dataset.vk).join(',')");
  // ... and not once it is released (some time after the whole recording's key activity: the end)
  b.eval("owlView.seek(" + std::to_string(rec["t_end"].get<int64_t>()) + ")");
  EXPECT_TRUE(b.wait_for("!" + key_down, 10));

  // Clicking an event seeks the video to it.
  ASSERT_TRUE(b.wait_for("document.querySelector('#evlist .ev[data-topic=keyboard]')"));
  b.eval("owlView.seek(" + std::to_string(held_t) + ")");
  ASSERT_TRUE(b.wait_for("document.querySelector('#evlist .ev[data-topic=keyboard]')"));
  const int64_t target = std::stoll(b.eval("(() => { const e = [...document.querySelectorAll('#evlist "
                                           ".ev[data-topic=keyboard]')].pop(); e.click(); return e.dataset.t; })()")
                                        .get<std::string>());
  EXPECT_TRUE(b.wait_for("!document.querySelector('video').seeking"));
  const double now = b.eval("owlView.now()").get<double>();
  EXPECT_NEAR(now, static_cast<double>(target), 2e6) << "clicked event at " << target;
  EXPECT_TRUE(b.wait_for("document.querySelector('#evlist .ev.current')"));

  // Screenshot for the README (D2E_VIEW_SCREENSHOT=path to keep it elsewhere).
  b.eval("owlView.seek(" + std::to_string(held_t) + ")");
  b.wait_for("document.querySelector('video').readyState >= 2 && !document.querySelector('video').seeking");
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  auto shot = b.call("Page.captureScreenshot", {{"format", "png"}});
  const char* keep = std::getenv("D2E_VIEW_SCREENSHOT");
  const fs::path png = keep ? fs::path(keep) : fs::path(D2E_BINARY_DIR) / "tests/view/owl-view.png";
  std::ofstream(png, std::ios::binary) << base64_decode(shot["data"].get<std::string>());
  EXPECT_GT(fs::file_size(png), 10000u);

  // The comparison view shows both tracks and the metrics.
  b.navigate(base + "#/cmp?gt=rec.mcap&pred=rec.pred.mcap");
  ASSERT_TRUE(b.wait_for("document.querySelector('#main').dataset.ready === 'cmp'"))
      << b.eval("document.body.innerText");
  EXPECT_TRUE(b.wait_for("document.querySelector('#metrics table')", 20))
      << b.eval("document.querySelector('#metrics').innerText");
  EXPECT_NE(b.eval("document.querySelector('#metrics').innerText").get<std::string>().find("keyboard"),
            std::string::npos);
  auto rows = b.eval("owlView.rows.map(r => r.label)");
  EXPECT_NE(std::find(rows.begin(), rows.end(), "keyboard"), rows.end()) << rows.dump();
  EXPECT_NE(std::find(rows.begin(), rows.end(), "pred keyboard"), rows.end()) << rows.dump();
  b.eval("owlView.seek(" + std::to_string(held_t) + ")");
  EXPECT_TRUE(b.wait_for("document.querySelector('#kbd .key.pred') || document.querySelector('#kbd .key.down')", 10));

  // Nothing went wrong in the page.
  b.call("Runtime.evaluate", {{"expression", "1"}});  // collect pending events
  EXPECT_TRUE(b.errors.empty()) << [&] {
    std::string s;
    for (auto& e : b.errors) s += e + "\n";
    return s;
  }();
}

// The training run view (issue 25 item 2): the nested diagnostics of metrics.jsonl (validation's accuracy
// per role, the action head's Pearson, the acts probe's shares) are metrics one can pick and plot.
TEST_F(ViewBrowser, RunViewPlotsNestedDiagnostics) {
  TempDir t;
  fs::create_directories(t.path / "root/run");
  {
    std::ofstream m(t.path / "root/run/metrics.jsonl");
    for (int s = 1; s <= 4; ++s)
      m << json{{"step", s}, {"loss", 5.0 - s}, {"accuracy_by_role", {{"key", 0.1 * s}}}}.dump() << "\n";
    for (int s : {2, 4}) {
      m << json{{"step", s},
                {"split", "val"},
                {"loss", 4.5 - s},
                {"accuracy_by_role", {{"key", 0.2 * s}, {"delta", 0.15 * s}}},
                {"motion_pearson", {0.3, 0.4}}}
               .dump()
        << "\n";
      m << json{{"step", s}, {"split", "acts_probe"}, {"acts_when_player_acted", 0.2 * s}}.dump() << "\n";
    }
  }
  RunningServer server(t.path / "root");
  Browser b(exe_, t.path / "profile");
  b.navigate("http://127.0.0.1:" + std::to_string(server.port) + "/#/run?path=run/metrics.jsonl");
  ASSERT_TRUE(b.wait_for("document.querySelector('#chart').dataset.points === '6'", 20))  // the loss, train + val
      << b.eval("document.querySelector('#main').innerText");
  auto pick = [&](const std::string& metric) {
    b.eval("(() => { const s = document.querySelector('#metric'); s.value = '" + metric +
           "'; s.dispatchEvent(new Event('change')); return s.value; })()");
  };
  for (const char* k :
       {"accuracy_by_role.key", "accuracy_by_role.delta", "motion_pearson[1]", "acts_when_player_acted"})
    EXPECT_TRUE(b.eval("!!document.querySelector('#metric option[value=\"" + std::string(k) + "\"]')").get<bool>())
        << k;
  pick("accuracy_by_role.key");
  EXPECT_TRUE(b.wait_for("document.querySelector('#chart').dataset.points === '6'", 10));
  EXPECT_EQ(b.eval("document.querySelector('#chart').dataset.series").get<std::string>(), "train val");
  pick("acts_when_player_acted");
  EXPECT_TRUE(b.wait_for("document.querySelector('#chart').dataset.points === '2'", 10));
  EXPECT_EQ(b.eval("document.querySelector('#chart').dataset.series").get<std::string>(), "acts_probe");
  b.call("Runtime.evaluate", {{"expression", "1"}});
  EXPECT_TRUE(b.errors.empty()) << (b.errors.empty() ? "" : b.errors.front());
}
