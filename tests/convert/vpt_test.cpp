// owl convert vpt's library: fixture episodes in VPT's format converted and read back.
#include "convert/vpt.hpp"

#include "convert/errors.hpp"
#include "fixtures.hpp"
#include "media/probe.hpp"
#include "read_back.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>

using namespace d2e;
using namespace d2e::convert_test;
namespace fs = std::filesystem;

namespace {

std::set<int64_t> mapped(const std::vector<std::string>& keys, convert::VptKeys set) {
  std::set<int64_t> out;
  for (const auto& k : keys)
    if (auto vk = convert::vpt_key_vk(k, set)) out.insert(*vk);
  return out;
}

std::set<int> buttons_of(const std::vector<int>& b) { return {b.begin(), b.end()}; }

std::vector<int64_t> frame_pts(const std::string& video) {
  std::vector<int64_t> pts;
  for (const auto& p : media::list_video_packets(video)) pts.push_back(p.pts_ns);
  std::sort(pts.begin(), pts.end());
  return pts;
}

std::string slurp(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), {}};
}

}  // namespace

TEST(Vpt, KeyNamesMapToWindowsVirtualKeys) {
  using convert::VptKeys;
  EXPECT_EQ(convert::vpt_key_vk("key.keyboard.w", VptKeys::Actions), 'W');
  EXPECT_EQ(convert::vpt_key_vk("key.keyboard.left.shift", VptKeys::Actions), 0xA0);
  EXPECT_EQ(convert::vpt_key_vk("key.keyboard.left.control", VptKeys::Actions), 0xA2);
  EXPECT_EQ(convert::vpt_key_vk("key.keyboard.escape", VptKeys::Actions), 0x1B);
  EXPECT_EQ(convert::vpt_key_vk("key.keyboard.9", VptKeys::Actions), '9');
  EXPECT_EQ(convert::vpt_key_vk("key.keyboard.f3", VptKeys::Actions), std::nullopt);  // not an action
  EXPECT_EQ(convert::vpt_key_vk("key.keyboard.f3", VptKeys::All), 0x72);
  EXPECT_EQ(convert::vpt_key_vk("key.keyboard.left.alt", VptKeys::All), 0xA4);
  EXPECT_EQ(convert::vpt_key_vk("key.keyboard.keypad.7", VptKeys::All), 0x67);
  EXPECT_EQ(convert::vpt_key_vk("key.keyboard.grave.accent", VptKeys::All), 0xC0);
  EXPECT_EQ(convert::vpt_key_vk("key.keyboard.world.1", VptKeys::All), std::nullopt);
  int actions = 0;
  for (const char* k : {"escape",
                        "s",
                        "q",
                        "w",
                        "1",
                        "2",
                        "3",
                        "4",
                        "5",
                        "6",
                        "7",
                        "8",
                        "9",
                        "e",
                        "space",
                        "a",
                        "d",
                        "left.shift",
                        "left.control",
                        "f"})
    actions += convert::vpt_key_vk(std::string("key.keyboard.") + k, VptKeys::Actions).has_value();
  EXPECT_EQ(actions, 20);
}

