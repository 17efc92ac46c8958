// The viewer's first-hour defects (issue 27 item 4), each checked in a real headless Chromium
// against the real recordings (or, for the port, against the real owl program):
// - the pointer overlay lies on the picture (it was drawn against the stage's full height on a
//   canvas 36 px shorter), and the "pred keys" legend leaves the video's controls free;
// - the timeline opens on the recording at 0 s, the clock never reads "-0.000 s", and a zoomed-in
//   window following the playhead stays inside the recording;
// - the transcoded HEVC video lasts as long as its source (its last frame lasted the gap before it);
// - FSL frames are thumbnails when the recordings lie under PATH (media_root honoured);
// - an event dataset has a view of its own (its link gave raw {"error":"not a file"});
// - "compare with…" offers any .mcap under PATH, and a label file without actions is explained;
// - a second owl view on a port in use is refused.
#include "browser.hpp"
#include "media/video_reader.hpp"
#include "run_program.hpp"
#include "view_test_util.hpp"

#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <nlohmann/json.hpp>
#include <sys/socket.h>

#include <chrono>
#include <cmath>
#include <fstream>
#include <httplib.h>
#include <thread>
#include <unistd.h>

using namespace d2e;
using namespace d2e::view_test;
using d2e_test::run_owl;
using d2e_test::run_program;
using nlohmann::json;
namespace fs = std::filesystem;

namespace {

const fs::path kShots = fs::path(D2E_BINARY_DIR) / "tests/view";

std::string base_url(const RunningServer& s) { return "http://127.0.0.1:" + std::to_string(s.port) + "/"; }

void copy_recording(const std::string& name, const fs::path& dir, const std::string& as) {
  fs::create_directories(dir);
  fs::copy_file(owamcap_dir() / (name + ".mcap"), dir / (as + ".mcap"));
  fs::copy_file(owamcap_dir() / (name + ".mkv"), dir / (name + ".mkv"));
}

// Navigates, first clearing the page's "rendered" mark: a change of the hash alone renders the
// new view after the navigation command has returned.
void go(Browser& b, const std::string& url) {
  try {
    b.eval("document.querySelector('#main') && delete document.querySelector('#main').dataset.ready");
  } catch (const std::runtime_error&) {  // about:blank
  }
  b.navigate(url);
}

// Opens the recording (or comparison) view and waits for its video to show a frame.
void open_with_video(Browser& b, const std::string& url, const std::string& ready) {
  go(b, url);
  ASSERT_TRUE(b.wait_for("document.querySelector('#main').dataset.ready === '" + ready + "'"))
      << b.eval("document.body.innerText");
  ASSERT_TRUE(b.wait_for("document.querySelector('video').readyState >= 2", 60))
      << b.eval("document.querySelector('#status').innerText");
}

// Seeks and waits until the video is there and the page has drawn that time.
void seek_and_settle(Browser& b, int64_t t) {
  b.eval("owlView.seek(" + std::to_string(t) + ")");
  ASSERT_TRUE(
      b.wait_for("!document.querySelector('video').seeking && document.querySelector('video').readyState >= 2"));
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // a few redraws (every 50 ms)
}

std::string page_errors(Browser& b) {
  b.call("Runtime.evaluate", {{"expression", "1"}});  // collect pending events
  std::string s;
  for (auto& e : b.errors) s += e + "\n";
  return s;
}

// The pointer dot as the user sees it: the centroid of the overlay's opaque pixels in the dot's
// colours (#00c8ff, #ff3030 while a button is held), in CSS pixels from the video element's
// top-left corner, through the canvas's displayed size (a canvas whose pixels are stretched to
// another height shows the dot elsewhere than where it was drawn).
const char* kFindDot = R"JS((() => {
  const c = document.querySelector('#overlay'), v = document.querySelector('video');
  const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
  let n = 0, sx = 0, sy = 0;
  for (let i = 0; i < d.length; i += 4) {
    if (d[i + 3] !== 255) continue;
    if (!((d[i] === 0 && d[i + 1] === 200 && d[i + 2] === 255) || (d[i] === 255 && d[i + 1] === 48 && d[i + 2] === 48))) continue;
    const p = i / 4; sx += p % c.width; sy += Math.floor(p / c.width); n++;
  }
  const rc = c.getBoundingClientRect(), rv = v.getBoundingClientRect();
  return { n, x: n ? rc.left + (sx / n + 0.5) * rc.width / c.width - rv.left : -1,
           y: n ? rc.top + (sy / n + 0.5) * rc.height / c.height - rv.top : -1,
           W: rv.width, H: rv.height, vw: v.videoWidth, vh: v.videoHeight };
})())JS";

