// The IDM baselines (idm/baseline.hpp, `owl idm baseline noop|motion`): phase correlation finds a
// known shift, in memory and in a real H.264 video panned over a texture (written with d2e's
// VideoWriter); the fit recovers a known linear mouse/shift relation and its lag; the outputs pass
// `owl mcap doctor` and are scored by `owl idm eval`; bad inputs are clear errors.
#include "idm/baseline.hpp"

#include "idm_test_util.hpp"
#include "media/video_writer.hpp"
#include "owa/reader.hpp"
#include "run_program.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <fstream>
#include <random>

using namespace d2e;
using idm_test::McapBuilder;
using idm_test::TempDir;
namespace fs = std::filesystem;

namespace {

// A smooth random gray texture (w x h), seeded.
std::vector<double> texture(int w, int h, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0, 255);
  std::vector<double> a(static_cast<size_t>(w) * h), b(a.size());
  for (auto& v : a) v = u(rng);
  for (int pass = 0; pass < 2; ++pass) {  // two 3x3 box blurs: structure at a few pixels
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        double s = 0;
        int c = 0;
        for (int dy = -1; dy <= 1; ++dy)
          for (int dx = -1; dx <= 1; ++dx) {
            const int xx = x + dx, yy = y + dy;
            if (xx < 0 || yy < 0 || xx >= w || yy >= h) continue;
            s += a[static_cast<size_t>(yy) * w + xx], ++c;
          }
        b[static_cast<size_t>(y) * w + x] = s / c;
      }
    std::swap(a, b);
  }
  for (auto& v : a) v = std::clamp((v - 127.5) * 4 + 127.5, 0.0, 255.0);  // contrast back
  return a;
}

// A 20 fps video of a 320x240 window panned over a large texture: between frame k-1 and k the
// picture's content moves by shifts[k-1] (source pixels); with `hud`, the rows from hud * height down
// show a still picture (a game's status bar). Returns the pts of every frame.
constexpr int kW = 320, kH = 240;
std::vector<int64_t> pan_video(const std::string& path, const std::vector<std::pair<int, int>>& shifts,
                               double hud = 1.0) {
  const int TW = 1400, TH = 1000;
  auto tex = texture(TW, TH, 7);
  media::VideoWriterOptions o;
  o.fps_num = 20, o.crf = 12, o.preset = "ultrafast", o.keyint = 20;
  media::VideoWriter w(path, kW, kH, media::InputPixels::BGR24, o);
  int ox = (TW - kW) / 2, oy = (TH - kH) / 2;
  std::vector<int64_t> pts;
  std::vector<uint8_t> px(static_cast<size_t>(kW) * kH * 3);
  for (size_t k = 0; k <= shifts.size(); ++k) {
    if (k > 0) ox -= shifts[k - 1].first, oy -= shifts[k - 1].second;  // content moves opposite to the window
    if (ox < 0 || oy < 0 || ox + kW > TW || oy + kH > TH) throw std::runtime_error("pan leaves the texture");
    for (int y = 0; y < kH; ++y)
      for (int x = 0; x < kW; ++x) {
        const bool still = y >= hud * kH;
        const auto v = static_cast<uint8_t>(still ? tex[static_cast<size_t>(y) * TW + x]
                                                  : tex[static_cast<size_t>(y + oy) * TW + (x + ox)]);
        auto* p = &px[(static_cast<size_t>(y) * kW + x) * 3];
        p[0] = v, p[1] = static_cast<uint8_t>(255 - v), p[2] = v;
      }
    pts.push_back(w.write(px.data()));
  }
  w.finish();
  return pts;
}