TEST(Vpt, EveryTickKeysButtonsAndDeltasSurviveAndFramesAreTheVideos) {
  const std::string d = dir("vpt_every_tick");
  auto ticks = vpt_script(120);
  std::string jsonl = vpt_episode(d + "/in", "cheeky-cornflower-setter-02e496ce4abb-20220421-092639", ticks);
  auto r = convert::convert_vpt(jsonl, batch(d + "/out"), {});
  ASSERT_EQ(r.status, convert::Status::Complete) << (r.problems.empty() ? r.error : r.problems[0]);
  EXPECT_EQ(r.ticks, 120u);
  EXPECT_EQ(r.frames, 120u);
  EXPECT_EQ(r.gui_ticks, 10u);
  EXPECT_EQ(r.mcap, d + "/out/cheeky-cornflower-setter-02e496ce4abb-20220421-092639.mcap");

  auto msgs = read_all(r.mcap);
  ASSERT_FALSE(msgs.empty());
  // window first, as the OWA converter writes it
  EXPECT_EQ(msgs[0].topic, "window");
  EXPECT_EQ(msgs[0].json, R"({"title":"VPT-)" + r.mcap + R"(","rect":[0,0,1280,720],"hWnd":-1})");
  // one screen message per video frame, at tick k x 50 ms, pointing at the frame's own pts
  std::vector<int64_t> pts = frame_pts(d + "/in/cheeky-cornflower-setter-02e496ce4abb-20220421-092639.mp4");
  ASSERT_EQ(pts.size(), 120u);
  std::vector<const Msg*> screens;
  for (const auto& m : msgs)
    if (m.topic == "screen") screens.push_back(&m);
  ASSERT_EQ(screens.size(), 120u);
  for (size_t k = 0; k < screens.size(); ++k) {
    const auto& s = std::get<owa::ScreenCaptured>(screens[k]->message);
    EXPECT_EQ(screens[k]->log_time, k * 50'000'000u);
    EXPECT_EQ(s.utc_ns, int64_t(k) * 50'000'000);
    ASSERT_TRUE(s.media_ref);
    EXPECT_EQ(s.media_ref->uri, "../in/cheeky-cornflower-setter-02e496ce4abb-20220421-092639.mp4");
    EXPECT_EQ(s.media_ref->pts_ns, pts[k]);
    EXPECT_EQ(s.shape, (owa::Shape{640, 360}));
    EXPECT_EQ(s.source_shape, (owa::Shape{1280, 720}));
  }
  // tick i's events at (i+1) x 50 ms, after that time's screen message
  auto states = replay(msgs);
  for (size_t i = 0; i < ticks.size(); ++i) {
    uint64_t t = (i + 1) * 50'000'000;
    InputState s = state_at(states, t);
    EXPECT_EQ(s.keys, mapped(ticks[i].keys, convert::VptKeys::Actions)) << "tick " << i;
    EXPECT_EQ(s.buttons, buttons_of(ticks[i].buttons)) << "tick " << i;
    EXPECT_EQ(s.dx, int64_t(std::nearbyint(ticks[i].dx))) << "tick " << i;
    EXPECT_EQ(s.dy, int64_t(std::nearbyint(ticks[i].dy))) << "tick " << i;
  }
  for (size_t k = 1; k < msgs.size(); ++k) {
    EXPECT_LE(msgs[k - 1].log_time, msgs[k].log_time);
    if (msgs[k].topic == "screen" && msgs[k - 1].log_time == msgs[k].log_time) {
      EXPECT_TRUE(msgs[k - 1].topic == "screen" || msgs[k - 1].topic == "window")
          << "a screen message comes before the input events of its time";
    }
  }
  // the record that makes a second run skip it
  auto rec = convert_record(r.mcap);
  EXPECT_EQ(rec["converter"], "vpt");
  EXPECT_EQ(rec["status"], "complete");
  EXPECT_EQ(rec["ticks"], "120");
  EXPECT_EQ(rec["video"], "../in/cheeky-cornflower-setter-02e496ce4abb-20220421-092639.mp4");
  EXPECT_FALSE(fs::exists(d + "/out/cheeky-cornflower-setter-02e496ce4abb-20220421-092639.mcap.tmp"));
}