// Opaque-ish overlay pixels in a rectangle given in CSS pixels of the video element.
std::string painted_in(double x0, double y0, double x1, double y1) {
  return "(() => { const c = document.querySelector('#overlay'), v = document.querySelector('video');"
         "const rc = c.getBoundingClientRect(), rv = v.getBoundingClientRect();"
         "const sx = c.width / rc.width, sy = c.height / rc.height;"
         "const X0 = Math.max(0, Math.floor((rv.left + " +
         std::to_string(x0) + " - rc.left) * sx)), Y0 = Math.max(0, Math.floor((rv.top + " + std::to_string(y0) +
         " - rc.top) * sy));"
         "const X1 = Math.min(c.width, Math.ceil((rv.left + " +
         std::to_string(x1) + " - rc.left) * sx)), Y1 = Math.min(c.height, Math.ceil((rv.top + " + std::to_string(y1) +
         " - rc.top) * sy));"
         "if (X1 <= X0 || Y1 <= Y0) return 0;"
         "const d = c.getContext('2d').getImageData(X0, Y0, X1 - X0, Y1 - Y0).data; let n = 0;"
         "for (let i = 3; i < d.length; i += 4) if (d[i] > 32) n++; return n; })()";
}

}  // namespace

TEST_F(ViewBrowser, PointerOverlayLiesOnThePictureAndPredKeysLeaveTheControlsFree) {
  TempDir t;
  copy_recording("0.5.1", t.path / "root", "rec");
  write_pseudo_labels((t.path / "root/rec.mcap").string(), (t.path / "root/rec.pred.mcap").string());
  RunningServer server(t.path / "root");
  httplib::Client c("127.0.0.1", server.port);
  auto rec = json::parse(c.Get("/api/recording?path=rec.mcap")->body);
  auto mouse = json::parse(c.Get("/api/events?path=rec.mcap&topics=mouse&from=" + rec["t_begin"].dump() +
                                 "&to=" + std::to_string(rec["t_end"].get<int64_t>() + 1))
                               ->body)["events"];
  // The lowest pointer position (where a vertical error is largest) that stays put for 20 ms.
  int64_t at = -1, mx = 0, my = -1;
  for (size_t i = 0; i + 1 < mouse.size(); ++i) {
    const auto& d = mouse[i]["d"];
    if (!d.contains("x") || mouse[i + 1]["t"].get<int64_t>() - mouse[i]["t"].get<int64_t>() < 20'000'000) continue;
    if (d["y"].get<int64_t>() > my) {
      at = mouse[i]["t"].get<int64_t>() + 5'000'000;
      mx = d["x"];
      my = d["y"];
    }
  }
  ASSERT_GE(at, 0) << "no pointer position in the recording";

  Browser b(exe_, t.path / "profile");
  open_with_video(b, base_url(server) + "#/cmp?gt=rec.mcap&pred=rec.pred.mcap", "cmp");
  seek_and_settle(b, at);
  json dot = b.eval(kFindDot);
  screenshot(b, kShots / "owl-view-pointer.png");
  ASSERT_GT(dot["n"].get<int>(), 10) << "no pointer dot drawn at " << at << ": " << dot.dump();

  // Where the dot belongs: the picture is the video scaled to fit the element (object-fit:
  // contain), and the recording's pointer positions are desktop coordinates of a window capture
  // (the window rect's origin is the picture's top-left, source_shape its size in pixels).
  const double W = dot["W"], H = dot["H"], vw = dot["vw"], vh = dot["vh"];
  const double s = std::min(W / vw, H / vh), ox = (W - vw * s) / 2, oy = (H - vh * s) / 2;
  const auto win = rec["window"], src = rec["source"];
  ASSERT_GT(win[2].get<int>(), 0);
  const double ex = ox + (static_cast<double>(mx) - win[0].get<double>()) * vw / src[0].get<double>() * s;
  const double ey = oy + (static_cast<double>(my) - win[1].get<double>()) * vh / src[1].get<double>() * s;
  ASSERT_GT(ey, H * 0.6) << "the test wants a position low on the picture";
  EXPECT_NEAR(dot["x"].get<double>(), ex, 2.0) << dot.dump();
  EXPECT_NEAR(dot["y"].get<double>(), ey, 2.0) << dot.dump() << " (pointer " << mx << "," << my << ")";
  // The overlay covers the video element exactly.
  EXPECT_TRUE(b.eval("(() => { const a = document.querySelector('#overlay').getBoundingClientRect(), v = "
                     "document.querySelector('video').getBoundingClientRect(); return Math.abs(a.top - v.top) < 1 && "
                     "Math.abs(a.height - v.height) < 1 && Math.abs(a.width - v.width) < 1; })()") == true);

  // The predicted keys are listed beside the clock; nothing is painted over the video's
  // controls (the play button and the time, bottom left).
  int64_t pred_t = -1;
  auto pk = json::parse(c.Get("/api/events?path=rec.pred.mcap&topics=keyboard&from=" + rec["t_begin"].dump() +
                              "&to=" + std::to_string(rec["t_end"].get<int64_t>() + 1))
                            ->body)["events"];
  for (const auto& e : pk)
    if (e["d"]["event_type"] == "press") {
      pred_t = e["t"].get<int64_t>() + 10'000'000;
      break;
    }
  ASSERT_GE(pred_t, 0);
  seek_and_settle(b, pred_t);
  EXPECT_TRUE(b.wait_for("/^pred keys: \\S/.test(document.querySelector('#pred-keys').textContent)", 5))
      << b.eval("document.querySelector('#pred-keys').textContent");
  EXPECT_EQ(b.eval(painted_in(0, H - 40, 220, H)).get<int>(), 0) << "the overlay paints over the video's controls";
  screenshot(b, kShots / "owl-view-pred-keys.png");
  // The legend is outside the video.
  EXPECT_TRUE(b.eval("document.querySelector('#pred-keys').getBoundingClientRect().top >= "
                     "document.querySelector('video').getBoundingClientRect().bottom") == true);
  EXPECT_EQ(page_errors(b), "");
}

