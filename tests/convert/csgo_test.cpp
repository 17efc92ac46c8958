// owl convert csgo's library: fixture HDF5 files in the dataset's layout converted and read back.
#include "convert/csgo.hpp"

#include "convert/errors.hpp"
#include "fixtures.hpp"
#include "media/probe.hpp"
#include "media/video_reader.hpp"
#include "read_back.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

using namespace d2e;
using namespace d2e::convert_test;
namespace fs = std::filesystem;

namespace {

convert::CsgoOptions fast() {
  convert::CsgoOptions o;
  o.video.preset = "ultrafast";
  return o;
}

int64_t frame_ns(int i) { return int64_t(i) * 62'500'000; }

}  // namespace

TEST(Csgo, ActionVectorsDecodeAsTheDatasetDefinesThem) {
  CsgoFixtureFrame f;
  f.keys = {0, 4, 10};  // w, space, r
  f.left = true;
  f.xbin = 0, f.ybin = 14;  // -1000, +200
  auto v = csgo_vector(f);
  auto a = convert::decode_csgo_action(v.data());
  EXPECT_EQ(a.keys, (std::vector<int>{0, 4, 10}));
  EXPECT_TRUE(a.left);
  EXPECT_FALSE(a.right);
  EXPECT_EQ(a.dx, -1000);
  EXPECT_EQ(a.dy, 200);
  // the zero bins (11 of x, 7 of y) are no movement; so is a vector with no bin set
  f = {};
  v = csgo_vector(f);
  a = convert::decode_csgo_action(v.data());
  EXPECT_EQ(a.dx, 0);
  EXPECT_EQ(a.dy, 0);
  std::vector<double> zero(51, 0.0);
  a = convert::decode_csgo_action(zero.data());
  EXPECT_TRUE(a.keys.empty());
  EXPECT_EQ(a.dx, 0);
  // soft values (a model's output written back): > 0.5 counts, the largest bin wins (first on ties)
  std::vector<double> soft(51, 0.0);
  soft[1] = 0.51, soft[2] = 0.5, soft[12] = 0.9;
  soft[13 + 3] = 0.6, soft[13 + 20] = 0.6;
  soft[36 + 9] = 0.4;
  a = convert::decode_csgo_action(soft.data());
  EXPECT_EQ(a.keys, (std::vector<int>{1}));
  EXPECT_TRUE(a.right);
  EXPECT_EQ(a.dx, -200);
  EXPECT_EQ(a.dy, 0);
  EXPECT_EQ(convert::kCsgoKeyVk[5], 0x11);  // ctrl: VK_CONTROL, as the OWA converter
  EXPECT_EQ(convert::kCsgoKeyVk[6], 0x10);  // shift: VK_SHIFT
}