TEST(Vpt, MessagesAreTheOwaConvertersJson) {
  const std::string d = dir("vpt_json");
  std::vector<VptFixtureTick> ticks(3);
  ticks[0].keys = {"key.keyboard.w", "key.keyboard.f3"};
  ticks[0].dx = 2.5, ticks[0].dy = -0.5;  // round half to even, as Python's round(): 2, 0
  ticks[1].keys = {"key.keyboard.w", "key.keyboard.left.shift"};
  ticks[1].buttons = {1};
  ticks[1].dx = 3.5;  // 4
  ticks[2].keys = {};
  std::string jsonl = vpt_episode(d, "ep", ticks);
  auto r = convert::convert_vpt(jsonl, batch(d + "/out"), {});
  ASSERT_EQ(r.status, convert::Status::Complete);
  std::vector<std::string> lines;
  for (const auto& m : read_all(r.mcap)) lines.push_back(m.topic + " " + std::to_string(m.log_time) + " " + m.json);
  std::vector<std::string> want = {
      R"(window 0 {"title":"VPT-)" + r.mcap + R"(","rect":[0,0,1280,720],"hWnd":-1})",
      R"(screen 0 {"utc_ns":0,"source_shape":[1280,720],"shape":[640,360],"media_ref":{"uri":"../ep.mp4","pts_ns":0}})",
      R"(screen 50000000 {"utc_ns":50000000,"source_shape":[1280,720],"shape":[640,360],"media_ref":{"uri":"../ep.mp4","pts_ns":50000000}})",
      R"(keyboard 50000000 {"event_type":"press","vk":87,"timestamp":50000000})",
      R"(mouse/raw 50000000 {"last_x":2,"last_y":0,"us_flags":0,"button_flags":0,"button_data":0,"timestamp":50000000})",
      R"(screen 100000000 {"utc_ns":100000000,"source_shape":[1280,720],"shape":[640,360],"media_ref":{"uri":"../ep.mp4","pts_ns":100000000}})",
      R"(keyboard 100000000 {"event_type":"press","vk":160,"timestamp":100000000})",
      R"(mouse/raw 100000000 {"last_x":4,"last_y":0,"us_flags":0,"button_flags":0,"button_data":0,"timestamp":100000000})",
      R"(mouse/raw 100000000 {"last_x":0,"last_y":0,"us_flags":0,"button_flags":4,"button_data":0,"timestamp":100000000})",
      R"(keyboard 150000000 {"event_type":"release","vk":87,"timestamp":150000000})",
      R"(keyboard 150000000 {"event_type":"release","vk":160,"timestamp":150000000})",
      R"(mouse/raw 150000000 {"last_x":0,"last_y":0,"us_flags":0,"button_flags":8,"button_data":0,"timestamp":150000000})",
  };
  EXPECT_EQ(lines, want);
  ASSERT_EQ(r.notes.size(), 1u);
  EXPECT_NE(r.notes[0].find("key.keyboard.f3"), std::string::npos);
}

TEST(Vpt, AllKeysHotbarTapsStuckAttackAndTheMilliClock) {
  const std::string d = dir("vpt_options");
  std::vector<VptFixtureTick> ticks(6);
  for (int i = 0; i < 6; ++i) ticks[i].milli = 1649575088006 + 50 * i + (i == 5 ? -120 : 0);  // tick 5 goes back
  ticks[0].buttons = {0}, ticks[0].new_buttons = {0};  // attack down from the start: stuck
  ticks[1].buttons = {0};
  ticks[2].buttons = {0}, ticks[2].new_buttons = {0};  // pressed again: real from here
  ticks[3].buttons = {0};
  ticks[0].hotbar = ticks[1].hotbar = 2;
  ticks[2].hotbar = ticks[3].hotbar = 5;  // scrolled to slot 6
  ticks[4].hotbar = ticks[5].hotbar = 5;
  ticks[1].keys = {"key.keyboard.f3", "key.keyboard.left.alt"};
  std::string jsonl = vpt_episode(d, "ep", ticks);
  convert::VptOptions o;
  o.keys = convert::VptKeys::All;
  o.hotbar_keys = true;
  o.fix_stuck_attack = true;
  o.clock = convert::VptClock::Milli;
  auto r = convert::convert_vpt(jsonl, batch(d + "/out"), o);
  ASSERT_EQ(r.status, convert::Status::Complete);
  auto msgs = read_all(r.mcap);
  auto at = [&](int step) { return uint64_t(ticks[step].milli) * 1'000'000; };
  // step times: milli of the step (tick 5's is clamped to tick 4's), the last one 50 ms after
  std::vector<uint64_t> screen_times;
  for (const auto& m : msgs)
    if (m.topic == "screen") screen_times.push_back(m.log_time);
  EXPECT_EQ(screen_times, (std::vector<uint64_t>{at(0), at(1), at(2), at(3), at(4), at(4)}));
  bool clamp_note = false;
  for (const auto& n : r.notes) clamp_note |= n.find("line 6 (tick 5): milli goes back by 70 ms") != std::string::npos;
  EXPECT_TRUE(clamp_note);
  auto states = replay(msgs);
  InputState s1 = state_at(states, at(2));  // tick 1 (written with step 2)
  EXPECT_EQ(s1.keys, (std::set<int64_t>{0x72, 0xA4}));
  EXPECT_TRUE(s1.buttons.empty()) << "stuck attack dropped";
  InputState s2 = state_at(states, at(3));  // tick 2: the slot changes to 5 -> key '6' tapped
  EXPECT_EQ(s2.keys, (std::set<int64_t>{'6'}));
  EXPECT_EQ(s2.buttons, (std::set<int>{0}));
  InputState s3 = state_at(states, at(4));  // ticks 3 and 4 (tick 4 on the clamped time of step 5 = step 4)
  EXPECT_TRUE(s3.keys.empty());
}