TEST_F(ViewBrowser, TimelineStartsAtZeroAndStaysInsideTheRecording) {
  TempDir t;
  copy_recording("0.4.2", t.path / "root", "rec");
  RunningServer server(t.path / "root");
  Browser b(exe_, t.path / "profile");
  open_with_video(b, base_url(server) + "#/rec?path=rec.mcap", "rec");
  const json rec = b.eval("({ b: owlView.rec.t_begin, e: owlView.rec.t_end })");
  const double t0 = rec["b"], t1 = rec["e"];
  ASSERT_LT(t0, 0) << "the test wants a recording whose events start before its first frame";

  // It opens on the whole recording, labelled from 0 s; the clock reads no negative time.
  b.eval("owlView.timeline.draw()");
  json tl = b.eval("({ a: owlView.timeline.a, b: owlView.timeline.b, ticks: owlView.timeline.ticks })");
  EXPECT_NEAR(tl["a"].get<double>(), t0, 1);
  EXPECT_NEAR(tl["b"].get<double>(), t1, 1);
  ASSERT_FALSE(tl["ticks"].empty());
  EXPECT_EQ(tl["ticks"][0]["label"], "0.000 s") << tl["ticks"].dump();
  for (const auto& k : tl["ticks"]) EXPECT_NE(k["label"].get<std::string>()[0], '-') << tl["ticks"].dump();
  // At the start the clock reads the time of the first frame since the first event, never a
  // negative one; times within half a millisecond of 0 read "0.000 s", not "-0.000 s".
  seek_and_settle(b, static_cast<int64_t>(t0));
  const std::string clock = b.eval("document.querySelector('#clock').textContent");
  EXPECT_TRUE(clock[0] >= '0' && clock[0] <= '9') << clock;
  EXPECT_EQ(b.eval("fmtSec(-1e5)"), "0.000 s");
  EXPECT_EQ(b.eval("fmtSec(-2e6)"), "-0.002 s");

  // Zoomed in (the wheel, over the timeline), then seeking near the end: the window follows the
  // playhead and ends at the recording's end, not past it; and back at the start, not before it.
  for (int i = 0; i < 6; ++i)
    b.eval(
        "document.querySelector('#timeline').dispatchEvent(new WheelEvent('wheel', { deltaY: -100, clientX: "
        "document.querySelector('#timeline').getBoundingClientRect().left + 400, bubbles: true, cancelable: true }))");
  tl = b.eval("({ a: owlView.timeline.a, b: owlView.timeline.b })");
  const double span = tl["b"].get<double>() - tl["a"].get<double>();
  ASSERT_LT(span, (t1 - t0) / 2) << tl.dump();
  for (double at : {t1 - 0.05e9, t1, t0 + 0.01e9, t0}) {
    seek_and_settle(b, static_cast<int64_t>(at));
    tl = b.eval("({ a: owlView.timeline.a, b: owlView.timeline.b, now: owlView.timeline.now })");
    EXPECT_GE(tl["a"].get<double>(), t0 - 1) << "at " << at << ": " << tl.dump();
    EXPECT_LE(tl["b"].get<double>(), t1 + 1) << "at " << at << ": " << tl.dump();
    EXPECT_NEAR(tl["b"].get<double>() - tl["a"].get<double>(), span, 1) << tl.dump();
    EXPECT_GE(tl["now"].get<double>(), tl["a"].get<double>()) << tl.dump();
    EXPECT_LE(tl["now"].get<double>(), tl["b"].get<double>()) << tl.dump();
  }
  EXPECT_EQ(page_errors(b), "");
}