TEST(Csgo, EveryFrameKeysClicksAndDeltasSurviveAndTheVideoHoldsTheFrames) {
  const std::string d = dir("csgo_every_frame");
  auto frames = csgo_script(100);
  write_csgo_hdf5(d + "/hdf5_dm_july2021_expert_7.hdf5", frames);
  auto r = convert::convert_csgo(d + "/hdf5_dm_july2021_expert_7.hdf5", batch(d + "/out"), fast());
  ASSERT_EQ(r.status, convert::Status::Complete) << r.error << (r.problems.empty() ? "" : r.problems[0]);
  EXPECT_EQ(r.frames, 100u);
  EXPECT_EQ(r.mcap, d + "/out/hdf5_dm_july2021_expert_7.mcap");
  EXPECT_EQ(r.video, d + "/out/hdf5_dm_july2021_expert_7.mkv");
  ASSERT_TRUE(fs::exists(r.video));

  // the video: 280x150, 16 fps, keyframe every 30, no B-frames
  media::VideoProbe p = media::probe_video(r.video);
  EXPECT_EQ(p.width, 280);
  EXPECT_EQ(p.height, 150);
  EXPECT_EQ(p.frame_count, 100);
  EXPECT_EQ(p.b_frames, 0);
  EXPECT_EQ(p.keyframe_interval_frames.min, 30);
  EXPECT_EQ(p.keyframe_interval_frames.max, 30);
  EXPECT_NEAR(p.average_fps, 16.0, 0.05);
  std::vector<int64_t> pts;
  for (const auto& pk : media::list_video_packets(r.video)) pts.push_back(pk.pts_ns);

  auto msgs = read_all(r.mcap);
  std::vector<const Msg*> screens, windows;
  for (const auto& m : msgs) {
    if (m.topic == "screen") screens.push_back(&m);
    if (m.topic == "window") windows.push_back(&m);
  }
  ASSERT_EQ(screens.size(), 100u);
  // a window message each second (frames 0, 16, 32, ...), as the OWA converter writes them
  ASSERT_EQ(windows.size(), 7u);
  for (size_t k = 0; k < windows.size(); ++k) {
    EXPECT_EQ(windows[k]->log_time, k * 1'000'000'000u);
    EXPECT_EQ(windows[k]->json, R"({"title":"Counter-Strike: Global Offensive","rect":[0,0,280,150],"hWnd":1})");
  }
  media::VideoReader reader(r.video);
  for (int i = 0; i < 100; ++i) {
    const auto& s = std::get<owa::ScreenCaptured>(screens[i]->message);
    EXPECT_EQ(screens[i]->log_time, uint64_t(frame_ns(i)));
    EXPECT_EQ(s.utc_ns, frame_ns(i));
    EXPECT_EQ(s.shape, (owa::Shape{280, 150}));
    EXPECT_EQ(s.source_shape, (owa::Shape{280, 150}));
    ASSERT_TRUE(s.media_ref);
    EXPECT_EQ(s.media_ref->uri, "hdf5_dm_july2021_expert_7.mkv");
    EXPECT_EQ(*s.media_ref->pts_ns, pts[i]) << "the container's own time of frame " << i;
    EXPECT_LE(std::llabs(*s.media_ref->pts_ns - frame_ns(i)), 500'000);  // Matroska keeps milliseconds
    if (i % 9 == 0) {
      // the frame at that time is frame i, in its colours: the dataset's BGR shown as RGB
      media::Image img = reader.frame_at(*s.media_ref->pts_ns);
      auto want = csgo_pixels(i);
      const int on_bar = (i % 14) * 20 + 10, off_bar = ((i % 14 + 7) % 14) * 20 + 10;
      for (int px : {on_bar, off_bar}) {
        const uint8_t* got = img.data.data() + (75 * 280 + px) * 3;
        const uint8_t* bgr = want.data() + (75 * 280 + px) * 3;
        EXPECT_NEAR(got[0], bgr[2], 6) << "R of frame " << i << " at x " << px;
        EXPECT_NEAR(got[1], bgr[1], 6) << "G of frame " << i << " at x " << px;
        EXPECT_NEAR(got[2], bgr[0], 6) << "B of frame " << i << " at x " << px;
      }
    }
  }
  // each frame's action: keys, clicks and bin deltas at the frame's time
  auto states = replay(msgs);
  for (int i = 0; i < 100; ++i) {
    InputState s = state_at(states, uint64_t(frame_ns(i)));
    std::set<int64_t> keys;
    for (int k : frames[i].keys) keys.insert(convert::kCsgoKeyVk[k]);
    EXPECT_EQ(s.keys, keys) << "frame " << i;
    std::set<int> buttons;
    if (frames[i].left) buttons.insert(0);
    if (frames[i].right) buttons.insert(1);
    EXPECT_EQ(s.buttons, buttons) << "frame " << i;
    EXPECT_EQ(s.dx, convert::kCsgoMouseX[frames[i].xbin]) << "frame " << i;
    EXPECT_EQ(s.dy, convert::kCsgoMouseY[frames[i].ybin]) << "frame " << i;
  }
  // kill/death flags are kept in the record
  auto rec = convert_record(r.mcap);
  std::string kills;
  for (int i = 0; i < 100; ++i)
    if (frames[i].kill) kills += (kills.empty() ? "" : ",") + std::to_string(i);
  EXPECT_FALSE(kills.empty());
  EXPECT_EQ(rec["kill_frames"], kills);
  EXPECT_EQ(rec["status"], "complete");
  EXPECT_EQ(rec["video"], "hdf5_dm_july2021_expert_7.mkv");
  EXPECT_EQ(rec["video_size"], std::to_string(fs::file_size(r.video)));
  // nothing left behind but the two outputs
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(d + "/out")) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  EXPECT_EQ(names, (std::vector<std::string>{"hdf5_dm_july2021_expert_7.mcap", "hdf5_dm_july2021_expert_7.mkv"}));
}

TEST(Csgo, MessagesAreTheOwaConvertersJson) {
  const std::string d = dir("csgo_json");
  std::vector<CsgoFixtureFrame> frames(3);
  frames[0].keys = {0, 5};  // w, ctrl
  frames[0].left = true;
  frames[0].xbin = 12, frames[0].ybin = 6;  // +2, -2
  frames[1].keys = {5};
  frames[1].left = true, frames[1].right = true;
  frames[2] = {};
  write_csgo_hdf5(d + "/a.hdf5", frames);
  convert::CsgoOptions o = fast();
  o.container = "mp4";  // exact frame times: 62.5 ms
  auto r = convert::convert_csgo(d + "/a.hdf5", batch(d), o);
  ASSERT_EQ(r.status, convert::Status::Complete) << r.error;
  std::vector<std::string> lines;
  for (const auto& m : read_all(r.mcap)) lines.push_back(m.topic + " " + std::to_string(m.log_time) + " " + m.json);
  std::vector<std::string> want = {
      R"(window 0 {"title":"Counter-Strike: Global Offensive","rect":[0,0,280,150],"hWnd":1})",
      R"(screen 0 {"utc_ns":0,"source_shape":[280,150],"shape":[280,150],"media_ref":{"uri":"a.mp4","pts_ns":0}})",
      R"(keyboard 0 {"event_type":"press","vk":87,"timestamp":0})",
      R"(keyboard 0 {"event_type":"press","vk":17,"timestamp":0})",
      R"(mouse/raw 0 {"last_x":2,"last_y":-2,"us_flags":0,"button_flags":0,"button_data":0,"timestamp":0})",
      R"(mouse/raw 0 {"last_x":0,"last_y":0,"us_flags":0,"button_flags":1,"button_data":0,"timestamp":0})",
      R"(screen 62500000 {"utc_ns":62500000,"source_shape":[280,150],"shape":[280,150],"media_ref":{"uri":"a.mp4","pts_ns":62500000}})",
      R"(keyboard 62500000 {"event_type":"release","vk":87,"timestamp":62500000})",
      R"(mouse/raw 62500000 {"last_x":0,"last_y":0,"us_flags":0,"button_flags":4,"button_data":0,"timestamp":62500000})",
      R"(screen 125000000 {"utc_ns":125000000,"source_shape":[280,150],"shape":[280,150],"media_ref":{"uri":"a.mp4","pts_ns":125000000}})",
      R"(keyboard 125000000 {"event_type":"release","vk":17,"timestamp":125000000})",
      R"(mouse/raw 125000000 {"last_x":0,"last_y":0,"us_flags":0,"button_flags":2,"button_data":0,"timestamp":125000000})",
      R"(mouse/raw 125000000 {"last_x":0,"last_y":0,"us_flags":0,"button_flags":8,"button_data":0,"timestamp":125000000})",
  };
  EXPECT_EQ(lines, want);
}

TEST(Csgo, DamagedFramesEndTheConversionThereAndNameTheFrame) {
  const std::string d = dir("csgo_damage");
  auto frames = csgo_script(40);
  struct Case {
    const char* name;
    CsgoDamage damage;
    uint64_t converted;
    std::string problem;
  } cases[] = {
      {"missing_y",
       {.missing_y = 12},
       12,
       "frame 12: dataset 'frame_12_y' is missing; frames 12..39 are not converted"},
      {"wrong_y",
       {.wrong_y_shape = 5},
       5,
       "frame 5: frame_5_y has shape (50,), expected (51,) (11 keys, 2 clicks, 23 mouse-x bins, 15 mouse-y bins)"},
      {"gap",
       {.gap = 30},
       30,
       "frame 30: dataset frame_30_x is missing (the file has 39 frame_<i>_x datasets, up to "
       "frame_39_x); frames 30.. are not converted"},
      {"float_x", {.float_pixels = 3}, 3, "frame 3: frame_3_x holds float64, expected uint8 pixels"},
  };
  for (const auto& c : cases) {
    std::string in = d + "/" + c.name + ".hdf5";
    write_csgo_hdf5(in, frames, c.damage);
    auto r = convert::convert_csgo(in, batch(d + "/out"), fast());
    ASSERT_EQ(r.status, convert::Status::Partial) << c.name << ": " << r.error;
    EXPECT_EQ(r.frames, c.converted) << c.name;
    ASSERT_EQ(r.problems.size(), 1u) << c.name;
    EXPECT_EQ(r.problems[0].rfind(in + ": ", 0), 0u) << r.problems[0];
    EXPECT_NE(r.problems[0].find(c.problem), std::string::npos) << r.problems[0];
    EXPECT_EQ(media::list_video_packets(r.video).size(), c.converted) << c.name;
    EXPECT_EQ(convert_record(r.mcap)["status"], "partial");
  }
  // damage at frame 0 converts nothing
  write_csgo_hdf5(d + "/first.hdf5", frames, {.missing_y = 0});
  auto r = convert::convert_csgo(d + "/first.hdf5", batch(d + "/out"), fast());
  EXPECT_EQ(r.status, convert::Status::Failed);
  EXPECT_NE(r.error.find("frame 0: dataset 'frame_0_y' is missing"), std::string::npos) << r.error;
  EXPECT_FALSE(fs::exists(d + "/out/first.mcap"));
  EXPECT_FALSE(fs::exists(d + "/out/first.mkv"));
  // --strict: a partial file fails and leaves nothing
  auto b = batch(d + "/strict");
  b.strict = true;
  r = convert::convert_csgo(d + "/missing_y.hdf5", b, fast());
  EXPECT_EQ(r.status, convert::Status::Failed);
  EXPECT_TRUE(fs::is_empty(d + "/strict"));
}

TEST(Csgo, TruncatedForeignAndOddSizedFilesFailClearly) {
  const std::string d = dir("csgo_bad_files");
  write_csgo_hdf5(d + "/cut.hdf5", csgo_script(30));
  fs::resize_file(d + "/cut.hdf5", fs::file_size(d + "/cut.hdf5") / 2);
  auto expect_error = [&](const std::string& in, const std::string& what) {
    try {
      convert::convert_csgo(in, batch(d + "/out"), fast());
      ADD_FAILURE() << in << ": no error";
    } catch (const convert::Error& e) {
      EXPECT_EQ(e.file(), in);
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  expect_error(d + "/cut.hdf5", "truncated HDF5 file");
  std::ofstream(d + "/text.hdf5") << "not hdf5 at all\n";
  expect_error(d + "/text.hdf5", "not an HDF5 file");
  expect_error(d + "/none.hdf5", "no such file");
  hid_t f = H5Fcreate((d + "/empty.hdf5").c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  H5Fclose(f);
  expect_error(d + "/empty.hdf5", "no frame_<i>_x dataset");
  write_csgo_hdf5(d + "/odd.hdf5", csgo_script(3), {}, 151, 280);
  auto r = convert::convert_csgo(d + "/odd.hdf5", batch(d + "/out"), fast());
  EXPECT_EQ(r.status, convert::Status::Failed);
  EXPECT_NE(r.error.find("must be even"), std::string::npos) << r.error;
  EXPECT_TRUE(fs::is_empty(d + "/out"));
}

TEST(Csgo, RgbOptionSkippingAndBatch) {
  const std::string d = dir("csgo_batch");
  fs::create_directories(d + "/in");
  for (int i = 1; i <= 3; ++i)
    write_csgo_hdf5(d + "/in/hdf5_aim_july2021_expert_" + std::to_string(i) + ".hdf5", csgo_script(8, i));
  auto b = batch(d + "/out");
  size_t n = 0;
  auto s = convert::convert_csgo_batch({d + "/in"}, b, fast(), [&](const convert::EpisodeResult&) { ++n; });
  EXPECT_EQ(n, 3u);
  EXPECT_EQ(s.complete, 3u);
  s = convert::convert_csgo_batch({d + "/in"}, b, fast(), nullptr);
  EXPECT_EQ(s.skipped, 3u);
  // the video went missing: converted again
  fs::remove(d + "/out/hdf5_aim_july2021_expert_2.mkv");
  s = convert::convert_csgo_batch({d + "/in"}, b, fast(), nullptr);
  EXPECT_EQ(s.complete, 1u);
  EXPECT_EQ(s.skipped, 2u);
  // rgb: channels taken as they are
  auto o = fast();
  o.channels = convert::ChannelOrder::RGB;
  b.shard_index = 0, b.shard_count = 3;
  s = convert::convert_csgo_batch({d + "/in"}, b, o, nullptr);
  EXPECT_EQ(s.selected, 1u);
  EXPECT_EQ(s.complete, 1u);
  media::VideoReader reader(d + "/out/hdf5_aim_july2021_expert_1.mkv");
  media::Image img = reader.frame_at(0);
  auto want = csgo_pixels(0);
  const uint8_t* got = img.data.data() + (75 * 280 + 200) * 3;
  EXPECT_NEAR(got[0], want[(75 * 280 + 200) * 3 + 0], 6);  // R = the stored first channel
  EXPECT_NEAR(got[2], want[(75 * 280 + 200) * 3 + 2], 6);
}