TEST(Vpt, MalformedLineConvertsTheTicksBeforeIt) {
  const std::string d = dir("vpt_bad_json");
  auto ticks = vpt_script(60);
  std::string jsonl = vpt_episode(d, "ep", ticks);
  {
    std::string text = slurp(jsonl);
    size_t pos = 0;
    for (int i = 0; i < 40; ++i) pos = text.find('\n', pos) + 1;
    text.insert(pos + 10, "}{");  // line 41 (tick 40) broken
    std::ofstream(jsonl, std::ios::binary | std::ios::trunc) << text;
  }
  auto r = convert::convert_vpt(jsonl, batch(d + "/out"), {});
  ASSERT_EQ(r.status, convert::Status::Partial);
  EXPECT_EQ(r.ticks, 40u);
  EXPECT_EQ(r.frames, 41u);
  ASSERT_EQ(r.problems.size(), 1u) << r.problems[1];
  EXPECT_NE(r.problems[0].find(jsonl + ": line 41 (tick 40): not valid JSON"), std::string::npos) << r.problems[0];
  EXPECT_NE(r.problems[0].find("ticks 40..59 are not converted"), std::string::npos) << r.problems[0];
  auto rec = convert_record(r.mcap);
  EXPECT_EQ(rec["status"], "partial");
  EXPECT_EQ(rec["problems"], r.problems[0]);
  // strict: no output at all
  auto b = batch(d + "/strict");
  b.strict = true;
  auto s = convert::convert_vpt(jsonl, b, {});
  EXPECT_EQ(s.status, convert::Status::Failed);
  EXPECT_FALSE(fs::exists(s.mcap));
}

TEST(Vpt, BlankLinesAndCrlf) {
  const std::string d = dir("vpt_blank");
  auto ticks = vpt_script(12);
  std::string jsonl = vpt_episode(d, "ep", ticks);
  std::string text = slurp(jsonl);
  // CRLF line ends and blank lines at the end are fine
  std::string crlf;
  for (char c : text) crlf += c == '\n' ? std::string("\r\n") : std::string(1, c);
  std::ofstream(jsonl, std::ios::binary | std::ios::trunc) << crlf << "\r\n\n  \n";
  auto r = convert::convert_vpt(jsonl, batch(d + "/out"), {});
  EXPECT_EQ(r.status, convert::Status::Complete) << (r.problems.empty() ? r.error : r.problems[0]);
  EXPECT_EQ(r.ticks, 12u);
  // a blank line inside is damage: the ticks before it are converted
  size_t pos = 0;
  for (int i = 0; i < 5; ++i) pos = text.find('\n', pos) + 1;
  std::ofstream(jsonl, std::ios::binary | std::ios::trunc) << text.substr(0, pos) << "\n" << text.substr(pos);
  r = convert::convert_vpt(jsonl, batch(d + "/out"), {});
  ASSERT_EQ(r.status, convert::Status::Partial);
  EXPECT_EQ(r.ticks, 5u);
  ASSERT_FALSE(r.problems.empty());
  EXPECT_EQ(r.problems[0], jsonl +
                               ": line 6 (tick 5): empty line (one JSON object per tick expected); ticks 5..12 are "
                               "not converted");
}