TEST_F(ViewBrowser, TranscodedVideoLastsAsLongAsItsSource) {
  TempDir t;
  copy_recording("0.5.1", t.path / "root", "a");
  copy_recording("0.4.2", t.path / "root", "b");
  RunningServer server(t.path / "root");
  Browser b(exe_, t.path / "profile");
  for (const auto& [rec, video] : {std::pair{"a.mcap", "0.5.1.mkv"}, std::pair{"b.mcap", "0.4.2.mkv"}}) {
    media::VideoReader r((owamcap_dir() / video).string());
    const double source_s = static_cast<double>(r.info().end_ns - r.info().begin_ns) / 1e9;
    open_with_video(b, base_url(server) + "#/rec?path=" + rec, "rec");
    ASSERT_TRUE(b.wait_for("document.querySelector('#status').textContent.includes('transcoded')"))
        << b.eval("document.querySelector('#status').textContent");
    ASSERT_TRUE(b.wait_for("isFinite(document.querySelector('video').duration)"));
    // Frames of 1/60 s: the last one lasts one frame, not the pause before it (0.5.1.mkv showed
    // 12.8 s for its 7.46 s).
    EXPECT_NEAR(b.eval("document.querySelector('video').duration").get<double>(), source_s, 0.05) << video;
  }
  EXPECT_EQ(page_errors(b), "");
}

TEST_F(ViewBrowser, FslFramesAreThumbnailsWhenTheRecordingsAreUnderPath) {
  // The recording in PATH/recs, the datasets in PATH/data: the episode path (0.5.1.mcap) is
  // relative to media_root (PATH/recs), not to the FSL folder.
  TempDir t;
  copy_recording("0.5.1", t.path / "root/recs", "0.5.1");
  const std::string d = (t.path / "root/data").string();
  ASSERT_EQ(run_owl("data events " + (t.path / "root/recs/0.5.1.mcap").string() + " -o " + d +
                    "/ev --intervals all --mouse-from-absolute")
                .rc,
            0);
  auto r = run_owl("data fsl " + d + "/ev -o " + d + "/fsl --seq-len 1024");
  ASSERT_EQ(r.rc, 0) << r.out;
  RunningServer server(t.path / "root");
  Browser b(exe_, t.path / "profile");
  go(b, base_url(server) + "#/fsl?path=data/fsl&seq=0");
  ASSERT_TRUE(b.wait_for("document.querySelector('#main').dataset.ready === 'fsl'"))
      << b.eval("document.body.innerText");
  const int frames = b.eval("document.querySelectorAll('#tokens img.frame').length").get<int>();
  EXPECT_GT(frames, 0);
  EXPECT_EQ(b.eval("document.querySelectorAll('#tokens .tok.img').length").get<int>(), 0)
      << b.eval("[...document.querySelectorAll('#tokens .tok.img')].map(e => e.title).join('\\n')");
  EXPECT_FALSE(b.eval("!!document.querySelector('#fsl-missing')").get<bool>());
  // ... and they load (JPEGs of the frames).
  EXPECT_TRUE(
      b.wait_for("[...document.querySelectorAll('#tokens img.frame')].every(i => i.complete && i.naturalWidth "
                 "== 160)",
                 30))
      << b.eval("[...document.querySelectorAll('#tokens img.frame')].map(i => i.naturalWidth).join(',')");
  screenshot(b, kShots / "owl-view-fsl.png");

  // A dataset whose recordings are not served says why its frames have no thumbnail.
  TempDir t2;
  fs::create_directories(t2.path / "root");
  fs::copy(d + "/fsl", t2.path / "root/fsl");
  fs::remove_all(t.path / "root/recs");
  RunningServer s2(t2.path / "root");
  go(b, base_url(s2) + "#/fsl?path=fsl&seq=0");
  ASSERT_TRUE(b.wait_for("document.querySelector('#main').dataset.ready === 'fsl'"));
  EXPECT_GT(b.eval("document.querySelectorAll('#tokens .tok.img').length").get<int>(), 0);
  EXPECT_NE(b.eval("document.querySelector('#fsl-missing').textContent").get<std::string>().find("0.5.1.mkv"),
            std::string::npos)
      << b.eval("document.querySelector('#fsl-missing').textContent");
  EXPECT_EQ(page_errors(b), "");
}