// A recording of that video: screens at log = T0 + pts, and for each interval k (frames k-1 -> k) one
// mouse/raw move (ax * sx + bx, ay * sy + by) at 20 ms after frame k-1, `lag_ms` earlier.
constexpr int64_t T0 = 1'700'000'000'000'000'000;
void pan_recording(const std::string& mcap, const std::string& video_name, const std::vector<int64_t>& pts,
                   const std::vector<std::pair<int, int>>& shifts, double ax, double bx, double ay, double by,
                   int lag_ms, bool with_mouse = true) {
  McapBuilder b(mcap);
  struct Ev {
    int64_t t;
    int kind;
    int64_t a, c;
  };
  std::vector<Ev> ev;
  for (auto p : pts) ev.push_back({T0 + p, 0, p, 0});
  if (with_mouse)
    for (size_t k = 0; k < shifts.size(); ++k) {
      const int64_t gx = std::llround(ax * shifts[k].first + bx), gy = std::llround(ay * shifts[k].second + by);
      if (gx || gy) ev.push_back({T0 + pts[k] + 20 * idm_test::ms - lag_ms * idm_test::ms, 1, gx, gy});
    }
  std::stable_sort(ev.begin(), ev.end(), [](auto& x, auto& y) { return x.t < y.t; });
  for (auto& e : ev) {
    if (e.kind == 0) b.screen(e.t, e.a, video_name);
    else b.mouse(e.t, e.a, e.c);
  }
  b.w.close();
}

std::vector<std::pair<int, int>> random_shifts(size_t n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> dx(-8, 8), dy(-5, 5);
  std::vector<std::pair<int, int>> s(n);
  for (auto& v : s) v = {dx(rng), dy(rng)};
  return s;
}

nlohmann::json json_of(const std::string& text) {
  auto p = text.find('{');
  return nlohmann::json::parse(text.substr(p, text.rfind('}') - p + 1));
}

}  // namespace

TEST(IdmBaseline, PhaseCorrelationFindsACircularShift) {
  const int n = 64;
  auto tex = texture(n, n, 3);
  std::vector<double> moved(tex.size());
  const int sx = 5, sy = -3;
  for (int y = 0; y < n; ++y)
    for (int x = 0; x < n; ++x)
      moved[static_cast<size_t>(y) * n + x] = tex[static_cast<size_t>((y - sy + n) % n) * n + (x - sx + n) % n];
  idm::PhaseCorrelator pc(n);
  auto s = pc.shift(pc.prepare_gray(tex.data()), pc.prepare_gray(moved.data()));
  ASSERT_TRUE(s.valid);
  EXPECT_NEAR(s.dx, sx, 0.3);
  EXPECT_NEAR(s.dy, sy, 0.3);
  EXPECT_GT(s.peak, 0.3);
  // a flat frame has nothing to correlate
  std::vector<double> flat(tex.size(), 40.0);
  EXPECT_TRUE(pc.prepare_gray(flat.data()).empty());
  EXPECT_FALSE(pc.shift(pc.prepare_gray(flat.data()), pc.prepare_gray(tex.data())).valid);
  EXPECT_THROW(idm::PhaseCorrelator(100), std::invalid_argument);
}

TEST(IdmBaseline, ShiftOfARealPannedVideo) {
  TempDir dir;
  const auto video = dir.file("pan.mkv");
  std::vector<std::pair<int, int>> shifts(19, {6, -3});  // 20 frames, 1 s, content moves right and up
  pan_video(video, shifts);
  idm::MotionSettings st;
  auto in = idm::open_input(video, st.size, {});
  ASSERT_EQ(in.screens.size(), 20u);
  auto est = idm::estimate_shifts(in, st);
  ASSERT_EQ(est.size(), 19u);
  for (auto& s : est) {
    SCOPED_TRACE(s.index);
    ASSERT_TRUE(s.valid);
    EXPECT_NEAR(s.sx, 6, 1.0);
    EXPECT_NEAR(s.sy, -3, 1.0);
  }
  // parts of the frame see the same motion
  auto in2 = idm::open_input(video, st.size, {});
  auto regions = idm::default_fit_regions();
  auto per_region = idm::estimate_shifts(in2, st.size, regions);
  ASSERT_EQ(per_region.size(), regions.size());
  for (size_t k = 0; k < regions.size(); ++k)
    for (auto& s : per_region[k]) {
      SCOPED_TRACE(regions[k].text());
      EXPECT_NEAR(s.sx, 6, 1.0);
      EXPECT_NEAR(s.sy, -3, 1.0);
    }
}