TEST(Vpt, MissingAndWrongFieldsNameTheLineAndField) {
  const std::string f = "x.jsonl";
  auto err = [&](const std::string& line) {
    try {
      convert::parse_vpt_line(line, f, 7);
    } catch (const convert::Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_EQ(err(R"({"keyboard":{"keys":[]}})"), "x.jsonl: line 7 (tick 6): missing field mouse");
  EXPECT_EQ(err(R"({"mouse":{"dy":0,"buttons":[]},"keyboard":{"keys":[]}})"),
            "x.jsonl: line 7 (tick 6): missing field mouse.dx");
  EXPECT_EQ(err(R"({"mouse":{"dx":"1","dy":0,"buttons":[]},"keyboard":{"keys":[]}})"),
            "x.jsonl: line 7 (tick 6): mouse.dx is string, expected a number");
  EXPECT_EQ(err(R"({"mouse":{"dx":1,"dy":0,"buttons":[]},"keyboard":{}})"),
            "x.jsonl: line 7 (tick 6): missing field keyboard.keys");
  EXPECT_EQ(err(R"({"mouse":{"dx":1,"dy":0,"buttons":[0.5]},"keyboard":{"keys":[]}})"),
            "x.jsonl: line 7 (tick 6): mouse.buttons holds number, expected integers (button numbers)");
  EXPECT_EQ(err(R"({"mouse":{"dx":1,"dy":0,"buttons":[]},"keyboard":{"keys":[3]}})"),
            "x.jsonl: line 7 (tick 6): keyboard.keys holds number, expected key names");
  EXPECT_EQ(err(R"({"mouse":{"dx":1,"dy":0,"buttons":[]},"keyboard":{"keys":[]},"hotbar":9})"),
            "x.jsonl: line 7 (tick 6): hotbar is 9, expected a slot 0..8");
  EXPECT_EQ(err("[1,2]"), "x.jsonl: line 7 (tick 6): a JSON array, expected an object");
  EXPECT_NE(err(R"({"mouse":)").find("x.jsonl: line 7 (tick 6): not valid JSON"), std::string::npos);
  auto t = convert::parse_vpt_line(
      R"({"mouse":{"dx":1.5,"dy":-2,"buttons":[0,2]},"keyboard":{"keys":["key.keyboard.w"]}})", f, 1);
  EXPECT_EQ(t.dx, 1.5);
  EXPECT_EQ(t.buttons, (std::vector<int>{0, 2}));
  EXPECT_FALSE(t.gui_open);
  EXPECT_FALSE(t.hotbar);
}

TEST(Vpt, TicksAndFramesThatDisagreeAreReported) {
  const std::string d = dir("vpt_counts");
  auto ticks = vpt_script(50);
  // a video shorter than the action file: the ticks without a frame are left out
  std::string a = vpt_episode(d + "/short", "ep", ticks, 30);
  auto r = convert::convert_vpt(a, batch(d + "/out_short"), {});
  ASSERT_EQ(r.status, convert::Status::Partial);
  EXPECT_EQ(r.ticks, 30u);
  EXPECT_EQ(r.frames, 30u);
  ASSERT_EQ(r.problems.size(), 1u);
  EXPECT_NE(r.problems[0].find(a + ": line 31 (tick 30): the video ep.mp4 has 30 frames for 50 ticks; ticks 30..49 "
                                   "are not converted"),
            std::string::npos)
      << r.problems[0];
  // a video longer: frames after the last tick's are left out
  std::string b = vpt_episode(d + "/long", "ep", ticks, 60);
  auto l = convert::convert_vpt(b, batch(d + "/out_long"), {});
  ASSERT_EQ(l.status, convert::Status::Partial);
  EXPECT_EQ(l.ticks, 50u);
  EXPECT_EQ(l.frames, 51u);
  ASSERT_EQ(l.problems.size(), 1u);
  EXPECT_NE(l.problems[0].find("frames 51..59 have no action tick"), std::string::npos) << l.problems[0];
  // one frame more than ticks is the normal end (the frame after the last tick): complete
  std::string c = vpt_episode(d + "/plus1", "ep", ticks, 51);
  EXPECT_EQ(convert::convert_vpt(c, batch(d + "/out_plus1"), {}).status, convert::Status::Complete);
}

TEST(Vpt, VideoCutShortConvertsUpToTheDamage) {
  const std::string d = dir("vpt_cut_video");
  auto ticks = vpt_script(80);
  std::string jsonl = vpt_episode(d, "ep", ticks);
  write_vpt_video(d + "/ep.mp4", 80, "-movflags +faststart");
  fs::resize_file(d + "/ep.mp4", fs::file_size(d + "/ep.mp4") * 6 / 10);
  auto r = convert::convert_vpt(jsonl, batch(d + "/out"), {});
  ASSERT_EQ(r.status, convert::Status::Partial) << r.error;
  EXPECT_GT(r.ticks, 10u);
  EXPECT_LT(r.ticks, 80u);
  ASSERT_GE(r.problems.size(), 2u);
  EXPECT_NE(r.problems[0].find("ep.mp4: "), std::string::npos) << r.problems[0];
  EXPECT_NE(r.problems[1].find("frames for 80 ticks"), std::string::npos) << r.problems[1];
  // every frame referenced is in the part that is there
  auto pts = frame_pts(d + "/ep.mp4");
  for (const auto& m : read_all(r.mcap))
    if (m.topic == "screen") {
      EXPECT_TRUE(
          std::binary_search(pts.begin(), pts.end(), *std::get<owa::ScreenCaptured>(m.message).media_ref->pts_ns));
    }
  // a video without its index (moov) cannot be used at all
  write_vpt_video(d + "/ep.mp4", 80);
  fs::resize_file(d + "/ep.mp4", fs::file_size(d + "/ep.mp4") / 2);
  auto f = convert::convert_vpt(jsonl, batch(d + "/out2"), {});
  EXPECT_EQ(f.status, convert::Status::Failed);
  EXPECT_NE(f.error.find("video unreadable"), std::string::npos) << f.error;
  EXPECT_FALSE(fs::exists(f.mcap));
}

TEST(Vpt, NoVideoOrNoTicksFail) {
  const std::string d = dir("vpt_fail");
  write_vpt_jsonl(d + "/a.jsonl", vpt_script(5));
  auto r = convert::convert_vpt(d + "/a.jsonl", batch(d + "/out"), {});
  EXPECT_EQ(r.status, convert::Status::Failed);
  EXPECT_EQ(r.error, d + "/a.jsonl: no video a.mp4 next to it");
  write_vpt_video(d + "/b.mp4", 5);
  std::ofstream(d + "/b.jsonl") << "\n\n";
  r = convert::convert_vpt(d + "/b.jsonl", batch(d + "/out"), {});
  EXPECT_EQ(r.status, convert::Status::Failed);
  EXPECT_NE(r.error.find("no action ticks"), std::string::npos) << r.error;
  std::ofstream(d + "/b.jsonl") << "{\"mouse\": 3}\n";
  r = convert::convert_vpt(d + "/b.jsonl", batch(d + "/out"), {});
  EXPECT_EQ(r.status, convert::Status::Failed);
  EXPECT_NE(r.error.find("line 1 (tick 0): mouse is not an object"), std::string::npos) << r.error;
}

TEST(Vpt, BatchShardsSkipsUpToDateOutputsAndRefusesNameClashes) {
  const std::string d = dir("vpt_batch");
  for (int i = 0; i < 5; ++i) vpt_episode(d + "/data", "ep" + std::to_string(i), vpt_script(20, i));
  auto b = batch(d + "/out");
  std::vector<std::string> seen;
  auto on = [&](const convert::EpisodeResult& r) { seen.push_back(fs::path(r.input).filename().string()); };
  b.shard_index = 1, b.shard_count = 2;
  auto s = convert::convert_vpt_batch({d + "/data"}, b, {}, on);
  EXPECT_EQ(s.inputs, 5u);
  EXPECT_EQ(s.selected, 2u);
  EXPECT_EQ(seen, (std::vector<std::string>{"ep1.jsonl", "ep3.jsonl"}));
  b.shard_index = 0, b.shard_count = 1;
  seen.clear();
  s = convert::convert_vpt_batch({d + "/data"}, b, {}, on);
  EXPECT_EQ(s.complete, 3u);
  EXPECT_EQ(s.skipped, 2u);
  // the action file changed: converted again; other options: converted again
  std::ofstream(d + "/data/ep0.jsonl", std::ios::app) << "";
  fs::last_write_time(d + "/data/ep0.jsonl", fs::last_write_time(d + "/data/ep0.jsonl") + std::chrono::seconds(5));
  s = convert::convert_vpt_batch({d + "/data"}, b, {}, nullptr);
  EXPECT_EQ(s.complete, 1u);
  EXPECT_EQ(s.skipped, 4u);
  convert::VptOptions all;
  all.keys = convert::VptKeys::All;
  s = convert::convert_vpt_batch({d + "/data"}, b, all, nullptr);
  EXPECT_EQ(s.complete, 5u);
  b.overwrite = true;
  s = convert::convert_vpt_batch({d + "/data/ep2.mp4"}, b, all, nullptr);  // a video names its episode
  EXPECT_EQ(s.complete, 1u);
  // two episodes with one name in different folders would share an output
  vpt_episode(d + "/other", "ep2", vpt_script(5));
  EXPECT_THROW(convert::convert_vpt_batch({d + "/data", d + "/other"}, b, {}, nullptr), convert::Error);
  EXPECT_THROW(convert::convert_vpt_batch({d + "/nothing"}, b, {}, nullptr), convert::Error);
}