TEST_F(ViewBrowser, EventDatasetLinkOpensItsView) {
  TempDir t;
  copy_recording("0.5.1", t.path / "root/recs", "0.5.1");
  auto r = run_owl("data events " + (t.path / "root/recs").string() + " -o " + (t.path / "root/ev").string());
  ASSERT_EQ(r.rc, 0) << r.out;
  RunningServer server(t.path / "root");
  Browser b(exe_, t.path / "profile");
  go(b, base_url(server) + "#/dir?path=");
  ASSERT_TRUE(b.wait_for("document.querySelector('#main').dataset.ready === 'dir'"));
  ASSERT_TRUE(b.eval("!!document.querySelector('tr.entry[data-kind=events] a')").get<bool>())
      << b.eval("document.body.innerText");
  b.eval("document.querySelector('tr.entry[data-kind=events] a').click()");
  ASSERT_TRUE(b.wait_for("document.querySelector('#main').dataset.ready === 'events'"))
      << b.eval("location.href") << ": " << b.eval("document.body.innerText");
  EXPECT_EQ(b.eval("document.body.innerText.includes('not a file')").get<bool>(), false);
  // Its episode links to the recording view of the recording it came from.
  ASSERT_EQ(b.eval("document.querySelectorAll('#episodes tr.episode').length").get<int>(), 1);
  EXPECT_EQ(b.eval("document.querySelector('#episodes tr.episode a').getAttribute('href')"),
            "#/rec?path=recs%2F0.5.1.mcap");
  screenshot(b, kShots / "owl-view-events.png");
  b.eval("document.querySelector('#episodes tr.episode a').click()");
  EXPECT_TRUE(b.wait_for("document.querySelector('#main').dataset.ready === 'rec'"))
      << b.eval("document.body.innerText");
  EXPECT_EQ(page_errors(b), "");
}