TEST(IdmBaseline, FitRecoversALinearMouseModelAndItsLag) {
  TempDir dir;
  auto shifts = random_shifts(59, 11);
  const auto pts = pan_video(dir.file("rec.mkv"), shifts);
  // the mouse moves opposite to the picture, as in mouse-look games; the picture shows it 100 ms late
  pan_recording(dir.file("rec.mcap"), "rec.mkv", pts, shifts, -2.0, 1.0, -3.0, 0.0, 100);
  auto p = idm::fit_motion(std::vector<std::string>{dir.file("rec.mcap")}, idm::MotionSettings{});
  EXPECT_NEAR(p.a_x, -2.0, 0.2);
  EXPECT_NEAR(p.b_x, 1.0, 1.0);
  EXPECT_NEAR(p.a_y, -3.0, 0.3);
  EXPECT_NEAR(p.b_y, 0.0, 1.0);
  EXPECT_EQ(p.lag_ms, 100);
  ASSERT_TRUE(p.fit && p.fit->pearson_x && p.fit->pearson_y);
  EXPECT_LT(*p.fit->pearson_x, -0.95);
  EXPECT_LT(*p.fit->pearson_y, -0.95);
  EXPECT_EQ(p.fit->intervals, 59u);
  // JSON round trip
  p.save(dir.file("p.json"));
  auto q = idm::MotionParams::load(dir.file("p.json"));
  EXPECT_DOUBLE_EQ(q.a_x, p.a_x);
  EXPECT_DOUBLE_EQ(q.b_y, p.b_y);
  EXPECT_EQ(q.lag_ms, 100);
  EXPECT_EQ(q.settings.size, p.settings.size);

  // predictions: each interval's move back, split over its screen steps, at the GT's time
  auto in = idm::open_input(dir.file("rec.mcap"), p.settings.size, {});
  auto out = idm::predict_motion(in, idm::estimate_shifts(in, p.settings), p);
  int64_t sum_gt = 0, sum_pred = 0;
  for (auto& s : shifts) sum_gt += std::llabs(std::llround(-2.0 * s.first + 1.0));
  for (auto& e : out.actions) sum_pred += std::abs(e.dx);
  EXPECT_NEAR(static_cast<double>(sum_pred), static_cast<double>(sum_gt), 0.15 * static_cast<double>(sum_gt));
  EXPECT_EQ(out.screens.size(), 60u);
}

TEST(IdmBaseline, FitChoosesTheRegionWithoutTheStillStatusBar) {
  TempDir dir;
  auto shifts = random_shifts(59, 13);
  const auto pts = pan_video(dir.file("hud.mkv"), shifts, 0.55);  // the lower 45 % never moves
  pan_recording(dir.file("hud.mcap"), "hud.mkv", pts, shifts, -2.0, 0.0, -2.0, 0.0, 0);
  const std::vector<std::string> rec{dir.file("hud.mcap")};
  auto whole = idm::fit_motion(rec, idm::MotionSettings{});
  auto best = idm::fit_motion(rec, idm::MotionSettings{}, {}, false, idm::default_fit_regions());
  EXPECT_LE(best.settings.region.y1, 0.6) << best.settings.region.text();
  ASSERT_TRUE(best.fit && best.fit->predicted_pearson_x && best.fit->regions.size() == 4);
  EXPECT_GT(*best.fit->predicted_pearson_x, 0.95);
  EXPECT_NEAR(best.a_x, -2.0, 0.2);
  // the whole frame is worse (the still part pulls the correlation peak to zero shift)
  ASSERT_TRUE(whole.fit && whole.fit->predicted_pearson_x);
  EXPECT_LT(*whole.fit->predicted_pearson_x, *best.fit->predicted_pearson_x);
  // the region is kept in the parameters
  best.save(dir.file("p.json"));
  EXPECT_EQ(idm::MotionParams::load(dir.file("p.json")).settings.region, best.settings.region);
  EXPECT_THROW(idm::MotionRegion::parse("0,0,2,1"), std::invalid_argument);
  EXPECT_THROW(idm::MotionRegion::parse("0,0,1"), std::invalid_argument);
  EXPECT_EQ(idm::MotionRegion::parse("0,0,1,0.6").text(), "0,0,1,0.6");
}

TEST(IdmBaseline, CommandsWriteWhatEvalScores) {
  TempDir dir;
  auto shifts = random_shifts(59, 5);
  const auto pts = pan_video(dir.file("rec.mkv"), shifts);
  pan_recording(dir.file("rec.mcap"), "rec.mkv", pts, shifts, -2.0, 0.0, -2.0, 0.0, 0);
  const std::string d = "'" + dir.path.string() + "/";

  // motion: fit and predict in one call
  auto r = d2e_test::run_owl("idm baseline motion " + d + "rec.mcap' -o " + d + "pred.mcap' --fit " + d +
                             "rec.mcap' --save-params " + d + "p.json' -q");
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("lag 0 ms"), std::string::npos) << r.out;
  auto p = idm::MotionParams::load(dir.file("p.json"));
  EXPECT_NEAR(p.a_x, -2.0, 0.2);
  r = d2e_test::run_owl("mcap doctor " + d + "pred.mcap'");
  EXPECT_EQ(r.rc, 0) << r.out;
  r = d2e_test::run_owl("idm eval " + d + "rec.mcap' " + d + "pred.mcap' --json");
  ASSERT_EQ(r.rc, 0) << r.out;
  auto m = json_of(r.out)["mouse_move"];
  ASSERT_TRUE(m["pearson_x"].is_number()) << r.out;
  EXPECT_GT(m["pearson_x"].get<double>(), 0.9) << r.out;
  EXPECT_GT(m["pearson_y"].get<double>(), 0.9) << r.out;
  EXPECT_LT(m["scale_ratio_x"].get<double>(), 1.3) << r.out;

  // motion with saved parameters, on the bare video, into a directory (owl idm label's layout)
  r = d2e_test::run_owl("idm baseline motion " + d + "rec.mkv' -o " + d + "out' --params " + d + "p.json' -q");
  ASSERT_EQ(r.rc, 0) << r.out;
  ASSERT_TRUE(fs::exists(dir.path / "out" / "rec.mcap"));
  r = d2e_test::run_owl("idm eval " + d + "rec.mcap' " + d + "out/rec.mcap' --json");
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_GT(json_of(r.out)["mouse_move"]["pearson_x"].get<double>(), 0.9) << r.out;

  // noop: only the screens
  r = d2e_test::run_owl("idm baseline noop " + d + "rec.mcap' -o " + d + "noop.mcap' -q");
  ASSERT_EQ(r.rc, 0) << r.out;
  {
    owa::Reader rd(dir.file("noop.mcap"));
    auto cur = rd.messages(owa::ReadFilter{});
    owa::McapMessage msg;
    size_t screens = 0, other = 0;
    while (cur.next(msg)) (msg.topic == "screen" ? screens : other)++;
    EXPECT_EQ(screens, 60u);
    EXPECT_EQ(other, 0u);
    bool meta = false;
    for (auto& md : rd.metadata())
      if (md.name == "d2e/idm_label") meta = md.metadata.at("baseline") == "noop";
    EXPECT_TRUE(meta);
  }
  r = d2e_test::run_owl("mcap doctor " + d + "noop.mcap'");
  EXPECT_EQ(r.rc, 0) << r.out;
  r = d2e_test::run_owl("idm eval " + d + "rec.mcap' " + d + "noop.mcap' --json");
  ASSERT_EQ(r.rc, 0) << r.out;
  m = json_of(r.out)["mouse_move"];
  EXPECT_TRUE(m["pearson_x"].is_null()) << r.out;  // a constant prediction has no correlation
  EXPECT_GT(m["sample_count"].get<int>(), 0) << r.out;

  // --max-duration as label: the first half second only
  r = d2e_test::run_owl("idm baseline noop " + d + "rec.mkv' -o " + d + "short.mcap' --max-duration 0.5 -q");
  ASSERT_EQ(r.rc, 0) << r.out;
  owa::Reader rs(dir.file("short.mcap"));
  EXPECT_EQ(rs.message_count(), 10u);
}