TEST_F(ViewBrowser, CompareWithALabelFileAnywhereUnderPathAndEmptyPredictionsExplained) {
  // The recording and its labels in different folders: the directory view offers no comparison
  // form there (one recording per folder); the recording view's "compare with…" does.
  TempDir t;
  copy_recording("0.5.1", t.path / "root/game", "rec");
  fs::create_directories(t.path / "root/labels/run1");
  write_pseudo_labels((t.path / "root/game/rec.mcap").string(), (t.path / "root/labels/run1/pred.mcap").string());
  auto r = run_owl("idm baseline noop " + (t.path / "root/game/rec.mcap").string() + " -o " +
                   (t.path / "root/labels/noop.mcap").string());
  ASSERT_EQ(r.rc, 0) << r.out;
  RunningServer server(t.path / "root");
  Browser b(exe_, t.path / "profile");
  go(b, base_url(server) + "#/rec?path=game%2Frec.mcap");
  ASSERT_TRUE(b.wait_for("document.querySelector('#main').dataset.ready === 'rec'"));
  ASSERT_TRUE(b.wait_for("document.querySelectorAll('#compare-with option').length >= 3"))
      << b.eval("document.querySelector('#compare-with').innerText");
  const json options = b.eval("[...document.querySelectorAll('#compare-with option')].map(o => o.value)");
  EXPECT_NE(std::find(options.begin(), options.end(), "labels/run1/pred.mcap"), options.end()) << options.dump();
  EXPECT_NE(std::find(options.begin(), options.end(), "labels/noop.mcap"), options.end()) << options.dump();
  EXPECT_EQ(std::find(options.begin(), options.end(), "game/rec.mcap"), options.end()) << options.dump();

  b.eval(
      "(() => { const s = document.querySelector('#compare-with'); s.value = 'labels/run1/pred.mcap'; "
      "s.dispatchEvent(new Event('change')); })()");
  ASSERT_TRUE(b.wait_for("document.querySelector('#main').dataset.ready === 'cmp'"))
      << b.eval("document.body.innerText");
  EXPECT_TRUE(b.wait_for("document.querySelector('#metrics table')", 20))
      << b.eval("document.querySelector('#metrics').innerText");
  EXPECT_FALSE(b.eval("!!document.querySelector('#pred-note')").get<bool>());

  // A label file with no actions: the page says why the pred rows are empty.
  go(b, base_url(server) + "#/cmp?gt=game%2Frec.mcap&pred=labels%2Fnoop.mcap");
  ASSERT_TRUE(b.wait_for("document.querySelector('#main').dataset.ready === 'cmp'"));
  ASSERT_TRUE(b.eval("!!document.querySelector('#pred-note')").get<bool>()) << b.eval("document.body.innerText");
  const std::string note = b.eval("document.querySelector('#pred-note').textContent");
  EXPECT_NE(note.find("no keyboard or mouse events"), std::string::npos) << note;
  EXPECT_NE(note.find("labels/noop.mcap"), std::string::npos) << note;
  screenshot(b, kShots / "owl-view-noop.png");
  EXPECT_EQ(page_errors(b), "");
}

TEST(ViewProgram, SecondViewOnAPortInUseIsRefused) {
  // A free port: bind 0, read it, close (the first owl view takes it at once).
  int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
  socklen_t len = sizeof a;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  const int port = ntohs(a.sin_port);
  ::close(fd);

  TempDir t;
  const std::string view = d2e_test::owl_program() + " view " + owamcap_dir().string() + " --port " +
                           std::to_string(port);
  const std::string log = (t.path / "first.log").string();
  auto first = run_program(view + " >" + log + " 2>&1 & echo $!");
  const std::string pid = first.out.substr(0, first.out.find('\n'));
  ASSERT_FALSE(pid.empty());
  bool up = false;
  for (int i = 0; i < 100 && !up; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    std::ifstream f(log);
    up = std::string(std::istreambuf_iterator<char>(f), {}).find("serving") != std::string::npos;
  }
  ASSERT_TRUE(up) << "the first owl view did not start";

  auto second = run_program("timeout 10 " + view + " 2>&1");
  EXPECT_EQ(second.rc, 1) << second.out;
  EXPECT_NE(second.out.find("127.0.0.1:" + std::to_string(port)), std::string::npos) << second.out;
  EXPECT_NE(second.out.find("in use"), std::string::npos) << second.out;
  EXPECT_EQ(second.out.find("serving"), std::string::npos) << second.out;

  // The first one still answers every request (none goes to a second listener).
  httplib::Client c("127.0.0.1", port);
  for (int i = 0; i < 20; ++i) {
    auto res = c.Get("/api/config");
    ASSERT_TRUE(res);
    EXPECT_EQ(res->status, 200);
  }
  run_program("kill " + pid);
}

TEST(ViewProgram, TwoServersCannotShareAPort) {
  TempDir t;
  d2e::view::ServerOptions o;
  o.root = owamcap_dir();
  o.port = 0;
  d2e::view::Server first(o);
  o.port = first.bind();
  d2e::view::Server second(o);
  try {
    second.bind();
    FAIL() << "a second server listened on port " << o.port;
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("127.0.0.1:" + std::to_string(o.port)), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("in use"), std::string::npos) << e.what();
  }
}