TEST(IdmBaseline, BadInputIsAClearError) {
  TempDir dir;
  auto shifts = random_shifts(19, 2);
  const auto pts = pan_video(dir.file("rec.mkv"), shifts);
  pan_recording(dir.file("nomouse.mcap"), "rec.mkv", pts, shifts, 0, 0, 0, 0, 0, false);
  std::ofstream(dir.file("zero.mkv"));  // no frames at all
  std::ofstream(dir.file("bad.json")) << "{\"d2e_idm_baseline\": \"motion\", \"a_x\": \"fast\"}";
  const std::string d = "'" + dir.path.string() + "/";
  auto expect = [&](const std::string& args, int rc, const std::string& needle) {
    SCOPED_TRACE(args);
    auto r = d2e_test::run_owl(args);
    EXPECT_EQ(r.rc, rc) << r.out;
    EXPECT_NE(r.out.find(needle), std::string::npos) << r.out;
  };
  expect("idm baseline noop /no/such/dir/x.mkv -o " + d + "o.mcap'", 1, "/no/such/dir/x.mkv");
  expect("idm baseline noop " + d + "zero.mkv' -o " + d + "o.mcap'", 1, "zero.mkv: cannot read as a video");
  expect("idm baseline motion " + d + "rec.mkv' -o " + d + "o.mcap' --fit " + d + "nomouse.mcap'", 1,
         "nomouse.mcap: no mouse/raw movement events");
  expect("idm baseline motion " + d + "rec.mkv' -o " + d + "o.mcap' --fit /no/such/dir/t.mcap", 1,
         "/no/such/dir/t.mcap");
  expect("idm baseline motion " + d + "rec.mkv' -o " + d + "o.mcap' --params " + d + "bad.json'", 1,
         "bad.json: motion parameters: 'a_x' must be a finite number");
  expect("idm baseline motion " + d + "rec.mkv' -o " + d + "o.mcap'", 2, "--fit");
  expect("idm baseline motion " + d + "rec.mkv' -o " + d + "o.mcap' --params a.json --fit b.mcap", 2, "excludes");
  expect("idm baseline motion " + d + "rec.mkv' -o " + d + "o.mcap' --params a.json --size 100", 2, "power of two");
  expect("idm baseline motion " + d + "rec.mkv' --params a.json", 2, "-o");
  expect("idm baseline motion " + d + "rec.mkv' -o " + d + "o.mcap' --params a.json --region 0,0,2,1", 2, "--region");
  expect("idm baseline", 2, "");
  expect("idm baseline noop", 2, "INPUT");
  EXPECT_FALSE(fs::exists(dir.path / "o.mcap"));
}

// Issue 28 item 3: --save-params (or an output) that names an input, a --fit recording or the --params file is
// refused before any work, and the file is left as it was.
TEST(IdmBaseline, NeverWritesOverWhatItReads) {
  TempDir dir;
  auto shifts = random_shifts(19, 2);
  const auto pts = pan_video(dir.file("rec.mkv"), shifts);
  pan_recording(dir.file("rec.mcap"), "rec.mkv", pts, shifts, -2.0, 0.0, -2.0, 0.0, 0);
  const std::string d = "'" + dir.path.string() + "/";
  auto r = d2e_test::run_owl("idm baseline motion --fit " + d + "rec.mcap' --save-params " + d + "p.json' -q");
  ASSERT_EQ(r.rc, 0) << r.out;
  auto bytes = [](const std::string& p) {
    std::ifstream f(p, std::ios::binary);
    return std::string((std::istreambuf_iterator<char>(f)), {});
  };
  const std::string rec = bytes(dir.file("rec.mcap")), params = bytes(dir.file("p.json"));
  for (const std::string& args : {
           "rec.mcap' -o " + d + "out.mcap' --params " + d + "p.json' --save-params " + d + "rec.mcap'",
           "rec.mcap' -o " + d + "out.mcap' --params " + d + "p.json' --save-params " + d + "./p.json'",
           "rec.mkv' -o " + d + "rec.mcap' --fit " + d + "rec.mcap'",
       }) {
    r = d2e_test::run_owl("idm baseline motion " + d + args + " -q");
    EXPECT_EQ(r.rc, 1) << args << ": " << r.out;
    EXPECT_NE(r.out.find("is the same file as the input"), std::string::npos) << r.out;
  }
  EXPECT_TRUE(bytes(dir.file("rec.mcap")) == rec);
  EXPECT_TRUE(bytes(dir.file("p.json")) == params);
  EXPECT_FALSE(fs::exists(dir.path / "out.mcap"));
}
